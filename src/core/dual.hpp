#pragma once
// Forward-mode dual numbers: a value and its derivative along one direction.
//
// The backlash-like hysteresis (2) needs dv/dt. v = v(X, θ̂, t) by (21), and dX/dt, dθ̂/dt do not
// depend on du/dt, so dv/dt is exact along the flow: seed X with dX/dt, θ̂ with dθ̂/dt and t with
// 1, evaluate (21) in Dual arithmetic, and read the derivative. No finite differences.

#include <cmath>
#include <type_traits>

#include "core/trig.hpp"

namespace trackbound {

struct Dual {
  double v = 0.0;  // value
  double d = 0.0;  // derivative along the seeded direction

  constexpr Dual() = default;
  constexpr Dual(double value) : v(value) {}  // NOLINT: constants promote implicitly
  constexpr Dual(double value, double derivative) : v(value), d(derivative) {}
};

inline double Value(double x) { return x; }
inline double Value(const Dual& x) { return x.v; }

// tanh as the loop evaluates it: the boundary layer of (21), whose argument s/ε is tiny for
// most of a run (|s| ≪ ε once the loop tracks) and otherwise mostly below 0.35, and the sigmoid
// regressor of (37)/(39), tanh(x/2) with |x/2| mostly between 0.3 and 10. libm's tanh takes an
// expm1 on all of that;
//   - below 0.35, the Taylor polynomial x Σ_k c_k x^{2k} (c_k = 2^{2k+2}(2^{2k+2} − 1)
//     B_{2k+2}/(2k+2)!): through x⁹ below 2^-5 (first omitted term below 1e−17 relative),
//     through x²⁵ from 2^-5 to 0.35 (first omitted term below 1e−17 relative at 0.35, as the
//     terms fall by (2x/π)² each); within 0.62 ulp of the exact value (libm's: 2.2 there);
//   - from 0.35 to 22, 1 − 2/(e^{2|x|} + 1) with the sign of x: one exp and one division, within
//     1.9 ulp (libm's: 2.1 on the same range); the subtraction loses at most a factor 2 of the
//     quotient's relative error, since the quotient is at most 2/3 of the result there;
//   - elsewhere (above 22, NaN), libm's.
// All measured against long double (tests/core/test_controller.cpp).
inline double Tanh(double x) {
  if (x == 0.0) return x;  // ±0 keeps its sign
  const double a = std::abs(x);
  const double x2 = x * x;
  if (a < 0.03125) {
    return x + x * x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0))));
  }
  if (a < 0.35) {
    const double q =
        -0.3333333333333333 +
        x2 * (0.13333333333333333 +
              x2 * (-0.05396825396825397 +
                    x2 * (0.021869488536155203 +
                          x2 * (-0.008863235529902197 +
                                x2 * (0.003592128036572481 +
                                      x2 * (-0.0014558343870513183 +
                                            x2 * (0.000590027440945586 +
                                                  x2 * (-0.00023912911424355248 +
                                                        x2 * (9.691537956929451e-05 +
                                                              x2 * (-3.927832388331683e-05 +
                                                                    x2 * 1.5918905069328964e-05))))))))));
    return x + x * x2 * q;
  }
  if (a < 22.0) return std::copysign(1.0 - 2.0 / (std::exp(2.0 * a) + 1.0), x);
  return std::tanh(x);
}

inline Dual operator+(Dual a, Dual b) { return {a.v + b.v, a.d + b.d}; }
inline Dual operator-(Dual a, Dual b) { return {a.v - b.v, a.d - b.d}; }
inline Dual operator-(Dual a) { return {-a.v, -a.d}; }
inline Dual operator*(Dual a, Dual b) { return {a.v * b.v, a.d * b.v + a.v * b.d}; }
inline Dual operator/(Dual a, Dual b) {
  return {a.v / b.v, (a.d * b.v - a.v * b.d) / (b.v * b.v)};
}
inline Dual& operator+=(Dual& a, Dual b) { return a = a + b; }
inline Dual& operator-=(Dual& a, Dual b) { return a = a - b; }
inline Dual& operator*=(Dual& a, Dual b) { return a = a * b; }

inline Dual sqrt(Dual a) {
  const double r = std::sqrt(a.v);
  return {r, r > 0.0 ? a.d / (2.0 * r) : 0.0};
}
inline Dual exp(Dual a) {
  const double e = std::exp(a.v);
  return {e, e * a.d};
}
inline Dual log(Dual a) { return {std::log(a.v), a.d / a.v}; }
inline Dual sin(Dual a) { return {std::sin(a.v), std::cos(a.v) * a.d}; }
inline Dual cos(Dual a) { return {std::cos(a.v), -std::sin(a.v) * a.d}; }
inline Dual tanh(Dual a) {
  const double th = std::tanh(a.v);
  return {th, (1.0 - th * th) * a.d};
}
// Tanh in dual numbers: Tanh's value, (1 − tanh²) times the derivative (tanh below keeps libm's).
inline Dual Tanh(Dual a) {
  const double th = Tanh(a.v);
  return {th, (1.0 - th * th) * a.d};
}
// sin and cos of core/trig.hpp in dual numbers, one reduction for both parts (sin and cos above
// keep libm's).
inline Dual Sin(Dual a) {
  double s, c;
  SinCos(a.v, &s, &c);
  return {s, c * a.d};
}
inline Dual Cos(Dual a) {
  double s, c;
  SinCos(a.v, &s, &c);
  return {c, -s * a.d};
}
// d|a|/dt = sgn(a) da/dt; at a = 0 we take the derivative of the branch a ≥ 0 (measure zero).
inline Dual abs(Dual a) { return a.v < 0.0 ? -a : a; }
inline Dual pow(Dual a, int p) {
  const double pm1 = std::pow(a.v, p - 1);
  return {pm1 * a.v, p * pm1 * a.d};
}

}  // namespace trackbound

namespace trackbound {

// A value with N directional derivatives at once. The hysteresis needs dv/dt along the flow,
// where one seed (dė_{n−1}) depends on v itself; v̇ is linear in the seeds, so one pass with a
// slot per unknown seed gives v and every term of v̇, and each transcendental is evaluated once
// (ClosedLoop::Rhs).
// S is the scalar of the value and the slots: DualN<3, DualN<K>> carries ∂/∂z of v and of every
// slot of v̇ (forward over forward), for the Jacobian of (2) (ClosedLoop::Jacobian). For
// S = double every operation is the one DualN<N> always computed.
template <int N, class S = double>
struct DualN {
  S v = S(0.0);
  S d[N] = {};

  constexpr DualN() = default;
  constexpr DualN(double value) : v(value) {}  // NOLINT: constants promote implicitly
  constexpr DualN(const S& value)  // NOLINT: so do inner values
    requires(!std::is_same_v<S, double>)
      : v(value) {}
};

// The double at the bottom of any nesting: branch tests read it.
template <int N, class S>
inline double Value(const DualN<N, S>& x) { return Value(x.v); }

template <int N, class S, class F>
inline DualN<N, S> Scaled(const DualN<N, S>& a, const std::type_identity_t<S>& value, const F& factor) {
  DualN<N, S> r(value);
  for (int k = 0; k < N; ++k) r.d[k] = factor * a.d[k];
  return r;
}
template <int N, class S>
inline DualN<N, S> operator+(const DualN<N, S>& a, const DualN<N, S>& b) {
  DualN<N, S> r(a.v + b.v);
  for (int k = 0; k < N; ++k) r.d[k] = a.d[k] + b.d[k];
  return r;
}
template <int N, class S>
inline DualN<N, S> operator-(const DualN<N, S>& a, const DualN<N, S>& b) {
  DualN<N, S> r(a.v - b.v);
  for (int k = 0; k < N; ++k) r.d[k] = a.d[k] - b.d[k];
  return r;
}
template <int N, class S>
inline DualN<N, S> operator-(const DualN<N, S>& a) { return Scaled(a, -a.v, -1.0); }
template <int N, class S>
inline DualN<N, S> operator*(const DualN<N, S>& a, const DualN<N, S>& b) {
  DualN<N, S> r(a.v * b.v);
  for (int k = 0; k < N; ++k) r.d[k] = a.d[k] * b.v + a.v * b.d[k];
  return r;
}
template <int N, class S>
inline DualN<N, S> operator/(const DualN<N, S>& a, const DualN<N, S>& b) {
  const S q = a.v / b.v;
  DualN<N, S> r(q);
  for (int k = 0; k < N; ++k) r.d[k] = (a.d[k] - q * b.d[k]) / b.v;
  return r;
}
// With a constant on either side (template deduction does not convert the double).
template <int N, class S>
inline DualN<N, S> operator+(const DualN<N, S>& a, double b) { return Scaled(a, a.v + b, 1.0); }
template <int N, class S>
inline DualN<N, S> operator+(double a, const DualN<N, S>& b) { return Scaled(b, a + b.v, 1.0); }
template <int N, class S>
inline DualN<N, S> operator-(const DualN<N, S>& a, double b) { return Scaled(a, a.v - b, 1.0); }
template <int N, class S>
inline DualN<N, S> operator-(double a, const DualN<N, S>& b) { return Scaled(b, a - b.v, -1.0); }
template <int N, class S>
inline DualN<N, S> operator*(const DualN<N, S>& a, double b) { return Scaled(a, a.v * b, b); }
template <int N, class S>
inline DualN<N, S> operator*(double a, const DualN<N, S>& b) { return Scaled(b, a * b.v, a); }
template <int N, class S>
inline DualN<N, S> operator/(const DualN<N, S>& a, double b) { return Scaled(a, a.v / b, 1.0 / b); }
template <int N, class S>
inline DualN<N, S> operator/(double a, const DualN<N, S>& b) {
  const S q = a / b.v;
  return Scaled(b, q, -q / b.v);
}
template <int N, class S>
inline DualN<N, S>& operator+=(DualN<N, S>& a, const DualN<N, S>& b) { return a = a + b; }
template <int N, class S>
inline DualN<N, S>& operator-=(DualN<N, S>& a, const DualN<N, S>& b) { return a = a - b; }
template <int N, class S>
inline DualN<N, S>& operator*=(DualN<N, S>& a, const DualN<N, S>& b) { return a = a * b; }

// Unqualified calls on a.v: std:: for S = double, these overloads (ADL) for a nested S.
template <int N, class S>
inline DualN<N, S> sqrt(const DualN<N, S>& a) {
  using std::sqrt;
  const S r = sqrt(a.v);
  return Scaled(a, r, Value(r) > 0.0 ? 0.5 / r : S(0.0));
}
template <int N, class S>
inline DualN<N, S> exp(const DualN<N, S>& a) {
  using std::exp;
  const S e = exp(a.v);
  return Scaled(a, e, e);
}
template <int N, class S>
inline DualN<N, S> log(const DualN<N, S>& a) {
  using std::log;
  return Scaled(a, log(a.v), 1.0 / a.v);
}
template <int N, class S>
inline DualN<N, S> sin(const DualN<N, S>& a) {
  using std::sin, std::cos;
  return Scaled(a, sin(a.v), cos(a.v));
}
template <int N, class S>
inline DualN<N, S> cos(const DualN<N, S>& a) {
  using std::sin, std::cos;
  return Scaled(a, cos(a.v), -sin(a.v));
}
template <int N, class S>
inline DualN<N, S> tanh(const DualN<N, S>& a) {
  using std::tanh;
  const S th = tanh(a.v);
  return Scaled(a, th, 1.0 - th * th);
}
// SinCos, Sin and Cos of core/trig.hpp for DualN, through the nested scalar S.
template <int N, class S>
inline void SinCos(const DualN<N, S>& a, DualN<N, S>* s, DualN<N, S>* c) {
  S s0, c0;
  SinCos(a.v, &s0, &c0);
  *s = Scaled(a, s0, c0);
  *c = Scaled(a, c0, -s0);
}
template <int N, class S>
inline DualN<N, S> Sin(const DualN<N, S>& a) {
  S s0, c0;
  SinCos(a.v, &s0, &c0);
  return Scaled(a, s0, c0);
}
template <int N, class S>
inline DualN<N, S> Cos(const DualN<N, S>& a) {
  S s0, c0;
  SinCos(a.v, &s0, &c0);
  return Scaled(a, c0, -s0);
}
template <int N, class S>
inline DualN<N, S> Tanh(const DualN<N, S>& a) {
  const S th = Tanh(a.v);
  return Scaled(a, th, 1.0 - th * th);
}
// As Dual's abs: the derivative of the branch a ≥ 0 at a = 0.
template <int N, class S>
inline DualN<N, S> abs(const DualN<N, S>& a) { return Value(a) < 0.0 ? -a : a; }
template <int N, class S>
inline DualN<N, S> pow(const DualN<N, S>& a, int p) {
  using std::pow;
  const S pm1 = pow(a.v, p - 1);
  return Scaled(a, pm1 * a.v, static_cast<double>(p) * pm1);
}

}  // namespace trackbound
