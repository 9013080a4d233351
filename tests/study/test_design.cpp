// Sampling designs and the counter-based stream.

#include <catch2/catch.hpp>
#include <set>
#include <vector>

#include "study/design.hpp"

using namespace trackbound;

TEST_CASE("Sobol points match the published sequence", "[design]") {
  // Joe & Kuo direction numbers, the first points after the origin (dimensions 1-3), as listed by
  // Joe & Kuo and reproduced by SciPy's unscrambled Sobol generator.
  const double expected[6][3] = {{0.5, 0.5, 0.5},       {0.75, 0.25, 0.25}, {0.25, 0.75, 0.75},
                                 {0.375, 0.375, 0.625}, {0.875, 0.875, 0.125}, {0.625, 0.125, 0.875}};
  const Design d(DesignKind::kSobol, 3, 64, /*seed=*/1, /*scramble=*/false);
  for (int i = 0; i < 6; ++i) {
    double u[3];
    d.Point(static_cast<std::uint64_t>(i), u);
    for (int j = 0; j < 3; ++j) CHECK(u[j] == expected[i][j]);
  }
}

TEST_CASE("Scrambled Sobol points keep one point per dyadic interval", "[design]") {
  const Design d(DesignKind::kSobol, 2, 16, 99, true);
  std::set<int> cells0, cells1;
  for (std::uint64_t i = 0; i < 16; ++i) {
    double u[2];
    d.Point(i, u);
    CHECK(u[0] > 0.0);
    CHECK(u[0] < 1.0);
    cells0.insert(static_cast<int>(u[0] * 16));
    cells1.insert(static_cast<int>(u[1] * 16));
  }
  // Points 0..15 of the (skipped) sequence plus a digital shift: a (0, 4, 2)-net minus its origin
  // point replaced by point 16 — each coordinate still hits at least 15 of the 16 cells.
  CHECK(cells0.size() >= 15);
  CHECK(cells1.size() >= 15);
}

TEST_CASE("Latin hypercube puts exactly one point in each stratum of each dimension", "[design]") {
  const std::uint64_t n = 97;
  const Design d(DesignKind::kLatinHypercube, 4, n, 5);
  std::vector<std::set<std::uint64_t>> strata(4);
  for (std::uint64_t i = 0; i < n; ++i) {
    double u[4];
    d.Point(i, u);
    for (int j = 0; j < 4; ++j) strata[static_cast<std::size_t>(j)].insert(static_cast<std::uint64_t>(u[j] * static_cast<double>(n)));
  }
  for (const auto& s : strata) CHECK(s.size() == n);
}

TEST_CASE("Design points depend only on (seed, index)", "[design]") {
  for (DesignKind k : {DesignKind::kMonteCarlo, DesignKind::kLatinHypercube, DesignKind::kSobol}) {
    const Design a(k, 3, 50, 42), b(k, 3, 50, 42), c(k, 3, 50, 43);
    double ua[3], ub[3], uc[3];
    a.Point(17, ua);
    // Asking in another order, from another object, gives the same numbers.
    b.Point(3, ub);
    b.Point(17, ub);
    c.Point(17, uc);
    for (int j = 0; j < 3; ++j) {
      CHECK(ua[j] == ub[j]);
      CHECK(ua[j] > 0.0);
      CHECK(ua[j] < 1.0);
    }
    CHECK((ua[0] != uc[0] || ua[1] != uc[1]));
  }
}

TEST_CASE("Monte Carlo points look uniform", "[design]") {
  const Design d(DesignKind::kMonteCarlo, 1, 20000, 3);
  double sum = 0.0;
  int below = 0;
  for (std::uint64_t i = 0; i < 20000; ++i) {
    double u;
    d.Point(i, &u);
    sum += u;
    below += u < 0.25;
  }
  // Mean 0.5 ± 4 standard errors (sd 0.289/√20000 = 0.002); P(u < 0.25) = 0.25 ± 4 × 0.0031.
  CHECK(sum / 20000.0 == Approx(0.5).margin(0.0082));
  CHECK(below / 20000.0 == Approx(0.25).margin(0.0123));
}
