#include "sim/simulate.hpp"

#include "sim/sampled.hpp"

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
  // (34) is judged window by window on the output grid: at least one whole window.
  if (output_dt > horizon) ThrowViolation("output_dt", output_dt, "output_dt <= horizon (" + FormatValue(horizon) + ")");
  if (!(transient >= 0.0)) ThrowViolation("transient", transient, "transient >= 0");
  if (!(transient < horizon)) {
    ThrowViolation("transient", transient, "transient < horizon (" + FormatValue(horizon) + "): the reading after the transient needs a time after it");
  }
  integrator.Validate();
}

Method ConfirmationMethod(Method first) { return first == Method::kCvode ? Method::kNdf : Method::kCvode; }

SimulationOptions ConfirmationOptions(const SimulationOptions& options, std::optional<Method> first) {
  SimulationOptions tight = options;
  tight.integrator.method = ConfirmationMethod(first.value_or(options.integrator.method));
  // 100x tighter, but not below what double precision can deliver (IntegratorOptions::Validate).
  tight.integrator.rtol = std::max(options.integrator.rtol / 100.0, 1e-14);
  tight.integrator.atol = std::max(options.integrator.atol / 100.0, 1e-300);
  tight.envelope_points = 0;
  return tight;
}

std::size_t OutputGridSize(double horizon, double dt) {
  return static_cast<std::size_t>(std::ceil(horizon / dt - 1e-9)) + 1;
}

std::vector<double> OutputGrid(double horizon, double dt) {
  const std::size_t points = OutputGridSize(horizon, dt);
  std::vector<double> grid;
  grid.reserve(points);
  for (std::size_t i = 0; i + 1 < points; ++i) grid.push_back(static_cast<double>(i) * dt);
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

double DecayRate(std::span<const double> t, std::span<const double> e, double t0) {
  std::vector<double> env(e.size());
  double running = 0.0;
  for (std::size_t i = e.size(); i-- > 0;) {
    running = std::max(running, e[i]);
    env[i] = running;
  }
  double n = 0, st = 0, sy = 0, stt = 0, sty = 0;
  // The envelope is a running maximum, so it holds one value over long stretches: its logarithm
  // is taken once per stretch (the same bits as one per point).
  double last_env = kNaN, last_log = kNaN;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (t[i] < t0 || !(env[i] > 0.0)) continue;
    if (!(env[i] == last_env)) {
      last_env = env[i];
      last_log = std::log(last_env);
    }
    const double y = last_log;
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

double StepSquareIntegral(double h, const Dual& a, const Dual& b) {
  const double trapezoid = 0.5 * h * (a.v * a.v + b.v * b.v);
  const double ma = h * a.d, mb = h * b.d;  // the slopes in units of the step
  const double size = std::max(std::abs(a.v), std::abs(b.v));
  if (!(std::abs(ma) <= kSlopeTrust * size && std::abs(mb) <= kSlopeTrust * size)) return trapezoid;
  // h ∫₀¹ p(s)² ds with p = a.v H00 + ma H10 + b.v H01 + mb H11, the cubic Hermite basis on
  // [0, 1]: its Gram matrix is [156 22 54 −13; 22 4 13 −3; 54 13 156 −22; −13 −3 −22 4] / 420.
  const double q = 156.0 * (a.v * a.v + b.v * b.v) + 4.0 * (ma * ma + mb * mb) + 108.0 * a.v * b.v +
                   44.0 * (a.v * ma - b.v * mb) + 26.0 * (a.v * -mb + ma * b.v) - 6.0 * ma * mb;
  return std::max(h * q / 420.0, 0.0);  // ≥ 0 in exact arithmetic; the max guards the rounding
}

void RunSummary::DropGrids() {
  grid_e_norm = {};
  grid_t = {};
  trajectory.window_max = {};
  trajectory.window_max_floor = {};
  trajectory.window_upper = {};
}

double RunSummary::e_norm_max_after_transient() const {
  return std::isnan(trajectory.e_norm_after_transient.t) ? kNaN : trajectory.e_norm_after_transient.value;
}

namespace {

// Sees every accepted step. The quantities of ‖e‖ are cut at each output time and at
// t = transient inside it (they need only the dense output); the loop itself, (21) in dual
// numbers, is evaluated once per step, at its end (src/sim/trajectory.hpp). The output times get
// the grid metrics, and the full signals only when a trace is kept.
class SimulationObserver : public StepObserver {
 public:
  SimulationObserver(const ClosedLoop& loop, const TheoremBound& bound,
                     const SimulationOptions& options, const std::vector<double>& grid,
                     TrajectoryChecker& checker, RunSummary& sum, Trace* trace, TimeTerms* terms)
      : loop_(loop), terms_(terms), bound_(bound), options_(options), grid_(grid), checker_(checker), sum_(sum),
        trace_(trace), n_(loop.order()), z_(static_cast<std::size_t>(loop.state_size())),
        z_dot_(static_cast<std::size_t>(loop.state_size())) {
    sum_.grid_e_norm.assign(grid.size(), kNaN);
    pb_norm_ = loop.controller().PB().norm();
    eps_horizon_ = loop.controller().BoundaryLayer(grid.back());
  }

  void OnStart(double t0, const double* z0) override {
    loop_.Rhs(t0, z0, z_dot_.data());  // exact dz/dt at the start
    const CheckPoint p0 = loop_.Check(t0, z0, z_dot_.data());
    Output(0, z0, ToErrorPoint(p0));
    checker_.Start(p0);
    prev_v_ = p0.v;
    prev_t_step_ = t0;
    next_ = 1;
  }

  void OnStep(double t_left, double t_right, const double* z, const DenseOutput& dense) override {
    const TrajectoryChecker::ErrorAt error_at = [&](double t) {
      dense.AtWithRate(t, z_.data(), z_dot_.data());
      return MakeErrorPoint(t, z_.data(), z_dot_.data(), n_);
    };
    const TrajectoryChecker::CheckAt check_at = [&](double t) {
      dense.AtWithRate(t, z_.data(), z_dot_.data());
      return loop_.Check(t, z_.data(), z_dot_.data(), terms_);
    };
    // The ‖e‖ pieces end at each output time inside the step and at t = transient.
    double cut = t_left;
    std::size_t g = next_;
    for (;;) {
      double b = t_right;
      if (g < grid_.size() && grid_[g] < b) b = grid_[g];
      if (options_.transient > cut && options_.transient < b) b = options_.transient;
      if (b == t_right) break;
      const ErrorPoint pb = error_at(b);
      // An output time: its signals before the search below moves z_ elsewhere.
      if (g < grid_.size() && grid_[g] == b) Output(g++, z_.data(), pb);
      checker_.Cut(pb, error_at);
      cut = b;
    }
    // The step's end. dz/dt only guides the search for interior maxima: the solver's own last
    // evaluation at t_right serves where it has one, within the Newton tolerance.
    if (!dense.LastDerivative(t_right, z_dot_.data())) dense.At(t_right, 1, z_dot_.data());
    const CheckPoint pb = loop_.Check(t_right, z, z_dot_.data(), terms_);
    if (g < grid_.size() && grid_[g] == t_right) Output(g++, z, ToErrorPoint(pb));
    next_ = g;
    checker_.Step(pb, error_at, check_at);
    // ∫ v² dt over the step, from v and dv/dt at both ends.
    int_v2 += StepSquareIntegral(t_right - prev_t_step_, prev_v_, pb.v);
    prev_v_ = pb.v;
    prev_t_step_ = t_right;
  }

  double last_output_time() const { return prev_t_; }
  std::size_t outputs() const { return next_; }  // output times reached: grid[0, outputs())
  double int_te = 0.0, int_e2 = 0.0, int_v2 = 0.0;

 private:
  // The metrics at output time i from ‖e‖; the traces need every signal, so only then is the
  // loop evaluated in full.
  void Output(std::size_t i, const double* z, const ErrorPoint& p) {
    const double t = grid_[i];
    const double e_norm = p.e_norm.v;
    if (i > 0) {
      const double dt = t - prev_t_;
      int_te += 0.5 * dt * (prev_t_ * prev_e_ + t * e_norm);
      int_e2 += 0.5 * dt * (prev_e_ * prev_e_ + e_norm * e_norm);
    }
    prev_t_ = t;
    prev_e_ = e_norm;
    sum_.grid_e_norm[i] = e_norm;
    if (std::isnan(sum_.t_switching)) {
      // The integrator resolves s = PB·e only to ‖PB‖ times its per-step allowance of e.
      double allowance = 0.0;
      for (int k = 0; k < n_; ++k) {
        const double a = options_.integrator.rtol * std::abs(p.e[k]) + options_.integrator.atol;
        allowance += a * a;
      }
      // ε(t) ≥ ε(horizon) for every t of the grid (ε decreases): where even ε(horizon) is above
      // the square of the right side, ε(t) is too, and no exponential is needed to know it.
      const double squared = pb_norm_ * pb_norm_ * allowance;
      if (!(eps_horizon_ * eps_horizon_ > 1.000001 * squared) &&
          loop_.controller().BoundaryLayer(t) < pb_norm_ * std::sqrt(allowance)) {
        sum_.t_switching = t;
      }
    }
    if (trace_ != nullptr) {
      const LoopSignals sig = loop_.Evaluate(t, z);
      Trace& tr = *trace_;
      tr.t.push_back(t);
      for (int k = 0; k < n_; ++k) {
        tr.X.push_back(sig.X[k]);
        tr.X_d.push_back(sig.X_d[k]);
        tr.e.push_back(sig.e[k]);
      }
      tr.e_norm.push_back(sig.e_norm);
      tr.s.push_back(sig.s);
      tr.f.push_back(sig.f);
      tr.theta_hat.push_back(sig.theta_hat);
      tr.v.push_back(sig.v);
      tr.v_rate.push_back(sig.v_rate);
      tr.u.push_back(sig.u);
      tr.deviation.push_back(sig.deviation);
      tr.D.push_back(sig.D);
      tr.bound.push_back(bound_.ErrorBound(t));
      tr.epsilon.push_back(sig.epsilon);
    }
  }

  const ClosedLoop& loop_;
  TimeTerms* terms_;  // shared with the system: the last right-hand side's time terms
  const TheoremBound& bound_;
  const SimulationOptions& options_;
  const std::vector<double>& grid_;
  TrajectoryChecker& checker_;
  RunSummary& sum_;
  Trace* trace_;
  int n_;
  double pb_norm_ = 0.0;
  double eps_horizon_ = 0.0;  // ε at the last output time, the smallest ε of the grid
  std::vector<double> z_, z_dot_;
  std::size_t next_ = 1;  // the next output time (outputs 0 .. next_ - 1 are done)
  double prev_t_ = 0.0, prev_e_ = 0.0;  // the last output time and its ‖e‖
  Dual prev_v_;                          // v and dv/dt at the last step end
  double prev_t_step_ = 0.0;
};

}  // namespace

RunSummary Simulate(const ClosedLoop& loop, const TheoremBound& bound,
                    const SimulationOptions& options, Trace* trace) {
  if (loop.config().implementation.Active()) {
    // A digital controller with its implementation: outside Theorem 1 (sim/sampled.hpp).
    if (trace != nullptr) *trace = Trace{};
    return SimulateSampled(loop, bound, options, trace);
  }
  RunSummary sum;
  if (trace != nullptr) {
    *trace = Trace{};
    trace->n = loop.order();
  }
  // Built in place and viewed by the observer and the checker: no copy of the grid, a window
  // array or the record is made per run.
  sum.grid_t = OutputGrid(options.horizon, options.output_dt);
  const std::vector<double>& grid = sum.grid_t;
  TrajectorySettings settings;
  settings.sigma1 = loop.config().controller.sigma1;
  settings.transient = options.transient;
  settings.rtol = options.integrator.rtol;
  settings.atol = options.integrator.atol;
  settings.deviation_band = loop.DeviationBand();
  settings.hysteresis = loop.config().actuator.kind == ActuatorKind::kBacklashHysteresis;
  settings.windows = grid;
  TrajectoryChecker checker(std::move(settings));
  const ClosedLoopSystem system(loop);
  SimulationObserver observer(loop, bound, options, grid, checker, sum, trace, system.terms());
  const IntegrationResult r =
      IntegrateSteps(system, loop.InitialState(), grid.front(), grid.back(), options.integrator, observer);
  sum.status = r.status;
  sum.stats = r.stats;
  sum.trajectory = std::move(checker).TakeRecord();
  sum.e_norm_final = sum.trajectory.e_norm_last;
  sum.theta_hat_final = sum.trajectory.theta_hat_last;
  const Eigen::VectorXd z0 = loop.InitialState();
  sum.e_norm_initial = z0.head(loop.order()).norm();
  sum.itae = observer.int_te;
  sum.v2_integral = observer.int_v2;
  const double t_last = observer.last_output_time();
  sum.rms = t_last > 0.0 ? std::sqrt(observer.int_e2 / t_last) : 0.0;
  const std::size_t reached = observer.outputs();
  sum.decay_rate = DecayRate(std::span(grid).first(reached), std::span(sum.grid_e_norm).first(reached),
                             options.transient);
  for (std::size_t i : EnvelopeIndices(grid.size(), options.envelope_points)) {
    sum.envelope.push_back(sum.grid_e_norm[i]);
  }
  return sum;
}

}  // namespace trackbound
