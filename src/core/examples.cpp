#include "core/examples.hpp"

#include "core/validate.hpp"

namespace trackbound {

ClosedLoopConfig Example1() {
  ClosedLoopConfig c;
  c.name = "example1";
  c.plant.name = "(37): xdot = a sigma(x) + b u";
  c.plant.order = 1;
  // (37) ẋ = a σ(x) + b u with a = 1: in the form (1), a_1 = −a, Y_1 = σ(x) (docs/theory.md §1).
  c.plant.a = {-1.0};
  c.plant.regressors = {Regressor{.kind = RegressorKind::kSigmoid, .i = 0}};
  c.plant.b = 1.0;
  c.actuator.kind = ActuatorKind::kBacklashHysteresis;
  c.actuator.hysteresis = BacklashHysteresis{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.0};
  c.reference.terms = {Sinusoid{.amplitude = 12.5, .omega = 2.3}};
  ControllerParams& p = c.controller;
  p.sigma1 = 0.01;
  p.sigma2 = 0.05;
  p.gamma = 3.0;
  p.l = 0.1;
  p.k = Eigen::RowVectorXd::Constant(1, -1.01);
  p.Q = Eigen::MatrixXd::Constant(1, 1, 10.0);
  p.h_i = {0.01};
  p.h = 0.01;
  p.theta_hat0 = 0.0;
  c.x0 = Eigen::VectorXd::Constant(1, 1.05);
  return c;
}

ClosedLoopConfig Example2() {
  ClosedLoopConfig c;
  c.name = "example2";
  c.plant.name = "(39): xddot = a1 sigma(x) - a2 (xdot^2 + 2x) sin(xdot) - 0.5 a3 x sin 3t + b u";
  c.plant.order = 2;
  // (39) in the form (1): a_1 = −a1 (Y_1 = σ(x)), a_2 = a2, a_3 = a3 (Y_3 = 0.5 x sin 3t).
  c.plant.a = {-1.0, 1.0, 1.0};
  c.plant.regressors = {
      Regressor{.kind = RegressorKind::kSigmoid, .i = 0},
      Regressor{.kind = RegressorKind::kQuadraticSine, .i = 0, .j = 1},
      Regressor{.kind = RegressorKind::kStateSinTime, .i = 0, .gain = 0.5, .omega = 3.0},
  };
  c.plant.b = 1.0;
  c.actuator.kind = ActuatorKind::kDeadZone;
  c.actuator.dead_zone = DeadZone{.m = 1.0, .b_r = 0.5, .b_l = -0.6};
  c.reference.terms = {Sinusoid{.amplitude = 2.5, .omega = 1.0}};
  ControllerParams& p = c.controller;
  p.sigma1 = 0.01;
  p.sigma2 = 0.1;
  p.gamma = 4.0;
  p.l = 100.0;
  p.k.resize(2);
  p.k << -1.0, -1.1;
  p.Q.resize(2, 2);
  p.Q << 6.0, 3.0, 3.0, 6.0;
  p.h_i = {1.0, 1.0, 1.0};
  p.h = 1.0;
  p.theta_hat0 = 0.0;
  c.x0.resize(2);
  c.x0 << -2.5, 3.5;
  return c;
}

ClosedLoopConfig ExampleByNumber(int number) {
  if (number == 1) return Example1();
  if (number == 2) return Example2();
  ThrowViolation("example", number, "1 or 2 (the paper's Examples 1 and 2)");
}

}  // namespace trackbound
