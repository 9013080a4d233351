#pragma once
// Reference trajectory x_d(t) with its first n derivatives in closed form (Assumption 1).

#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "core/time_function.hpp"
#include "core/trig.hpp"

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
  // Or x_d(t) written as an expression (then offset and terms are unused).
  std::shared_ptr<const TimeFunction> function;
  // For a function: a certified sup of |x_d^{(certified_order)}| over [0, certified_horizon]
  // (TimeFunction::CertifiedSup), computed once for a study by Certify: branch and bound is too
  // slow to repeat for every sample.
  // It holds for the named constants' values it was computed with (certified_constants).
  int certified_order = -1;
  double certified_horizon = 0.0;
  double certified_sup = std::numeric_limits<double>::infinity();
  std::vector<double> certified_constants;

  void Certify(int order, double horizon, const std::vector<double>& constants) {
    if (!function) return;
    certified_order = order;
    certified_horizon = horizon;
    certified_constants = constants;
    certified_sup = function->CertifiedSup(order, horizon, constants.data());
  }

  // out[k] = x_d^{(k)}(t) for k = 0..order. constants: Plant::constants (for a function).
  void Derivatives(double t, int order, double* out, const double* constants = nullptr) const {
    if (function) {
      function->Derivatives(t, order, out, constants);
      return;
    }
    for (int k = 0; k <= order; ++k) out[k] = (k == 0) ? offset : 0.0;
    for (const Sinusoid& s : terms) {
      const double arg = s.omega * t + s.phase;
      double sn, cs;
      SinCos(arg, &sn, &cs);  // core/trig.hpp
      double scale = s.amplitude;
      // d^k/dt^k sin(ωt+φ) = ω^k sin(ωt+φ+kπ/2): cycles sin, cos, −sin, −cos.
      const double cycle[4] = {sn, cs, -sn, -cs};
      for (int k = 0; k <= order; ++k) {
        out[k] += scale * cycle[k & 3];
        scale *= s.omega;
      }
    }
  }

  // A certified bound on sup |x_d^{(k)}(t)| over 0 ≤ t ≤ horizon: for sinusoids Σ_j |A_j| |ω_j|^k
  // over all t (exact for a single term); for a function the certified value if it covers k and
  // the horizon, else computed now.
  double SupDerivative(int k, double horizon = std::numeric_limits<double>::infinity(),
                       const std::vector<double>& constants = {}) const {
    if (function) {
      const bool same = !function->expression().DependsOnConstants() || constants == certified_constants;
      if (certified_order == k && certified_horizon >= horizon && same) return certified_sup;
      return function->CertifiedSup(k, horizon, constants.data());
    }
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
  // Or d(t) written as an expression, added to the above (which are then zero).
  std::shared_ptr<const TimeFunction> function;
  // For a function: its certified sup over [0, certified_horizon] for the named constants'
  // values certified_constants (Certify).
  double certified_horizon = 0.0;
  double certified_sup = std::numeric_limits<double>::infinity();
  std::vector<double> certified_constants;

  void Certify(double horizon, const std::vector<double>& constants) {
    if (!function) return;
    certified_horizon = horizon;
    certified_constants = constants;
    certified_sup = function->CertifiedSup(0, horizon, constants.data());
  }

  // constants: Plant::constants (for a function).
  double operator()(double t, const double* constants = nullptr) const {
    double d = (step_amplitude != 0.0 && t >= step_time) ? step_amplitude : 0.0;
    for (const Sinusoid& s : terms) d += s.amplitude * Sin(s.omega * t + s.phase);
    if (function) d += (*function)(t, constants);
    return d;
  }
  // d(t) as above and dd/dt (the step contributes nothing away from its jump, nor sign() away
  // from its), with one reduction for the sine and cosine of each term: the loop's time terms
  // need both at every new time (ClosedLoop::FillTimeTerms).
  void ValueAndRate(double t, const double* constants, double* d, double* rate) const {
    double value = (step_amplitude != 0.0 && t >= step_time) ? step_amplitude : 0.0;
    double r = 0.0;
    for (const Sinusoid& s : terms) {
      double sn, cs;
      SinCos(s.omega * t + s.phase, &sn, &cs);  // Sin's and Cos's bits (core/trig.hpp)
      value += s.amplitude * sn;
      r += s.amplitude * s.omega * cs;
    }
    if (function) {
      value += (*function)(t, constants);
      r += function->Rate(t, constants);
    }
    *d = value;
    *rate = r;
  }
  // Certified sup |d(t)| over 0 ≤ t ≤ horizon: Σ |A_j| + |step| (+ the function's).
  double Sup(double horizon = std::numeric_limits<double>::infinity(),
             const std::vector<double>& constants = {}) const {
    double sup = std::abs(step_amplitude);
    for (const Sinusoid& s : terms) sup += std::abs(s.amplitude);
    if (function) {
      const bool same = !function->expression().DependsOnConstants() || constants == certified_constants;
      sup += certified_horizon >= horizon && same ? certified_sup
                                                  : function->CertifiedSup(0, horizon, constants.data());
    }
    return sup;
  }
};

}  // namespace trackbound
