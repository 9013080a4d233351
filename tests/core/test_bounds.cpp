// The certified d0 (docs/theory.md §4) and the constants of (19)–(35).

#include <catch2/catch.hpp>
#include <cmath>

#include <limits>

#include "core/bounds.hpp"
#include "core/controller.hpp"
#include "core/examples.hpp"

using namespace trackbound;

TEST_CASE("Certified d0 of Example 1 is 31.5685", "[bounds]") {
  const ClosedLoop loop(Example1());
  // 2.8185 = (c − B1)/α (v(0) = 0 since θ̂(0) = 0) plus sup|ẋ_d| = 12.5 · 2.3 = 28.75.
  CHECK(CertifiedD0(loop) == Approx(31.5685).epsilon(1e-12));
}

TEST_CASE("Certified d0 of Example 2 is 3.1", "[bounds]") {
  const ClosedLoop loop(Example2());
  // m max(b_r, −b_l) = 0.6 plus sup|ẍ_d| = 2.5.
  CHECK(CertifiedD0(loop) == Approx(3.1).epsilon(1e-12));
  // Rounded outward: never below the sum as computed, above it by at most 32 units of round-off.
  CHECK(CertifiedD0(loop) > 0.6 + 2.5);
  CHECK(CertifiedD0(loop) <= (0.6 + 2.5) * (1.0 + 32.0 * 1.2e-16));
}

TEST_CASE("Theorem constants (19), (20), (24), (31) for Example 2", "[bounds]") {
  const ClosedLoop loop(Example2());
  const TheoremBound tb = MakeTheoremBound(loop, 3.1);
  CHECK(tb.rho == 1.0);
  CHECK(tb.theta == Approx(3.1));  // max{|a_i| = 1, ‖k‖ = 1.4866, d0 = 3.1}
  CHECK(tb.theta_star == Approx(3.1));
  // e(0) = X(0) − X_d(0) = (−2.5, 3.5 − 2.5) = (−2.5, 1).
  Eigen::Vector2d e0(-2.5, 1.0);
  const double V0 = e0.dot(loop.controller().P() * e0) + 1.0 / 4.0 * 3.1 * 3.1;
  CHECK(tb.V0 == Approx(V0).epsilon(1e-12));
  CHECK(tb.C == Approx(V0 + 1.0 * 100.0 / (0.1 - 0.01)).epsilon(1e-12));
  CHECK(tb.ErrorBound(0.0) == Approx(std::sqrt(tb.C / tb.lambda_min_P)).epsilon(1e-14));
  CHECK(tb.ErrorBound(10.0) == Approx(tb.ErrorBound(0.0) * std::exp(-0.1)).epsilon(1e-14));
}

TEST_CASE("theta includes |a_i| and ||k||", "[bounds]") {
  ClosedLoopConfig c = Example2();
  c.plant.a = {-50.0, 1.0, 1.0};
  const ClosedLoop loop(c);
  CHECK(MakeTheoremBound(loop, 3.1).theta == 50.0);
  CHECK(MakeTheoremBound(loop, 0.0).theta == 50.0);
  const ClosedLoop ex2(Example2());
  CHECK(MakeTheoremBound(ex2, 0.0).theta == Approx(std::sqrt(1.0 + 1.21)));
}

// The step of (30) that the constant ρl/(σ2 − σ1) of (31)–(35) rests on. Divided by 2ρ, with
// s = eᵀPB, a = θ̂f ≥ 0 and ε = l e^{−2σ2 t}, its first line is
//   g = |s| a + s v = |s| a − s² a² / (s tanh(s/ε) a + ε),
// and (30) claims g ≤ ε. Algebra (docs/theory.md): g = ε x (1 − x(1 − T)) / (x T + 1) with
// x = |s| a/ε, T = tanh(|s|/ε), which is ≤ ε x/(x + 1) ≤ ε for every x ≥ 0.
TEST_CASE("The first line of (30) stays below epsilon over a wide grid", "[bounds]") {
  // Evaluate v with the controller's own (21), so the test covers the code the loop runs.
  // l = 1, σ2 = 0.5 make ε(t) = e^{−t}: ε is chosen through t = −ln ε.
  ControllerParams p = Example1().controller;
  p.l = 1.0;
  p.sigma2 = 0.5;
  const Controller controller(p, 1);
  constexpr double u = std::numeric_limits<double>::epsilon() / 2;  // unit round-off
  double worst_direct = 0.0, worst_stable = 0.0;
  long points = 0;
  for (double log_eps = -250.0; log_eps <= 4.0; log_eps += 0.5) {
    const double eps = std::pow(10.0, log_eps);
    const double t = -std::log(eps);
    for (double log_y = -10.0; log_y <= 10.0; log_y += 0.25) {  // |s|/ε from 1e−10 to 1e10
      const double abs_s = eps * std::pow(10.0, log_y);
      for (double log_a = -6.0; log_a <= 6.0; log_a += 0.5) {
        const double a = std::pow(10.0, log_a);
        for (double s : {abs_s, -abs_s}) {
          const double v = controller.ControlV(s, a, t);
          // The controller's ε is exp(log l − 2σ2 t), within a few ulps of eps.
          const double eps_used = controller.BoundaryLayer(t);
          const double g = std::abs(s) * a + s * v;
          // g is the difference of two terms of size |s| a and |s v|: its round-off is a few
          // units of u in their size, the allowance (8 u) stated here. The rest must be ≤ ε.
          const double allowance = 8.0 * u * (std::abs(s) * a + std::abs(s * v));
          CHECK(g <= eps_used * (1.0 + 8.0 * u) + allowance);
          worst_direct = std::max(worst_direct, g / eps_used);
          // The same quantity in the form of the proof, free of cancellation: ≤ ε to round-off.
          const double x = std::abs(s) * a / eps_used, T = std::tanh(std::abs(s) / eps_used);
          const double g_stable = eps_used * x * (1.0 - x * (1.0 - T)) / (x * T + 1.0);
          CHECK(g_stable <= eps_used * (1.0 + 8.0 * u));
          CHECK(g_stable <= eps_used * x / (x + 1.0) * (1.0 + 8.0 * u));
          worst_stable = std::max(worst_stable, g_stable / eps_used);
          ++points;
        }
      }
    }
  }
  INFO(points << " points; largest g/ε: direct " << worst_direct << ", stable form " << worst_stable);
  CHECK(points > 400000);
  CHECK(worst_stable <= 1.0 + 8.0 * u);
  // The supremum 1 is approached (x → ∞ with T → 1), so the inequality is tight, not loose.
  CHECK(worst_stable > 0.999);
}
