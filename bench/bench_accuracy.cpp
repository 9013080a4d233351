// Accuracy of what the verdicts rest on, for both paper examples at the default tolerances, 10x
// looser and 100x tighter (the rerun's): the relative error of theta_hat(20 s) and of ||e|| on the
// output grid against a run at rtol 1e-12, the largest ratio of that error of ||e|| to the
// integrator's per-step allowance ||(rtol |e_i| + atol)_i|| (what kFloorFactor must exceed,
// docs/theory.md section 9), the overshoot of the actuator's band (section 10), and the max ratio
// of (34) on output grids of 0.05 and 0.001 s (section 8).
//
//   build/bench_accuracy

#include <cmath>
#include <cstdio>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/simulate.hpp"
#include "sim/trajectory.hpp"

using namespace trackbound;

int main() {
  std::printf("%-8s %-8s %-8s %7s %12s %12s %14s %14s %16s %16s\n", "example", "rtol", "atol", "steps",
              "theta_err", "e_err_max", "err/allowance", "band_over/band", "ratio(dt=0.05)",
              "ratio(dt=0.001)");
  for (int example : {1, 2}) {
    const ClosedLoop loop(ExampleByNumber(example));
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
    SimulationOptions ref;
    ref.output_dt = 0.01;
    ref.integrator.rtol = 1e-12;
    ref.integrator.atol = 1e-15;
    const RunSummary R = Simulate(loop, bound, ref);
    for (double scale : {10.0, 1.0, 0.01}) {
      SimulationOptions o;
      o.output_dt = 0.01;
      o.integrator.rtol *= scale;
      o.integrator.atol *= scale;
      Trace trace;
      const RunSummary s = Simulate(loop, bound, o, &trace);
      double e_err = 0.0, worst = 0.0;
      const int n = loop.order();
      for (std::size_t i = 0; i < s.grid_e_norm.size() && i < R.grid_e_norm.size(); ++i) {
        const double err = std::abs(s.grid_e_norm[i] - R.grid_e_norm[i]);
        e_err = std::max(e_err, err / R.grid_e_norm[i]);
        double allowance = 0.0;
        for (int k = 0; k < n; ++k) {
          const double a = o.integrator.rtol * std::abs(trace.e[i * n + k]) + o.integrator.atol;
          allowance += a * a;
        }
        worst = std::max(worst, err / std::sqrt(allowance));
      }
      const TrajectoryRecord& t = s.trajectory;
      const double over = (t.deviation_max - t.deviation_band) / t.deviation_band;
      SimulationOptions coarse = o, fine = o;
      coarse.output_dt = 0.05;
      fine.output_dt = 0.001;
      const double B0 = bound.ErrorBound(0.0);
      const double rc = Simulate(loop, bound, coarse).trajectory.e_scaled.value / B0;
      const double rf = Simulate(loop, bound, fine).trajectory.e_scaled.value / B0;
      std::printf("%-8d %-8.0e %-8.0e %7ld %12.1e %12.1e %14.1f %14.1e %16.9f %16.9f\n", example,
                  o.integrator.rtol, o.integrator.atol, s.stats.steps,
                  std::abs(s.theta_hat_final / R.theta_hat_final - 1.0), e_err, worst, over, rc, rf);
      std::fflush(stdout);
    }
  }
  return 0;
}
