// Accuracy of what the verdicts rest on, for both paper examples at the default tolerances, 10x
// looser and 100x tighter (the rerun's): the relative error of theta_hat(20 s) and of ||e|| on the
// output grid against a run at rtol 1e-12, the largest ratio of that error of ||e|| to the
// integrator's per-step allowance ||(rtol |e_i| + atol)_i|| and to the allowance of e scaled up to
// the bound (at_bound: what kFloorFactor must exceed, docs/theory.md section 9), the overshoot of
// the actuator's band (section 10), and the max ratio of (34) on output grids of 0.05 and 0.001 s
// (section 8).
//
//   build/bench_accuracy            the table above
//   build/bench_accuracy --box N    N loops drawn uniformly (fixed seed) from the box of
//                                   studies/example1_uncertain.toml: the distribution of
//                                   err/allowance and at_bound at the default tolerances

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <vector>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/simulate.hpp"
#include "sim/trajectory.hpp"

using namespace trackbound;

namespace {

// The largest relative error of ||e|| on the output grid and its ratio to the per-step allowance.
// The floor only decides where ||e|| > B, and there the allowance is at least the one of e scaled
// up to the bound, (rtol |e_i| max(1, B/||e||) + atol)_i: *at_bound is the error against that.
void Compare(const ClosedLoop& loop, const RunSummary& R, const SimulationOptions& o, const Trace& trace,
             const RunSummary& s, double* e_err, double* worst, double* at_bound) {
  *e_err = 0.0;
  *worst = 0.0;
  *at_bound = 0.0;
  const int n = loop.order();
  for (std::size_t i = 0; i < s.grid_e_norm.size() && i < R.grid_e_norm.size(); ++i) {
    const double err = std::abs(s.grid_e_norm[i] - R.grid_e_norm[i]);
    *e_err = std::max(*e_err, err / R.grid_e_norm[i]);
    const double up = std::max(1.0, trace.bound[i] / trace.e_norm[i]);
    double allowance = 0.0, allowance_b = 0.0;
    for (int k = 0; k < n; ++k) {
      const double a = o.integrator.rtol * std::abs(trace.e[i * n + k]) + o.integrator.atol;
      const double b = o.integrator.rtol * std::abs(trace.e[i * n + k]) * up + o.integrator.atol;
      allowance += a * a;
      allowance_b += b * b;
    }
    *worst = std::max(*worst, err / std::sqrt(allowance));
    *at_bound = std::max(*at_bound, err / std::sqrt(allowance_b));
  }
}

// The run every error is measured against: rtol 1e-12 on the 0.01 s grid.
RunSummary ReferenceRun(const ClosedLoop& loop, const TheoremBound& bound) {
  SimulationOptions ref;
  ref.output_dt = 0.01;
  ref.integrator.rtol = 1e-12;
  ref.integrator.atol = 1e-15;
  return Simulate(loop, bound, ref);
}

int Box(int count) {
  std::mt19937_64 rng(20261214);
  const auto U = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  std::vector<double> ratios, at_bounds;
  long steps = 0;
  for (int k = 0; k < count; ++k) {
    ClosedLoopConfig c = ExampleByNumber(1);
    c.plant.a[0] = U(-1.5, -0.5);
    c.plant.b = U(0.5, 1.5);
    c.actuator.hysteresis.alpha = U(0.5, 1.5);
    c.actuator.hysteresis.c = U(1.58175, 4.74525);
    c.actuator.hysteresis.B1 = U(0.1725, 0.5175);
    c.actuator.hysteresis.u0 = U(-1.0, 1.0);
    c.controller.theta_hat0 = U(0.0, 2.0);
    c.x0[0] = U(0.525, 1.575);
    c.reference.terms[0].amplitude = U(10.0, 15.0);
    c.reference.terms[0].omega = U(1.84, 2.76);
    const ClosedLoop loop(c);
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
    const RunSummary R = ReferenceRun(loop, bound);
    SimulationOptions o;
    o.output_dt = 0.01;
    Trace trace;
    const RunSummary s = Simulate(loop, bound, o, &trace);
    double e_err = 0.0, worst = 0.0, at_bound = 0.0;
    Compare(loop, R, o, trace, s, &e_err, &worst, &at_bound);
    ratios.push_back(worst);
    at_bounds.push_back(at_bound);
    steps += s.stats.steps;
    std::printf("loop %3d: steps %6ld  e_err_max %8.1e  err/allowance %9.1f  at the bound %7.1f\n", k,
                s.stats.steps, e_err, worst, at_bound);
    std::fflush(stdout);
  }
  std::sort(ratios.begin(), ratios.end());
  std::sort(at_bounds.begin(), at_bounds.end());
  std::printf("%d loops, mean steps %.0f: err/allowance median %.1f, 90%% %.1f, max %.1f; at the bound "
              "median %.1f, 90%% %.1f, max %.1f\n",
              count, static_cast<double>(steps) / count, ratios[ratios.size() / 2],
              ratios[(ratios.size() * 9) / 10], ratios.back(), at_bounds[at_bounds.size() / 2],
              at_bounds[(at_bounds.size() * 9) / 10], at_bounds.back());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 3 && std::strcmp(argv[1], "--box") == 0) return Box(std::atoi(argv[2]));
  std::printf("%-8s %-8s %-8s %7s %12s %12s %14s %9s %14s %16s %16s\n", "example", "rtol", "atol", "steps",
              "theta_err", "e_err_max", "err/allowance", "at_bound", "band_over/band", "ratio(dt=0.05)",
              "ratio(dt=0.001)");
  for (int example : {1, 2}) {
    const ClosedLoop loop(ExampleByNumber(example));
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
    const RunSummary R = ReferenceRun(loop, bound);
    for (double scale : {10.0, 1.0, 0.01}) {
      SimulationOptions o;
      o.output_dt = 0.01;
      o.integrator.rtol *= scale;
      o.integrator.atol *= scale;
      Trace trace;
      const RunSummary s = Simulate(loop, bound, o, &trace);
      double e_err = 0.0, worst = 0.0, at_bound = 0.0;
      Compare(loop, R, o, trace, s, &e_err, &worst, &at_bound);
      const TrajectoryRecord& t = s.trajectory;
      const double over = (t.deviation_max - t.deviation_band) / t.deviation_band;
      SimulationOptions coarse = o, fine = o;
      coarse.output_dt = 0.05;
      fine.output_dt = 0.001;
      const double B0 = bound.ErrorBound(0.0);
      const double rc = Simulate(loop, bound, coarse).trajectory.e_scaled.value / B0;
      const double rf = Simulate(loop, bound, fine).trajectory.e_scaled.value / B0;
      std::printf("%-8d %-8.0e %-8.0e %7ld %12.1e %12.1e %14.1f %9.1f %14.1e %16.9f %16.9f\n", example,
                  o.integrator.rtol, o.integrator.atol, s.stats.steps,
                  std::abs(s.theta_hat_final / R.theta_hat_final - 1.0), e_err, worst, at_bound, over, rc,
                  rf);
      std::fflush(stdout);
    }
  }
  return 0;
}
