// The NLopt minimax wrapper on problems with known optima.

#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "core/validate.hpp"
#include "tune/optimizer.hpp"

using namespace trackbound;

namespace {
// max of three paraboloids whose common value at the optimum (0, 0) is 1: a non-smooth minimax.
EvaluationResult ThreeBowls(const std::vector<double>& x) {
  const double a = x[0], b = x[1];
  return {{(a - 1) * (a - 1) + b * b, (a + 1) * (a + 1) + b * b, a * a + (b - 1) * (b - 1)}, {}};
}
const std::vector<DesignVariable> kBox = {{"x", -2.0, 2.0}, {"y", -2.0, 2.0}};
}  // namespace

TEST_CASE("Direct minimax: DIRECT-L then Sbplx finds the analytic optimum", "[tune]") {
  OptimizerOptions o;
  o.max_evaluations = 600;
  const OptimizationResult r = MinimizeMax(kBox, ThreeBowls, o);
  REQUIRE(r.feasible);
  // The optimum is (0, 0) with value 1; at distance d the value grows like 2d, so 1e-3 in the
  // value bounds the distance by about 5e-4.
  CHECK(r.best_objective == Approx(1.0).margin(1e-3));
  CHECK(std::abs(r.best_x[0]) < 2e-3);
  CHECK(std::abs(r.best_x[1]) < 2e-3);
  CHECK(r.history.size() <= 600);
  CHECK_FALSE(r.global_result.empty());
  CHECK_FALSE(r.local_result.empty());
}

TEST_CASE("Epigraph minimax: ISRES then COBYLA with vector constraints", "[tune]") {
  OptimizerOptions o;
  o.global = Algorithm::kIsres;
  o.local = Algorithm::kCobyla;
  o.epigraph = true;
  o.max_evaluations = 3000;
  o.local_share = 0.5;
  const OptimizationResult r = MinimizeMax(kBox, ThreeBowls, o);
  REQUIRE(r.feasible);
  CHECK(r.best_objective == Approx(1.0).margin(5e-3));
  CHECK(std::abs(r.best_x[0]) < 1e-2);
  CHECK(std::abs(r.best_x[1]) < 1e-2);
}

TEST_CASE("A point asked for again is not evaluated again", "[tune]") {
  // The local phase starts at the global phase's best point, which NLopt then asks for again.
  std::map<std::vector<double>, int> calls;
  const auto counted = [&](const std::vector<double>& x) {
    ++calls[x];
    return ThreeBowls(x);
  };
  OptimizerOptions o;
  o.max_evaluations = 60;
  const OptimizationResult r = MinimizeMax(kBox, counted, o);
  std::map<std::vector<double>, int> asked;
  for (const EvaluationRecord& e : r.history) ++asked[e.x];
  REQUIRE(asked.size() < r.history.size());  // some point was asked for twice
  CHECK(calls.size() == asked.size());
  for (const auto& [x, n] : calls) CHECK(n == 1);
  // Each repeated request has the first one's result.
  for (const EvaluationRecord& e : r.history) {
    const EvaluationResult f = ThreeBowls(e.x);
    CHECK(e.objective == *std::max_element(f.values.begin(), f.values.end()));
  }
}

TEST_CASE("Log-scale variables are searched in log x", "[tune]") {
  const std::vector<DesignVariable> v = {{"l", 0.01, 1000.0, true}};
  const auto f = [](const std::vector<double>& x) {
    const double d = std::log10(x[0]) - 1.0;
    return EvaluationResult{{d * d}, {}};
  };
  OptimizerOptions o;
  o.max_evaluations = 200;
  const OptimizationResult r = MinimizeMax(v, f, o);
  CHECK(r.best_x[0] == Approx(10.0).epsilon(1e-3));
  for (const EvaluationRecord& e : r.history) {
    CHECK(e.x[0] >= 0.01);
    CHECK(e.x[0] <= 1000.0);
  }
}

TEST_CASE("A failed evaluation makes the candidate infeasible, never best", "[tune]") {
  // The objective would be smallest at x = 1, but every evaluation with x > 0.5 fails.
  const std::vector<DesignVariable> v = {{"x", -1.0, 1.0}};
  const auto f = [](const std::vector<double>& x) {
    EvaluationResult r{{-x[0]}, {}};
    if (x[0] > 0.5) {
      r.failed = true;
      r.message = "simulation failed";
    }
    return r;
  };
  OptimizerOptions o;
  o.max_evaluations = 150;
  const OptimizationResult r = MinimizeMax(v, f, o);
  REQUIRE(r.feasible);
  CHECK(r.best_x[0] <= 0.5);
  CHECK(r.best_x[0] == Approx(0.5).margin(1e-2));
  bool saw_failure = false;
  for (const EvaluationRecord& e : r.history) {
    if (e.x[0] > 0.5) {
      saw_failure = true;
      CHECK_FALSE(e.feasible);
      CHECK(std::isinf(e.objective));
    }
  }
  CHECK(saw_failure);
}

TEST_CASE("Inequality constraints bound the feasible set", "[tune]") {
  const std::vector<DesignVariable> v = {{"x", 0.0, 1.0}};
  const auto f = [](const std::vector<double>& x) { return EvaluationResult{{x[0]}, {0.3 - x[0]}}; };
  for (bool epigraph : {false, true}) {
    OptimizerOptions o;
    o.epigraph = epigraph;
    if (epigraph) {
      o.global = Algorithm::kIsres;
      o.local = Algorithm::kCobyla;
      o.max_evaluations = 2000;
    }
    const OptimizationResult r = MinimizeMax(v, f, o);
    REQUIRE(r.feasible);
    CHECK(r.best_x[0] >= 0.3);
    CHECK(r.best_objective == Approx(0.3).margin(2e-3));
  }
}

TEST_CASE("Exceptions never cross the C callback and are rethrown", "[tune]") {
  int calls = 0;
  const auto f = [&](const std::vector<double>& x) {
    if (++calls == 5) throw std::runtime_error("boom in evaluation 5");
    return ThreeBowls(x);
  };
  REQUIRE_THROWS_WITH(MinimizeMax(kBox, f, OptimizerOptions{}), "boom in evaluation 5");
  CHECK(calls == 5);  // force-stopped at once
}

TEST_CASE("The same seed gives the same search", "[tune]") {
  OptimizerOptions o;
  o.global = Algorithm::kCrs2;
  o.max_evaluations = 120;
  o.seed = 42;
  const OptimizationResult a = MinimizeMax(kBox, ThreeBowls, o);
  const OptimizationResult b = MinimizeMax(kBox, ThreeBowls, o);
  REQUIRE(a.history.size() == b.history.size());
  for (std::size_t i = 0; i < a.history.size(); ++i) CHECK(a.history[i].x == b.history[i].x);
}

TEST_CASE("Invalid variables and options are rejected", "[tune]") {
  using Catch::Matchers::Contains;
  OptimizerOptions o;
  REQUIRE_THROWS_WITH(MinimizeMax({{"l", 1.0, 0.5}}, ThreeBowls, o), Contains("tune.l") && Contains("lo < hi"));
  REQUIRE_THROWS_WITH(MinimizeMax({{"l", 0.0, 5.0, true}}, ThreeBowls, o), Contains("log-scale"));
  REQUIRE_THROWS_AS(MinimizeMax({}, ThreeBowls, o), InvalidInput);
  OptimizerOptions bad = o;
  bad.max_evaluations = 0;
  REQUIRE_THROWS_WITH(MinimizeMax(kBox, ThreeBowls, bad), Contains("max_evaluations"));
  bad = o;
  bad.epigraph = true;  // DIRECT-L takes no constraints
  REQUIRE_THROWS_WITH(MinimizeMax(kBox, ThreeBowls, bad), Contains("epigraph"));
  CHECK(ParseAlgorithm("bobyqa") == Algorithm::kBobyqa);
  CHECK_FALSE(ParseAlgorithm("newton").has_value());
}
