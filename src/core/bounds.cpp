#include "core/bounds.hpp"

#include <algorithm>
#include <limits>

namespace trackbound {

double CertifiedD0(const ClosedLoop& loop, double horizon) {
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
  // A bound computed in floating point is rounded outward: the few roundings above (and those of
  // the empirical sup it is compared with) are covered by 32 units of round-off.
  const double sum = std::abs(c.plant.b) * actuator_part + c.plant.disturbance.Sup(horizon, c.plant.constants) +
                     c.reference.SupDerivative(n, horizon, c.plant.constants);
  return sum * (1.0 + 32.0 * std::numeric_limits<double>::epsilon() / 2.0);
}

TheoremBound MakeTheoremBound(const ClosedLoop& loop, double d0) {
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
  tb.C = V0 + tb.rho * p.l / (p.sigma2 - p.sigma1);  // (31)
  tb.theta_tilde_bound = std::sqrt(p.gamma * tb.C / tb.rho);  // (35)
  return tb;
}

}  // namespace trackbound
