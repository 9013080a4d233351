// The certified d0 of NOTES.md §4 and the constants of (19)–(35).

#include <catch2/catch.hpp>
#include <cmath>

#include "core/bounds.hpp"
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
  // The corrected bound of NOTES.md §3 scales only the ρl/(σ2 − σ1) term.
  const TheoremBound corrected = MakeTheoremBound(loop, 3.1, 2.0);
  CHECK(corrected.C - tb.C == Approx(100.0 / 0.09).epsilon(1e-12));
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
