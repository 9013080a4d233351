#pragma once
// Actuator nonlinearities u = N(v): backlash-like hysteresis (2), symmetric dead zone (3), none.

#include <algorithm>
#include <cmath>
#include <string>

#include "core/dual.hpp"

namespace trackbound {

// (2): du/dt = α |dv/dt| (c v − u) + B1 dv/dt, with c > B1 and α > 0.
struct BacklashHysteresis {
  double alpha = 1.0;  // α, 1/(unit of v): rate at which u approaches the line c v
  double c = 3.1635;   // c, slope of the asymptotes; ρ = b c
  double B1 = 0.345;   // B1, slope while reversing; c > B1
  double u0 = 0.0;     // u(0), initial actuator output

  double Rate(double v, double v_dot, double u) const {
    return alpha * std::abs(v_dot) * (c * v - u) + B1 * v_dot;  // (2)
  }
  // (2) for the deviation w = u − c v of Lemma 1 (d1 of (4)): substituting u = c v + w,
  //   dw/dt = −α |dv/dt| w + (B1 − c) dv/dt.
  // The closed loop integrates w, not u (docs/theory.md, "Lemma 1's band").
  // T = double for the right-hand side, a dual number for ClosedLoop::Jacobian (|v̇| takes the
  // branch v̇ ≥ 0 at 0).
  template <class T>
  T DeviationRate(const T& v_dot, const T& w) const {
    using std::abs;
    return -alpha * abs(v_dot) * w + (B1 - c) * v_dot;  // (2)
  }
  // Lemma 1's band: while v rises w relaxes toward −(c − B1)/α, while it falls toward
  // +(c − B1)/α, so |w(t)| ≤ max(|w(0)|, (c − B1)/α) for α > 0 and c > B1 (docs/theory.md).
  double Band(double w0) const { return std::max(std::abs(w0), (c - B1) / alpha); }
  // Lemma 1, (4)–(5), for a monotone input from (v0, u0) to v (sgn(dv/dt) = sgn(v − v0)).
  double ClosedFormMonotone(double v0, double v) const {
    const double sgn = (v >= v0) ? 1.0 : -1.0;
    const double decay = std::exp(-alpha * (v - v0) * sgn);
    // e^{−αv sgn} ∫_{v0}^{v} (B1 − c) e^{αζ sgn} dζ = (B1 − c)/(α sgn) (1 − e^{−α(v−v0) sgn})
    const double d1 = (u0 - c * v0) * decay + (B1 - c) / (alpha * sgn) * (1.0 - decay);
    return c * v + d1;  // (4)
  }
};

// (3): u = m (v − b_r) for v ≥ b_r, 0 for b_l < v < b_r, m (v − b_l) for v ≤ b_l.
struct DeadZone {
  double m = 1.0;     // slope; ρ = b m
  double b_r = 0.5;   // right break point, ≥ 0
  double b_l = -0.6;  // left break point, ≤ 0

  // T = double, or a dual number (ClosedLoop::Jacobian): slope m where v ≥ b_r or v ≤ b_l, 0
  // strictly inside.
  template <class T>
  T Apply(const T& v) const {
    if (Value(v) >= b_r) return m * (v - b_r);  // (3)
    if (Value(v) <= b_l) return m * (v - b_l);  // (3)
    return T(0.0);
  }
  // Lemma 2, (7): d2 = u − m v; |d2| ≤ |m| max(b_r, −b_l).
  double D2(double v) const { return Apply(v) - m * v; }
  double Band() const { return std::abs(m) * std::max(b_r, -b_l); }
};

enum class ActuatorKind { kNone, kBacklashHysteresis, kDeadZone };

struct Actuator {
  ActuatorKind kind = ActuatorKind::kNone;
  BacklashHysteresis hysteresis;  // used when kind == kBacklashHysteresis
  DeadZone dead_zone;             // used when kind == kDeadZone

  bool HasState() const { return kind == ActuatorKind::kBacklashHysteresis; }
  // ρ of (9)–(10): b c, b m, or b for a direct actuator.
  double Rho(double b) const {
    switch (kind) {
      case ActuatorKind::kBacklashHysteresis: return b * hysteresis.c;
      case ActuatorKind::kDeadZone: return b * dead_zone.m;
      case ActuatorKind::kNone: return b;
    }
    return b;
  }
  // Throws InvalidInput; c > B1 is checked only when enforce_assumptions.
  void Validate(bool enforce_assumptions = true) const;
};

std::string ToString(ActuatorKind kind);

}  // namespace trackbound
