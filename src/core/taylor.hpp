#pragma once
// Truncated Taylor series and intervals, for functions of t written as expressions
// (core/time_function.hpp):
//   - Taylor<K, S> carries f(t0), f'(t0), ..., f^{(K−1)}(t0)/(K−1)! through every operation of an
//     expression (the standard recurrences of automatic differentiation in Taylor mode), so a
//     reference x_d(t) has its derivatives up to x_d^{(n+1)} exactly, not by differences;
//   - Interval encloses the range of a value: with S = Interval the same recurrences enclose
//     every derivative over a whole interval of t, which is what a certified sup needs.
//
// Numeric core: no I/O.

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <type_traits>

#include "core/dual.hpp"

namespace trackbound {

// [lo, hi], widened outward after every operation by kIntervalUlps units in the last place of
// each end. IEEE + − × ÷ and sqrt are correctly rounded (1/2 ulp); glibc documents at most 2 ulps
// for sin, cos, exp, log and tanh on x86_64; 4 covers both with a margin.
struct Interval {
  double lo = 0.0, hi = 0.0;
  constexpr Interval() = default;
  constexpr Interval(double v) : lo(v), hi(v) {}  // NOLINT: constants promote implicitly
  constexpr Interval(double a, double b) : lo(a), hi(b) {}
  bool Contains(double x) const { return lo <= x && x <= hi; }
  double Magnitude() const { return std::max(std::abs(lo), std::abs(hi)); }  // sup |x|
};
inline constexpr int kIntervalUlps = 4;

inline double Value(const Interval& x) { return 0.5 * (x.lo + x.hi); }

inline Interval Outward(double lo, double hi) {
  if (std::isnan(lo) || std::isnan(hi)) {
    const double inf = std::numeric_limits<double>::infinity();
    return {-inf, inf};
  }
  for (int i = 0; i < kIntervalUlps; ++i) {
    lo = std::nextafter(lo, -std::numeric_limits<double>::infinity());
    hi = std::nextafter(hi, std::numeric_limits<double>::infinity());
  }
  return {lo, hi};
}

inline Interval operator+(const Interval& a, const Interval& b) { return Outward(a.lo + b.lo, a.hi + b.hi); }
inline Interval operator-(const Interval& a, const Interval& b) { return Outward(a.lo - b.hi, a.hi - b.lo); }
inline Interval operator-(const Interval& a) { return {-a.hi, -a.lo}; }
inline Interval operator*(const Interval& a, const Interval& b) {
  const double p[4] = {a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi};
  return Outward(*std::min_element(p, p + 4), *std::max_element(p, p + 4));
}
inline Interval operator/(const Interval& a, const Interval& b) {
  if (b.Contains(0.0)) {
    const double inf = std::numeric_limits<double>::infinity();
    return {-inf, inf};
  }
  const double q[4] = {a.lo / b.lo, a.lo / b.hi, a.hi / b.lo, a.hi / b.hi};
  return Outward(*std::min_element(q, q + 4), *std::max_element(q, q + 4));
}
inline Interval& operator+=(Interval& a, const Interval& b) { return a = a + b; }
inline Interval& operator-=(Interval& a, const Interval& b) { return a = a - b; }

inline Interval exp(const Interval& a) { return Outward(std::exp(a.lo), std::exp(a.hi)); }
inline Interval log(const Interval& a) {
  if (!(a.hi > 0.0)) return Outward(std::numeric_limits<double>::quiet_NaN(), 0.0);
  return Outward(a.lo > 0.0 ? std::log(a.lo) : -std::numeric_limits<double>::infinity(), std::log(a.hi));
}
inline Interval sqrt(const Interval& a) {
  if (!(a.hi >= 0.0)) return Outward(std::numeric_limits<double>::quiet_NaN(), 0.0);
  return Outward(a.lo > 0.0 ? std::sqrt(a.lo) : 0.0, std::sqrt(a.hi));
}
inline Interval tanh(const Interval& a) {
  const Interval r = Outward(std::tanh(a.lo), std::tanh(a.hi));
  return {std::max(r.lo, -1.0), std::min(r.hi, 1.0)};
}
inline Interval abs(const Interval& a) {
  if (a.lo >= 0.0) return a;
  if (a.hi <= 0.0) return -a;
  return {0.0, std::max(-a.lo, a.hi)};
}
// min, max and sign are monotone in each argument.
inline Interval min_of(const Interval& a, const Interval& b) { return {std::min(a.lo, b.lo), std::min(a.hi, b.hi)}; }
inline Interval max_of(const Interval& a, const Interval& b) { return {std::max(a.lo, b.lo), std::max(a.hi, b.hi)}; }
inline Interval sign_of(const Interval& a) {
  const auto sgn = [](double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); };
  return {sgn(a.lo), sgn(a.hi)};
}
// sin over [lo, hi]: the ends, and ±1 where a maximum π/2 + 2kπ or a minimum −π/2 + 2kπ lies
// inside (tested on the ends' quarter-period indices, with a one-quarter safety overlap).
inline Interval sin(const Interval& a) {
  if (!(a.hi - a.lo < 2.0 * std::numbers::pi) || !std::isfinite(a.lo) || !std::isfinite(a.hi)) {
    return {-1.0, 1.0};
  }
  const Interval ends = Outward(std::min(std::sin(a.lo), std::sin(a.hi)), std::max(std::sin(a.lo), std::sin(a.hi)));
  double lo = std::max(ends.lo, -1.0), hi = std::min(ends.hi, 1.0);
  // k such that π/2 + 2kπ ∈ [a.lo, a.hi] (maxima), and −π/2 + 2kπ (minima).
  const auto has = [&](double offset) {
    const double k = std::ceil((a.lo - offset) / (2.0 * std::numbers::pi) - 1e-9);
    return offset + 2.0 * std::numbers::pi * k <= a.hi + 1e-9 * (1.0 + std::abs(a.hi));
  };
  if (has(0.5 * std::numbers::pi)) hi = 1.0;
  if (has(-0.5 * std::numbers::pi)) lo = -1.0;
  return {lo, hi};
}
inline Interval cos(const Interval& a) { return sin(a + Interval(0.5 * std::numbers::pi)); }
// Expressions call Sin, Cos (core/trig.hpp) and Tanh (core/dual.hpp), the loop's own; on
// intervals these are the enclosures above.
inline Interval Sin(const Interval& a) { return sin(a); }
inline Interval Cos(const Interval& a) { return cos(a); }
inline Interval Tanh(const Interval& a) { return tanh(a); }

// A truncated Taylor series in the time offset: c[k] = f^{(k)}(t0) / k!.
template <int K, class S = double>
struct Taylor {
  S c[K] = {};
  constexpr Taylor() = default;
  constexpr Taylor(double v) { c[0] = S(v); }  // NOLINT: constants promote implicitly
};

template <int K, class S>
inline double Value(const Taylor<K, S>& x) {
  using trackbound::Value;
  if constexpr (std::is_same_v<S, double>) {
    return x.c[0];
  } else {
    return Value(x.c[0]);
  }
}

template <int K, class S>
Taylor<K, S> operator+(const Taylor<K, S>& a, const Taylor<K, S>& b) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) r.c[k] = a.c[k] + b.c[k];
  return r;
}
template <int K, class S>
Taylor<K, S> operator-(const Taylor<K, S>& a, const Taylor<K, S>& b) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) r.c[k] = a.c[k] - b.c[k];
  return r;
}
template <int K, class S>
Taylor<K, S> operator-(const Taylor<K, S>& a) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) r.c[k] = -a.c[k];
  return r;
}
template <int K, class S>
Taylor<K, S> operator*(const Taylor<K, S>& a, const Taylor<K, S>& b) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) {
    S s = a.c[0] * b.c[k];
    for (int j = 1; j <= k; ++j) s += a.c[j] * b.c[k - j];
    r.c[k] = s;
  }
  return r;
}
template <int K, class S>
Taylor<K, S> operator/(const Taylor<K, S>& a, const Taylor<K, S>& b) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) {
    S s = a.c[k];
    for (int j = 1; j <= k; ++j) s -= b.c[j] * r.c[k - j];
    r.c[k] = s / b.c[0];
  }
  return r;
}
// With a constant on either side (template deduction does not convert the double).
template <int K, class S>
Taylor<K, S> operator+(const Taylor<K, S>& a, double b) { return a + Taylor<K, S>(b); }
template <int K, class S>
Taylor<K, S> operator+(double a, const Taylor<K, S>& b) { return Taylor<K, S>(a) + b; }
template <int K, class S>
Taylor<K, S> operator-(const Taylor<K, S>& a, double b) { return a - Taylor<K, S>(b); }
template <int K, class S>
Taylor<K, S> operator-(double a, const Taylor<K, S>& b) { return Taylor<K, S>(a) - b; }
template <int K, class S>
Taylor<K, S> operator*(const Taylor<K, S>& a, double b) {
  Taylor<K, S> r;
  for (int k = 0; k < K; ++k) r.c[k] = a.c[k] * S(b);
  return r;
}
template <int K, class S>
Taylor<K, S> operator*(double a, const Taylor<K, S>& b) { return b * a; }
template <int K, class S>
Taylor<K, S> operator/(const Taylor<K, S>& a, double b) { return a / Taylor<K, S>(b); }
template <int K, class S>
Taylor<K, S> operator/(double a, const Taylor<K, S>& b) { return Taylor<K, S>(a) / b; }

template <int K, class S>
Taylor<K, S> exp(const Taylor<K, S>& a) {
  using std::exp;
  Taylor<K, S> r;
  r.c[0] = exp(a.c[0]);
  for (int k = 1; k < K; ++k) {
    S s = S(0.0);
    for (int j = 1; j <= k; ++j) s += S(static_cast<double>(j)) * a.c[j] * r.c[k - j];
    r.c[k] = s * S(1.0 / k);
  }
  return r;
}
template <int K, class S>
Taylor<K, S> log(const Taylor<K, S>& a) {
  using std::log;
  Taylor<K, S> r;
  r.c[0] = log(a.c[0]);
  for (int k = 1; k < K; ++k) {
    S s = a.c[k];
    for (int j = 1; j < k; ++j) s -= S(static_cast<double>(j) / k) * r.c[j] * a.c[k - j];
    r.c[k] = s / a.c[0];
  }
  return r;
}
template <int K, class S>
Taylor<K, S> sqrt(const Taylor<K, S>& a) {
  using std::sqrt;
  Taylor<K, S> r;
  r.c[0] = sqrt(a.c[0]);
  for (int k = 1; k < K; ++k) {
    S s = a.c[k];
    for (int j = 1; j < k; ++j) s -= r.c[j] * r.c[k - j];
    r.c[k] = s / (S(2.0) * r.c[0]);
  }
  return r;
}
// sin and cos together: s' = c a', c' = −s a'.
template <int K, class S>
void SinCos(const Taylor<K, S>& a, Taylor<K, S>* s_out, Taylor<K, S>* c_out) {
  using std::cos, std::sin;
  Taylor<K, S> s, c;
  if constexpr (std::is_same_v<S, double>) {
    SinCos(a.c[0], &s.c[0], &c.c[0]);  // the loop's own (core/trig.hpp), as a sinusoid's x_d
  } else {
    s.c[0] = sin(a.c[0]);
    c.c[0] = cos(a.c[0]);
  }
  for (int k = 1; k < K; ++k) {
    S ss = S(0.0), cc = S(0.0);
    for (int j = 1; j <= k; ++j) {
      const S ja = S(static_cast<double>(j)) * a.c[j];
      ss += ja * c.c[k - j];
      cc += ja * s.c[k - j];
    }
    s.c[k] = ss * S(1.0 / k);
    c.c[k] = -(cc * S(1.0 / k));
  }
  *s_out = s;
  *c_out = c;
}
template <int K, class S>
Taylor<K, S> sin(const Taylor<K, S>& a) {
  Taylor<K, S> s, c;
  SinCos(a, &s, &c);
  return s;
}
template <int K, class S>
Taylor<K, S> cos(const Taylor<K, S>& a) {
  Taylor<K, S> s, c;
  SinCos(a, &s, &c);
  return c;
}
// r = tanh(a): r' = (1 − r²) a'.
template <int K, class S>
Taylor<K, S> tanh(const Taylor<K, S>& a) {
  using std::tanh;
  Taylor<K, S> r, w;  // w = 1 − r²
  if constexpr (std::is_same_v<S, double>) {
    r.c[0] = Tanh(a.c[0]);  // the loop's own (core/dual.hpp)
  } else {
    r.c[0] = tanh(a.c[0]);
  }
  w.c[0] = S(1.0) - r.c[0] * r.c[0];
  for (int k = 1; k < K; ++k) {
    S s = S(0.0);
    for (int j = 1; j <= k; ++j) s += S(static_cast<double>(j)) * a.c[j] * w.c[k - j];
    r.c[k] = s * S(1.0 / k);
    S q = r.c[0] * r.c[k];
    for (int j = 1; j <= k; ++j) q += r.c[j] * r.c[k - j];
    w.c[k] = -q;
  }
  return r;
}
template <int K, class S>
Taylor<K, S> Sin(const Taylor<K, S>& a) {
  return sin(a);
}
template <int K, class S>
Taylor<K, S> Cos(const Taylor<K, S>& a) {
  return cos(a);
}
template <int K, class S>
Taylor<K, S> Tanh(const Taylor<K, S>& a) {
  return tanh(a);
}
// |a| = sgn(a0) a away from a0 = 0 (a reference with |·| is refused: Assumption 1 wants it smooth).
template <int K, class S>
Taylor<K, S> abs(const Taylor<K, S>& a) {
  return Value(a) < 0.0 ? -a : a;
}

}  // namespace trackbound
