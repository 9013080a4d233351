// Cost of one closed loop of each paper example with each integrator: RHS evaluations, steps and
// wall time (median over repetitions, one thread), at 10x looser, the default and 100x tighter
// tolerances, with the relative error of theta_hat(20 s) against a CVODE run at 1000x tighter.
//
//   build/bench_closed_loop [--quick]
//
// --quick runs fewer repetitions and skips the slow explicit runs of Example 1.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;

namespace {

struct Row {
  RunSummary summary;
  double median_s = 0.0;
  int reps = 0;
};

Row Measure(const ClosedLoop& loop, const TheoremBound& bound, const SimulationOptions& options,
            int reps) {
  Row row;
  std::vector<double> times;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    row.summary = Simulate(loop, bound, options);
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(times.begin(), times.end());
  row.median_s = times[times.size() / 2];
  row.reps = reps;
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  std::printf("%-8s %-7s %-8s %-8s %-9s %10s %9s %10s %14s %9s %s\n", "example", "method", "rtol",
              "atol", "output_dt", "rhs_evals", "steps", "median_ms", "theta_hat(T)", "rel_err",
              "status");
  for (int example : {2, 1}) {
    const ClosedLoop loop(ExampleByNumber(example));
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
    SimulationOptions reference_options;
    reference_options.output_dt = 20.0;
    reference_options.integrator.rtol *= 1e-3;
    reference_options.integrator.atol *= 1e-3;
    reference_options.integrator.method = Method::kCvode;  // independent of the method measured
    const double reference = Simulate(loop, bound, reference_options).theta_hat_final;
    for (Method method : {Method::kNdf, Method::kCvode, Method::kDopri5}) {
      for (double scale : {10.0, 1.0, 0.01}) {
        for (double output_dt : {0.01, 20.0}) {
          SimulationOptions options;
          options.output_dt = output_dt;
          options.integrator.method = method;
          options.integrator.rtol *= scale;
          options.integrator.atol *= scale;
          options.integrator.max_steps = 20'000'000;
          const bool slow = method == Method::kDopri5;
          if (slow && (quick || output_dt < 1.0 || scale > 1.0)) {
            continue;
          }
          const int reps = slow ? 1 : (quick ? 5 : (example == 2 ? 200 : 50));
          const Row row = Measure(loop, bound, options, reps);
          std::printf("%-8d %-7s %-8.0e %-8.0e %-9g %10ld %9ld %10.3f %14.9f %9.1e %s\n",
                      example, ToString(method).c_str(), options.integrator.rtol,
                      options.integrator.atol, output_dt, row.summary.stats.rhs_evals,
                      row.summary.stats.steps, 1e3 * row.median_s, row.summary.theta_hat_final,
                      std::abs(row.summary.theta_hat_final / reference - 1.0),
                      ToString(row.summary.status.code).c_str());
          std::fflush(stdout);
        }
      }
    }
  }
  return 0;
}
