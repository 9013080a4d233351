// Classification of runs and the statistics of summaries.

#include <catch2/catch.hpp>
#include <cmath>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "study/checks.hpp"
#include "study/stats.hpp"

using namespace trackbound;

TEST_CASE("Run classes follow their precedence", "[checks]") {
  CHECK(Classify(true, true, 0.5, 0.9) == RunClass::kHolds);
  CHECK(Classify(true, true, 1.2, 1.5) == RunClass::kViolatesCertified);
  CHECK(Classify(true, true, 0.8, 1.1) == RunClass::kViolatesEmpiricalOnly);
  CHECK(Classify(false, true, 3.0, 3.0) == RunClass::kAssumptionNotMet);
  CHECK(Classify(true, false, 0.5, 0.6) == RunClass::kNumericalFailure);
  // A violation seen before the solver failed is still a violation.
  CHECK(Classify(true, false, 2.0, 2.0) == RunClass::kViolatesCertified);
  // No ratio at all (nothing simulated) is never a pass.
  CHECK(Classify(true, true, std::nan(""), std::nan("")) == RunClass::kNumericalFailure);
}

TEST_CASE("CheckRun on constructed summaries", "[checks]") {
  const ClosedLoop loop(Example2());
  const double d0 = CertifiedD0(loop);
  const TheoremBound cert = MakeTheoremBound(loop, d0);
  const double B0 = cert.ErrorBound(0.0);
  RunSummary s;
  s.status.code = SimStatusCode::kReachedEnd;
  s.d0_empirical = 2.0;
  s.theta_hat_min = 0.0;
  s.theta_hat_max = 5.0;
  s.v_bound_ratio_max = 0.3;
  SECTION("a trace well inside the bound holds") {
    s.e_scaled_max = 0.5 * B0;
    const RunChecks c = CheckRun(loop, s, d0, "");
    CHECK(c.ratio_certified == Approx(0.5).epsilon(1e-12));
    CHECK(c.ratio_empirical >= c.ratio_certified);  // smaller d0, smaller bound
    CHECK(c.cls == RunClass::kHolds);
  }
  SECTION("a trace above the certified bound violates it") {
    s.e_scaled_max = 1.01 * B0;
    const RunChecks c = CheckRun(loop, s, d0, "");
    CHECK(c.cls == RunClass::kViolatesCertified);
    CHECK(c.ratio_certified == Approx(1.01).epsilon(1e-12));
  }
  SECTION("an unmet assumption wins") {
    s.e_scaled_max = 5.0 * B0;
    const RunChecks c = CheckRun(loop, s, d0, "b m > 0");
    CHECK(c.cls == RunClass::kAssumptionNotMet);
  }
  SECTION("a failed run with no violation is a numerical failure") {
    s.e_scaled_max = 0.1 * B0;
    s.status.code = SimStatusCode::kMaxStepsExceeded;
    CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kNumericalFailure);
  }
}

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
