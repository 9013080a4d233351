// The verdict of one run (readings of (34) against the floor, invariants, class) and the decision
// table that turns a first run and its reruns into the sample's class: one test per row.

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "study/verdict.hpp"

using namespace trackbound;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

// A run summary with the given windows: window k spans [k, k + 1] s; each entry is
// (largest ‖e‖e^{σ1t}, its floor, largest ‖e‖e^{σ1t} + floor). σ1 = 0 keeps the scaling trivial.
RunSummary Windows(const std::vector<std::array<double, 3>>& w) {
  RunSummary s;
  s.status.code = SimStatusCode::kReachedEnd;
  s.status.t_reached = static_cast<double>(w.size());
  for (std::size_t k = 0; k <= w.size(); ++k) s.grid_t.push_back(static_cast<double>(k));
  s.grid_e_norm.assign(w.size() + 1, 0.0);
  TrajectoryRecord& t = s.trajectory;
  for (const auto& [m, floor, upper] : w) {
    t.window_max.push_back(m);
    t.window_max_floor.push_back(floor);
    t.window_upper.push_back(upper);
    if (m > t.e_scaled.value) t.e_scaled = {m, 0.0};
  }
  return s;
}

RunChecks Checks(RunClass cls, double t_violation_cert = kNaN, double t_violation_emp = kNaN) {
  RunChecks c;
  c.cls = cls;
  c.certified.t_violation = t_violation_cert;
  c.empirical.t_violation = t_violation_emp;
  return c;
}
}  // namespace

TEST_CASE("(34) is judged window by window against the floor", "[verdict]") {
  const double B = 1.0;
  SECTION("a margin larger than the floor and than the single run's margin holds") {
    const Reading r = JudgeBound(Windows({{0.3, 0.01, 0.31}, {0.45, 0.01, 0.46}}), 0.0, B);
    CHECK(r.judgement == Judgement::kHolds);
    CHECK(r.ratio == 0.45);
    CHECK(std::isnan(r.t_violation));
    CHECK(std::isnan(r.t_unresolved));
  }
  SECTION("one integration holds only with a factor 1 + kSingleRunMargin to spare; a rerun needs the floor and its difference") {
    static_assert(kSingleRunMargin == 1.0, "the windows below are chosen for a factor 2");
    const RunSummary s = Windows({{0.3, 0.01, 0.31}, {0.8, 0.01, 0.81}});
    const Reading first = JudgeBound(s, 0.0, B);
    CHECK(first.judgement == Judgement::kUnresolved);
    CHECK(first.t_unresolved == 1.0);  // the window of 0.8, not the one of 0.3
    CHECK(first.ratio == 0.8);
    // The same windows as a rerun whose ‖e‖ agrees with the first run's at the output times.
    const std::vector<double> same = s.grid_e_norm;
    CHECK(JudgeBound(s, 0.0, B, &same).judgement == Judgement::kHolds);
    // Exactly at the margin still holds (≤), just above it does not.
    CHECK(JudgeBound(Windows({{0.5, 0.0, 0.5}}), 0.0, B).judgement == Judgement::kHolds);
    CHECK(JudgeBound(Windows({{0.5000001, 0.0, 0.5000001}}), 0.0, B).judgement == Judgement::kUnresolved);
  }
  SECTION("above the bound by more than the floor violates, and says where") {
    const Reading r = JudgeBound(Windows({{0.5, 0.01, 0.51}, {1.05, 0.01, 1.06}}), 0.0, B);
    CHECK(r.judgement == Judgement::kViolates);
    CHECK(r.t_violation == 1.0);
  }
  SECTION("within the floor of the bound, either side, is unresolved") {
    CHECK(JudgeBound(Windows({{1.005, 0.01, 1.015}}), 0.0, B).judgement == Judgement::kUnresolved);
    const Reading below = JudgeBound(Windows({{0.5, 0.0, 0.5}, {0.995, 0.01, 1.005}}), 0.0, B);
    CHECK(below.judgement == Judgement::kUnresolved);
    CHECK(below.t_unresolved == 1.0);
  }
  SECTION("a rerun's difference to the run it checks widens the floor") {
    RunSummary s = Windows({{1.05, 0.001, 1.051}});
    CHECK(JudgeBound(s, 0.0, B).judgement == Judgement::kViolates);
    std::vector<double> reference = {0.0, 0.1};  // the other run's ‖e‖ at t = 1 differs by 0.1
    CHECK(JudgeBound(s, 0.0, B, &reference).judgement == Judgement::kUnresolved);
  }
  SECTION("windows past the end of a run (nothing seen) are not judged") {
    const Reading r = JudgeBound(Windows({{0.4, 0.01, 0.41}, {-kInf, 0.0, -kInf}}), 0.0, B);
    CHECK(r.judgement == Judgement::kHolds);
  }
  SECTION("t_from leaves out the windows before it") {
    const RunSummary s = Windows({{1.5, 0.01, 1.51}, {0.4, 0.01, 0.41}});
    CHECK(JudgeBound(s, 0.0, B).judgement == Judgement::kViolates);
    CHECK(JudgeBound(s, 0.0, B, nullptr, 1.0).judgement == Judgement::kHolds);
  }
}

TEST_CASE("A run's own class follows its precedence", "[verdict]") {
  const ClosedLoop loop(Example2());
  const double d0 = CertifiedD0(loop);
  const double B0 = MakeTheoremBound(loop, d0).ErrorBound(0.0);
  // σ1 of Example 2 is 0.01; windows of 1 s scaled by e^{σ1 t} are close to 1, and the
  // constructed ratios are far from the bound (a factor 1 + kSingleRunMargin below it for both
  // readings), so the scaling does not matter here.
  RunSummary s = Windows({{0.2 * B0, 1e-9, 0.2 * B0}, {0.15 * B0, 1e-9, 0.15 * B0}});
  s.trajectory.d0 = {d0 * 0.5, 0.0};
  s.trajectory.theta_hat_min = 0.0;
  s.trajectory.theta_hat_max = 5.0;
  CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kHolds);
  CHECK(CheckRun(loop, s, d0, "b m > 0").cls == RunClass::kAssumptionNotMet);
  SECTION("an invariant broken is never a pass and never a violation") {
    s.trajectory.broken = InvariantBreak::kHysteresisBand;
    CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kInaccurate);
    s.trajectory.window_max[1] = 5.0 * B0;
    CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kInaccurate);
  }
  SECTION("a violation before a solver failure still counts") {
    s.trajectory.window_max[1] = s.trajectory.window_upper[1] = 1.5 * B0;
    s.trajectory.e_scaled.value = 1.5 * B0;
    s.status.code = SimStatusCode::kMaxStepsExceeded;
    const RunChecks c = CheckRun(loop, s, d0, "");
    CHECK(c.cls == RunClass::kViolatesCertified);
    CHECK(c.certified.ratio == Approx(1.5).epsilon(1e-12));
    CHECK(c.empirical.ratio >= c.certified.ratio);  // smaller d0, smaller bound
  }
  SECTION("within the floor is inconclusive, not a pass") {
    s.trajectory.window_upper[1] = 1.01 * B0;
    CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kInconclusive);
  }
  SECTION("a first run within a factor 1 + kSingleRunMargin of the bound is rerun; the rerun can hold") {
    s.trajectory.window_max[1] = s.trajectory.window_upper[1] = 0.7 * B0;
    s.trajectory.e_scaled.value = 0.7 * B0;
    s.trajectory.d0 = {d0, 0.0};  // the empirical reading then has the certified bound
    const RunChecks first = CheckRun(loop, s, d0, "");
    CHECK(first.cls == RunClass::kInconclusive);
    CHECK(first.certified.judgement == Judgement::kUnresolved);
    CHECK(NeedsRerun(first.cls));
    const std::vector<double> same = s.grid_e_norm;  // a rerun that agrees with it
    const RunChecks rerun = CheckRun(loop, s, d0, "", &same);
    CHECK(rerun.cls == RunClass::kHolds);
    const Decision d = Decide(first, rerun, s.status.t_reached);
    CHECK(d.cls == RunClass::kHolds);
    CHECK(d.row == DecisionRow::kRerunHolds);
    CHECK_FALSE(d.needs_third_run);
  }
  SECTION("a failed run with nothing against it is a numerical failure") {
    s.status.code = SimStatusCode::kStepSizeUnderflow;
    CHECK(CheckRun(loop, s, d0, "").cls == RunClass::kNumericalFailure);
  }
  SECTION("(35) uses the ends of the range theta_hat covered") {
    const TheoremBound cert = MakeTheoremBound(loop, d0);
    const RunChecks c = CheckRun(loop, s, d0, "");
    const double dev = std::max(cert.theta_star - 0.0, 5.0 - cert.theta_star);
    CHECK(c.theta_tilde_ratio == Approx(dev / cert.theta_tilde_bound).epsilon(1e-14));
  }
}

TEST_CASE("Decision table: which first runs are rerun", "[verdict]") {
  CHECK_FALSE(NeedsRerun(RunClass::kHolds));             // row 1
  CHECK_FALSE(NeedsRerun(RunClass::kAssumptionNotMet));  // row 2
  for (RunClass c : {RunClass::kViolatesCertified, RunClass::kViolatesEmpiricalOnly, RunClass::kNumericalFailure,
                     RunClass::kInaccurate, RunClass::kInconclusive}) {
    CHECK(NeedsRerun(c));
  }
}

TEST_CASE("Decision table: one case per row", "[verdict]") {
  const auto decide = [](RunChecks a, RunChecks b, double rerun_reached = 20.0) {
    return Decide(a, b, rerun_reached);
  };
  const RunChecks vc = Checks(RunClass::kViolatesCertified, 3.0, 2.0);
  const RunChecks ve = Checks(RunClass::kViolatesEmpiricalOnly, kNaN, 4.0);
  const RunChecks nf = Checks(RunClass::kNumericalFailure);
  const RunChecks in = Checks(RunClass::kInaccurate);
  const RunChecks ic = Checks(RunClass::kInconclusive);
  const RunChecks holds = Checks(RunClass::kHolds);

  Decision d = decide(vc, vc);  // row 3: the only counterexample to Theorem 1
  CHECK(d.row == DecisionRow::kCertifiedConfirmed);
  CHECK(d.cls == RunClass::kViolatesCertified);
  d = decide(vc, ve);  // row 4: certified not reproduced, empirical is
  CHECK(d.row == DecisionRow::kCertifiedThenEmpirical);
  CHECK(d.cls == RunClass::kViolatesEmpiricalOnly);
  d = decide(ve, vc);  // row 5: both show at least the empirical violation
  CHECK(d.row == DecisionRow::kEmpiricalThenCertified);
  CHECK(d.cls == RunClass::kViolatesEmpiricalOnly);
  d = decide(ve, ve);  // row 6
  CHECK(d.row == DecisionRow::kEmpiricalConfirmed);
  CHECK(d.cls == RunClass::kViolatesEmpiricalOnly);
  for (const RunChecks& first : {vc, ve, nf, in, ic}) {  // row 7
    d = decide(first, holds);
    CHECK(d.row == DecisionRow::kRerunHolds);
    CHECK(d.cls == RunClass::kHolds);
  }
  d = decide(vc, nf, 2.5);  // row 8: the rerun stopped before t = 3, where the first run violated
  CHECK(d.row == DecisionRow::kRerunFailedBeforeViolation);
  CHECK(d.cls == RunClass::kInconclusive);
  d = decide(ve, nf, 3.9);  // row 8 for the empirical reading (violation at t = 4)
  CHECK(d.row == DecisionRow::kRerunFailedBeforeViolation);
  d = decide(vc, nf, 3.5);  // row 9: it checked t = 3 and saw no violation
  CHECK(d.row == DecisionRow::kRerunFailedAfter);
  CHECK(d.cls == RunClass::kNumericalFailure);
  for (const RunChecks& first : {vc, ve, nf, in, ic}) {  // rows 10 and 11
    d = decide(first, in);
    CHECK(d.row == DecisionRow::kRerunInaccurate);
    CHECK(d.cls == RunClass::kInaccurate);
    d = decide(first, ic);
    CHECK(d.row == DecisionRow::kRerunInconclusive);
    CHECK(d.cls == RunClass::kInconclusive);
  }
  for (const RunChecks& first : {nf, in, ic}) {  // row 12
    d = decide(first, nf);
    CHECK(d.row == DecisionRow::kFailedAgain);
    CHECK(d.cls == RunClass::kNumericalFailure);
    CHECK_FALSE(d.needs_third_run);
  }
  for (const RunChecks& first : {nf, in, ic}) {  // row 13: seen by the rerun only
    for (const RunChecks& rerun : {vc, ve}) {
      d = decide(first, rerun);
      CHECK(d.row == DecisionRow::kThirdRun);
      CHECK(d.needs_third_run);
    }
  }
  // Nothing else needs a third run.
  for (const RunChecks& first : {vc, ve}) {
    for (const RunChecks& rerun : {vc, ve, nf, in, ic, holds}) CHECK_FALSE(decide(first, rerun).needs_third_run);
  }
}

TEST_CASE("The documented decision table lists every row once", "[verdict]") {
  const std::vector<DecisionRowInfo>& t = DecisionTable();
  REQUIRE(t.size() == kNumDecisionRows - 1);
  for (std::size_t i = 0; i < t.size(); ++i) {
    CHECK(static_cast<int>(t[i].row) == static_cast<int>(i) + 1);
    CHECK_FALSE(Describe(t[i].row).empty());
  }
}

TEST_CASE("Class groups separate what the theorem covers", "[verdict]") {
  CHECK(GroupOf(RunClass::kHolds) == ClassGroup::kTheoremApplies);
  CHECK(GroupOf(RunClass::kViolatesCertified) == ClassGroup::kTheoremApplies);
  CHECK(GroupOf(RunClass::kViolatesEmpiricalOnly) == ClassGroup::kTheoremApplies);
  CHECK(GroupOf(RunClass::kAssumptionNotMet) == ClassGroup::kAssumptionsNotMet);
  for (RunClass c : {RunClass::kNumericalFailure, RunClass::kInaccurate, RunClass::kInconclusive}) {
    CHECK(GroupOf(c) == ClassGroup::kUndecided);
  }
}
