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

SimulationOptions ConfirmationOptions(const SimulationOptions& options) {
  SimulationOptions tight = options;
  tight.integrator.method = Method::kBdf;
  tight.integrator.rtol /= 100.0;
  tight.integrator.atol /= 100.0;
  tight.envelope_points = 0;
  return tight;
}

std::vector<double> OutputGrid(double horizon, double dt) {
  const auto steps = static_cast<long>(std::ceil(horizon / dt - 1e-9));
  std::vector<double> grid;
  grid.reserve(static_cast<std::size_t>(steps) + 1);
  for (long i = 0; i < steps; ++i) grid.push_back(static_cast<double>(i) * dt);
  grid.push_back(horizon);
  return grid;
}

std::vector<std::size_t> EnvelopeIndices(std::size_t grid_size, int points) {
  std::vector<std::size_t> idx;
  if (points < 2 || grid_size < 2) return idx;
  for (int j = 0; j < points; ++j) {
    idx.push_back(static_cast<std::size_t>(std::llround(static_cast<double>(j) *
                                                        static_cast<double>(grid_size - 1) /
                                                        static_cast<double>(points - 1))));
  }
  return idx;
}

namespace {
// Minus the least-squares slope of log(suffix max of e) against t, over t ≥ t0.
double DecayRate(const std::vector<double>& t, const std::vector<double>& e, double t0) {
  std::vector<double> env(e.size());
  double running = 0.0;
  for (std::size_t i = e.size(); i-- > 0;) {
    running = std::max(running, e[i]);
    env[i] = running;
  }
  double n = 0, st = 0, sy = 0, stt = 0, sty = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (t[i] < t0 || !(env[i] > 0.0)) continue;
    const double y = std::log(env[i]);
    n += 1;
    st += t[i];
    sy += y;
    stt += t[i] * t[i];
    sty += t[i] * y;
  }
  const double den = n * stt - st * st;
  if (n < 3 || !(den > 0.0)) return kNaN;
  return -(n * sty - st * sy) / den;
}
}  // namespace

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

  const double sigma1 = loop.config().controller.sigma1;
  std::vector<double> ts, es;  // ‖e‖ on the grid, for the decay fit and the envelope
  double prev_t = 0.0, prev_e = 0.0, prev_v = 0.0, int_te = 0.0, int_e2 = 0.0, int_v2 = 0.0;
  const auto observe = [&](double t, const double* z) {
    const LoopSignals sig = loop.Evaluate(t, z);
    if (!ts.empty()) {
      const double dt = t - prev_t;
      int_te += 0.5 * dt * (prev_t * prev_e + t * sig.e_norm);
      int_e2 += 0.5 * dt * (prev_e * prev_e + sig.e_norm * sig.e_norm);
      int_v2 += 0.5 * dt * (prev_v * prev_v + sig.v * sig.v);
    }
    prev_v = sig.v;
    prev_t = t;
    prev_e = sig.e_norm;
    ts.push_back(t);
    es.push_back(sig.e_norm);
    const double scaled = sig.e_norm * std::exp(sigma1 * t);
    if (scaled > sum.e_scaled_max) {
      sum.e_scaled_max = scaled;
      sum.e_scaled_argmax_t = t;
    }
    sum.theta_hat_min = std::isnan(sum.theta_hat_min) ? sig.theta_hat : std::min(sum.theta_hat_min, sig.theta_hat);
    sum.theta_hat_max = std::isnan(sum.theta_hat_max) ? sig.theta_hat : std::max(sum.theta_hat_max, sig.theta_hat);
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
  sum.itae = int_te;
  sum.v2_integral = int_v2;
  sum.rms = prev_t > 0.0 ? std::sqrt(int_e2 / prev_t) : 0.0;
  sum.decay_rate = DecayRate(ts, es, options.transient);
  for (std::size_t i : EnvelopeIndices(grid.size(), options.envelope_points)) {
    sum.envelope.push_back(i < es.size() ? es[i] : kNaN);
  }
  return sum;
}

}  // namespace trackbound
