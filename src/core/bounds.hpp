#pragma once

#include <limits>
// Theorem 1's guarantees (31)–(36) for one closed loop, and the certified d0 (docs/theory.md).

#include <algorithm>
#include <cmath>

#include "core/closed_loop.hpp"

namespace trackbound {

// d0 ≤ |b| sup|d1 or d2| + sup|d| + sup|x_d^{(n)}|, known before simulating (docs/theory.md,
// "The certified d0"):
//   hysteresis: |d1(t)| ≤ max(|u(0) − c v(0)|, (c − B1)/α);  dead zone: |d2| ≤ |m| max(b_r, −b_l).
// Example 1: 31.5685, Example 2: 3.1 (each rounded up by 32 units of round-off).
// The sups of d and x_d^{(n)} are over 0 ≤ t ≤ horizon: sinusoids are bounded for all t (the
// horizon does not matter); a reference or disturbance written as an expression is bounded by
// branch and bound over [0, horizon] (TimeFunction::CertifiedSup), +inf for an infinite horizon.
double CertifiedD0(const ClosedLoop& loop, double horizon = std::numeric_limits<double>::infinity());

// The constants of (19), (20), (24) and (31)–(35) for a chosen d0.
struct TheoremBound {
  double rho = 0.0;           // ρ = b c or b m (9)–(10)
  double d0 = 0.0;            // (18)
  double theta = 0.0;         // (19): max{|a_i|, ‖k‖, d0}
  double theta_star = 0.0;    // (20): θ/ρ
  double theta_tilde0 = 0.0;  // (25) at t = 0: θ* − θ̂(0)
  double V0 = 0.0;            // (24) at t = 0: e(0)ᵀPe(0) + (ρ/γ) θ̃(0)²
  double lambda_min_P = 0.0;
  double sigma1 = 0.0;
  double C = 0.0;             // (31): V(0) + ρ l/(σ2 − σ1)

  // (34): ‖e(t)‖ ≤ sqrt(C / λmin(P)) e^{−σ1 t}.
  double ErrorBound(double t) const { return std::sqrt(C / lambda_min_P) * std::exp(-sigma1 * t); }
  // (35): |θ̃(t)| ≤ sqrt(γ C / ρ).
  double theta_tilde_bound = 0.0;
};

TheoremBound MakeTheoremBound(const ClosedLoop& loop, double d0);

}  // namespace trackbound
