// Lyapunov equation (15), f (17), control law (21) and adaptive law (22).

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <numbers>

#include "core/closed_loop.hpp"
#include "core/controller.hpp"
#include "core/examples.hpp"
#include "core/trig.hpp"
#include "core/validate.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

TEST_CASE("P solves (15): Example 1 gives P = 5", "[controller]") {
  const ClosedLoop loop(Example1());
  // Closed form: 2 (σ1 + k) P = −Q with σ1 + k = −1, Q = 10.
  REQUIRE(loop.controller().P()(0, 0) == Approx(5.0).epsilon(1e-12));
}

TEST_CASE("P solves (15): Example 2 reproduces (41) to 4 decimals", "[controller]") {
  const ClosedLoop loop(Example2());
  const Eigen::MatrixXd& P = loop.controller().P();
  // (41) is printed to 4 decimals, so agreement within half a unit of the 4th decimal.
  CHECK(P(0, 0) == Approx(5.8617).margin(5e-5));
  CHECK(P(0, 1) == Approx(3.0586).margin(5e-5));
  CHECK(P(1, 0) == Approx(3.0586).margin(5e-5));
  CHECK(P(1, 1) == Approx(5.5584).margin(5e-5));
  // And the residual of (15) itself is at round-off level.
  const ControllerParams& p = loop.config().controller;
  const Eigen::MatrixXd M = CompanionA(2) + p.sigma1 * Eigen::MatrixXd::Identity(2, 2) +
                            CompanionB(2) * p.k;
  CHECK((M.transpose() * P + P * M + p.Q).norm() < 1e-12);
}

TEST_CASE("A non-Hurwitz A + sigma1 I + B k is rejected with a clear error", "[controller]") {
  ClosedLoopConfig c = Example2();
  c.controller.k << 1.0, -1.1;  // a positive real eigenvalue
  REQUIRE_THROWS_AS(ClosedLoop(c), InvalidInput);
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("Hurwitz") && Contains("real part"));
  ClosedLoopConfig c1 = Example1();
  c1.controller.k[0] = -0.01;  // σ1 + k = 0: marginal, not Hurwitz
  REQUIRE_THROWS_WITH(ClosedLoop(c1), Contains("Hurwitz"));
}

TEST_CASE("SolveLyapunov rejects a Q that yields no positive definite P", "[controller]") {
  Eigen::MatrixXd M(2, 2);
  M << -1.0, 0.0, 0.0, -2.0;
  Eigen::MatrixXd Q(2, 2);
  Q << -1.0, 0.0, 0.0, 1.0;  // indefinite right-hand side
  REQUIRE_THROWS_WITH(SolveLyapunov(M, Q), Contains("P = P^T > 0"));
}

TEST_CASE("Controller parameters are validated with field, value and constraint", "[controller]") {
  ClosedLoopConfig c = Example1();
  c.controller.sigma2 = 0.005;
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("controller.sigma2 = 0.005") && Contains("sigma2 > sigma1"));
  c = Example1();
  c.controller.theta_hat0 = -1.0;
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("theta_hat0"));
  c = Example1();
  c.controller.gamma = 0.0;
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("controller.gamma"));
  c = Example2();
  c.controller.h_i = {1.0};
  REQUIRE_THROWS_WITH(ClosedLoop(c), Contains("h_i"));
}

namespace {
// (21) with the minus sign, written as docs/theory.md §2 gives it, for moderate arguments.
double ReferenceV(double s, double a, double t, const ControllerParams& p) {
  const double E = std::exp(2.0 * p.sigma2 * t);
  return -s * a * a / (s * std::tanh(s * E / p.l) * a + p.l / E);
}
}  // namespace

TEST_CASE("Control law (21) matches its printed form with the minus sign", "[controller]") {
  const ClosedLoop loop(Example1());
  const Controller& ctl = loop.controller();
  const ControllerParams& p = loop.config().controller;
  for (double s : {-3.0, -1e-3, 1e-6, 0.2, 5.0}) {
    for (double a : {0.1, 1.0, 13.0}) {
      for (double t : {0.0, 1.0, 20.0}) {
        // Same formula, reordered: agreement to a few ulps.
        CHECK(ctl.ControlV(s, a, t) == Approx(ReferenceV(s, a, t, p)).epsilon(1e-12));
      }
    }
  }
  // v opposes s: the corrected sign drives s toward 0.
  CHECK(ctl.ControlV(1.0, 2.0, 0.0) < 0.0);
  CHECK(ctl.ControlV(-1.0, 2.0, 0.0) > 0.0);
}

TEST_CASE("Control law (21) stays finite at s = 0, theta_hat = 0 and t up to 1e4 s", "[controller]") {
  const ClosedLoop loop(Example1());  // σ2 = 0.05: e^{2σ2 t} overflows past t ≈ 7 090 s
  const Controller& ctl = loop.controller();
  for (double t : {0.0, 20.0, 7000.0, 7100.0, 1e4}) {
    CHECK(ctl.ControlV(0.0, 5.0, t) == 0.0);
    CHECK(ctl.ControlV(1e-3, 0.0, t) == 0.0);
    CHECK(ctl.ControlV(0.0, 0.0, t) == 0.0);
    for (double s : {-1.0, -1e-12, 1e-300, 1e-12, 1.0}) {
      const double v = ctl.ControlV(s, 5.0, t);
      CHECK(std::isfinite(v));
      CHECK(std::abs(v) <= 5.0 * (1.0 + 0.2785 * 5.0));  // (36)
    }
  }
  // Past the overflow time (21) is the switching law −sgn(s) θ̂ f.
  CHECK(ctl.ControlV(1e-12, 5.0, 1e4) == Approx(-5.0).epsilon(1e-15));
  CHECK(ctl.ControlV(-1e-12, 5.0, 1e4) == Approx(5.0).epsilon(1e-15));
  // Naive evaluation is NaN there, which is why the law is rewritten.
  const double E = std::exp(2.0 * 0.05 * 1e4);
  CHECK(std::isinf(E));
  // Dual evaluation (for dv/dt) is finite too.
  const Dual vd = ctl.ControlV(Dual(1e-12, 1.0), Dual(5.0, 0.1), Dual(1e4, 1.0));
  CHECK(std::isfinite(vd.v));
  CHECK(std::isfinite(vd.d));
  const Dual v0 = ctl.ControlV(Dual(0.0, 1.0), Dual(5.0, 0.1), Dual(1e4, 1.0));
  CHECK(std::isfinite(v0.d));
}

TEST_CASE("Adaptive law (22) is finite where exp(2 sigma1 t) overflows", "[controller]") {
  ClosedLoopConfig c = Example1();
  c.controller.sigma1 = 0.1;  // e^{2σ1 t} overflows at t ≈ 3 550 s
  c.controller.sigma2 = 0.2;
  c.controller.k[0] = -1.1;
  const ClosedLoop loop(c);
  const Controller& ctl = loop.controller();
  CHECK(ctl.ThetaHatRate(0.0, 3.0, 1e4) == 0.0);
  CHECK(std::isfinite(ctl.ThetaHatRate(1e-300, 3.0, 1e4)));
  CHECK(std::isfinite(ctl.ThetaHatRate(1.0, 3.0, 1e4)));
  // Where nothing overflows it is exactly γ e^{2σ1 t} |s| f (to round-off of exp/log).
  CHECK(ctl.ThetaHatRate(-0.5, 2.0, 3.0) ==
        Approx(3.0 * std::exp(2.0 * 0.1 * 3.0) * 0.5 * 2.0).epsilon(1e-13));
}

TEST_CASE("f of (17) for Example 2", "[controller]") {
  const ClosedLoop loop(Example2());
  const double Y[3] = {0.3, -2.0, 0.5};
  const double e[2] = {0.6, -0.8};  // ‖e‖ = 1
  const double expected = std::sqrt(0.09 + 1) + std::sqrt(4.0 + 1) + std::sqrt(0.25 + 1) +
                          std::sqrt(1.0 + 1.0) + 1.0;
  CHECK(loop.controller().F(Y, 3, e, 2) == Approx(expected).epsilon(1e-15));
}

namespace {
// v along the straight line (z + τ ż, t + τ), whose derivative at τ = 0 is dv/dt along the flow.
double VAlong(const ClosedLoop& loop, const Eigen::VectorXd& z, const Eigen::VectorXd& dz, double t,
              double tau) {
  const Eigen::VectorXd zt = z + tau * dz;
  return loop.Evaluate(t + tau, zt.data()).v;
}

void CheckVRate(const ClosedLoop& loop, const Eigen::VectorXd& z, double t) {
  Eigen::VectorXd dz(z.size());
  loop.Rhs(t, z.data(), dz.data());
  const double exact = loop.Evaluate(t, z.data()).v_rate;
  const double h = 1e-6;
  // Fourth-order central difference: truncation O(h^4 v^(5)) and round-off O(eps |v| / h), about
  // 1e-11 relative here. At these points the second-order stencil's error was seen to shrink
  // exactly as h^2 (1e-4 at h = 1e-5 where v is steep), so the dual derivative is the limit;
  // 1e-7 bounds both terms with room.
  const double central = (-VAlong(loop, z, dz, t, 2.0 * h) + 8.0 * VAlong(loop, z, dz, t, h) -
                          8.0 * VAlong(loop, z, dz, t, -h) + VAlong(loop, z, dz, t, -2.0 * h)) /
                         (12.0 * h);
  CHECK(exact == Approx(central).epsilon(1e-7).margin(1e-9));
}
}  // namespace

TEST_CASE("dv/dt from forward-mode duals matches a central difference", "[controller]") {
  const ClosedLoop ex1(Example1());
  Eigen::VectorXd z(3);
  for (double t : {0.3, 2.0, 15.0}) {
    z << 1.05, 2.5, 0.3;
    CheckVRate(ex1, z, t);
    z << 12.0 * std::sin(2.3 * t) + 0.01, 6.0, -4.0;  // near the reference: s small, high gain
    CheckVRate(ex1, z, t);
  }
  const ClosedLoop ex2(Example2());
  Eigen::VectorXd z2(3);
  for (double t : {0.5, 4.0, 18.0}) {
    z2 << -2.5, 3.5, 1.0;
    CheckVRate(ex2, z2, t);
    z2 << 2.5 * std::sin(t) - 0.02, 2.5 * std::cos(t) + 0.01, 12.0;
    CheckVRate(ex2, z2, t);
  }
}

TEST_CASE("Sin and Cos, the loop's sine and cosine, are within an ulp of the exact value", "[controller]") {
  // One reduction by π/2 in 33-bit parts and fdlibm's kernels (core/trig.hpp); measured at most
  // 0.78 ulp off (libm's: 0.52) on random arguments up to the reduction's limit 2^20 π/2 and
  // exact to half an ulp next to multiples of π/2. Against long double, an ulp taken at the exact
  // value (the smallest subnormal where that is 0).
  const auto error = [](double y, long double exact) {
    const double magnitude = std::abs(static_cast<double>(exact));
    const double ulp = magnitude > 0.0 ? std::nextafter(magnitude, 2.0) - magnitude
                                       : std::numeric_limits<double>::denorm_min();
    return static_cast<double>(std::abs(static_cast<long double>(y) - exact)) / ulp;
  };
  double worst = 0.0;
  bool consistent = true;  // SinCos gives Sin's and Cos's bits
  const auto check = [&](double x) {
    const long double xl = x;
    const long double s = std::sin(xl), c = std::cos(xl);
    double sv, cv;
    SinCos(x, &sv, &cv);
    worst = std::max({worst, error(sv, s), error(cv, c), error(Sin(x), s), error(Cos(x), c)});
    consistent = consistent && sv == Sin(x) && cv == Cos(x);
  };
  for (int k = 0; k < 200000; ++k) {
    const double x = 200.0 * (k / 200000.0) + 1e-7 * k;  // [0, 200.02], not on a lattice of π
    check(x);
    check(-x);
  }
  for (double x = 1e-300; x < kTrigReductionLimit; x *= 1.013) check(x);
  for (int k = 1; k < 20000; ++k) {  // next to k π/2, where the reduction cancels most
    const double x = k * (std::numbers::pi / 2);
    check(x);
    check(std::nextafter(x, 0.0));
    check(std::nextafter(x, 1e300));
  }
  CHECK(worst <= 1.0);
  CHECK(consistent);
  // Signs, non-finite arguments and the range above the reduction's limit: libm's.
  double s, c;
  SinCos(-0.0, &s, &c);
  CHECK((s == 0.0 && std::signbit(s) && c == 1.0));
  CHECK(std::isnan(Sin(std::numeric_limits<double>::quiet_NaN())));
  CHECK(std::isnan(Cos(std::numeric_limits<double>::infinity())));
  CHECK(std::isnan(Sin(-std::numeric_limits<double>::infinity())));
  for (double x : {kTrigReductionLimit, 1e7, -3e12}) {
    CHECK(Sin(x) == std::sin(x));
    CHECK(Cos(x) == std::cos(x));
  }
  // The duals: value and derivative from one reduction.
  const Dual d = Sin(Dual(2.0, 3.0)), e = Cos(Dual(2.0, 3.0));
  CHECK((d.v == Sin(2.0) && d.d == Cos(2.0) * 3.0));
  CHECK((e.v == Cos(2.0) && e.d == -Sin(2.0) * 3.0));
  DualN<2> x(2.0);
  x.d[1] = 3.0;
  const DualN<2> y = Sin(x);
  CHECK((y.v == Sin(2.0) && y.d[0] == 0.0 && y.d[1] == Cos(2.0) * 3.0));
}

TEST_CASE("Tanh, the loop's tanh, is within two ulps of the exact value", "[controller]") {
  // Below 2^-5 Tanh is its Taylor polynomial through x^9 (measured: at most 0.57 ulp off), from
  // 2^-5 to 0.35 through x^25 (at most 0.62 ulp, libm's 2.2); from 0.35 to 22 it is
  // 1 − 2/(e^{2|x|} + 1) (at most 1.9 ulp, libm's 2.1 on the same points); above, libm's tanh
  // itself. Against long double (64-bit mantissa, 11 more bits than double), an ulp taken at the
  // exact value.
  const auto error = [](double y, double x) {
    const long double exact = std::tanh(static_cast<long double>(x));
    const double magnitude = std::abs(static_cast<double>(exact));
    const double ulp = std::nextafter(magnitude, 2.0) - magnitude;
    return static_cast<double>(std::abs(static_cast<long double>(y) - exact)) / ulp;
  };
  double worst = 0.0;
  const auto check = [&](double x) { worst = std::max(worst, error(Tanh(x), x)); };
  for (int k = 1; k < 200000; ++k) {
    const double x = 0.03125 * (k / 200000.0);
    check(x);
    check(-x);
  }
  for (double x = 1e-300; x < 0.03125; x *= 1.7) check(x);
  check(std::nextafter(0.03125, 0.0));
  CHECK(worst <= 1.0);
  // The longer polynomial's range and the exponential's, each with libm's error on the same
  // points for comparison.
  const auto range = [&](double lo, double hi, double bound) {
    worst = 0.0;
    double worst_libm = 0.0;
    for (int k = 0; k < 400000; ++k) {
      const double x = lo + (hi - lo) * (k / 400000.0);
      check(x);
      check(-x);
      worst_libm = std::max(worst_libm, error(std::tanh(x), x));
    }
    check(std::nextafter(hi, 0.0));
    CHECK(worst <= bound);
    CHECK(worst <= worst_libm);
  };
  range(0.03125, 0.35, 1.0);
  range(0.35, 22.0, 2.0);
  for (double x : {22.0, 400.0, -1e300}) CHECK(Tanh(x) == std::tanh(x));
  CHECK(Tanh(0.0) == 0.0);
  CHECK(std::signbit(Tanh(-0.0)));
  CHECK(std::isnan(Tanh(std::numeric_limits<double>::quiet_NaN())));
  CHECK(Tanh(std::numeric_limits<double>::infinity()) == 1.0);
  CHECK(Tanh(-std::numeric_limits<double>::infinity()) == -1.0);
  // Its dual carries the same value and (1 - tanh²) dx.
  const Dual d = Tanh(Dual(0.01, 2.0));
  CHECK(d.v == Tanh(0.01));
  CHECK(d.d == (1.0 - d.v * d.v) * 2.0);
}
