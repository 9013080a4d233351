// Distributions: inverse CDFs against closed forms and published quantiles.

#include <catch2/catch.hpp>
#include <cmath>

#include "core/validate.hpp"
#include "study/distribution.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

TEST_CASE("Fixed values ignore the design point", "[distributions]") {
  const Uncertain q = 3.5;
  CHECK(IsFixed(q));
  CHECK(InverseCdf(q, 0.1) == 3.5);
  CHECK(Median(q) == 3.5);
}

TEST_CASE("Uniform and log-uniform inverse CDFs", "[distributions]") {
  const Uncertain u = Uniform{2.0, 6.0};
  CHECK(InverseCdf(u, 0.25) == Approx(3.0).epsilon(1e-15));
  CHECK(Median(u) == Approx(4.0).epsilon(1e-15));
  const Uncertain lu = LogUniform{0.01, 100.0};
  CHECK(InverseCdf(lu, 0.5) == Approx(1.0).epsilon(1e-14));
  CHECK(InverseCdf(lu, 0.75) == Approx(10.0).epsilon(1e-14));
  CHECK(SearchRange(lu) == std::pair{0.01, 100.0});
}

TEST_CASE("Normal quantiles match the published table", "[distributions]") {
  // Φ⁻¹(0.975) = 1.959963984540054, Φ⁻¹(0.8413447460685429) = 1 (standard tables, 15 digits).
  const Uncertain n = Normal{10.0, 2.0};
  CHECK(InverseCdf(n, 0.975) == Approx(10.0 + 2.0 * 1.959963984540054).epsilon(1e-14));
  CHECK(InverseCdf(n, 0.8413447460685429) == Approx(12.0).epsilon(1e-13));
  CHECK(Median(n) == Approx(10.0).epsilon(1e-15));
  const auto [lo, hi] = SearchRange(n, 1e-3);
  CHECK(lo == Approx(10.0 - 2.0 * 3.090232306167813).epsilon(1e-13));
  CHECK(hi == Approx(10.0 + 2.0 * 3.090232306167813).epsilon(1e-13));
}

TEST_CASE("Truncated normal stays in its interval with the right median", "[distributions]") {
  const Uncertain t = TruncatedNormal{0.0, 1.0, 0.0, 10.0};  // half-normal
  // Median of the half-normal: Φ⁻¹(0.75) = 0.6744897501960817.
  CHECK(Median(t) == Approx(0.6744897501960817).epsilon(1e-12));
  for (double u : {1e-12, 0.01, 0.5, 0.99, 1.0 - 1e-12}) {
    const double x = InverseCdf(t, u);
    CHECK(x >= 0.0);
    CHECK(x <= 10.0);
  }
}

TEST_CASE("Discrete choice splits (0, 1) into equal parts", "[distributions]") {
  const Uncertain c = Choice{{1.0, 2.0, 3.0}};
  CHECK(InverseCdf(c, 0.1) == 1.0);
  CHECK(InverseCdf(c, 0.5) == 2.0);
  CHECK(InverseCdf(c, 0.9) == 3.0);
  CHECK(Median(c) == 2.0);
}

TEST_CASE("The median of a choice is that of its sorted values, as numpy's", "[distributions]") {
  CHECK(Median(Choice{{3.0, 1.0, 2.0}}) == 2.0);       // the list's middle entry is 1
  CHECK(Median(Choice{{4.0, 1.0, 3.0, 2.0}}) == 2.5);  // even count: mean of 2 and 3
  CHECK(Median(Choice{{-1.0}}) == -1.0);
  CHECK(Median(Choice{{5.0, 5.0}}) == 5.0);
}

TEST_CASE("Invalid distributions are rejected with the key and the constraint", "[distributions]") {
  REQUIRE_THROWS_WITH(Validate(Uniform{2.0, 1.0}, "actuator.c"),
                      Contains("actuator.c") && Contains("lo < hi"));
  REQUIRE_THROWS_WITH(Validate(Uniform{1.0, 1.0}, "b"), Contains("lo < hi"));
  // Both ends finite but hi − lo not: every draw lo + u (hi − lo) would be infinite.
  REQUIRE_THROWS_WITH(Validate(Uniform{-1e308, 1e308}, "b"), Contains("hi - lo finite"));
  REQUIRE_THROWS_WITH(Validate(Uncertain{Grid{-1e308, 1e308, 3, false}}, "b"), Contains("hi - lo finite"));
  REQUIRE_THROWS_WITH(Validate(Normal{0.0, 0.0}, "m"), Contains("sd > 0"));
  REQUIRE_THROWS_WITH(Validate(LogUniform{0.0, 1.0}, "l"), Contains("0 < lo < hi"));
  REQUIRE_THROWS_WITH(Validate(Choice{{}}, "x"), Contains("not empty"));
  REQUIRE_THROWS_WITH(Validate(TruncatedNormal{0.0, 1.0, 50.0, 60.0}, "x"),
                      Contains("probability"));
}

TEST_CASE("A grid axis: exact ends, equal steps on its scale, cell centres pick levels", "[distributions]") {
  const Grid lin{0.0, 3.0, 4, false};
  CHECK(lin.Level(0) == 0.0);
  CHECK(lin.Level(1) == 1.0);
  CHECK(lin.Level(3) == 3.0);
  const Grid log{1.0, 1000.0, 4, true};
  CHECK(log.Level(0) == 1.0);
  CHECK(log.Level(3) == 1000.0);  // exactly hi, not exp(log(1000))
  CHECK(log.Level(1) == Approx(10.0).epsilon(1e-14));
  CHECK(log.Level(2) == Approx(100.0).epsilon(1e-14));
  for (int j = 0; j < 4; ++j) CHECK(InverseCdf(log, (j + 0.5) / 4) == log.Level(j));
  CHECK(Median(Grid{1.0, 100.0, 3, true}) == Approx(10.0).epsilon(1e-14));  // the middle level
  CHECK(Median(log) == Approx(std::sqrt(1000.0)).epsilon(1e-14));          // even: the centre on its scale
  CHECK(SearchRange(log) == std::pair{1.0, 1000.0});
  CHECK(Describe(log) == "grid [1, 1000], 4 levels, log");
  CHECK_THROWS_WITH(Validate(Uncertain{Grid{0.0, 1.0, 3, true}}, "controller.l"), Catch::Contains("0 < lo"));
  CHECK_THROWS_WITH(Validate(Uncertain{Grid{0.0, 1.0, 1, false}}, "controller.l"), Catch::Contains("levels"));
}

TEST_CASE("Support: the closed range of values a sample can take", "[distributions]") {
  CHECK(Support(Uniform{1.0, 2.0}) == std::pair{1.0, 2.0});
  CHECK(Support(Choice{{3.0, -1.0}}) == std::pair{-1.0, 3.0});
  CHECK(std::isinf(Support(Normal{0.0, 1.0}).first));
  CHECK(Support(TruncatedNormal{0.0, 1.0, 0.5, 2.0}) == std::pair{0.5, 2.0});
}
