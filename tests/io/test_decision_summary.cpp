// Every row of the decision table through the real runner and results writer (fault injection
// gives each sample its first-run, rerun and third-run outcome), and the summary's text and JSON
// showing each row's count.

#include <catch2/catch.hpp>
#include <filesystem>
#include <map>

#include "io/study_file.hpp"
#include "io/study_io.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
const char* kStudy = R"(
[study]
samples = 26
seed = 5
design = "mc"
keep_worst = 2
envelope_points = 5
[plant]
example = 2
b = { uniform = [0.9, 1.1] }
[simulation]
horizon = 1.0
output_dt = 0.1
transient = 0.5
)";

struct Outcome {
  RunClass first, rerun = RunClass::kHolds, third = RunClass::kHolds;
  double rerun_t_reached = 1.0;  // for rows 8 and 9: the first run's violation is at t = 0.5
};
}  // namespace

TEST_CASE("Each decision-table row is counted in the summary's JSON and text", "[decision]") {
  using C = RunClass;
  // Two samples per row; row 13 once to row 3 (confirmed by the third run) and once to row 7.
  const std::vector<std::pair<int, Outcome>> plan = {
      {1, {C::kHolds}},
      {2, {C::kAssumptionNotMet}},
      {3, {C::kViolatesCertified, C::kViolatesCertified}},
      {4, {C::kViolatesCertified, C::kViolatesEmpiricalOnly}},
      {5, {C::kViolatesEmpiricalOnly, C::kViolatesCertified}},
      {6, {C::kViolatesEmpiricalOnly, C::kViolatesEmpiricalOnly}},
      {7, {C::kNumericalFailure, C::kHolds}},
      {8, {C::kViolatesCertified, C::kNumericalFailure, C::kHolds, 0.3}},
      {9, {C::kViolatesCertified, C::kNumericalFailure, C::kHolds, 0.8}},
      {10, {C::kInconclusive, C::kInaccurate}},
      {11, {C::kInaccurate, C::kInconclusive}},
      {12, {C::kInaccurate, C::kNumericalFailure}},
      {13, {C::kNumericalFailure, C::kViolatesCertified, C::kViolatesCertified}},
  };
  StudySpec spec = io::ParseStudy(kStudy, "decision.toml");
  std::map<std::uint64_t, Outcome> by_sample;
  for (std::size_t k = 0; k < plan.size(); ++k) {
    by_sample[2 * k] = plan[k].second;
    by_sample[2 * k + 1] = plan[k].second;
  }
  by_sample[25].third = C::kHolds;  // row 13 the second time: the third run holds (row 7)
  spec.inject = [&by_sample](std::uint64_t i, int run, RunSummary& s, RunChecks& c) {
    const Outcome& o = by_sample.at(i);
    c.cls = run == 0 ? o.first : run == 1 ? o.rerun : o.third;
    if (c.cls == C::kAssumptionNotMet) c.assumptions = "b m > 0";
    c.certified.t_violation = c.empirical.t_violation = 0.5;
    if (run == 1) s.status.t_reached = o.rerun_t_reached;
  };
  const std::string path = (std::filesystem::temp_directory_path() / "trackbound_decision.h5").string();
  std::filesystem::remove(path);
  nlohmann::json s;
  {
    io::StudyWriter writer(path, spec, 1);
    RunnerOptions options;
    options.threads = 2;
    const StudyOutcome out = RunStudy(spec, options, writer);
    s = writer.Finish(out);
  }
  REQUIRE(s["decision_table"].size() == 13);
  std::map<int, std::uint64_t> count;
  for (const auto& row : s["decision_table"]) count[row["row"].get<int>()] = row["count"].get<std::uint64_t>();
  for (int row = 1; row <= 12; ++row) CHECK(count[row] == 2);
  CHECK(count[13] == 2);
  const auto& by = s["decision_table"][12]["by_row_of_rerun_and_third_run"];
  CHECK(by["3"] == 1);
  CHECK(by["7"] == 1);
  // The classes that follow from the rows.
  CHECK(s["classes"]["holds"] == 2 + 2 + 1);                    // rows 1, 7, 13/7
  CHECK(s["classes"]["assumption_not_met"] == 2);               // row 2
  CHECK(s["classes"]["violates_certified"] == 2 + 1);           // rows 3, 13/3
  CHECK(s["classes"]["violates_empirical_only"] == 6);          // rows 4, 5, 6
  CHECK(s["classes"]["inconclusive"] == 2 + 2);                 // rows 8, 11
  CHECK(s["classes"]["numerical_failure"] == 2 + 2);            // rows 9, 12
  CHECK(s["classes"]["inaccurate"] == 2);                       // row 10
  CHECK(s["reruns"] == 26 - 4);  // all but rows 1 and 2
  CHECK(s["third_runs"] == 2);
  CHECK(s["conclusive_runs"] == 5 + 3 + 6);
  CHECK(s["violations"]["certified"]["count"] == 3);
  CHECK(s["violations"]["empirical"]["count"] == 9);
  CHECK(s["groups"]["undecided"]["count"] == 10);
  CHECK(s["groups"]["assumptions_not_met"]["count"] == 2);
  // The text prints every row with its count, and row 13's split.
  const std::string text = io::FormatStudySummary(s);
  for (int row = 1; row <= 13; ++row) {
    const std::string number = (row < 10 ? "     " : "    ") + std::to_string(row) + "  ";
    CHECK_THAT(text, Contains(number));
  }
  CHECK_THAT(text, Contains("of which by row 3 on (rerun, third run): 1"));
  CHECK_THAT(text, Contains("3 confirmed violation of the certified bound (34) in 14 conclusive runs"));
  // The per-sample datasets say the same.
  const io::StoredSample stored = io::ReadStoredSample(path, 14);  // row 8 (plan entry 7)
  for (const auto& [name, v] : stored.values) {
    if (name == "decision") CHECK(v == 8.0);
    if (name == "class") CHECK(v == static_cast<double>(static_cast<int>(C::kInconclusive)));
  }
  std::filesystem::remove(path);
}

TEST_CASE("Runs that cannot decide give no statement of confidence", "[decision]") {
  // Every first run violates just before its solver fails, and every rerun fails before that
  // time (row 8): nothing was decided, so no rate and no confidence bound may be claimed.
  using C = RunClass;
  StudySpec spec = io::ParseStudy(kStudy, "undecided.toml");
  spec.inject = [](std::uint64_t, int run, RunSummary& s, RunChecks& c) {
    c.cls = run == 0 ? C::kViolatesCertified : C::kNumericalFailure;
    c.certified.t_violation = c.empirical.t_violation = 0.5;
    if (run == 1) s.status.t_reached = 0.3;
  };
  const std::string path = (std::filesystem::temp_directory_path() / "trackbound_undecided.h5").string();
  std::filesystem::remove(path);
  nlohmann::json s;
  {
    io::StudyWriter writer(path, spec, 1);
    RunnerOptions options;
    options.threads = 2;
    s = writer.Finish(RunStudy(spec, options, writer));
  }
  CHECK(s["conclusive_runs"] == 0);
  CHECK(s["classes"]["inconclusive"] == spec.samples);
  for (const char* reading : {"certified", "empirical"}) {
    CHECK(s["violations"][reading]["clopper_pearson_upper_95"].is_null());
    CHECK(s["violations"][reading]["rate"].is_null());
    CHECK_THAT(s["violations"][reading]["statement"].get<std::string>(), Contains("no conclusive run"));
  }
  const std::string text = io::FormatStudySummary(s);
  CHECK_THAT(text, !Contains("confidence"));
  CHECK_THAT(text, Contains("nothing can be said about the rate"));
  std::filesystem::remove(path);
}
