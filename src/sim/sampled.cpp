#include "sim/sampled.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <limits>
#include <string>

#include <boost/numeric/odeint.hpp>

namespace trackbound {
namespace {

namespace odeint = boost::numeric::odeint;
using State = std::vector<double>;

// The continuous-time part: plant (1) in error coordinates (13), the actuator (2)/(3) driven by
// the actuator input v_a (the held value, or the lag's state), and the lag τ_a ẇ_a = v − w_a.
class PlantSide {
 public:
  explicit PlantSide(const ClosedLoopConfig& c)
      : c_(c), n_(c.plant.order), hysteresis_(c.actuator.kind == ActuatorKind::kBacklashHysteresis) {
    int next = n_;
    if (hysteresis_) ih_ = next++;
    if (c.implementation.actuator_lag > 0.0) ia_ = next++;
    size_ = next;
  }
  int size() const { return size_; }
  int ih() const { return ih_; }
  int ia() const { return ia_; }
  long evals() const { return evals_; }

  double v_held = 0.0;  // the value the computer applies now

  double ActuatorInput(const State& y) const { return ia_ >= 0 ? y[static_cast<std::size_t>(ia_)] : v_held; }
  // u = N(v_a): (4) u = c v_a + w_h with the integrated deviation, or the dead zone (3).
  double U(const State& y) const {
    const double va = ActuatorInput(y);
    switch (c_.actuator.kind) {
      case ActuatorKind::kBacklashHysteresis: return c_.actuator.hysteresis.c * va + y[static_cast<std::size_t>(ih_)];
      case ActuatorKind::kDeadZone: return c_.actuator.dead_zone.Apply(va);
      case ActuatorKind::kNone: break;
    }
    return va;
  }

  void operator()(const State& y, State& dy, double t) const {
    ++evals_;
    double xd[kMaxOrder + 2] = {}, X[kMaxOrder] = {}, Y[kMaxRegressors] = {};
    c_.reference.Derivatives(t, n_, xd, c_.plant.constants.data());
    for (int i = 0; i < n_; ++i) X[i] = y[static_cast<std::size_t>(i)] + xd[i];
    const std::size_t r = c_.plant.regressors.size();
    for (std::size_t k = 0; k < r; ++k) Y[k] = c_.plant.regressors[k].Evaluate(X, t, c_.plant.constants.data());
    const double va = ActuatorInput(y);
    const double va_dot = ia_ >= 0 ? (v_held - va) / c_.implementation.actuator_lag : 0.0;
    for (int i = 0; i + 1 < n_; ++i) dy[static_cast<std::size_t>(i)] = y[static_cast<std::size_t>(i + 1)];
    dy[static_cast<std::size_t>(n_ - 1)] = c_.plant.HighestDerivative(t, U(y), Y) - xd[n_];  // (1), (13)
    if (ih_ >= 0) {
      dy[static_cast<std::size_t>(ih_)] = c_.actuator.hysteresis.DeviationRate(va_dot, y[static_cast<std::size_t>(ih_)]);  // (2)
    }
    if (ia_ >= 0) dy[static_cast<std::size_t>(ia_)] = va_dot;
  }

 private:
  const ClosedLoopConfig& c_;
  int n_, ih_ = -1, ia_ = -1, size_ = 0;
  bool hysteresis_;
  mutable long evals_ = 0;
};

void Raise(Sup& s, double value, double t) {
  if (value > s.value || std::isnan(s.t)) {
    s.value = value;
    s.t = t;
  }
}

}  // namespace

std::string SampledMethod(Method method) { return method == Method::kCvode ? "rkf78" : "dopri5"; }

RunSummary SimulateSampled(const ClosedLoop& loop, const TheoremBound& bound, const SimulationOptions& options,
                           Trace* trace, SampledLog* log) {
  const auto start = std::chrono::steady_clock::now();
  const ClosedLoopConfig& c = loop.config();
  const Implementation& im = c.implementation;
  RunSummary sum;
  TrajectoryRecord& tr = sum.trajectory;
  const int n = loop.order();
  const double T = im.sample_period, tau = im.input_delay, horizon = options.horizon;
  const double sigma1 = c.controller.sigma1, transient = options.transient;
  const double rtol = options.integrator.rtol, atol = options.integrator.atol;
  PlantSide plant(c);
  State y(static_cast<std::size_t>(plant.size()), 0.0);
  const Eigen::VectorXd z0 = loop.InitialState();
  for (int i = 0; i < n; ++i) y[static_cast<std::size_t>(i)] = z0[i];
  // Before the first value arrives the actuator input is 0: w_h(0) = u(0) − c · 0, w_a(0) = 0.
  if (plant.ih() >= 0) y[static_cast<std::size_t>(plant.ih())] = c.actuator.hysteresis.u0;
  double theta_hat = c.controller.theta_hat0;
  double e_norm0 = 0.0;
  for (int i = 0; i < n; ++i) e_norm0 += y[static_cast<std::size_t>(i)] * y[static_cast<std::size_t>(i)];
  e_norm0 = std::sqrt(e_norm0);
  sum.e_norm_initial = e_norm0;
  const double diverged_at = kDivergedNorm * std::max(1.0, e_norm0);
  const double theta_hat_limit = kDivergedThetaHat * std::max(1.0, c.controller.theta_hat0);

  const std::vector<double> grid = OutputGrid(horizon, options.output_dt);
  const std::size_t G = grid.size();
  sum.grid_t = grid;
  sum.grid_e_norm.assign(G, kNaN);
  const std::size_t W = G >= 2 ? G - 1 : 0;
  tr.window_max.assign(W, kNaN);
  tr.window_max_floor.assign(W, 0.0);  // no floor: (34) is a comparison here, not a verdict
  tr.window_upper.assign(W, kNaN);
  tr.deviation_band = loop.DeviationBand();
  const double rho = loop.rho();
  std::size_t window = 0;  // the window the current point lies in (the later one at a grid time)

  // The actuator's output, its deviation (Lemma 1's w or Lemma 2's N(v) − m v) and D of (9)/(10).
  struct ActuatorSignals {
    double u, deviation, D;
  };
  const auto actuator = [&](double t, const State& s) {
    const double u = plant.U(s), va = plant.ActuatorInput(s);
    double deviation = 0.0;
    if (plant.ih() >= 0) deviation = s[static_cast<std::size_t>(plant.ih())];
    else if (c.actuator.kind == ActuatorKind::kDeadZone) deviation = c.actuator.dead_zone.D2(va);
    return ActuatorSignals{u, deviation, c.plant.b * u - rho * va + c.plant.disturbance(t, c.plant.constants.data())};
  };
  double int_te = 0.0, int_e2 = 0.0, last_grid_t = 0.0, last_grid_e = kNaN;
  const auto visit = [&](double t, const State& s) -> bool {
    double e2 = 0.0;
    for (int i = 0; i < n; ++i) e2 += s[static_cast<std::size_t>(i)] * s[static_cast<std::size_t>(i)];
    const double e_norm = std::sqrt(e2);
    const bool finite = std::all_of(s.begin(), s.end(), [](double x) { return std::isfinite(x); });
    if (!finite || !(e_norm <= diverged_at) || !(theta_hat <= theta_hat_limit)) return false;
    ++tr.points;
    const double scaled = e_norm * std::exp(sigma1 * t);
    Raise(tr.e_scaled, scaled, t);
    if (t >= transient) {
      Raise(tr.e_scaled_after_transient, scaled, t);
      Raise(tr.e_norm_after_transient, e_norm, t);
    }
    const ActuatorSignals a = actuator(t, s);
    Raise(tr.u_abs, std::abs(a.u), t);
    Raise(tr.v_abs, std::abs(plant.v_held), t);
    double xd[kMaxOrder + 2] = {};
    c.reference.Derivatives(t, n, xd, c.plant.constants.data());
    Raise(tr.d0, std::abs(a.D) + std::abs(xd[n]), t);
    tr.deviation_max = std::max(tr.deviation_max, std::abs(a.deviation));
    tr.theta_hat_min = std::isnan(tr.theta_hat_min) ? theta_hat : std::min(tr.theta_hat_min, theta_hat);
    tr.theta_hat_max = std::isnan(tr.theta_hat_max) ? theta_hat : std::max(tr.theta_hat_max, theta_hat);
    for (std::size_t w = window == 0 ? 0 : window - 1; w <= window + 1; ++w) {
      if (w >= W) continue;
      if (!(t >= grid[w] && t <= grid[w + 1])) continue;
      tr.window_max[w] = std::isnan(tr.window_max[w]) ? scaled : std::max(tr.window_max[w], scaled);
      tr.window_upper[w] = tr.window_max[w];
    }
    tr.t_last = t;
    tr.e_norm_last = e_norm;
    tr.theta_hat_last = theta_hat;
    return true;
  };
  const auto trace_row = [&](double t, const State& s) {
    if (trace == nullptr) return;
    double z[kMaxOrder + 3] = {};
    for (int i = 0; i < n; ++i) z[i] = s[static_cast<std::size_t>(i)];
    z[n] = theta_hat;
    const LoopSignals sig = loop.Evaluate(t, z);  // the plant's state and the controller's terms at t
    trace->n = n;
    trace->t.push_back(t);
    for (int i = 0; i < n; ++i) {
      trace->X.push_back(sig.X[i]);
      trace->X_d.push_back(sig.X_d[i]);
      trace->e.push_back(sig.e[i]);
    }
    trace->e_norm.push_back(sig.e_norm);
    trace->s.push_back(sig.s);
    trace->f.push_back(sig.f);
    trace->theta_hat.push_back(theta_hat);
    trace->v.push_back(plant.v_held);
    trace->v_rate.push_back(kNaN);  // the held value has no rate
    const ActuatorSignals a = actuator(t, s);
    trace->u.push_back(a.u);
    trace->deviation.push_back(a.deviation);
    trace->D.push_back(a.D);
    trace->bound.push_back(bound.ErrorBound(t));
    trace->epsilon.push_back(sig.epsilon);
  };

  long steps = 0;
  // The integration from t = 0 to the horizon with one controlled stepper (SampledMethod).
  const auto march = [&](auto stepper) {
    std::deque<SampledEvent> pending;
    std::uint64_t k = 0;           // next sample index
    std::size_t next_grid = 0;     // next output time
    double v_last = 0.0;           // the last computed value (after saturation and rate limit)
    double t = 0.0;
    double dt = std::min({T, options.output_dt, horizon}) * 0.1;
    const auto sample_time = [&](std::uint64_t j) { return static_cast<double>(j) * T; };
    const auto stop = [&](SimStatusCode code, const std::string& message) {
      sum.status.code = code;
      sum.status.message = message;
    };
    const auto diverged = [&](double at) {
      stop(SimStatusCode::kNonFiniteState,
           "diverged: ||e|| above 1e3 max(1, ||e(0)||), theta_hat above 1e6 max(1, theta_hat(0)) or a state not "
           "finite at t = " + std::to_string(at));
    };
    bool ok = true;
    for (;;) {
      // The events at t: the computer samples, values arrive, the output grid is recorded.
      if (sample_time(k) == t) {
        double z[kMaxOrder + 3] = {};
        for (int i = 0; i < n; ++i) z[i] = y[static_cast<std::size_t>(i)] + im.Noise(i, t);  // measured X − X_d
        z[n] = theta_hat;
        const LoopSignals sig = loop.Evaluate(t, z);  // (21) and (22) at the measured point
        double v = sig.v;
        const double a = theta_hat * sig.f;
        if (a > 0.0) Raise(tr.v_ratio, std::abs(v) / (a + kKappa * a * a), t);  // (36), as computed
        if (std::isfinite(im.saturation)) v = std::clamp(v, -im.saturation, im.saturation);
        // Only a step beyond the limit is changed (v_last + (v − v_last) is not v in floating point).
        if (std::isfinite(im.rate_limit) && std::abs(v - v_last) > im.rate_limit * T) {
          v = v_last + std::copysign(im.rate_limit * T, v - v_last);
        }
        v_last = v;
        pending.push_back({t + tau, v});
        if (log != nullptr) log->computed.push_back({t, v});
        theta_hat += T * sig.theta_hat_rate;  // (22), forward Euler over the sample period
        ++k;
        if (!std::isfinite(v) || !std::isfinite(theta_hat)) {
          stop(SimStatusCode::kNonFiniteState, "the controller's output or theta_hat is not finite at t = " + std::to_string(t));
          ok = false;
          break;
        }
      }
      while (!pending.empty() && pending.front().t <= t) {
        const double v_new = pending.front().v;
        if (plant.ih() >= 0 && plant.ia() < 0 && v_new != plant.v_held) {
          // A jump of the hysteresis' input: (2) along its monotone solution, Lemma 1's closed form.
          BacklashHysteresis h = c.actuator.hysteresis;
          const double w = y[static_cast<std::size_t>(plant.ih())];
          h.u0 = h.c * plant.v_held + w;
          y[static_cast<std::size_t>(plant.ih())] = h.ClosedFormMonotone(plant.v_held, v_new) - h.c * v_new;
        }
        plant.v_held = v_new;
        if (log != nullptr) log->applied.push_back({t, v_new});
        pending.pop_front();
      }
      if (!visit(t, y)) {
        diverged(t);
        ok = false;
        break;
      }
      if (next_grid < G && grid[next_grid] == t) {
        const double e_norm = tr.e_norm_last;
        sum.grid_e_norm[next_grid] = e_norm;
        if (next_grid > 0 && std::isfinite(last_grid_e)) {
          const double h = t - last_grid_t;
          int_te += 0.5 * h * (last_grid_t * last_grid_e + t * e_norm);
          int_e2 += 0.5 * h * (last_grid_e * last_grid_e + e_norm * e_norm);
        }
        last_grid_t = t;
        last_grid_e = e_norm;
        trace_row(t, y);
        ++next_grid;
        window = std::min(next_grid > 0 ? next_grid - 1 : 0, W);  // points from here on lie in [grid[g], grid[g + 1]]
      }
      if (t >= horizon) break;
      // The next stop: a sample, an arrival, an output time or the end; no step crosses one.
      double t_next = horizon;
      if (sample_time(k) <= horizon) t_next = std::min(t_next, sample_time(k));
      if (!pending.empty()) t_next = std::min(t_next, pending.front().t);
      if (next_grid < G) t_next = std::min(t_next, grid[next_grid]);
      // v_a or the state jumped: no first-same-as-last derivative across a stop (Dormand–Prince).
      if constexpr (requires { stepper.reset(); }) stepper.reset();
      while (t < t_next) {
        // The floor of the step at its own time, as for the NDF and CVODE (docs/theory.md §12):
        // never set by the horizon, so a longer horizon does not change the run before it.
        const double h_min = IntegratorOptions::MinStep(t);
        double h = std::min(dt, t_next - t);
        if (t_next - (t + h) < h_min) h = t_next - t;
        const bool cut = h < dt;  // shortened to land on the stop point: keep the longer proposal
        if (stepper.try_step(std::ref(plant), y, t, h) == odeint::fail) {
          dt = h;  // reduced by the stepper
          if (dt < h_min) {
            stop(SimStatusCode::kStepSizeUnderflow, "step size underflow at t = " + std::to_string(t));
            ok = false;
            break;
          }
          continue;
        }
        dt = std::max(cut ? std::max(dt, h) : h, h_min);  // the stepper's proposal for the next step
        if (t_next - t <= h_min || t >= t_next) t = t_next;  // exactly on the stop point
        ++steps;
        if (steps > options.integrator.max_steps || plant.evals() > options.integrator.max_rhs_evals) {
          stop(SimStatusCode::kMaxStepsExceeded, "step budget max_steps = " + std::to_string(options.integrator.max_steps) +
                                                     " (or max_rhs_evals) used up at t = " + std::to_string(t));
          ok = false;
          break;
        }
        if (t < t_next && !visit(t, y)) {
          diverged(t);
          ok = false;
          break;
        }
      }
      if (!ok) break;
    }
  };
  if (SampledMethod(options.integrator.method) == "rkf78") {
    march(odeint::make_controlled<odeint::runge_kutta_fehlberg78<State>>(atol, rtol));
  } else {
    march(odeint::make_controlled<odeint::runge_kutta_dopri5<State>>(atol, rtol));
  }
  sum.stats.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sum.status.t_reached = tr.t_last;
  sum.stats.steps = steps;
  sum.stats.rhs_evals = plant.evals();
  sum.e_norm_final = tr.e_norm_last;
  sum.theta_hat_final = tr.theta_hat_last;
  sum.itae = int_te;
  sum.rms = last_grid_t > 0.0 ? std::sqrt(int_e2 / last_grid_t) : 0.0;
  sum.decay_rate = DecayRate(grid, sum.grid_e_norm, transient);
  for (std::size_t i : EnvelopeIndices(G, options.envelope_points)) sum.envelope.push_back(sum.grid_e_norm[i]);
  tr.floor_final = 0.0;
  return sum;
}

}  // namespace trackbound
