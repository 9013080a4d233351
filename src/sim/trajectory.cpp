#include "sim/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace trackbound {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kUnitRoundoff = std::numeric_limits<double>::epsilon() / 2;
// A located maximum is accepted once the secant bracket is this small relative to the step, or
// the value can no longer change by more than this relative amount.
constexpr double kBracketRelative = 1e-9;
constexpr double kValueRelative = 1e-12;
constexpr int kMaxBracketIterations = 30;
// A piece is searched only if its cubic model could raise the sup by more than this, relatively.
constexpr double kSkipRelative = 1e-9;

std::string Format(const char* fmt, double a, double b, double c, double d) {
  char buf[256];
  std::snprintf(buf, sizeof buf, fmt, a, b, c, d);
  return buf;
}
}  // namespace

std::string ToString(InvariantBreak b) {
  switch (b) {
    case InvariantBreak::kNone: return "none";
    case InvariantBreak::kHysteresisBand: return "hysteresis_band";
    case InvariantBreak::kDeadZoneBand: return "dead_zone_band";
    case InvariantBreak::kThetaHatDecrease: return "theta_hat_decrease";
  }
  return "?";
}

ErrorPoint MakeErrorPoint(double t, const double* z, const double* z_dot, int n) {
  ErrorPoint p;
  p.t = t;
  p.e = Eigen::Map<const StateVector>(z, n);
  Dual e2(0.0);
  for (int i = 0; i < n; ++i) e2 += Dual(z[i], z_dot[i]) * Dual(z[i], z_dot[i]);
  p.e_norm = sqrt(e2);
  return p;
}

ErrorPoint ToErrorPoint(const CheckPoint& p) {
  ErrorPoint x;
  x.t = p.t;
  x.e = p.e;
  x.e_norm = p.e_norm;
  return x;
}

double ErrorFloor(const StateVector& e, double e_norm, double rtol, double atol) {
  double sum = 0.0;
  for (int i = 0; i < e.size(); ++i) {
    const double allowance = rtol * std::abs(e[i]) + atol;
    sum += allowance * allowance;
  }
  // The rounding of ‖e‖ itself (a few units in its last place) is far below any rtol ≥ 1e-14.
  return kFloorFactor * std::sqrt(sum) + 8.0 * kUnitRoundoff * e_norm;
}

TrajectoryChecker::TrajectoryChecker(TrajectorySettings settings) : s_(std::move(settings)) {
  const std::size_t k = s_.windows.size() > 1 ? s_.windows.size() - 1 : 0;
  record_.window_max.assign(k, -kInf);
  record_.window_max_floor.assign(k, 0.0);
  record_.window_upper.assign(k, -kInf);
  record_.deviation_band = s_.deviation_band;
  record_.e_scaled.value = 0.0;
}

bool TrajectoryChecker::Active(int q, double t) const {
  return (q != kEScaledAfter && q != kENormAfter) || t >= s_.transient;
}

void TrajectoryChecker::PrepareError(double t, const StateVector& e, const Dual& e_norm,
                                     ErrorValues* x) const {
  x->p.t = t;
  x->p.e = e;
  x->p.e_norm = e_norm;
  const double growth = std::exp(s_.sigma1 * t);
  x->q[kEScaled] = Dual(e_norm.v * growth, (e_norm.d + s_.sigma1 * e_norm.v) * growth);
  x->q[kEScaledAfter] = x->q[kEScaled];
  x->q[kENormAfter] = e_norm;
}

TrajectoryChecker::ControlValues TrajectoryChecker::PrepareControl(const CheckPoint& p) {
  ControlValues x;
  x.t = p.t;
  x.q[kVAbs - kErrorCount] = abs(p.v);
  x.q[kUAbs - kErrorCount] = abs(p.u);
  x.q[kD0 - kErrorCount] = abs(p.D) + abs(p.x_d_n);
  const Dual cap = p.a + kKappa * p.a * p.a;  // (36)
  x.q[kVRatio - kErrorCount] = cap.v > 0.0 ? abs(p.v) / cap : Dual(0.0);
  return x;
}

Sup& TrajectoryChecker::SupOf(int q) {
  // In the order of Quantity: one indexed load where a switch cost a chain of compares at every
  // point (about 1% of a run).
  static constexpr Sup TrajectoryRecord::*kSups[kCount] = {
      &TrajectoryRecord::e_scaled, &TrajectoryRecord::e_scaled_after_transient,
      &TrajectoryRecord::e_norm_after_transient, &TrajectoryRecord::v_abs, &TrajectoryRecord::u_abs,
      &TrajectoryRecord::d0, &TrajectoryRecord::v_ratio};
  return record_.*kSups[q];
}

void TrajectoryChecker::Raise(int q, double t, double value) {
  Sup& sup = SupOf(q);
  if (std::isnan(sup.t) || value > sup.value) {
    sup.value = value;
    sup.t = t;
  }
}

// Every point evaluated (ends, cuts and refinement points alike) is a point of the trajectory, so
// each raises every sup of its kind it can.
void TrajectoryChecker::CountError(const ErrorValues& x) {
  const ErrorPoint& p = x.p;
  ++record_.points;
  for (int q = 0; q < kErrorCount; ++q) {
    if (Active(q, p.t)) Raise(q, p.t, x.q[q].v);
  }
  // The windows of (34) and the floor.
  if (record_.window_max.empty()) {
    last_floor_ = kNaN;
    return;
  }
  const double scaled = x.q[kEScaled].v;
  const double growth = p.e_norm.v > 0.0 ? scaled / p.e_norm.v : std::exp(s_.sigma1 * p.t);
  last_floor_ = ErrorFloor(p.e, p.e_norm.v, s_.rtol, s_.atol);
  const double floor = last_floor_ * growth;
  const std::span<const double> w = s_.windows;
  while (window_ + 1 < record_.window_max.size() && p.t > w[window_ + 1]) ++window_;
  while (window_ > 0 && p.t < w[window_]) --window_;
  const auto raise_window = [&](std::size_t k) {
    if (scaled > record_.window_max[k]) {
      record_.window_max[k] = scaled;
      record_.window_max_floor[k] = floor;
    }
    record_.window_upper[k] = std::max(record_.window_upper[k], scaled + floor);
  };
  // A point on a window boundary belongs to both windows.
  for (std::size_t k = window_; k <= window_ + 1 && k < record_.window_max.size(); ++k) {
    if (k != window_ && !(p.t >= w[k])) break;
    raise_window(k);
  }
  if (window_ > 0 && p.t == w[window_]) raise_window(window_ - 1);
}

void TrajectoryChecker::CountControl(const ControlValues& x) {
  ++record_.points;
  for (int q = kErrorCount; q < kCount; ++q) Raise(q, x.t, x.q[q - kErrorCount].v);
}

void TrajectoryChecker::Start(const CheckPoint& p0) {
  record_.theta_hat_min = record_.theta_hat_max = p0.theta_hat;
  PrepareError(p0.t, p0.e, p0.e_norm, &error_[last_]);
  CountError(error_[last_]);
  last_control_ = PrepareControl(p0);
  CountControl(last_control_);
  Invariants(p0);
}

// The piece from the last point of the ‖e‖ quantities to (t_b, e_b, ‖e_b‖), which becomes the
// last point. The two slots of error_ take turns, so no point is copied.
void TrajectoryChecker::ErrorPiece(double t_b, const StateVector& e_b, const Dual& e_norm_b, const ErrorAt& at) {
  const ErrorValues& a = error_[last_];
  last_ = 1 - last_;
  PrepareError(t_b, e_b, e_norm_b, &error_[last_]);
  const ErrorValues& b = error_[last_];
  CountError(b);
  if (!(b.p.t > a.p.t)) return;
  const auto eval = [&](int q) {
    return [this, q, &at](double t) {
      const ErrorPoint p = at(t);
      ErrorValues x;
      PrepareError(p.t, p.e, p.e_norm, &x);
      ++record_.refinements;
      CountError(x);
      return x.q[q];
    };
  };
  const double floor_b = last_floor_;
  // After the transient ‖e‖e^{σ1 t} is counted twice, with the same values: kEScaledAfter's sup
  // is never above kEScaled's, so where its piece is passed over, kEScaled's is too (the same
  // test with a sup at least as large), and only kENormAfter is left to search.
  static_assert(kEScaled < kENormAfter && kEScaledAfter < kENormAfter && kENormAfter + 1 == kErrorCount);
  const bool scaled_passed_over =
      Active(kEScaledAfter, a.p.t) &&
      PassedOver(kEScaledAfter, a.p.t, a.q[kEScaledAfter], b.p.t, b.q[kEScaledAfter]);
  for (int q = scaled_passed_over ? kENormAfter : 0; q < kErrorCount; ++q) {
    if (Active(q, a.p.t)) Refine(q, a.p.t, a.q[q], b.p.t, b.q[q], eval(q));
  }
  last_floor_ = floor_b;  // of b, not of the refinement points
}

void TrajectoryChecker::Cut(const ErrorPoint& b, const ErrorAt& at) { ErrorPiece(b.t, b.e, b.e_norm, at); }

void TrajectoryChecker::Step(const CheckPoint& b, const ErrorAt& at, const CheckAt& check) {
  ErrorPiece(b.t, b.e, b.e_norm, at);
  const ControlValues a = last_control_;
  last_control_ = PrepareControl(b);
  CountControl(last_control_);
  if (b.t > a.t) {
    for (int q = kErrorCount; q < kCount; ++q) {
      const int i = q - kErrorCount;
      Refine(q, a.t, a.q[i], b.t, last_control_.q[i], [this, i, &check](double t) {
        const ControlValues x = PrepareControl(check(t));
        ++record_.refinements;
        CountControl(x);
        return x.q[i];
      });
    }
  }
  Invariants(b);
}

// Whether the piece [ta, tb] of q needs no search: its cubic model cannot raise the sup of q, or
// a derivative at an end is not finite (no model; the ends alone are counted).
bool TrajectoryChecker::PassedOver(int q, double ta, Dual qa, double tb, Dual qb) {
  if (!std::isfinite(qa.d) || !std::isfinite(qb.d)) return true;
  // Hermite cubic on s ∈ [0, 1]: H(s) = h00 qa + h10 h qa' + h01 qb + h11 h qb'.
  const double h = tb - ta;
  const double m0 = h * qa.d, m1 = h * qb.d;
  // H(s) minus the chord is s(1 − s)[(1 − s)(m0 − Δ) − s(m1 − Δ)], Δ = qb − qa, so H stays below
  // max(qa, qb) + max(|m0 − Δ|, |m1 − Δ|) / 4. A piece whose cubic cannot raise the sup so far by
  // more than kSkipRelative is passed over: the maxima it could hold are within that of the sup
  // already counted (the error stated in docs/theory.md).
  const double delta = qb.v - qa.v;
  const double end_max = std::max(qa.v, qb.v);
  const double sup = SupOf(q).value;
  return end_max + 0.25 * std::max(std::abs(m0 - delta), std::abs(m1 - delta)) <=
         sup + kSkipRelative * std::abs(sup);
}

// Interior maximum of q on [ta, tb]: either dq/dt goes from + to −, or the cubic Hermite model
// through (q, dq/dt) at both ends peaks inside above both ends (two sign changes in one piece).
template <class Eval>
void TrajectoryChecker::Refine(int q, double ta, Dual qa, double tb, Dual qb, const Eval& eval) {
  if (PassedOver(q, ta, qa, tb, qb)) return;
  const double h = tb - ta;
  const double m0 = h * qa.d, m1 = h * qb.d;
  const double end_max = std::max(qa.v, qb.v);
  if (qa.d > 0.0 && qb.d < 0.0) {
    Bracket(ta, qa.d, tb, qb.d, eval);
    return;
  }
  // H'(s) = A s² + B s + C.
  const double A = 6.0 * (qa.v - qb.v) + 3.0 * (m0 + m1);
  const double B = -6.0 * (qa.v - qb.v) - 4.0 * m0 - 2.0 * m1;
  const double C = m0;
  double roots[2];
  int count = 0;
  if (std::abs(A) < 1e-300) {
    if (B != 0.0) roots[count++] = -C / B;
  } else {
    const double disc = B * B - 4.0 * A * C;
    if (disc >= 0.0) {
      const double r = std::sqrt(disc);
      roots[count++] = (-B - r) / (2.0 * A);
      roots[count++] = (-B + r) / (2.0 * A);
    }
  }
  for (int i = 0; i < count; ++i) {
    const double s = roots[i];
    if (!(s > 0.0 && s < 1.0)) continue;
    if (!(2.0 * A * s + B < 0.0)) continue;  // a maximum of the cubic
    const double s2 = s * s, s3 = s2 * s;
    const double H = (2 * s3 - 3 * s2 + 1) * qa.v + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * qb.v +
                     (s3 - s2) * m1;
    if (!(H > end_max)) continue;
    const double tc = ta + s * h;
    const Dual qc = eval(tc);
    if (qa.d > 0.0 && qc.d < 0.0) Bracket(ta, qa.d, tc, qc.d, eval);
    if (qc.d > 0.0 && qb.d < 0.0) Bracket(tc, qc.d, tb, qb.d, eval);
  }
}

// Illinois (modified regula falsi) on dq/dt over [lo, hi] with dq/dt(lo) > 0 > dq/dt(hi).
template <class Eval>
void TrajectoryChecker::Bracket(double lo, double d_lo, double hi, double d_hi, const Eval& eval) {
  const double width0 = hi - lo;
  int side = 0;  // which end was kept last: −1 lo, +1 hi
  double last = -kInf;
  for (int it = 0; it < kMaxBracketIterations && hi - lo > kBracketRelative * width0; ++it) {
    double t = (lo * d_hi - hi * d_lo) / (d_hi - d_lo);
    if (!(t > lo && t < hi)) t = 0.5 * (lo + hi);
    const Dual v = eval(t);
    if (!std::isfinite(v.d)) break;
    const bool settled = std::abs(v.v - last) <= kValueRelative * std::abs(v.v);
    last = v.v;
    if (v.d > 0.0) {
      lo = t;
      d_lo = v.d;
      if (side == -1) d_hi *= 0.5;
      side = -1;
    } else if (v.d < 0.0) {
      hi = t;
      d_hi = v.d;
      if (side == 1) d_lo *= 0.5;
      side = 1;
    } else {
      break;  // dq/dt = 0: the maximum itself
    }
    if (settled) break;
  }
}

void TrajectoryChecker::Break(InvariantBreak what, double t, const std::string& message) {
  if (record_.broken != InvariantBreak::kNone) return;
  record_.broken = what;
  record_.t_broken = t;
  record_.broken_message = message;
}

void TrajectoryChecker::Invariants(const CheckPoint& p) {
  record_.t_last = p.t;
  record_.e_norm_last = p.e_norm.v;
  record_.theta_hat_last = p.theta_hat;
  // The step end was the last point CountError saw: its floor is already known.
  record_.floor_final = std::isnan(last_floor_) ? ErrorFloor(p.e, p.e_norm.v, s_.rtol, s_.atol) : last_floor_;
  // Lemma 1 (hysteresis) or Lemma 2 (dead zone): |deviation| ≤ band.
  const double dev = std::abs(p.deviation);
  record_.deviation_max = std::max(record_.deviation_max, dev);
  if (std::isfinite(s_.deviation_band)) {
    // The per-step error allowance of the deviation: rtol |w| + atol for the integrated w of the
    // hysteresis. The dead zone's N(v) − m v is computed from v, so only the rounding of that
    // difference remains, which scales with its terms |N(v)| and |m v| (not with the band: for
    // |v| ≫ b_r both terms are large and cancel), covered by kInvariantFactor units of round-off.
    const double mv = std::abs(p.u.v - p.deviation);
    const double allowance = s_.hysteresis ? s_.rtol * std::max(dev, s_.deviation_band) + s_.atol
                                           : kUnitRoundoff * (std::abs(p.u.v) + mv + s_.deviation_band);
    const double tolerance = std::max(kInvariantFactor * allowance,
                                      s_.hysteresis ? kBandRelativeFloor * s_.deviation_band : 0.0);
    if (dev > s_.deviation_band + tolerance) {
      Break(s_.hysteresis ? InvariantBreak::kHysteresisBand : InvariantBreak::kDeadZoneBand, p.t,
            Format(s_.hysteresis ? "Lemma 1: |u - c v| = %.9g > band %.9g + tolerance %.3g at t = %.6g"
                                 : "Lemma 2: |N(v) - m v| = %.9g > band %.9g + tolerance %.3g at t = %.6g",
                   dev, s_.deviation_band, tolerance, p.t));
    }
  }
  // (22): dθ̂/dt ≥ 0, so θ̂ never falls below its running maximum (which starts at θ̂(0)).
  const double drop = record_.theta_hat_max - p.theta_hat;
  record_.theta_hat_drop_max = std::max(record_.theta_hat_drop_max, drop);
  const double tolerance =
      kInvariantFactor * (s_.rtol * std::abs(record_.theta_hat_max) + s_.atol);
  if (drop > tolerance) {
    Break(InvariantBreak::kThetaHatDecrease, p.t,
          Format("(22): theta_hat = %.12g fell %.3g below its running max %.12g (tolerance %.3g)",
                 p.theta_hat, drop, record_.theta_hat_max, tolerance));
  }
  record_.theta_hat_min = std::min(record_.theta_hat_min, p.theta_hat);
  record_.theta_hat_max = std::max(record_.theta_hat_max, p.theta_hat);
}

}  // namespace trackbound
