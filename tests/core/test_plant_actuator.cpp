// Plant (1) with the paper's sign convention, and the actuators (2), (3).

#include <catch2/catch.hpp>
#include <cmath>

#include "core/closed_loop.hpp"
#include "core/examples.hpp"
#include "core/validate.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
double Sigma(double x) { return (1.0 - std::exp(-x)) / (1.0 + std::exp(-x)); }
}  // namespace

TEST_CASE("Example 1 plant is (37): xdot = a sigma(x) + b u", "[plant]") {
  ClosedLoopConfig c = Example1();
  c.actuator.kind = ActuatorKind::kNone;  // u = v, so xdot is explicit
  const ClosedLoop loop(c);
  const double t = 0.7;
  // The state is the error e = x − x_d (11), x_d = 12.5 sin 2.3t; Rhs gives ė = ẋ − ẋ_d (13).
  const double x_d = 12.5 * std::sin(2.3 * t), x_d_dot = 12.5 * 2.3 * std::cos(2.3 * t);
  for (double x : {-3.0, 0.0, 1.05, 7.0}) {
    const double z[2] = {x - x_d, 2.0};
    double dz[2];
    loop.Rhs(t, z, dz);
    const LoopSignals sig = loop.Evaluate(t, z);
    CHECK(sig.X[0] == Approx(x).epsilon(1e-15));
    // a = b = 1 in (37); the a_1 = −a convention (docs/theory.md) must reproduce this sign.
    CHECK(dz[0] + x_d_dot == Approx(1.0 * Sigma(x) + 1.0 * sig.v).epsilon(1e-13));
  }
}

TEST_CASE("Example 2 plant is (39) with the dead zone (3)", "[plant]") {
  const ClosedLoop loop(Example2());
  const double t = 1.3;
  const double x = -0.7, xd = 1.9;
  // x_d = 2.5 sin t and its derivatives; the state is e = X − X_d.
  const double r0 = 2.5 * std::sin(t), r1 = 2.5 * std::cos(t), r2 = -2.5 * std::sin(t);
  const double z[3] = {x - r0, xd - r1, 4.0};
  double dz[3];
  loop.Rhs(t, z, dz);
  const LoopSignals sig = loop.Evaluate(t, z);
  const DeadZone dz3{.m = 1.0, .b_r = 0.5, .b_l = -0.6};
  const double u = dz3.Apply(sig.v);
  const double xddot = 1.0 * Sigma(x) - 1.0 * (xd * xd + 2.0 * x) * std::sin(xd) -
                       0.5 * 1.0 * x * std::sin(3.0 * t) + 1.0 * u;
  CHECK(dz[0] == z[1]);  // ė1 = e2
  CHECK(dz[1] + r2 == Approx(xddot).epsilon(1e-13));
  CHECK(sig.u == u);
  CHECK(sig.deviation == Approx(u - sig.v).epsilon(1e-15));  // d2 of (7), m = 1
}

TEST_CASE("Regressors are finite for large negative x (overflow-free sigmoid)", "[plant]") {
  const Regressor y{.kind = RegressorKind::kSigmoid, .i = 0};
  const double x[1] = {-800.0};
  CHECK(y.Evaluate(x, 0.0) == Approx(-1.0));
  const double x2[1] = {0.4};
  CHECK(y.Evaluate(x2, 0.0) == Approx(Sigma(0.4)).epsilon(1e-14));
}

TEST_CASE("Dead zone (3) and Lemma 2 (7)", "[actuator]") {
  const DeadZone d{.m = 2.0, .b_r = 0.5, .b_l = -0.6};
  CHECK(d.Apply(1.5) == Approx(2.0));
  CHECK(d.Apply(0.5) == 0.0);
  CHECK(d.Apply(0.0) == 0.0);
  CHECK(d.Apply(-0.6) == 0.0);
  CHECK(d.Apply(-1.6) == Approx(-2.0));
  // (7): d2 = −m b_r, −m v, −m b_l on the three pieces.
  CHECK(d.D2(3.0) == Approx(-1.0));
  CHECK(d.D2(0.2) == Approx(-0.4));
  CHECK(d.D2(-3.0) == Approx(1.2));
}

TEST_CASE("Hysteresis (2) right-hand side", "[actuator]") {
  const BacklashHysteresis h{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.0};
  CHECK(h.Rate(1.0, 2.0, 0.5) == Approx(1.0 * 2.0 * (3.1635 - 0.5) + 0.345 * 2.0));
  CHECK(h.Rate(1.0, -2.0, 0.5) == Approx(1.0 * 2.0 * (3.1635 - 0.5) - 0.345 * 2.0));
  CHECK(h.Rate(1.0, 0.0, 0.5) == 0.0);
}

TEST_CASE("Plant and actuator inputs are validated", "[plant][actuator]") {
  ClosedLoopConfig c = Example1();
  c.actuator.hysteresis.B1 = 4.0;  // c > B1 violated
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("actuator.c") && Contains("c > B1"));
  c = Example2();
  c.actuator.dead_zone.b_r = -0.1;
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("actuator.b_r"));
  c = Example2();
  c.plant.a.pop_back();
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("plant.a"));
  c = Example2();
  c.x0.resize(1);
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("initial.x0"));
  c = Example1();
  c.plant.b = 0.0;
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("plant.b"));
  REQUIRE_THROWS_WITH(ExampleByNumber(3), Contains("example = 3"));
}

TEST_CASE("The hysteresis rate uses dv/dt along the flow, checked by finite differences", "[plant]") {
  // Rhs computes v̇ in one pass with three derivative slots (dual.hpp). Two references:
  //  - Evaluate's v_rate, a separate one-slot dual pass seeded with Rhs's ė and θ̂̇ (which do not
  //    involve v̇): the same derivative by another evaluation order, to rounding (1e-12);
  //  - a central difference of v along (ė, θ̂̇, 1), independent of dual numbers, Richardson-
  //    extrapolated from h = 1e-6 and 5e-7 s: (21)'s large gain leaves about 1e-5 of truncation
  //    on Example 1, hence 1e-4 stated.
  const int which = GENERATE(1, 2);
  ClosedLoopConfig c = which == 1 ? Example1() : Example2();
  if (which == 2) {  // a second-order plant behind the hysteresis exercises ė_i = e_{i+1}
    c.actuator.kind = ActuatorKind::kBacklashHysteresis;
    c.actuator.hysteresis = {.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.2};
  }
  const ClosedLoop loop(c);
  const int n = loop.order();
  for (double t : {0.3, 2.0, 7.5}) {
    Eigen::VectorXd z = loop.InitialState();
    for (int i = 0; i < n; ++i) z[i] = 0.01 * (i + 1) * std::cos(t + i);  // a small error
    z[n] = 1.5 + t;                                                       // θ̂
    z[n + 1] = -0.7;                                                      // w
    std::vector<double> dz(static_cast<std::size_t>(loop.state_size()));
    loop.Rhs(t, z.data(), dz.data());
    const auto central = [&](double h) {
      Eigen::VectorXd zp = z, zm = z;
      for (int i = 0; i <= n; ++i) {
        zp[i] += h * dz[static_cast<std::size_t>(i)];
        zm[i] -= h * dz[static_cast<std::size_t>(i)];
      }
      return (loop.Evaluate(t + h, zp.data()).v - loop.Evaluate(t - h, zm.data()).v) / (2 * h);
    };
    const double v_dot = (4.0 * central(5e-7) - central(1e-6)) / 3.0;  // Richardson: O(h⁴)
    const double w_dot = c.actuator.hysteresis.DeviationRate(v_dot, z[n + 1]);
    INFO("plant " << which << ", t = " << t);
    const LoopSignals sig = loop.Evaluate(t, z.data());
    const double w_dot_dual = c.actuator.hysteresis.DeviationRate(sig.v_rate, z[n + 1]);
    CHECK(dz[static_cast<std::size_t>(n + 1)] == Approx(w_dot_dual).epsilon(1e-12));
    CHECK(dz[static_cast<std::size_t>(n + 1)] == Approx(w_dot).epsilon(1e-4));
    // And ė_{n−1} sees u = c v + w (Lemma 1's decomposition).
    CHECK(sig.u == Approx(c.actuator.hysteresis.c * sig.v + z[n + 1]).epsilon(1e-15));
  }
}
