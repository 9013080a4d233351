// Honest statistics for study summaries.

#include <catch2/catch.hpp>
#include <cmath>

#include "study/stats.hpp"

using namespace trackbound;

TEST_CASE("Clopper-Pearson upper bounds against known values", "[stats]") {
  // 0 failures: 1 − 0.05^{1/n} (the "rule of three" ≈ 3/n).
  CHECK(ClopperPearsonUpper(0, 100) == Approx(1.0 - std::pow(0.05, 0.01)).epsilon(1e-12));
  CHECK(ClopperPearsonUpper(0, 10000) == Approx(0.0002995283597765907).epsilon(1e-10));
  // The p with P(X <= k | n, p) = 0.05, found by bisection on the exact binomial sum
  // (Python, math.comb): 0.3941633024365048 for 1 in 10, 0.10225337764327451 for 5 in 100.
  CHECK(ClopperPearsonUpper(1, 10) == Approx(0.3941633024365048).epsilon(1e-10));
  CHECK(ClopperPearsonUpper(5, 100) == Approx(0.10225337764327451).epsilon(1e-10));
  CHECK(ClopperPearsonUpper(10, 10) == 1.0);
}

TEST_CASE("Quantiles interpolate like numpy's default", "[stats]") {
  const std::vector<double> v = {4.0, 1.0, 3.0, 2.0, std::nan("")};
  CHECK(Quantile(v, 0.0) == 1.0);
  CHECK(Quantile(v, 1.0) == 4.0);
  CHECK(Quantile(v, 0.5) == 2.5);
  CHECK(Quantile(v, 0.05) == Approx(1.15));
  CHECK(std::isnan(Quantile({std::nan("")}, 0.5)));
}

TEST_CASE("WorstRuns keeps the k largest ratios, ties by index", "[stats]") {
  WorstRuns w(3);
  for (auto [r, i] : std::vector<std::pair<double, std::uint64_t>>{
           {0.5, 0}, {0.9, 1}, {std::nan(""), 2}, {0.9, 3}, {0.1, 4}, {0.7, 5}, {0.95, 6}}) {
    w.Add(r, i);
  }
  CHECK(w.Indices() == std::vector<std::uint64_t>{6, 1, 3});
  WorstRuns none(0);
  none.Add(1.0, 0);
  CHECK(none.Indices().empty());
}
