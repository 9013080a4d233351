#include "core/bounds.hpp"

#include <algorithm>

namespace trackbound {

double CertifiedD0(const ClosedLoop& loop) {
  const ClosedLoopConfig& c = loop.config();
  const int n = c.plant.order;
  double actuator_part = 0.0;
  switch (c.actuator.kind) {
    case ActuatorKind::kBacklashHysteresis: {
      const BacklashHysteresis& h = c.actuator.hysteresis;
      const Eigen::VectorXd z0 = loop.InitialState();
      const double v0 = loop.Evaluate(0.0, z0.data()).v;
      actuator_part = std::max(std::abs(h.u0 - h.c * v0), (h.c - h.B1) / h.alpha);
      break;
    }
    case ActuatorKind::kDeadZone: {
      const DeadZone& d = c.actuator.dead_zone;
      actuator_part = std::abs(d.m) * std::max(d.b_r, -d.b_l);
      break;
    }
    case ActuatorKind::kNone: break;
  }
  return std::abs(c.plant.b) * actuator_part + c.plant.disturbance.Sup() +
         c.reference.SupDerivative(n);
}

double MaxBoundaryLayerFactor(double a) {
  if (!(a > 0.0)) return 0.0;
  const auto R = [a](double log_y) {
    const double y = std::exp(log_y);
    return y * a / (y * std::tanh(y) * a + 1.0);
  };
  // R can have an interior peak (near y ≈ 1/√a) and the limit 1 as y → ∞: scan log y on a grid
  // wide enough for both, then refine the best cell by golden section.
  constexpr int kGrid = 2000;
  constexpr double kLo = -30.0, kHi = 10.0, kStep = (kHi - kLo) / kGrid;
  int best = 0;
  double best_value = R(kLo);
  for (int i = 1; i <= kGrid; ++i) {
    const double v = R(kLo + i * kStep);
    if (v > best_value) {
      best_value = v;
      best = i;
    }
  }
  double lo = kLo + std::max(best - 1, 0) * kStep, hi = kLo + std::min(best + 1, kGrid) * kStep;
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double f1 = R(x1), f2 = R(x2);
  for (int it = 0; it < 100 && hi - lo > 1e-12; ++it) {
    if (f1 < f2) {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + g * (hi - lo);
      f2 = R(x2);
    } else {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - g * (hi - lo);
      f1 = R(x1);
    }
  }
  return std::max({best_value, f1, f2});
}

TheoremBound MakeTheoremBound(const ClosedLoop& loop, double d0, double r_bar) {
  const ClosedLoopConfig& c = loop.config();
  const ControllerParams& p = c.controller;
  TheoremBound tb;
  tb.rho = loop.rho();
  tb.d0 = d0;
  double theta = std::max(d0, p.k.norm());
  for (double a : c.plant.a) theta = std::max(theta, std::abs(a));
  tb.theta = theta;                  // (19)
  tb.theta_star = theta / tb.rho;    // (20)
  tb.theta_tilde0 = tb.theta_star - p.theta_hat0;
  const Eigen::VectorXd z0 = loop.InitialState();
  const Eigen::VectorXd e0 = loop.Evaluate(0.0, z0.data()).e;
  const double V0 = e0.dot(loop.controller().P() * e0) +
                    tb.rho / p.gamma * tb.theta_tilde0 * tb.theta_tilde0;  // (24)
  tb.V0 = V0;
  tb.lambda_min_P = loop.controller().lambda_min_P();
  tb.sigma1 = p.sigma1;
  tb.C = V0 + r_bar * tb.rho * p.l / (p.sigma2 - p.sigma1);  // (31)
  tb.theta_tilde_bound = std::sqrt(p.gamma * tb.C / tb.rho);  // (35)
  return tb;
}

}  // namespace trackbound
