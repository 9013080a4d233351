// The trajectory checker on synthetic signals with known maxima: interior maxima are located
// from the ends' values and derivatives, windows and invariants are kept as documented.

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "sim/trajectory.hpp"

using namespace trackbound;

namespace {
// A point whose ‖e‖ is sin(t) + 2 and whose v is 3 sin(2t), with their exact derivatives.
CheckPoint Point(double t, double theta_hat = 1.0, double deviation = 0.0) {
  CheckPoint p;
  p.t = t;
  p.e = StateVector::Constant(1, std::sin(t) + 2.0);
  p.e_norm = Dual(std::sin(t) + 2.0, std::cos(t));
  p.v = Dual(3.0 * std::sin(2.0 * t), 6.0 * std::cos(2.0 * t));
  p.a = Dual(1.0, 0.0);
  p.u = p.v;
  p.D = Dual(0.0, 0.0);
  p.x_d_n = Dual(0.0, 0.0);
  p.theta_hat = theta_hat;
  p.deviation = deviation;
  return p;
}

// Window k is [k, k + 1] s.
const std::vector<double> kWindows = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};

TrajectorySettings Settings() {
  TrajectorySettings s;
  s.sigma1 = 0.0;
  s.transient = 4.0;
  s.rtol = 1e-6;
  s.atol = 1e-9;
  s.windows = kWindows;
  return s;
}

ErrorPoint ErrorAt(double t) { return ToErrorPoint(Point(t)); }
CheckPoint CheckAt(double t) { return Point(t); }

void Step(TrajectoryChecker& c, const CheckPoint& p) { c.Step(p, ErrorAt, CheckAt); }

void Feed(TrajectoryChecker& c, double h, double t_end) {
  c.Start(Point(0.0));
  for (double t = h; t <= t_end + 1e-12; t += h) Step(c, Point(t));
}
}  // namespace

TEST_CASE("Interior maxima are located, not sampled", "[trajectory]") {
  // Steps of 0.7 s never land on a maximum of sin(t) (t = π/2 + 2πk) or of |3 sin 2t|.
  TrajectoryChecker c(Settings());
  Feed(c, 0.7, 9.8);
  const TrajectoryRecord& r = c.record();
  CHECK(r.e_scaled.value == Approx(3.0).epsilon(1e-12));
  CHECK(std::remainder(r.e_scaled.t - std::numbers::pi / 2, 2 * std::numbers::pi) == Approx(0.0).margin(1e-5));
  CHECK(r.v_abs.value == Approx(3.0).epsilon(1e-12));
  // After the transient (t ≥ 4) the first maximum of sin(t) + 2 is at 5π/2.
  CHECK(r.e_scaled_after_transient.value == Approx(3.0).epsilon(1e-12));
  CHECK(r.e_scaled_after_transient.t == Approx(5 * std::numbers::pi / 2).margin(1e-5));
  CHECK(r.refinements > 0);
}

TEST_CASE("A step holding a maximum and a minimum is searched too", "[trajectory]") {
  // One piece from t = 1 to t = 6.65: dq/dt > 0 at both ends, the maximum (q = 3 at π/2) and a
  // minimum lie inside. The Hermite model through both ends peaks inside, so it is found.
  TrajectoryChecker c(Settings());
  c.Start(Point(1.0));
  Step(c, Point(6.65));
  CHECK(c.record().e_scaled.value == Approx(3.0).epsilon(1e-12));
  CHECK(c.record().e_scaled.t == Approx(std::numbers::pi / 2).margin(1e-5));
}

TEST_CASE("Without refinement inside steps the grid would miss the peak", "[trajectory]") {
  // The same signal counted only at the step ends reads less: the checker's value is the true
  // one, and this test would fail if Refine did nothing.
  double ends = 0.0;
  for (double t = 0.0; t <= 9.8 + 1e-12; t += 0.7) ends = std::max(ends, std::sin(t) + 2.0);
  CHECK(ends < 3.0 - 1e-3);
}

TEST_CASE("Windows keep the largest value, its floor and the upper margin", "[trajectory]") {
  TrajectoryChecker c(Settings());
  Feed(c, 0.25, 10.0);
  const TrajectoryRecord& r = c.record();
  REQUIRE(r.window_max.size() == 10);
  // Window [1, 2] holds the maximum 3 at π/2.
  CHECK(r.window_max[1] == Approx(3.0).epsilon(1e-12));
  const double floor = kFloorFactor * (1e-6 * 3.0 + 1e-9);
  CHECK(r.window_max_floor[1] == Approx(floor).epsilon(1e-6));
  CHECK(r.window_upper[1] >= r.window_max[1] + 0.99 * floor);
  for (std::size_t k = 0; k < 10; ++k) CHECK(r.window_max[k] <= 3.0 + 1e-12);
}

TEST_CASE("Invariants: Lemma 1's band and (22)'s monotone theta_hat", "[trajectory]") {
  TrajectorySettings s = Settings();
  s.deviation_band = 2.0;
  s.hysteresis = true;
  SECTION("within the band and its tolerance") {
    TrajectoryChecker c(s);
    c.Start(Point(0.0, 1.0, 1.9));
    Step(c, Point(0.1, 1.1, 2.0 * (1.0 + 50.0 * 1e-6)));  // half the tolerance over
    CHECK(c.record().broken == InvariantBreak::kNone);
    CHECK(c.record().deviation_max > 2.0);
  }
  SECTION("beyond it") {
    TrajectoryChecker c(s);
    c.Start(Point(0.0, 1.0, 1.9));
    Step(c, Point(0.1, 1.1, 2.0 * (1.0 + 200.0 * 1e-6)));
    CHECK(c.record().broken == InvariantBreak::kHysteresisBand);
    CHECK(c.record().t_broken == 0.1);
    CHECK_THAT(c.record().broken_message, Catch::Matchers::Contains("Lemma 1"));
  }
  SECTION("the dead zone's band allows the rounding of N(v) - m v, not more") {
    TrajectorySettings d = Settings();
    d.deviation_band = 0.6;  // m = 1, b_r = 0.5, b_l = -0.6
    // v = 1e3: N(v) = v - 0.5 and m v = 1e3 cancel; their rounding is ~1e-13 of the band.
    CheckPoint p = Point(0.1, 1.1, -0.6 * (1.0 + 4e-13));
    p.u = Dual(1e3 + p.deviation, 0.0);  // so that |m v| = |u - deviation| = 1e3
    TrajectoryChecker ok(d);
    ok.Start(Point(0.0, 1.0, 0.0));
    Step(ok, p);
    CHECK(ok.record().broken == InvariantBreak::kNone);
    p.deviation = -0.6 * (1.0 + 1e-9);  // far beyond rounding
    p.u.v = 1e3 + p.deviation;
    TrajectoryChecker bad(d);
    bad.Start(Point(0.0, 1.0, 0.0));
    Step(bad, p);
    CHECK(bad.record().broken == InvariantBreak::kDeadZoneBand);
  }
  SECTION("theta_hat may not decrease") {
    TrajectoryChecker c(s);
    c.Start(Point(0.0, 1.0));
    Step(c, Point(0.1, 2.0));
    Step(c, Point(0.2, 1.99));
    CHECK(c.record().broken == InvariantBreak::kThetaHatDecrease);
    CHECK(c.record().theta_hat_drop_max == Approx(0.01).epsilon(1e-9));
    CHECK(c.record().theta_hat_min == 1.0);
    CHECK(c.record().theta_hat_max == 2.0);
  }
}
