// The [tune] section: parsed from the shipped tuning study, invalid sections rejected clearly,
// and sigma2 > sigma1 for every candidate by construction.

#include <catch2/catch.hpp>

#include "core/validate.hpp"
#include "io/study_file.hpp"
#include "io/tune_io.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
const std::string kBase = "[study]\nsamples = 4\nseed = 3\n[plant]\nexample = 2\n";
std::optional<TuneSpec> Tune(const std::string& tune) {
  const StudySpec s = io::ParseStudy(kBase + tune, "t.toml");
  return io::ParseTune(s, "t.toml");
}
}  // namespace

TEST_CASE("The shipped Example 2 tuning study parses", "[tune_file]") {
  const StudySpec s = io::LoadStudyFile(std::string(TRACKBOUND_STUDIES_DIR) + "/example2_tune.toml");
  const std::optional<TuneSpec> t = io::ParseTune(s, "example2_tune.toml");
  REQUIRE(t.has_value());
  REQUIRE(t->variables.size() == 4);
  CHECK(t->variables[2].name == "l");
  CHECK(t->variables[2].log_scale);  // [1, 1000] spans decades
  CHECK(t->out_of_sample_factor >= 10);
  CHECK(t->out_of_sample_seed != s.seed);
  CHECK(t->v_max.has_value());
}

TEST_CASE("sigma2 > sigma1 for every candidate (sigma2 = sigma1 + gap)", "[tune_file]") {
  const std::optional<TuneSpec> t =
      Tune("[tune]\nvariables = [\"sigma1\", \"sigma2\"]\nsigma1 = [0.005, 0.2]\nsigma2_gap = [0.001, 0.5]\n");
  REQUIRE(t.has_value());
  const ControllerParams base = io::ParseStudy(kBase, "t.toml").base.controller;
  for (double s1 : {0.005, 0.1, 0.2}) {
    for (double gap : {0.001, 0.3, 0.5}) {
      const ControllerParams p = ApplyDesign(base, *t, {s1, gap});
      CHECK(p.sigma2 > p.sigma1);
      CHECK(p.sigma2 == Approx(s1 + gap));
    }
  }
  const std::vector<double> paper = BaseDesign(base, *t);
  CHECK(paper[0] == 0.01);
  CHECK(paper[1] == Approx(0.09).epsilon(1e-12));  // the paper's sigma2 - sigma1
}

TEST_CASE("Invalid [tune] sections are rejected with key and constraint", "[tune_file]") {
  CHECK_FALSE(Tune("").has_value());
  REQUIRE_THROWS_WITH(Tune("[tune]\nsigma1 = [0.01, 0.05]\n"), Contains("tune.variables") && Contains("missing"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"k\"]\n"), Contains("'k' is not one of"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"l\"]\n"), Contains("tune.l") && Contains("missing"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"l\"]\nl = [10, 1]\n"), Contains("0 < lo < hi"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"sigma1\"]\nsigma1 = [0.01, 0.2]\n"),
                      Contains("below the fixed sigma2"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\nalgorithm = \"bobyqa\"\n"),
                      Contains("not a global algorithm"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\nepigraph = true\n"),
                      Contains("epigraph"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\nout_of_sample_factor = 2\n"),
                      Contains("out_of_sample_factor"));
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\nbudget = 3\n"),
                      Contains("tune.budget") && Contains("unknown key"));
}

TEST_CASE("A scenario over its step budget makes the candidate infeasible, and is not retried", "[tune_file]") {
  const StudySpec s = io::ParseStudy(kBase + "[simulation]\nhorizon = 2\n[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\n"
                                             "scenarios = 2\nscenario_max_steps = 20\n", "t.toml");
  const std::optional<TuneSpec> t = io::ParseTune(s, "t.toml");
  REQUIRE(t.has_value());
  CHECK(t->scenario_max_steps == 20);
  const ScenarioSet set = MakeScenarios(s, 2, s.seed);
  const EvaluationResult starved = EvaluateDesign(s, *t, set, {4.0}, 1);
  CHECK(starved.failed);
  CHECK_THAT(starved.message, Contains("max_steps_exceeded"));
  TuneSpec unlimited = *t;
  unlimited.scenario_max_steps = 0;  // the study's own budget: every scenario completes
  const EvaluationResult ok = EvaluateDesign(s, unlimited, set, {4.0}, 1);
  CHECK_FALSE(ok.failed);
  REQUIRE(ok.values.size() == 2);
  REQUIRE_THROWS_WITH(Tune("[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\nscenario_max_steps = 0\n"),
                      Contains("scenario_max_steps") && Contains("1 <= scenario_max_steps"));
}

TEST_CASE("The search stops a failed candidate at its first failure, with the same result", "[tune_file]") {
  // Four scenarios, each over a step budget of 20: the candidate fails on scenario 0 already.
  const StudySpec s = io::ParseStudy(kBase + "[simulation]\nhorizon = 2\n[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\n"
                                             "scenarios = 4\nscenario_max_steps = 20\n", "t.toml");
  const std::optional<TuneSpec> t = io::ParseTune(s, "t.toml");
  REQUIRE(t.has_value());
  const ScenarioSet set = MakeScenarios(s, 4, s.seed);
  const EvaluationResult all = EvaluateDesign(s, *t, set, {4.0}, 1);
  CHECK(all.failed);
  CHECK(all.runs == 4);
  for (int threads : {1, 2}) {
    const EvaluationResult first = EvaluateDesign(s, *t, set, {4.0}, threads, nullptr, /*stop_at_failure=*/true);
    CHECK(first.failed);
    CHECK(first.message == all.message);  // the lowest failed scenario's, whatever ran after it
    CHECK(first.values.size() == 4);
    CHECK(first.runs >= 1);
    if (threads == 1) CHECK(first.runs == 1);
  }
  // A candidate that does not fail runs every scenario either way, with the same values.
  TuneSpec unlimited = *t;
  unlimited.scenario_max_steps = 0;
  const EvaluationResult ok = EvaluateDesign(s, unlimited, set, {4.0}, 2, nullptr, /*stop_at_failure=*/true);
  CHECK_FALSE(ok.failed);
  CHECK(ok.runs == 4);
  CHECK(ok.values == EvaluateDesign(s, unlimited, set, {4.0}, 1).values);
}

TEST_CASE("A design that failed on a fresh scenario has no out-of-sample worst case, ratio or gap", "[tune_file]") {
  const StudySpec s = io::ParseStudy(kBase + "[tune]\nvariables = [\"gamma\"]\ngamma = [1, 9]\n", "t.toml");
  const std::optional<TuneSpec> t = io::ParseTune(s, "t.toml");
  REQUIRE(t.has_value());
  TuneOutcome o;
  o.in_sample_worst = 0.1;
  o.tuned_out_of_sample_worst = 0.3;  // the largest value of the scenarios that completed
  o.paper_out_of_sample_worst = 0.2;
  const auto oos = [&] { return io::TuneJson(s, *t, o)["out_of_sample"]; };
  CHECK(oos()["tuned_worst"].get<double>() == 0.3);
  CHECK(oos()["ratio_tuned_to_paper"].get<double>() == Approx(1.5));
  CHECK(oos()["gap_out_minus_in_sample"].get<double>() == Approx(0.2));
  o.tuned_out_of_sample_failed = true;
  o.tuned_out_of_sample_message = "inaccurate: Lemma 1";
  CHECK(oos()["tuned_worst"].is_null());
  CHECK(oos()["ratio_tuned_to_paper"].is_null());
  CHECK(oos()["gap_out_minus_in_sample"].is_null());
  CHECK(oos()["tuned_failure"] == "inaccurate: Lemma 1");
  o.tuned_out_of_sample_failed = false;
  o.paper_out_of_sample_failed = true;
  CHECK(oos()["tuned_worst"].get<double>() == 0.3);
  CHECK(oos()["paper_worst"].is_null());
  CHECK(oos()["ratio_tuned_to_paper"].is_null());
}
