#include "core/closed_loop.hpp"

#include <cmath>

#include "core/validate.hpp"

namespace trackbound {

void ClosedLoopConfig::Validate(bool enforce_assumptions) const {
  plant.Validate();
  actuator.Validate(enforce_assumptions);
  if (plant.order > kMaxOrder) ThrowViolation("plant.order", plant.order, "n <= 8");
  if (static_cast<int>(plant.regressors.size()) > kMaxRegressors) {
    ThrowViolation("plant.regressors (count)", plant.regressors.size(), "r <= 16");
  }
  controller.Validate(plant.order, static_cast<int>(plant.regressors.size()), enforce_assumptions);
  if (x0.size() != plant.order) {
    ThrowViolation("initial.x0 (length)", x0.size(), "X(0) has n = " + std::to_string(plant.order) + " entries");
  }
  for (int i = 0; i < x0.size(); ++i) {
    if (!std::isfinite(x0[i])) ThrowViolation("initial.x0[" + std::to_string(i) + "]", x0[i], "finite");
  }
  for (const Sinusoid& s : reference.terms) {
    if (!std::isfinite(s.amplitude) || !std::isfinite(s.omega) || !std::isfinite(s.phase)) {
      ThrowViolation("reference", s.amplitude, "finite amplitude, omega and phase");
    }
  }
}

std::string CheckAssumptions(const ClosedLoopConfig& c) {
  std::string out;
  const auto add = [&](const std::string& s) { out += (out.empty() ? "" : "; ") + s; };
  const double rho = c.actuator.Rho(c.plant.b);
  if (!(rho > 0.0)) {
    add(c.actuator.kind == ActuatorKind::kDeadZone ? "b m > 0"
        : c.actuator.kind == ActuatorKind::kBacklashHysteresis ? "b c > 0" : "b > 0");
  }
  if (c.actuator.kind == ActuatorKind::kBacklashHysteresis) {
    if (!(c.actuator.hysteresis.c > c.actuator.hysteresis.B1)) add("c > B1");
    if (!(c.actuator.hysteresis.alpha > 0.0)) add("alpha > 0");
  }
  const ControllerParams& p = c.controller;
  if (!(p.sigma1 > 0.0)) add("sigma1 > 0");
  if (!(p.sigma2 > p.sigma1)) add("sigma2 > sigma1");
  if (!(p.theta_hat0 >= 0.0)) add("theta_hat0 >= 0");
  const int n = c.plant.order;
  if (p.k.size() == n) {
    const Eigen::MatrixXd M =
        CompanionA(n) + p.sigma1 * Eigen::MatrixXd::Identity(n, n) + CompanionB(n) * p.k;
    if (!(Eigen::EigenSolver<Eigen::MatrixXd>(M, false).eigenvalues().real().maxCoeff() < 0.0)) {
      add("A + sigma1 I + B k Hurwitz");
    }
  }
  return out;
}

namespace {
ClosedLoopConfig Validated(ClosedLoopConfig c, bool enforce_assumptions) {
  c.Validate(enforce_assumptions);
  return c;
}
}  // namespace

ClosedLoop::ClosedLoop(ClosedLoopConfig config, bool enforce_assumptions)
    : config_(Validated(std::move(config), enforce_assumptions)),
      controller_(config_.controller, config_.plant.order) {}

Eigen::VectorXd ClosedLoop::InitialState() const {
  Eigen::VectorXd z(state_size());
  const int n = order();
  z.head(n) = config_.x0;
  z[n] = config_.controller.theta_hat0;
  if (config_.actuator.HasState()) z[n + 1] = config_.actuator.hysteresis.u0;
  return z;
}

template <class T>
T ClosedLoop::ControlFromState(const T* X, const T& theta_hat, const T& t, const T* X_d, T* e, T* Y,
                               T* s, T* f) const {
  const int n = order();
  const int r = static_cast<int>(config_.plant.regressors.size());
  const Eigen::VectorXd& PB = controller_.PB();
  *s = T(0.0);
  for (int i = 0; i < n; ++i) {
    e[i] = X[i] - X_d[i];  // (11)
    *s += PB[i] * e[i];    // s = eᵀ P B
  }
  for (int i = 0; i < r; ++i) Y[i] = config_.plant.regressors[i].Evaluate(X, t);
  *f = controller_.F(Y, r, e, n);                     // (17)
  return controller_.ControlV(*s, theta_hat * *f, t);  // (21)
}

void ClosedLoop::Rhs(double t, const double* z, double* dz) const {
  const int n = order();
  const Plant& plant = config_.plant;
  double xd[kMaxOrder + 1];
  config_.reference.Derivatives(t, n, xd);
  double e[kMaxOrder], Y[kMaxRegressors], s, f;
  const double theta_hat = z[n];
  const double v = ControlFromState(z, theta_hat, t, xd, e, Y, &s, &f);

  const Actuator& act = config_.actuator;
  double u = v;
  if (act.kind == ActuatorKind::kBacklashHysteresis) {
    u = z[n + 1];
  } else if (act.kind == ActuatorKind::kDeadZone) {
    u = act.dead_zone.Apply(v);  // (3)
  }
  for (int i = 0; i + 1 < n; ++i) dz[i] = z[i + 1];  // companion form
  dz[n - 1] = plant.HighestDerivative(t, u, Y);       // (1)
  dz[n] = controller_.ThetaHatRate(s, f, t);          // (22)

  if (act.kind == ActuatorKind::kBacklashHysteresis) {
    // dv/dt along the flow: seed each input of (21) with its time derivative.
    Dual Xd[kMaxOrder], Xref[kMaxOrder], ed[kMaxOrder], Yd[kMaxRegressors], sd, fd;
    for (int i = 0; i < n; ++i) {
      Xd[i] = Dual(z[i], dz[i]);
      Xref[i] = Dual(xd[i], xd[i + 1]);
    }
    const Dual vd = ControlFromState(Xd, Dual(theta_hat, dz[n]), Dual(t, 1.0), Xref, ed, Yd, &sd, &fd);
    dz[n + 1] = act.hysteresis.Rate(v, vd.d, u);  // (2)
  }
}

LoopSignals ClosedLoop::Evaluate(double t, const double* z) const {
  const int n = order();
  LoopSignals sig;
  sig.t = t;
  double xd[kMaxOrder + 1];
  config_.reference.Derivatives(t, n, xd);
  double dz[kMaxOrder + 2];
  Rhs(t, z, dz);
  Dual Xd[kMaxOrder], Xref[kMaxOrder], ed[kMaxOrder], Yd[kMaxRegressors], sd, fd;
  for (int i = 0; i < n; ++i) {
    Xd[i] = Dual(z[i], dz[i]);
    Xref[i] = Dual(xd[i], xd[i + 1]);
  }
  const double theta_hat = z[n];
  const Dual vd = ControlFromState(Xd, Dual(theta_hat, dz[n]), Dual(t, 1.0), Xref, ed, Yd, &sd, &fd);

  sig.X = Eigen::Map<const StateVector>(z, n);
  sig.X_d = Eigen::Map<const StateVector>(xd, n);
  sig.e = sig.X - sig.X_d;
  sig.e_norm = sig.e.norm();
  sig.s = sd.v;
  sig.f = fd.v;
  sig.theta_hat = theta_hat;
  sig.theta_hat_rate = dz[n];
  sig.v = vd.v;
  sig.v_rate = vd.d;
  const Actuator& act = config_.actuator;
  switch (act.kind) {
    case ActuatorKind::kBacklashHysteresis: sig.u = z[n + 1]; break;
    case ActuatorKind::kDeadZone: sig.u = act.dead_zone.Apply(sig.v); break;
    case ActuatorKind::kNone: sig.u = sig.v; break;
  }
  sig.D = config_.plant.b * sig.u - rho() * sig.v + config_.plant.disturbance(t);
  sig.x_d_n = xd[n];
  sig.epsilon = controller_.BoundaryLayer(t);
  return sig;
}

}  // namespace trackbound
