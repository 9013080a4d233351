#pragma once
// How the quantities a verdict rests on are taken over the whole trajectory, not over the output
// grid (docs/theory.md, "Maxima over the trajectory"):
//   - at every accepted integrator step, at every output time and at t = transient;
//   - inside a step, where the solver's dense output shows an interior maximum: q and dq/dt are
//     known at both ends (CheckPoint carries derivatives along the flow), so a maximum is located
//     where dq/dt changes sign from + to −, or where the cubic Hermite model of q through both
//     ends peaks inside the step, by a safeguarded secant iteration on dq/dt;
// and the invariants a correct simulation cannot break are checked at every accepted step.
//
// Numeric core: no I/O. Used by Simulate() (src/sim/simulate.cpp).

#include <functional>
#include <limits>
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
  std::vector<double> windows;  // the output grid: window k is [windows[k], windows[k + 1]]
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
  // Resolution floor of ‖e‖ at the last point, and per window k of the output grid: the largest
  // ‖e‖e^{σ1 t} (window_max), the floor scaled likewise at that point (window_max_floor) and the
  // largest ‖e‖e^{σ1 t} + floor e^{σ1 t} (window_upper). −inf where nothing was seen.
  double floor_final = 0.0;
  std::vector<double> window_max, window_max_floor, window_upper;
  // The last point seen.
  double t_last = 0.0, e_norm_last = std::numeric_limits<double>::quiet_NaN();
  double theta_hat_last = std::numeric_limits<double>::quiet_NaN();
  long points = 0;       // check points evaluated
  long refinements = 0;  // of them, inside a step to locate an interior maximum
};

// The floor of ‖e‖ at one point: kFloorFactor ‖(rtol |e_i| + atol)_i‖.
double ErrorFloor(const CheckPoint& p, double rtol, double atol);

// Fed by Simulate() with the points of one run, in time order.
class TrajectoryChecker {
 public:
  explicit TrajectoryChecker(TrajectorySettings settings);

  // The first point, t0 (dz/dt exact).
  void Start(const CheckPoint& p0);
  // The piece [last point, b.t] of one step, inside one output window; `at` evaluates the loop
  // at any time in it from the dense output. b is counted; interior maxima are located.
  void Segment(const CheckPoint& b, const std::function<CheckPoint(double)>& at);
  // The last point was an accepted step: check the invariants there.
  void AcceptedStep();

  const TrajectoryRecord& record() const { return record_; }

 private:
  enum Quantity { kEScaled, kEScaledAfter, kENormAfter, kVAbs, kUAbs, kD0, kVRatio, kCount };
  // A point with its quantities (value and time derivative), evaluated once.
  struct Point {
    CheckPoint p;
    Dual q[kCount];
  };
  bool Active(int q, double t) const;
  Point Prepare(const CheckPoint& p) const;
  Sup& SupOf(int q);
  void Count(const Point& p);
  void Refine(int q, const Point& a, const Point& b, const std::function<CheckPoint(double)>& at);
  void Bracket(int q, double lo, double d_lo, double hi, double d_hi,
               const std::function<CheckPoint(double)>& at);
  void Break(InvariantBreak what, double t, const std::string& message);

  TrajectorySettings s_;
  TrajectoryRecord record_;
  Point last_;              // the last point counted by Start or Segment
  std::size_t window_ = 0;  // cursor: the window of the last point
};

}  // namespace trackbound
