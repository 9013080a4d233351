#pragma once
// How the quantities a verdict rests on are taken over the whole trajectory, not over the output
// grid (docs/theory.md, "Maxima over the trajectory"):
//   - the quantities of ‖e‖ ((34) and the sups after the transient) at every accepted step, at
//     every output time and at t = transient: they need only e and de/dt, which the dense output
//     gives, so each costs an interpolation;
//   - the quantities of the control (|v|, |u|, d0, the ratio of (36)) at every accepted step:
//     they need (21) in dual numbers (ClosedLoop::Check), once per step, never at the output times;
//   - for both, inside a piece, where the dense output shows an interior maximum: q and dq/dt are
//     known at both ends, so a maximum is located where dq/dt changes sign from + to −, or where
//     the cubic Hermite model of q through both ends peaks inside the piece, by a safeguarded
//     secant iteration on dq/dt;
// and the invariants a correct simulation cannot break are checked at every accepted step.
//
// Numeric core: no I/O. Used by Simulate() (src/sim/simulate.cpp).

#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "core/closed_loop.hpp"

namespace trackbound {

// The resolution floor of ‖e(t)‖ is kFloorFactor times the integrator's per-step error allowance
// ‖(rtol |e_i| + atol)_i‖. The global error of ‖e‖ exceeds that allowance. Where a verdict can
// turn on it, near the bound, it is at most 59x the allowance of an e of the bound's size over 30
// loops of Example 1's study box at the defaults (bench_accuracy --box; docs/theory.md,
// "Resolution floor"), so the factor keeps a margin of about 170 over the worst.
inline constexpr double kFloorFactor = 1e4;
// An invariant counts as broken beyond kInvariantFactor times the per-step error allowance of the
// checked quantity: BDF methods of order ≥ 2 are not monotone and overshoot Lemma 1's band edge by
// up to 17x the allowance (measured, docs/theory.md, "Invariants").
inline constexpr double kInvariantFactor = 100.0;
// ... and never less than this fraction of Lemma 1's band: the overshoot at the band's edge does
// not shrink in proportion to rtol (1.0e-6 of the band at rtol 1e-8, 103 rtol, measured on a
// tuned Example 1 design), and at the defaults 100 rtol is this value.
inline constexpr double kBandRelativeFloor = 1e-4;
// (36): |v| ≤ θ̂ f + κ θ̂² f².
inline constexpr double kKappa = 0.2785;

struct TrajectorySettings {
  double sigma1 = 0.01;     // ‖e‖ e^{σ1 t} is what (34) bounds by a constant
  double transient = 1.0;   // the "after the transient" sups start here (s)
  double rtol = 1e-6, atol = 1e-9;  // of the run (the integrator's): floor and invariant tolerances
  double deviation_band = std::numeric_limits<double>::quiet_NaN();  // ClosedLoop::DeviationBand
  bool hysteresis = false;  // the deviation is Lemma 1's (else Lemma 2's, if a band is given)
  // The output grid: window k is [windows[k], windows[k + 1]]. A view: the grid must outlive the
  // checker.
  std::span<const double> windows;
};

// A supremum and where it is attained.
struct Sup {
  double value = 0.0;
  double t = std::numeric_limits<double>::quiet_NaN();
};

enum class InvariantBreak : int {
  kNone = 0,
  kHysteresisBand = 1,   // |u − c v| above Lemma 1's band
  kDeadZoneBand = 2,     // |N(v) − m v| above Lemma 2's band
  kThetaHatDecrease = 3, // θ̂ decreased (22) or fell below θ̂(0)
};
std::string ToString(InvariantBreak b);  // "none", "hysteresis_band", ...

// What the trajectory showed. The per-window arrays let the bound (34) be judged afterwards for
// any constant (the empirical one is only known at the end) against the floor, and against the
// difference to a rerun (see study/verdict.hpp).
struct TrajectoryRecord {
  Sup e_scaled;                // ‖e(t)‖ e^{σ1 t}: (34) holds iff this ≤ sqrt(C / λmin(P))
  Sup e_scaled_after_transient;
  Sup e_norm_after_transient;  // ‖e‖ for t ≥ transient
  Sup v_abs, u_abs;
  Sup d0;                      // |D(t)| + |x_d^{(n)}(t)|: the empirical d0 of (18)
  Sup v_ratio;                 // |v| / (θ̂ f + κ θ̂² f²) of (36)
  double theta_hat_min = std::numeric_limits<double>::quiet_NaN();
  double theta_hat_max = std::numeric_limits<double>::quiet_NaN();
  // Invariants, at the accepted steps.
  double deviation_max = 0.0;       // max |u − c v| or |N(v) − m v|
  double deviation_band = std::numeric_limits<double>::quiet_NaN();
  double theta_hat_drop_max = 0.0;  // largest decrease of θ̂ below its running max (≥ 0)
  InvariantBreak broken = InvariantBreak::kNone;  // the first one broken
  double t_broken = std::numeric_limits<double>::quiet_NaN();
  std::string broken_message;
  // Resolution floor of ‖e‖ at the last accepted step, and per window k of the output grid: the largest
  // ‖e‖e^{σ1 t} (window_max), the floor scaled likewise at that point (window_max_floor) and the
  // largest ‖e‖e^{σ1 t} + floor e^{σ1 t} (window_upper). −inf where nothing was seen.
  double floor_final = 0.0;
  std::vector<double> window_max, window_max_floor, window_upper;
  // The last accepted step (or t0).
  double t_last = 0.0, e_norm_last = std::numeric_limits<double>::quiet_NaN();
  double theta_hat_last = std::numeric_limits<double>::quiet_NaN();
  long points = 0;       // points evaluated: ‖e‖ at steps and output times, (21) at steps, and
  long refinements = 0;  // of them, those inside a piece to locate an interior maximum
};

// ‖e‖ at one instant with its rate along the flow: all the quantities of (34) need.
struct ErrorPoint {
  double t = 0.0;
  StateVector e;  // the state's first n entries
  Dual e_norm;    // ‖e‖ and d‖e‖/dt
};
// From e and de/dt (the first n entries of z and dz/dt).
ErrorPoint MakeErrorPoint(double t, const double* z, const double* z_dot, int n);
ErrorPoint ToErrorPoint(const CheckPoint& p);

// The floor of ‖e‖ at one point: kFloorFactor ‖(rtol |e_i| + atol)_i‖.
double ErrorFloor(const StateVector& e, double e_norm, double rtol, double atol);

// Fed by Simulate() with the points of one run, in time order. For each accepted step, Cut at
// every output time and at t = transient inside it, then Step at its end.
class TrajectoryChecker {
 public:
  using ErrorAt = std::function<ErrorPoint(double)>;
  using CheckAt = std::function<CheckPoint(double)>;

  explicit TrajectoryChecker(TrajectorySettings settings);

  // The first point, t0 (dz/dt exact); its invariants are checked.
  void Start(const CheckPoint& p0);
  // A point b inside the current step (b.t after the last point): the ‖e‖ quantities' piece
  // [last point, b.t] is searched for interior maxima with `at`, the dense output.
  void Cut(const ErrorPoint& b, const ErrorAt& at);
  // The end b of an accepted step: the ‖e‖ quantities' last piece, and the control quantities
  // over the whole step (from the last Start or Step) with `check`; then the invariants at b.
  void Step(const CheckPoint& b, const ErrorAt& at, const CheckAt& check);

  const TrajectoryRecord& record() const { return record_; }
  TrajectoryRecord TakeRecord() && { return std::move(record_); }

 private:
  // The quantities of ‖e‖, then those of the control.
  enum Quantity { kEScaled, kEScaledAfter, kENormAfter, kVAbs, kUAbs, kD0, kVRatio, kCount };
  static constexpr int kErrorCount = kVAbs;  // kEScaled .. kENormAfter
  struct ErrorValues {
    ErrorPoint p;
    Dual q[kErrorCount];
  };
  struct ControlValues {
    double t = 0.0;
    Dual q[kCount - kErrorCount];  // indexed by Quantity − kErrorCount
  };
  bool Active(int q, double t) const;
  // The ‖e‖ quantities at (t, e, ‖e‖) into *x.
  void PrepareError(double t, const StateVector& e, const Dual& e_norm, ErrorValues* x) const;
  static ControlValues PrepareControl(const CheckPoint& p);
  Sup& SupOf(int q);
  void Raise(int q, double t, double value);
  void CountError(const ErrorValues& x);
  void CountControl(const ControlValues& x);
  // Whether the piece [ta, tb] of q is passed over: its cubic model cannot raise the sup of q (or
  // an end's derivative is not finite, so there is no model).
  bool PassedOver(int q, double ta, Dual qa, double tb, Dual qb);
  // Interior maximum of q on [ta, tb] from its ends; `eval` evaluates (and counts) q at any t.
  template <class Eval>
  void Refine(int q, double ta, Dual qa, double tb, Dual qb, const Eval& eval);
  template <class Eval>
  void Bracket(double lo, double d_lo, double hi, double d_hi, const Eval& eval);
  void ErrorPiece(double t_b, const StateVector& e_b, const Dual& e_norm_b, const ErrorAt& at);
  void Invariants(const CheckPoint& p);
  void Break(InvariantBreak what, double t, const std::string& message);

  TrajectorySettings s_;
  TrajectoryRecord record_;
  ErrorValues error_[2];        // the last point of the ‖e‖ quantities (Start, Cut or Step) is
  int last_ = 0;                // error_[last_]; ErrorPiece puts the next one in the other
  ControlValues last_control_;  // the last step end (Start or Step)
  std::size_t window_ = 0;      // cursor: the window of the last point
  double last_floor_ = std::numeric_limits<double>::quiet_NaN();  // ErrorFloor of CountError's last point
};

}  // namespace trackbound
