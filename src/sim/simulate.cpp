#include "sim/simulate.hpp"

#include <algorithm>
#include <cmath>

#include "core/validate.hpp"

namespace trackbound {

void SimulationOptions::Validate() const {
  if (!(horizon > 0.0) || !std::isfinite(horizon)) ThrowViolation("horizon", horizon, "horizon > 0");
  if (!(output_dt > 0.0) || !std::isfinite(output_dt)) {
    ThrowViolation("output_dt", output_dt, "output_dt > 0");
  }
  if (horizon / output_dt > 1e8) {
    ThrowViolation("output_dt", output_dt, "horizon / output_dt <= 1e8 output points");
  }
  if (!(transient >= 0.0)) ThrowViolation("transient", transient, "transient >= 0");
  integrator.Validate();
}

std::vector<double> OutputGrid(double horizon, double dt) {
  const auto steps = static_cast<long>(std::ceil(horizon / dt - 1e-9));
  std::vector<double> grid;
  grid.reserve(static_cast<std::size_t>(steps) + 1);
  for (long i = 0; i < steps; ++i) grid.push_back(static_cast<double>(i) * dt);
  grid.push_back(horizon);
  return grid;
}

RunSummary Simulate(const ClosedLoop& loop, const TheoremBound& bound,
                    const SimulationOptions& options, Trace* trace) {
  constexpr double kKappa = 0.2785;  // (36)
  RunSummary sum;
  const int n = loop.order();
  const double pb_norm = loop.controller().PB().norm();
  if (trace != nullptr) {
    *trace = Trace{};
    trace->n = n;
  }

  const auto observe = [&](double t, const double* z) {
    const LoopSignals sig = loop.Evaluate(t, z);
    sum.e_norm_final = sig.e_norm;
    sum.theta_hat_final = sig.theta_hat;
    if (t >= options.transient) {
      sum.e_norm_max_after_transient = std::isnan(sum.e_norm_max_after_transient)
                                           ? sig.e_norm
                                           : std::max(sum.e_norm_max_after_transient, sig.e_norm);
    }
    sum.v_abs_max = std::max(sum.v_abs_max, std::abs(sig.v));
    sum.u_abs_max = std::max(sum.u_abs_max, std::abs(sig.u));
    const double B = bound.ErrorBound(t);  // (34)
    const double ratio = sig.e_norm / B;
    if (ratio > sum.bound_ratio_max) {
      sum.bound_ratio_max = ratio;
      sum.bound_ratio_argmax_t = t;
    }
    const double theta_tilde = bound.theta_star - sig.theta_hat;  // (25)
    sum.theta_tilde_ratio_max =
        std::max(sum.theta_tilde_ratio_max, std::abs(theta_tilde) / bound.theta_tilde_bound);
    const double a = sig.theta_hat * sig.f;
    const double v_cap = a + kKappa * a * a;  // (36)
    if (v_cap > 0.0) sum.v_bound_ratio_max = std::max(sum.v_bound_ratio_max, std::abs(sig.v) / v_cap);
    sum.d0_empirical = std::max(sum.d0_empirical, std::abs(sig.D) + std::abs(sig.x_d_n));
    if (std::isnan(sum.t_switching)) {
      const double resolution =
          std::numeric_limits<double>::epsilon() * pb_norm * std::max(sig.X.norm(), sig.X_d.norm());
      if (sig.epsilon < resolution) sum.t_switching = t;
    }
    if (trace != nullptr) {
      Trace& tr = *trace;
      tr.t.push_back(t);
      for (int i = 0; i < n; ++i) {
        tr.X.push_back(sig.X[i]);
        tr.X_d.push_back(sig.X_d[i]);
        tr.e.push_back(sig.e[i]);
      }
      tr.e_norm.push_back(sig.e_norm);
      tr.s.push_back(sig.s);
      tr.f.push_back(sig.f);
      tr.theta_hat.push_back(sig.theta_hat);
      tr.v.push_back(sig.v);
      tr.v_rate.push_back(sig.v_rate);
      tr.u.push_back(sig.u);
      tr.D.push_back(sig.D);
      tr.bound.push_back(B);
      tr.epsilon.push_back(sig.epsilon);
    }
  };

  const std::vector<double> grid = OutputGrid(options.horizon, options.output_dt);
  const ClosedLoopSystem system(loop);
  const IntegrationResult r =
      Integrate(system, loop.InitialState(), grid, options.integrator, observe);
  sum.status = r.status;
  sum.stats = r.stats;
  return sum;
}

}  // namespace trackbound
