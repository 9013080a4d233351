// Falsification: the box derived from the distributions, the confirmation rerun, the planted
// violation found in every repeat, determinism across thread counts, the [falsify] section, and
// the point study file reproducing the ratio.

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "core/validate.hpp"
#include "falsify/falsifier.hpp"
#include "io/falsify_io.hpp"
#include "io/study_file.hpp"
#include "study/runner.hpp"
#include "study/study.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
const std::string kQuick =
    "[study]\nname = \"q\"\nsamples = 4\nseed = 3\n[plant]\nexample = 2\nb = { uniform = [0.7, 1.3] }\n"
    "[actuator]\nkind = \"deadzone\"\nm = { normal = [1.0, 0.1] }\nb_r = { truncated_normal = [0.5, 0.1, 0.4, 0.7] }\n"
    "[controller]\ntheta_hat0 = { choice = [0.0, 0.5, 1.0] }\n"
    "[initial]\nx0 = [ { uniform = [-3.0, -2.0] }, 3.5 ]\n"
    "[simulation]\nhorizon = 2\noutput_dt = 0.05\nrtol = 1e-6\natol = 1e-9\n";

StudySpec Planted() {
  return io::LoadStudyFile(std::string(TRACKBOUND_STUDIES_DIR) + "/falsify_planted.toml");
}
}  // namespace

TEST_CASE("The search box is each distribution's support, or a quantile range", "[falsify]") {
  std::string text = kQuick;
  const std::string x0 = "{ uniform = [-3.0, -2.0] }";
  text.replace(text.find(x0), x0.size(), "{ log_uniform = [2.0, 3.0] }");
  const StudySpec s = io::ParseStudy(text, "q.toml");
  const SearchBox box = MakeSearchBox(s, 1e-3);
  REQUIRE(box.names == ParameterNames(s));
  const auto at = [&](const std::string& n) {
    for (const DesignVariable& v : box.variables) {
      if (v.name == n) return v;
    }
    FAIL("no " << n);
    return DesignVariable{};
  };
  CHECK(at("b").lo == 0.7);
  CHECK(at("b").hi == 1.3);
  CHECK_FALSE(at("b").log_scale);
  // normal(1, 0.1): [Φ⁻¹(0.001), Φ⁻¹(0.999)] = 1 ∓ 3.090232 · 0.1 (published quantile, 6 digits)
  CHECK(at("m").lo == Approx(1.0 - 0.3090232).epsilon(1e-6));
  CHECK(at("m").hi == Approx(1.0 + 0.3090232).epsilon(1e-6));
  CHECK(at("b_r").lo == 0.4);  // truncated normal: the truncation bounds
  CHECK(at("b_r").hi == 0.7);
  CHECK(at("theta_hat0").lo == 0.0);  // choice: its smallest and largest value
  CHECK(at("theta_hat0").hi == 1.0);
  CHECK(at("x0_1").log_scale);  // log-uniform: searched in log x
  CHECK(at("x0_1").lo == 2.0);
  const SearchBox narrow = MakeSearchBox(s, 0.01);
  for (std::size_t i = 0; i < narrow.names.size(); ++i) {
    if (narrow.names[i] == "m") CHECK(narrow.variables[i].lo > at("m").lo);  // a larger tail, a narrower box
  }
  REQUIRE_THROWS_WITH(MakeSearchBox(io::ParseStudy("[study]\nsamples = 2\nseed = 1\n[plant]\nexample = 2\n", "f.toml")),
                      Contains("no uncertain parameter"));
  REQUIRE_THROWS_WITH(MakeSearchBox(s, 0.7), Contains("falsify.tail"));
}

TEST_CASE("ConfigAt applies the values of the box point", "[falsify]") {
  const StudySpec s = io::ParseStudy(kQuick, "q.toml");
  const std::vector<std::string> names = ParameterNames(s);
  std::vector<double> x(names.size(), 0.0);
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == "b") x[i] = 1.25;
    if (names[i] == "m") x[i] = 0.9;
    if (names[i] == "b_r") x[i] = 0.45;
    if (names[i] == "theta_hat0") x[i] = 0.5;
    if (names[i] == "x0_1") x[i] = -2.5;
  }
  const ClosedLoopConfig c = ConfigAt(s, x);
  CHECK(c.plant.b == 1.25);
  CHECK(c.actuator.dead_zone.m == 0.9);
  CHECK(c.actuator.dead_zone.b_r == 0.45);
  CHECK(c.controller.theta_hat0 == 0.5);
  CHECK(c.x0[0] == -2.5);
  CHECK(c.x0[1] == 3.5);
  REQUIRE_THROWS(ConfigAt(s, {1.0}));
}

TEST_CASE("A falsifying point is confirmed only if it falsifies at 100x tighter tolerances", "[falsify]") {
  // Loose tolerances make e_norm_final of the default run differ from the confirmation run's;
  // a threshold between the two is exceeded by the first only.
  std::string text = kQuick;
  text.replace(text.find("rtol = 1e-6"), 11, "rtol = 1e-3");
  text.replace(text.find("atol = 1e-9"), 11, "atol = 1e-5");
  // CVODE, whose loose run lands above the tight one here (the figure below): the property under
  // test is the falsifier's, and it needs a first run that errs upward.
  text += "method = \"cvode\"\n";
  const StudySpec s = io::ParseStudy(text, "q.toml");
  FalsifySpec spec;
  spec.measure = Measure::kENormFinal;
  spec.threshold = -1.0;  // everything is a candidate: measure both runs
  const std::vector<double> x = {1.0, 1.0, 0.5, 0.5, -2.5};
  long reruns = 0;
  const FalsifyEvaluation both = EvaluatePoint(s, spec, x, &reruns);
  REQUIRE(both.candidate);
  CHECK(reruns == 1);
  CHECK(both.confirmed);
  const double coarse = both.measure, tight = both.confirm_measure;
  INFO("e_norm_final at rtol 1e-3: " << coarse << ", at 1e-5: " << tight);
  REQUIRE(std::isfinite(tight));
  // The two runs must be told apart far above round-off (measured: 9.4e-4 relative).
  REQUIRE(std::abs(coarse - tight) > 1e-4 * std::abs(tight));
  spec.threshold = 0.5 * (coarse + tight);
  reruns = 0;
  const FalsifyEvaluation between = EvaluatePoint(s, spec, x, &reruns);
  if (coarse > tight) {
    CHECK(between.candidate);
    CHECK_FALSE(between.confirmed);  // a tolerance artefact, not a counterexample
    CHECK(reruns == 1);
  } else {
    CHECK_FALSE(between.candidate);  // the default run stays below: no rerun needed
    CHECK(reruns == 0);
  }
  // A point outside Theorem 1's assumptions is never a candidate, whatever its measure.
  spec.threshold = -1.0;
  std::vector<double> bad = x;
  bad[0] = -1.0;  // b < 0: b m > 0 fails
  reruns = 0;
  const FalsifyEvaluation outside = EvaluatePoint(s, spec, bad, &reruns);
  CHECK(outside.cls == RunClass::kAssumptionNotMet);
  CHECK_FALSE(outside.candidate);
}

TEST_CASE("In an implementation box a diverging loop falsifies, confirmed by another method", "[falsify]") {
  // kQuick with its sample period and delay as box dimensions (the last two of the point).
  const std::string text = kQuick + "[implementation]\nsample_period = { log_uniform = [1e-3, 1e-2] }\n"
                                    "input_delay = { uniform = [0.0, 0.05] }\n";
  const StudySpec s = io::ParseStudy(text, "q.toml");
  REQUIRE(HasImplementation(s));
  FalsifySpec spec;
  spec.measure = Measure::kENormMaxAfterTransient;
  spec.threshold = 1e9;  // no finite value reaches it: only a divergence falsifies
  long reruns = 0;
  // 50 ms of delay at 100 Hz: the loop diverges within the 2 s horizon.
  const FalsifyEvaluation far = EvaluatePoint(s, spec, {1.0, 1.0, 0.5, 0.5, -2.5, 1e-2, 0.05}, &reruns);
  CHECK(far.cls == RunClass::kOutsideTheorem);
  CHECK(far.diverged);
  CHECK(far.measure < spec.threshold);
  CHECK(far.candidate);
  CHECK(far.confirmed);  // the rerun (Fehlberg 7(8), 100x tighter) diverges too
  CHECK(reruns == 1);
  // 1 kHz without delay over 2 s: tracks; nothing falsifies and nothing is rerun.
  reruns = 0;
  const FalsifyEvaluation near = EvaluatePoint(s, spec, {1.0, 1.0, 0.5, 0.5, -2.5, 1e-3, 0.0}, &reruns);
  CHECK(near.cls == RunClass::kOutsideTheorem);
  CHECK_FALSE(near.diverged);
  CHECK_FALSE(near.candidate);
  CHECK_FALSE(near.confirmed);
  CHECK(reruns == 0);
  // A threshold below the tracking loop's error: a candidate, confirmed by the second method.
  spec.threshold = 0.5 * near.measure;
  const FalsifyEvaluation low = EvaluatePoint(s, spec, {1.0, 1.0, 0.5, 0.5, -2.5, 1e-3, 0.0}, &reruns);
  CHECK(low.candidate);
  CHECK(low.confirmed);
  CHECK(std::abs(low.confirm_measure - low.measure) < 1e-6 * low.measure);
}

TEST_CASE("The planted violation is found in every repeat, with fewer simulations than random sampling", "[falsify]") {
  const StudySpec s = Planted();
  FalsifySpec spec = io::ParseFalsify(s, "falsify_planted.toml");
  REQUIRE(spec.bound_scale == 0.38);
  spec.repeat = 4;
  const FalsifyOutcome o = Falsify(s, spec, {}, 2);
  REQUIRE(o.search.size() == 4);
  CHECK(o.search_stats.falsified == 4);
  for (const FalsifyRun& r : o.search) {
    REQUIRE(r.simulations_to_falsify.has_value());
    CHECK(*r.simulations_to_falsify <= spec.budget);
    CHECK(r.simulations == *r.simulations_to_falsify);  // the search stops at the counterexample
    CHECK(r.history.back().confirmed);
    CHECK(r.history.back().measure > 1.0);
  }
  // Random sampling at the same budget: a run that does not falsify needs more than the budget.
  double random_mean = 0.0;
  for (const FalsifyRun& r : o.random) {
    random_mean += static_cast<double>(r.simulations_to_falsify ? *r.simulations_to_falsify : spec.budget + 1);
  }
  random_mean /= static_cast<double>(o.random.size());
  CHECK(o.search_stats.mean_simulations < random_mean);
  CHECK(o.best.confirmed);
  CHECK(o.best.ratio_certified > 0.38);
  CHECK(o.best.ratio_certified <= 1.0);  // the real bound (34) holds there
}

TEST_CASE("Falsification gives the same runs for 1 and 2 threads", "[falsify]") {
  const StudySpec s = Planted();
  FalsifySpec spec = io::ParseFalsify(s, "falsify_planted.toml");
  spec.repeat = 2;
  spec.budget = 150;
  spec.bound_scale = 1.0;  // nothing to find: both methods use the whole budget
  const FalsifyOutcome a = Falsify(s, spec, {}, 1), b = Falsify(s, spec, {}, 2);
  for (const auto& [x, y] : {std::pair{&a.search, &b.search}, std::pair{&a.random, &b.random}}) {
    REQUIRE(x->size() == y->size());
    for (std::size_t r = 0; r < x->size(); ++r) {
      REQUIRE((*x)[r].history.size() == (*y)[r].history.size());
      CHECK((*x)[r].history.size() == 150);
      for (std::size_t i = 0; i < (*x)[r].history.size(); ++i) {
        CHECK((*x)[r].history[i].x == (*y)[r].history[i].x);
        CHECK((*x)[r].history[i].measure == (*y)[r].history[i].measure);
      }
    }
  }
  CHECK(a.search[0].history[5].x != a.search[1].history[5].x);  // the repeats' seeds differ
  CHECK(a.random[0].history[0].x != a.random[1].history[0].x);
}

TEST_CASE("Warm starts are evaluated first and start the global phase", "[falsify]") {
  const StudySpec s = Planted();
  FalsifySpec spec = io::ParseFalsify(s, "falsify_planted.toml");
  spec.repeat = 1;
  spec.budget = 40;
  spec.bound_scale = 1.0;
  spec.random_baseline = false;
  const SearchBox box = MakeSearchBox(s);
  std::vector<double> corner, centre;
  for (const DesignVariable& v : box.variables) {
    corner.push_back(v.lo);
    centre.push_back(0.5 * (v.lo + v.hi));
  }
  const FalsifyOutcome o = Falsify(s, spec, {centre, corner}, 1);
  REQUIRE(o.search.size() == 1);
  const FalsifyRun& r = o.search[0];
  CHECK(r.history.size() == 40);
  CHECK(r.history[0].phase == "warm");
  CHECK(r.history[0].x == centre);
  CHECK(r.history[1].x == corner);
  CHECK(r.history[2].phase == "global");
  CHECK(o.random.empty());
}

TEST_CASE("Invalid [falsify] sections are rejected with key and constraint", "[falsify]") {
  const auto parse = [](const std::string& section) {
    const StudySpec s = io::ParseStudy(kQuick + section, "f.toml");
    return io::ParseFalsify(s, "f.toml");
  };
  CHECK(parse("").measure == Measure::kRatioCertified);
  CHECK(parse("").optimizer.global == Algorithm::kCrs2);
  CHECK(parse("[falsify]\nmeasure = \"ratio_empirical\"\n").measure == Measure::kRatioEmpirical);
  CHECK(parse("[falsify]\nmeasure = \"ratio_certified_after_transient\"\n").measure ==
        Measure::kRatioCertifiedAfterTransient);
  // "printed" was the old name of the empirical reading: it is gone, not an alias.
  REQUIRE_THROWS_WITH(parse("[falsify]\nmeasure = \"ratio_printed\"\n"), Contains("not one of"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nmeasure = \"ratio\"\n"), Contains("falsify.measure") && Contains("not one of"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nmeasure = \"itae\"\n"), Contains("falsify.threshold") && Contains("missing"));
  CHECK(parse("[falsify]\nmeasure = \"itae\"\nthreshold = 2.5\n").threshold == 2.5);
  REQUIRE_THROWS_WITH(parse("[falsify]\nbound_scale = 0\n"), Contains("falsify.bound_scale") && Contains("> 0"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nbudget = 0\n"), Contains("falsify.budget") && Contains("1 <= budget"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nalgorithm = \"sbplx\"\n"), Contains("not a global algorithm"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nlocal_share = 1.0\n"), Contains("falsify.local_share"));
  REQUIRE_THROWS_WITH(parse("[falsify]\ntail = 0.5\n"), Contains("falsify.tail"));
  REQUIRE_THROWS_WITH(parse("[falsify]\nsamples = 3\n"), Contains("falsify.samples") && Contains("unknown key"));
}

TEST_CASE("A confirmed point is named for what it is", "[falsify]") {
  // Only a certified reading of (34) against the bound as printed contradicts Theorem 1.
  CHECK(FalsifiedKind(Measure::kRatioCertified, 1.0) == "counterexample");
  CHECK(FalsifiedKind(Measure::kRatioCertifiedAfterTransient, 1.0) == "counterexample");
  CHECK(FalsifiedKind(Measure::kRatioEmpirical, 1.0) == "suspected");
  CHECK(FalsifiedKind(Measure::kRatioEmpiricalAfterTransient, 1.0) == "suspected");
  CHECK(FalsifiedKind(Measure::kRatioCertified, 0.38) == "falsified");  // a planted bound
  CHECK(FalsifiedKind(Measure::kVRatio, 1.0) == "falsified");
  CHECK(FalsifiedKind(Measure::kItae, 1.0) == "falsified");
  // A run with an [implementation] is outside Theorem 1 whatever is searched.
  CHECK(FalsifiedKind(Measure::kRatioCertified, 1.0, true) == "outside_theorem");
  CHECK(FalsifiedKind(Measure::kRatioEmpirical, 1.0, true) == "outside_theorem");
  CHECK(FalsifiedKind(Measure::kRatioCertified, 0.38, true) == "outside_theorem");
  CHECK(FalsifiedKind(Measure::kENormMaxAfterTransient, 1.0, true) == "outside_theorem");
}

TEST_CASE("The point study file reproduces the point's ratio exactly", "[falsify]") {
  const StudySpec s = Planted();
  FalsifySpec spec = io::ParseFalsify(s, "falsify_planted.toml");
  const SearchBox box = MakeSearchBox(s);
  std::vector<double> x;
  for (const DesignVariable& v : box.variables) x.push_back(v.lo + 0.3 * (v.hi - v.lo));
  long reruns = 0;
  const FalsifyEvaluation e = EvaluatePoint(s, spec, x, &reruns);
  const std::string text = io::PointToml(s, box, e, "test point", "worst");
  CHECK_THAT(text, Contains("# test point"));
  CHECK_THAT(text, !Contains("[falsify]"));
  const StudySpec back = io::ParseStudy(text, "worst.toml");
  CHECK(back.dims() == 0);
  CHECK(back.samples == 1);
  CHECK(back.name == "falsify_planted_worst");
  const SampleResult r = RunLoop(back, NominalConfig(back, nullptr), 0, {});
  CHECK(r.checks.certified.ratio == e.ratio_certified);  // bit for bit: same loop, same settings
  CHECK(r.checks.certified.ratio_after_transient == e.ratio_certified_after_transient);
  CHECK(r.checks.empirical.ratio == e.ratio_empirical);
}
