#pragma once
// One closed-loop simulation: integrate, evaluate every signal on an output grid, check (34).

#include <cstddef>
#include <limits>
#include <optional>
#include <span>
#include <vector>

#include "core/bounds.hpp"
#include "core/closed_loop.hpp"
#include "sim/integrator.hpp"
#include "sim/trajectory.hpp"

namespace trackbound {

struct SimulationOptions {
  double horizon = 20.0;    // T, s (the paper does not state one; docs/theory.md §11)
  double output_dt = 0.01;  // spacing of the output grid (traces, integrals, envelope), s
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
  std::vector<double> t, X, X_d, e, e_norm, s, f, theta_hat, v, v_rate, u, deviation, D, bound,
      epsilon;
  std::size_t size() const { return t.size(); }
};

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// What one simulation showed. The sups, the invariants and the floor are taken over the whole
// trajectory (src/sim/trajectory.hpp), and so is v2_integral; itae, rms, the decay fit and the
// envelope use the output grid. Nothing here depends on which d0 the bound (34) is judged with: that is
// study/verdict.hpp's job.
struct RunSummary {
  SimStatus status;
  SimStats stats;
  double e_norm_final = kNaN;     // ‖e(t_reached)‖, at the last accepted step
  double theta_hat_final = kNaN;  // θ̂(t_reached)
  double e_norm_initial = kNaN;   // ‖e(0)‖
  TrajectoryRecord trajectory;
  double itae = 0.0;            // ∫ t ‖e‖ dt (trapezoid on the output grid)
  double rms = 0.0;             // sqrt(∫ ‖e‖² dt / t) up to the last output time reached
  // ∫ v² dt up to t_reached, control effort: over the accepted steps, StepSquareIntegral of v
  // and dv/dt at each step's ends. Never negative.
  double v2_integral = 0.0;
  // Empirical decay rate of ‖e‖: minus the least-squares slope of log max_{τ≥t} ‖e(τ)‖ over
  // output times t ≥ transient (compare with σ1). NaN with fewer than 3 such points.
  double decay_rate = kNaN;
  std::vector<double> envelope;  // see SimulationOptions::envelope_points (NaN past t_reached)
  // ‖e‖ at every output time (NaN past t_reached): a rerun's difference to it is the measured
  // error of this run (study/verdict.hpp). Not stored in results files.
  std::vector<double> grid_e_norm;
  std::vector<double> grid_t;  // the output grid itself (window k of the trajectory record is
                               // [grid_t[k], grid_t[k + 1]])
  // First output time from which the boundary layer ε = l e^{−2σ2 t} of (21) is below the
  // integrator's resolution of s = eᵀPB (‖PB‖ times its per-step error allowance of e): from then
  // on (21) is numerically the switching law −sgn(s) θ̂ f (docs/theory.md). NaN if never.
  double t_switching = kNaN;

  // Frees what only the verdict of this run and its rerun need (grids and windows).
  void DropGrids();

  // Shorthands for the sups every command reports.
  double e_norm_max_after_transient() const;  // NaN if the run ended before the transient
  double v_abs_max() const { return trajectory.v_abs.value; }
  double u_abs_max() const { return trajectory.u_abs.value; }
  double d0_empirical() const { return trajectory.d0.value; }
};

// ∫ v² dt over one step of length h from v and dv/dt at its ends (a.v, a.d; b.v, b.d): the
// integral of the square of the cubic Hermite interpolant of v, exact when v is a cubic and never
// negative (its Gram matrix is positive definite). Where the end slopes do not describe the step,
// h |dv/dt| > kSlopeTrust max(|v(a)|, |v(b)|) at either end (a boundary layer of (21) thinner
// than the step, where dv/dt at a step's end measures how far the state is off the layer, not
// how v moves), or a slope is not finite, it is the trapezoid of v² alone. A straight v through
// zero has h |dv/dt| = 2 max |v|, so every step that resolves v keeps its slopes.
inline constexpr double kSlopeTrust = 8.0;
double StepSquareIntegral(double h, const Dual& a, const Dual& b);

// Simulates the loop from its initial state. bound gives the B(t) written to the trace. If trace
// is not null it receives every signal on the output grid. Never throws on numerical failure.
RunSummary Simulate(const ClosedLoop& loop, const TheoremBound& bound,
                    const SimulationOptions& options, Trace* trace = nullptr);

// The implementation a confirmation run uses: never the first run's own, so that a violation is
// reproduced by code that shares none with it. CVODE after the NDF (the default) or Dormand–Prince;
// trackbound's NDF after CVODE.
Method ConfirmationMethod(Method first);
// The settings of a confirmation run: ConfirmationMethod(first) at 100x tighter rtol and atol
// (rtol not below 1e-14), no envelope. first: the method of the study's first run, when options
// are already a confirmation run's (the third run of the decision table keeps the rerun's
// implementation); by default options' own. A study reruns every run it cannot pass with them
// (study/verdict.hpp); the tuner retries failed scenarios.
SimulationOptions ConfirmationOptions(const SimulationOptions& options, std::optional<Method> first = {});

// The output grid 0, dt, 2 dt, …, horizon (the last point is the horizon exactly).
std::vector<double> OutputGrid(double horizon, double dt);
// Its number of points, without making it.
std::size_t OutputGridSize(double horizon, double dt);
// The indices of `points` output times spread evenly over a grid of `grid_size` times.
std::vector<std::size_t> EnvelopeIndices(std::size_t grid_size, int points);
// The empirical decay rate of RunSummary::decay_rate: minus the least-squares slope of the log of
// the suffix maximum of e (‖e‖ on the grid t) against t, over t ≥ t0; NaN with fewer than 3 points.
double DecayRate(std::span<const double> t, std::span<const double> e, double t0);

// A loop as an OdeSystem for Integrate(). It keeps the time terms of the last time it was asked
// about (ClosedLoop::TimeTerms), so it belongs to one simulation and one thread; the loop itself
// stays shared.
class ClosedLoopSystem : public OdeSystem {
 public:
  explicit ClosedLoopSystem(const ClosedLoop& loop) : loop_(loop) {}
  int size() const override { return loop_.state_size(); }
  void Rhs(double t, const double* z, double* dz) const override { loop_.Rhs(t, z, dz, &terms_); }
  // Exact, by dual numbers (ClosedLoop::Jacobian); the NDF method uses it.
  bool Jacobian(double t, const double* z, double* J) const override {
    loop_.Jacobian(t, z, J, &terms_);
    return true;
  }
  TimeTerms* terms() const { return &terms_; }

 private:
  const ClosedLoop& loop_;
  mutable TimeTerms terms_;
};

}  // namespace trackbound
