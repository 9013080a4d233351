#pragma once
// Reference trajectory x_d(t) with its first n derivatives in closed form (Assumption 1).

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

namespace trackbound {

// One term A sin(ω t + φ).
struct Sinusoid {
  double amplitude = 0.0;  // A, in the unit of x
  double omega = 1.0;      // ω, rad/s
  double phase = 0.0;      // φ, rad
};

// x_d(t) = offset + Σ_j A_j sin(ω_j t + φ_j). The paper uses one term: 12.5 sin 2.3t (Example 1),
// 2.5 sin t (Example 2).
struct Reference {
  double offset = 0.0;
  std::vector<Sinusoid> terms;

  // out[k] = x_d^{(k)}(t) for k = 0..order.
  void Derivatives(double t, int order, double* out) const {
    for (int k = 0; k <= order; ++k) out[k] = (k == 0) ? offset : 0.0;
    for (const Sinusoid& s : terms) {
      const double arg = s.omega * t + s.phase;
      const double sn = std::sin(arg), cs = std::cos(arg);
      double scale = s.amplitude;
      // d^k/dt^k sin(ωt+φ) = ω^k sin(ωt+φ+kπ/2): cycles sin, cos, −sin, −cos.
      for (int k = 0; k <= order; ++k) {
        const double basis = (k % 4 == 0) ? sn : (k % 4 == 1) ? cs : (k % 4 == 2) ? -sn : -cs;
        out[k] += scale * basis;
        scale *= s.omega;
      }
    }
  }

  // A certified bound on sup_t |x_d^{(k)}(t)|: Σ_j |A_j| |ω_j|^k (exact for a single term).
  double SupDerivative(int k) const {
    double sup = (k == 0) ? std::abs(offset) : 0.0;
    for (const Sinusoid& s : terms) sup += std::abs(s.amplitude) * std::pow(std::abs(s.omega), k);
    return sup;
  }
};

// Bounded external disturbance d(t) of (1): a sum of sinusoids plus a step (none by default).
// Band-limited noise is a sum of many sinusoids whose phases come from the sample's stream.
struct Disturbance {
  std::vector<Sinusoid> terms;
  double step_amplitude = 0.0;  // d gains this value for t ≥ step_time
  double step_time = 0.0;       // s

  double operator()(double t) const {
    double d = (step_amplitude != 0.0 && t >= step_time) ? step_amplitude : 0.0;
    for (const Sinusoid& s : terms) d += s.amplitude * std::sin(s.omega * t + s.phase);
    return d;
  }
  // dd/dt (the step contributes nothing away from its jump).
  double Rate(double t) const {
    double r = 0.0;
    for (const Sinusoid& s : terms) r += s.amplitude * s.omega * std::cos(s.omega * t + s.phase);
    return r;
  }
  // Certified sup_t |d(t)|: Σ |A_j| + |step|.
  double Sup() const {
    double sup = std::abs(step_amplitude);
    for (const Sinusoid& s : terms) sup += std::abs(s.amplitude);
    return sup;
  }
};

}  // namespace trackbound
