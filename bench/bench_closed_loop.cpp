// Cost of one closed loop of each paper example with each integrator: RHS evaluations, steps and
// wall time (median over repetitions, one thread), at 10x looser, the default and 100x tighter
// tolerances, with the relative error of theta_hat(20 s) against a CVODE run at 1000x tighter.
//
//   build/bench_closed_loop [--quick]
//   build/bench_closed_loop --breakdown [reps]
//   build/bench_closed_loop --expressions [reps]
//   build/bench_closed_loop --clusters
//
// --quick runs fewer repetitions and skips the slow explicit runs of Example 1.
// --breakdown prints where one run's time goes, for ndf and cvode at the defaults: the
// integration alone (IntegrateSteps with an observer that does nothing), with the checks at every
// accepted step (output_dt = horizon), and with the 0.01 s output grid too. The three are
// interleaved run by run, so that a slower moment of the machine affects all three alike; the
// median and the best of `reps` runs (default 300 for Example 2, 60 for Example 1).
// --expressions compares each example with its regressors written as expressions (as a study
// file would: "sigmoid(x1)", "(x2^2 + 2*x1)*sin(x2)", "0.5*x1*sin(3*t)") against the built-in
// kinds: time per run (interleaved, median and best of `reps`, default 300 and 60) and θ̂(20 s).
// --clusters lists where Example 2's short steps (h < 1 ms) fall: clusters of them (gaps of more
// than 0.05 s apart), and for each how many were taken where the loop's Jacobian has its fast
// mode (an eigenvalue below −100 1/s: outside the dead zone, where (21) closes the loop) and how
// many where it has not (docs/theory.md, "Where Example 2's steps go").

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include <Eigen/Eigenvalues>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "core/expression.hpp"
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

class NullObserver : public StepObserver {
 public:
  void OnStart(double, const double*) override {}
  void OnStep(double, double, const double*, const DenseOutput&) override {}
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
double Best(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }

int Breakdown(int reps_arg) {
  std::printf("%-8s %-7s %-9s %16s %16s %16s %12s %12s\n", "example", "method", "statistic",
              "integrate_ms", "step_checks_ms", "grid_0.01_ms", "checks_steps", "checks_all");
  for (int example : {2, 1}) {
    const ClosedLoop loop(ExampleByNumber(example));
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
    const int reps = reps_arg > 0 ? reps_arg : (example == 2 ? 300 : 60);
    for (Method method : {Method::kNdf, Method::kCvode}) {
      SimulationOptions grid;
      grid.integrator.method = method;
      SimulationOptions steps = grid;
      steps.output_dt = steps.horizon;
      std::vector<double> t_int, t_steps, t_grid;
      for (int r = 0; r < reps; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        {
          const ClosedLoopSystem system(loop);
          NullObserver nothing;
          IntegrateSteps(system, loop.InitialState(), 0.0, grid.horizon, grid.integrator, nothing);
        }
        const auto t1 = std::chrono::steady_clock::now();
        Simulate(loop, bound, steps);
        const auto t2 = std::chrono::steady_clock::now();
        Simulate(loop, bound, grid);
        const auto t3 = std::chrono::steady_clock::now();
        t_int.push_back(std::chrono::duration<double>(t1 - t0).count());
        t_steps.push_back(std::chrono::duration<double>(t2 - t1).count());
        t_grid.push_back(std::chrono::duration<double>(t3 - t2).count());
      }
      const auto row = [&](const char* name, double i, double st, double g) {
        std::printf("%-8d %-7s %-9s %16.3f %16.3f %16.3f %11.0f%% %11.0f%%\n", example,
                    ToString(method).c_str(), name, 1e3 * i, 1e3 * st, 1e3 * g,
                    100.0 * (st - i) / st, 100.0 * (g - i) / g);
      };
      row("median", Median(t_int), Median(t_steps), Median(t_grid));
      row("best", Best(t_int), Best(t_steps), Best(t_grid));
      std::fflush(stdout);
    }
  }
  return 0;
}

class StepRecorder : public StepObserver {
 public:
  explicit StepRecorder(const ClosedLoop& loop) : loop_(loop) {}
  void OnStart(double, const double*) override {}
  void OnStep(double t_left, double t_right, const double* z, const DenseOutput&) override {
    const int k = loop_.state_size();
    std::vector<double> J(static_cast<std::size_t>(k * k));
    TimeTerms terms;
    loop_.Jacobian(t_right, z, J.data(), &terms);
    const Eigen::MatrixXd M = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                                            Eigen::RowMajor>>(J.data(), k, k);
    const double slowest_decay = Eigen::EigenSolver<Eigen::MatrixXd>(M, false).eigenvalues().real().minCoeff();
    steps.push_back({t_right, t_right - t_left, slowest_decay < -100.0});
  }
  struct Step {
    double t, h;
    bool fast;
  };
  std::vector<Step> steps;

 private:
  const ClosedLoop& loop_;
};

int Clusters() {
  const ClosedLoop loop(ExampleByNumber(2));
  const ClosedLoopSystem system(loop);
  StepRecorder recorder(loop);
  const IntegratorOptions options;
  const IntegrationResult r = IntegrateSteps(system, loop.InitialState(), 0.0, 20.0, options, recorder);
  std::printf("example 2, ndf at the defaults: %ld steps, %ld error-test failures, %ld convergence failures\n",
              r.stats.steps, r.stats.error_test_failures, r.stats.nonlinear_failures);
  std::printf("%-8s %10s %8s %12s %12s\n", "cluster", "from_t", "steps", "fast_mode", "no_fast_mode");
  int cluster = 0;
  long in_clusters = 0, fast = 0, slow = 0, count = 0, count_fast = 0;
  double last = -1.0, from = 0.0;
  const auto flush = [&] {
    if (count == 0) return;
    std::printf("%-8d %10.3f %8ld %12ld %12ld\n", cluster, from, count, count_fast, count - count_fast);
    in_clusters += count;
    if (cluster > 1) {  // the first is the initial transient
      fast += count_fast;
      slow += count - count_fast;
    }
  };
  for (const StepRecorder::Step& s : recorder.steps) {
    if (!(s.h < 1e-3)) continue;
    if (cluster == 0 || s.t - last > 0.05) {
      flush();
      ++cluster;
      from = s.t;
      count = count_fast = 0;
    }
    ++count;
    if (s.fast) ++count_fast;
    last = s.t;
  }
  flush();
  std::printf("%ld steps shorter than 1 ms in %d clusters; after the first: %ld with the fast mode, %ld without\n",
              in_clusters, cluster, fast, slow);
  return 0;
}

int Expressions(int reps_arg) {
  std::printf("%-8s %-22s %10s %10s %18s %8s\n", "example", "regressors", "median_ms", "best_ms",
              "theta_hat(T)", "steps");
  for (int example : {2, 1}) {
    const int reps = reps_arg > 0 ? reps_arg : (example == 2 ? 300 : 60);
    ClosedLoopConfig written = ExampleByNumber(example);
    ExpressionSymbols symbols;
    symbols.states = written.plant.order;
    written.plant.regressors.clear();
    const std::vector<const char*> texts =
        example == 2 ? std::vector<const char*>{"sigmoid(x1)", "(x2^2 + 2*x1)*sin(x2)", "0.5*x1*sin(3*t)"}
                     : std::vector<const char*>{"sigmoid(x1)"};
    for (const char* text : texts) {
      Regressor y;
      y.kind = RegressorKind::kExpression;
      y.expression = std::make_shared<const Expression>(Expression::Parse(text, symbols));
      written.plant.regressors.push_back(y);
    }
    const ClosedLoop builtin(ExampleByNumber(example)), expressions(written);
    const SimulationOptions options;
    const TheoremBound bound_b = MakeTheoremBound(builtin, CertifiedD0(builtin, options.horizon));
    const TheoremBound bound_e = MakeTheoremBound(expressions, CertifiedD0(expressions, options.horizon));
    std::vector<double> tb, te;
    RunSummary sb, se;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      sb = Simulate(builtin, bound_b, options);
      const auto t1 = std::chrono::steady_clock::now();
      se = Simulate(expressions, bound_e, options);
      const auto t2 = std::chrono::steady_clock::now();
      tb.push_back(std::chrono::duration<double>(t1 - t0).count());
      te.push_back(std::chrono::duration<double>(t2 - t1).count());
    }
    std::printf("%-8d %-22s %10.3f %10.3f %18.12f %8ld\n", example, "built-in kinds", 1e3 * Median(tb),
                1e3 * Best(tb), sb.theta_hat_final, sb.stats.steps);
    std::printf("%-8d %-22s %10.3f %10.3f %18.12f %8ld\n", example, "expressions", 1e3 * Median(te),
                1e3 * Best(te), se.theta_hat_final, se.stats.steps);
    std::printf("example %d: time ratio (median) %.2f, theta_hat relative difference %.2e\n", example,
                Median(te) / Median(tb), std::abs(se.theta_hat_final / sb.theta_hat_final - 1.0));
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--expressions") == 0) {
    return Expressions(argc > 2 ? std::atoi(argv[2]) : 0);
  }
  if (argc > 1 && std::strcmp(argv[1], "--clusters") == 0) return Clusters();
  if (argc > 1 && std::strcmp(argv[1], "--breakdown") == 0) {
    return Breakdown(argc > 2 ? std::atoi(argv[2]) : 0);
  }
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
