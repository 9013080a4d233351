#pragma once
// One closed-loop simulation: integrate, evaluate every signal on an output grid, check (34).

#include <limits>
#include <vector>

#include "core/bounds.hpp"
#include "core/closed_loop.hpp"
#include "sim/integrator.hpp"

namespace trackbound {

struct SimulationOptions {
  double horizon = 20.0;    // T, s (the paper does not state one; NOTES.md §7)
  double output_dt = 0.01;  // spacing of the output grid where signals are evaluated, s
  double transient = 1.0;   // metrics "after the transient" start here, s
  // If > 1, RunSummary::envelope receives ‖e‖ at this many output times spread evenly over the
  // grid (the common time grid of a study's envelope); 0 keeps none.
  int envelope_points = 0;
  IntegratorOptions integrator;

  void Validate() const;  // throws InvalidInput
};

// Time series on the output grid; matrices are stored row-major, one row per time.
struct Trace {
  int n = 0;
  std::vector<double> t, X, X_d, e, e_norm, s, f, theta_hat, v, v_rate, u, D, bound, epsilon;
  std::size_t size() const { return t.size(); }
};

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Metrics of one run; every max is over the output grid up to status.t_reached.
struct RunSummary {
  SimStatus status;
  SimStats stats;
  double e_norm_final = kNaN;               // ‖e(t_reached)‖
  double e_norm_max_after_transient = kNaN; // max ‖e‖ for t ≥ transient
  double theta_hat_final = kNaN;            // θ̂(t_reached)
  double v_abs_max = 0.0;                   // max |v|
  double u_abs_max = 0.0;                   // max |u|
  double bound_ratio_max = 0.0;             // max ‖e(t)‖ / B(t), B of (34) with the given θ
  double bound_ratio_argmax_t = 0.0;        // where it occurs
  double theta_tilde_ratio_max = 0.0;       // max |θ* − θ̂| / bound (35)
  double v_bound_ratio_max = 0.0;           // max |v| / (θ̂ f + κ θ̂² f²), (36), κ = 0.2785
  double d0_empirical = 0.0;                // sup |D(t)| + |x_d^{(n)}(t)| over the run (18)
  double e_scaled_max = 0.0;    // max ‖e(t)‖ e^{σ1 t}: the ratio to (34) is this / sqrt(C/λmin(P))
  double e_scaled_argmax_t = 0.0;
  double theta_hat_min = kNaN, theta_hat_max = kNaN;
  double itae = 0.0;            // ∫ t ‖e‖ dt (trapezoid on the output grid)
  double rms = 0.0;             // sqrt(∫ ‖e‖² dt / t_reached)
  double v2_integral = 0.0;     // ∫ v² dt, control effort
  // Empirical decay rate of ‖e‖: minus the least-squares slope of log max_{τ≥t} ‖e(τ)‖ over
  // output times t ≥ transient (compare with σ1). NaN with fewer than 3 such points.
  double decay_rate = kNaN;
  std::vector<double> envelope;  // see SimulationOptions::envelope_points (NaN past t_reached)
  // First output time from which the boundary layer ε = l e^{−2σ2 t} is below the resolution of s
  // (DBL_EPSILON ‖PB‖ max(‖X‖, ‖X_d‖)): from then on (21) is numerically the switching law
  // −sgn(s) θ̂ f (NOTES.md §6). NaN if that does not happen within the run.
  double t_switching = kNaN;
};

// Simulates the loop from its initial state. bound gives θ for the (34)–(36) checks. If trace is
// not null it receives every signal on the output grid. Never throws on numerical failure.
RunSummary Simulate(const ClosedLoop& loop, const TheoremBound& bound,
                    const SimulationOptions& options, Trace* trace = nullptr);

// The settings of a confirmation run: BDF at 100x tighter rtol and atol, no envelope. A study
// reruns violations and numerical failures with them; the tuner retries failed scenarios.
SimulationOptions ConfirmationOptions(const SimulationOptions& options);

// The output grid 0, dt, 2 dt, …, horizon (the last point is the horizon exactly).
std::vector<double> OutputGrid(double horizon, double dt);
// The indices of `points` output times spread evenly over a grid of `grid_size` times.
std::vector<std::size_t> EnvelopeIndices(std::size_t grid_size, int points);

// A loop as an OdeSystem for Integrate().
class ClosedLoopSystem : public OdeSystem {
 public:
  explicit ClosedLoopSystem(const ClosedLoop& loop) : loop_(loop) {}
  int size() const override { return loop_.state_size(); }
  void Rhs(double t, const double* z, double* dz) const override { loop_.Rhs(t, z, dz); }

 private:
  const ClosedLoop& loop_;
};

}  // namespace trackbound
