#include "core/time_function.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/taylor.hpp"

namespace trackbound {

namespace {

bool UsesNonSmooth(const Expression& e) {
  for (const Expression::Instruction& in : e.program()) {
    switch (in.op) {
      case Expression::Op::kAbs: case Expression::Op::kSign: case Expression::Op::kMin:
      case Expression::Op::kMax:
        return true;
      default: break;
    }
  }
  return false;
}

template <int K>
void TaylorDerivatives(const Expression& e, double t, double* out, const double* c) {
  Taylor<K> tt(t);
  tt.c[1] = 1.0;
  const Taylor<K> r = e.Evaluate<Taylor<K>>(nullptr, tt, c);
  double factorial = 1.0;
  for (int k = 0; k < K; ++k) {
    if (k > 0) factorial *= k;
    out[k] = r.c[k] * factorial;
  }
}

// f^{(k)} enclosed over [lo, hi] (k + 2 Taylor coefficients over the interval): the direct
// enclosure intersected with the mean-value form.
template <int K>
Interval Enclose(const Expression& e, double lo, double hi, int k, const double* c) {
  using T = Taylor<K, Interval>;
  T t(0.0);
  t.c[0] = Interval(lo, hi);
  t.c[1] = Interval(1.0);
  const T r = e.Evaluate<T>(nullptr, t, c);
  Interval kf(1.0), k1f(1.0);  // k! and (k + 1)!, exact in double for k ≤ 9
  for (int j = 2; j <= k; ++j) kf = kf * Interval(static_cast<double>(j));
  k1f = kf * Interval(static_cast<double>(k + 1));
  const Interval natural = r.c[k] * kf;
  if (K < k + 2) return natural;
  // Mean-value form: f^{(k)}(mid) + f^{(k+1)}([lo, hi]) [−w/2, w/2], tighter for small pieces.
  const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo);
  T tm(0.0);
  tm.c[0] = Interval(mid);
  tm.c[1] = Interval(1.0);
  const Interval at_mid = e.Evaluate<T>(nullptr, tm, c).c[k] * kf;
  const Interval mv = at_mid + (r.c[k + 1] * k1f) * Interval(-half, half);
  return {std::max(natural.lo, mv.lo), std::min(natural.hi, mv.hi)};
}

Interval EncloseK(const Expression& e, double lo, double hi, int k, const double* c) {
  // K = k + 2 coefficients: the k-th derivative and the next.
  switch (k) {
    case 0: return Enclose<2>(e, lo, hi, k, c);
    case 1: return Enclose<3>(e, lo, hi, k, c);
    case 2: return Enclose<4>(e, lo, hi, k, c);
    case 3: return Enclose<5>(e, lo, hi, k, c);
    case 4: return Enclose<6>(e, lo, hi, k, c);
    case 5: return Enclose<7>(e, lo, hi, k, c);
    case 6: return Enclose<8>(e, lo, hi, k, c);
    case 7: return Enclose<9>(e, lo, hi, k, c);
    case 8: return Enclose<10>(e, lo, hi, k, c);
    default: return Enclose<11>(e, lo, hi, k, c);
  }
}

// The plain interval program (no Taylor series): the natural enclosure of f itself, where the
// function may jump (sign) and the mean-value form would not hold.
Interval EncloseValue(const Expression& e, double lo, double hi, const double* c) {
  return e.Evaluate<Interval>(nullptr, Interval(lo, hi), c);
}

}  // namespace

TimeFunction::TimeFunction(Expression expression, bool smooth)
    : expression_(std::move(expression)), smooth_(smooth) {
  if (expression_.DependsOnState()) {
    ThrowViolation("expression", expression_.text(), "a function of t alone (no x1..xn)");
  }
  if (smooth_ && UsesNonSmooth(expression_)) {
    ThrowViolation("expression", expression_.text(),
                   "smooth: a reference must be n + 1 times differentiable (Assumption 1), so abs, "
                   "sign, min and max are not allowed in it");
  }
}

double TimeFunction::operator()(double t, const double* c) const {
  return expression_.Evaluate<double>(nullptr, t, c);
}

double TimeFunction::Rate(double t, const double* c) const {
  return expression_.Evaluate<Dual>(nullptr, Dual(t, 1.0), c).d;
}

void TimeFunction::Derivatives(double t, int order, double* out, const double* c) const {
  switch (std::clamp(order, 0, kMaxTimeDerivative)) {
    case 0: out[0] = (*this)(t, c); return;
    case 1: return TaylorDerivatives<2>(expression_, t, out, c);
    case 2: return TaylorDerivatives<3>(expression_, t, out, c);
    case 3: return TaylorDerivatives<4>(expression_, t, out, c);
    case 4: return TaylorDerivatives<5>(expression_, t, out, c);
    case 5: return TaylorDerivatives<6>(expression_, t, out, c);
    case 6: return TaylorDerivatives<7>(expression_, t, out, c);
    case 7: return TaylorDerivatives<8>(expression_, t, out, c);
    case 8: return TaylorDerivatives<9>(expression_, t, out, c);
    default: return TaylorDerivatives<10>(expression_, t, out, c);
  }
}

double TimeFunction::CertifiedSup(int k, double horizon, const double* c) const {
  const double inf = std::numeric_limits<double>::infinity();
  if (!smooth_) k = 0;
  k = std::clamp(k, 0, kMaxTimeDerivative);
  if (!(horizon > 0.0) || !std::isfinite(horizon)) return inf;
  const auto point = [&](double t) {
    double d[kMaxTimeDerivative + 1];
    Derivatives(t, k, d, c);
    return std::abs(d[k]);
  };
  const auto enclose = [&](double lo, double hi) {
    return smooth_ ? EncloseK(expression_, lo, hi, k, c)
                   : (k == 0 ? EncloseValue(expression_, lo, hi, c) : Interval(-inf, inf));
  };
  // Start from 256 equal pieces; settle a piece whose enclosure cannot exceed the largest value
  // seen by more than the tolerance, split the others.
  constexpr int kInitialPieces = 256;
  double lower = 0.0;
  std::vector<std::pair<double, double>> pieces;
  for (int i = 0; i < kInitialPieces; ++i) {
    const double lo = horizon * i / kInitialPieces;
    const double hi = i + 1 == kInitialPieces ? horizon : horizon * (i + 1) / kInitialPieces;
    pieces.emplace_back(lo, hi);
    const double v = point(0.5 * (lo + hi));
    if (!std::isfinite(v)) return inf;
    lower = std::max(lower, v);
  }
  lower = std::max({lower, point(0.0), point(horizon)});
  double upper = lower;
  int enclosures = 0;
  const double coefficients = smooth_ ? k + 2 : 1;
  const int max_enclosures = static_cast<int>(std::clamp(
      kSupWorkBudget / (static_cast<double>(expression_.program().size()) * coefficients * coefficients),
      static_cast<double>(kSupMinEnclosures), static_cast<double>(kSupMaxEnclosures)));
  while (!pieces.empty()) {
    const auto [lo, hi] = pieces.back();
    pieces.pop_back();
    const Interval r = enclose(lo, hi);
    ++enclosures;
    const double u = r.Magnitude();
    if (!std::isfinite(u) && hi - lo <= horizon * 1e-12) return inf;  // not finite there
    if (u <= lower * (1.0 + kSupRelativeTolerance) + kSupAbsoluteTolerance) {
      upper = std::max(upper, u);
      continue;
    }
    if (enclosures >= max_enclosures || hi - lo <= horizon * 1e-12) {
      upper = std::max(upper, u);  // still an upper bound, only looser
      continue;
    }
    const double mid = 0.5 * (lo + hi);
    const double v = point(mid);
    if (!std::isfinite(v)) return inf;
    lower = std::max(lower, v);
    pieces.emplace_back(lo, mid);
    pieces.emplace_back(mid, hi);
  }
  return upper;
}

}  // namespace trackbound
