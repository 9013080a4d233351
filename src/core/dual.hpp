#pragma once
// Forward-mode dual numbers: a value and its derivative along one direction.
//
// The backlash-like hysteresis (2) needs dv/dt. v = v(X, θ̂, t) by (21), and dX/dt, dθ̂/dt do not
// depend on du/dt, so dv/dt is exact along the flow: seed X with dX/dt, θ̂ with dθ̂/dt and t with
// 1, evaluate (21) in Dual arithmetic, and read the derivative. No finite differences.

#include <cmath>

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
// d|a|/dt = sgn(a) da/dt; at a = 0 we take the derivative of the branch a ≥ 0 (measure zero).
inline Dual abs(Dual a) { return a.v < 0.0 ? -a : a; }
inline Dual pow(Dual a, int p) {
  const double pm1 = std::pow(a.v, p - 1);
  return {pm1 * a.v, p * pm1 * a.d};
}

}  // namespace trackbound
