// The parallel runner: serial equals parallel, samples are reproducible one by one, and a bad
// sample never stops a study.

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <new>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/trajectory.hpp"
#include "study/runner.hpp"

using namespace trackbound;

namespace {
StudySpec SmallStudy(std::uint64_t samples) {
  StudySpec s;
  s.name = "test";
  s.base = Example2();
  s.samples = samples;
  s.seed = 11;
  s.design = DesignKind::kMonteCarlo;
  s.keep_worst = 3;
  s.envelope_points = 11;
  s.simulation.horizon = 3.0;
  s.simulation.output_dt = 0.05;
  s.simulation.integrator.rtol = 1e-6;
  s.simulation.integrator.atol = 1e-9;
  s.parameters.push_back({"b", Uniform{0.7, 1.3}, [](ClosedLoopConfig& c, double x) { c.plant.b = x; }});
  s.parameters.push_back({"x0_1", Uniform{-3.0, -2.0}, [](ClosedLoopConfig& c, double x) { c.x0[0] = x; }});
  return s;
}

class Collect : public StudySink {
 public:
  void Write(std::span<const SampleResult> batch) override {
    for (const SampleResult& r : batch) rows.push_back(r);
  }
  std::vector<SampleResult> rows;
};

bool Same(double a, double b) { return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof a) == 0; }

void CheckSame(const SampleResult& a, const SampleResult& b) {
  CHECK(a.index == b.index);
  CHECK(a.values == b.values);
  CHECK(Same(a.checks.certified.ratio, b.checks.certified.ratio));
  CHECK(Same(a.checks.certified.ratio_after_transient, b.checks.certified.ratio_after_transient));
  CHECK(Same(a.checks.v_ratio, b.checks.v_ratio));
  CHECK(Same(a.summary.d0_empirical(), b.summary.d0_empirical()));
  CHECK(Same(a.summary.trajectory.deviation_max, b.summary.trajectory.deviation_max));
  CHECK(Same(a.summary.theta_hat_final, b.summary.theta_hat_final));
  CHECK(Same(a.summary.e_norm_final, b.summary.e_norm_final));
  CHECK(a.summary.stats.rhs_evals == b.summary.stats.rhs_evals);
  CHECK(a.summary.envelope.size() == b.summary.envelope.size());
  for (std::size_t i = 0; i < a.summary.envelope.size(); ++i) {
    CHECK(Same(a.summary.envelope[i], b.summary.envelope[i]));
  }
  CHECK(a.checks.cls == b.checks.cls);
  CHECK(a.cls == b.cls);
  CHECK(a.decision == b.decision);
}
}  // namespace

TEST_CASE("1 and 2 threads give identical per-sample results", "[runner]") {
  const StudySpec spec = SmallStudy(24);
  Collect one, two;
  RunnerOptions o1;
  o1.threads = 1;
  o1.batch = 7;  // batches that do not divide the sample count
  RunnerOptions o2;
  o2.threads = 2;
  o2.batch = 5;
  const StudyOutcome a = RunStudy(spec, o1, one);
  const StudyOutcome b = RunStudy(spec, o2, two);
  REQUIRE(one.rows.size() == 24);
  REQUIRE(two.rows.size() == 24);
  for (std::size_t i = 0; i < 24; ++i) CheckSame(one.rows[i], two.rows[i]);
  CHECK(a.worst == b.worst);
  CHECK(a.worst.size() == 3);
  // Worst first.
  CHECK(one.rows[a.worst[0]].checks.certified.ratio >= one.rows[a.worst[1]].checks.certified.ratio);
}

TEST_CASE("A sample re-run alone equals the same sample inside the study", "[runner]") {
  const StudySpec spec = SmallStudy(10);
  Collect all;
  RunStudy(spec, RunnerOptions{}, all);
  const Design d = MakeDesign(spec);
  CheckSame(RunSample(spec, d, 6), all.rows[6]);
}

TEST_CASE("Diverging, non-finite and ill-posed samples get a status and never stop the study",
          "[runner]") {
  StudySpec spec = SmallStudy(30);
  spec.simulation.integrator.max_steps = 3000;
  // b drawn from a range across zero: b ≤ 0 breaks Assumption 2 (b m > 0) and b < 0 reverses the
  // loop's gain, so those runs diverge; theta_hat0 = -1 also violates an assumption.
  spec.parameters[0] = {"b", Uniform{-1.0, 1.0}, [](ClosedLoopConfig& c, double x) { c.plant.b = x; }};
  Collect rows;
  RunStudy(spec, RunnerOptions{}, rows);
  REQUIRE(rows.rows.size() == 30);
  int assumption = 0, holds = 0;
  for (const SampleResult& r : rows.rows) {
    const bool negative = r.values[0] <= 0.0;
    if (negative) {
      CHECK(r.checks.cls == RunClass::kAssumptionNotMet);
      CHECK_FALSE(r.checks.assumptions.empty());
      ++assumption;
    } else {
      CHECK(r.checks.cls != RunClass::kAssumptionNotMet);
      holds += r.checks.cls == RunClass::kHolds;
    }
  }
  CHECK(assumption > 5);
  CHECK(holds > 5);

  // A step budget far too small: every run is a numerical failure, none a pass.
  StudySpec starved = SmallStudy(6);
  starved.simulation.integrator.max_steps = 20;
  Collect failed;
  RunStudy(starved, RunnerOptions{}, failed);
  for (const SampleResult& r : failed.rows) {
    CHECK(r.summary.status.code == SimStatusCode::kMaxStepsExceeded);
    CHECK(r.checks.cls == RunClass::kNumericalFailure);
    // Rerun at 100x tighter tolerances with the same starved budget: fails again (row 12).
    CHECK(r.rerun);
    CHECK(r.rerun_checks.cls == RunClass::kNumericalFailure);
    CHECK(r.cls == RunClass::kNumericalFailure);
    CHECK(r.decision == DecisionRow::kFailedAgain);
  }

  // The printed sign of (21) as an injected unstable controller: the bound breaks before the
  // solver gives up, and the breach is confirmed by the tight rerun.
  StudySpec unstable = SmallStudy(4);
  unstable.base.controller.sign = ControlSign::kPrinted;
  unstable.simulation.integrator.max_steps = 5000;
  Collect bad;
  RunStudy(unstable, RunnerOptions{}, bad);
  for (const SampleResult& r : bad.rows) {
    CHECK(r.checks.cls != RunClass::kHolds);
    CHECK(r.cls != RunClass::kHolds);
    CHECK_FALSE(r.summary.status.ok());
  }
}

TEST_CASE("An ill-posed sample (alpha <= 0 drawn) is reported, not thrown", "[runner]") {
  StudySpec spec = SmallStudy(8);
  spec.base = Example1();
  spec.parameters = {{"alpha", Uniform{-1.0, 1.0},
                      [](ClosedLoopConfig& c, double x) { c.actuator.hysteresis.alpha = x; }}};
  Collect rows;
  RunStudy(spec, RunnerOptions{}, rows);
  for (const SampleResult& r : rows.rows) {
    if (r.values[0] <= 0.0) {
      CHECK(r.checks.cls == RunClass::kAssumptionNotMet);
      CHECK_THAT(r.summary.status.message, Catch::Matchers::Contains("alpha"));
    }
  }
}

TEST_CASE("A study run with CVODE is confirmed by the NDF, never by CVODE itself", "[runner]") {
  // With method = "cvode" the confirmation rerun used CVODE again: a violation would have been
  // "reproduced" by the implementation that made it. The rerun and the third run must be the
  // NDF's, bit for bit the runs Simulate makes with those settings.
  StudySpec spec = SmallStudy(2);
  spec.simulation.integrator.method = Method::kCvode;
  spec.inject = [](std::uint64_t index, int run, RunSummary&, RunChecks& c) {
    if (index == 0 && run == 0) c.cls = RunClass::kNumericalFailure;     // a rerun
    if (index == 0 && run == 1) c.cls = RunClass::kViolatesCertified;   // row 13: a third run
  };
  Collect rows;
  RunStudy(spec, RunnerOptions{}, rows);
  REQUIRE(rows.rows.size() == 2);
  const SampleResult& r = rows.rows[0];
  REQUIRE(r.rerun);
  REQUIRE(r.third);
  std::vector<double> values;
  const ClosedLoopConfig config = SampleConfig(spec, MakeDesign(spec), 0, &values);
  const ClosedLoop loop(config, /*enforce_assumptions=*/false);
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop, spec.simulation.horizon));
  SimulationOptions first = spec.simulation;
  first.envelope_points = spec.envelope_points;
  const SimulationOptions tight = ConfirmationOptions(first);
  REQUIRE(tight.integrator.method == Method::kNdf);
  const RunSummary rerun = Simulate(loop, bound, tight);
  CHECK(Same(r.rerun_summary.theta_hat_final, rerun.theta_hat_final));
  CHECK(r.rerun_summary.stats.rhs_evals == rerun.stats.rhs_evals);
  const RunSummary third = Simulate(loop, bound, ConfirmationOptions(tight, Method::kCvode));
  CHECK(Same(r.third_summary.theta_hat_final, third.theta_hat_final));
  CHECK(r.third_summary.stats.rhs_evals == third.stats.rhs_evals);
  // And not CVODE's at those tolerances.
  SimulationOptions cvode_tight = tight;
  cvode_tight.integrator.method = Method::kCvode;
  CHECK(Simulate(loop, bound, cvode_tight).stats.rhs_evals != r.rerun_summary.stats.rhs_evals);
}

TEST_CASE("Running out of memory stops the study; it is never a sample's class", "[runner]") {
  // An exhausted heap is the machine's limit, not the loop's: recorded as a numerical failure it
  // would make the results depend on the memory and the thread count.
  StudySpec spec = SmallStudy(6);
  spec.inject = [](std::uint64_t index, int, RunSummary&, RunChecks&) {
    if (index == 4) throw std::bad_alloc();
  };
  Collect rows;
  RunnerOptions options;
  options.batch = 2;
  try {
    RunStudy(spec, options, rows);
    FAIL("RunStudy returned");
  } catch (const OutOfMemory& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("out of memory in sample 4"));
    // horizon 3 s / output_dt 0.05 s: 61 points.
    CHECK_THAT(e.what(), Catch::Matchers::Contains("61 points"));
    CHECK_THAT(e.what(), Catch::Matchers::Contains("output_dt"));
  }
  // The batches before the failing one were written, whole and in order; none holds a row of a
  // sample that did not finish.
  REQUIRE(rows.rows.size() <= 4);
  for (std::size_t i = 0; i < rows.rows.size(); ++i) {
    CHECK(rows.rows[i].index == i);
    CHECK(rows.rows[i].cls != RunClass::kNumericalFailure);
  }
  // RunLoop itself throws rather than returning a failed sample.
  spec.inject = [](std::uint64_t, int, RunSummary&, RunChecks&) { throw std::bad_alloc(); };
  CHECK_THROWS_AS(RunLoop(spec, spec.base, 0, {}), OutOfMemory);
}

TEST_CASE("The decision table through the runner: the rerun's class is the verdict", "[runner]") {
  // Fault injection gives sample i a first-run and a rerun class; the runner must take the
  // decision table's row and class, and run a third simulation exactly for row 13.
  StudySpec spec = SmallStudy(4);
  spec.inject = [](std::uint64_t index, int run, RunSummary& s, RunChecks& c) {
    (void)s;
    if (index == 0 && run == 0) c.cls = RunClass::kViolatesCertified;  // rerun holds: row 7
    if (index == 1) c.cls = run == 0 ? RunClass::kNumericalFailure : RunClass::kViolatesCertified;
    if (index == 1 && run == 2) c.cls = RunClass::kViolatesCertified;  // row 13 then row 3
    if (index == 2 && run == 0) {
      c.cls = RunClass::kViolatesEmpiricalOnly;
      c.empirical.t_violation = 2.0;
    }
    if (index == 2 && run == 1) {
      c.cls = RunClass::kNumericalFailure;
      s.status.t_reached = 1.5;  // before the first run's violation: row 8
    }
  };
  Collect rows;
  RunStudy(spec, RunnerOptions{}, rows);
  REQUIRE(rows.rows.size() == 4);
  CHECK(rows.rows[0].decision == DecisionRow::kRerunHolds);
  CHECK(rows.rows[0].cls == RunClass::kHolds);
  CHECK_FALSE(rows.rows[0].third);
  CHECK(rows.rows[1].decision == DecisionRow::kThirdRun);
  CHECK(rows.rows[1].third);
  CHECK(rows.rows[1].decision_third == DecisionRow::kCertifiedConfirmed);
  CHECK(rows.rows[1].cls == RunClass::kViolatesCertified);
  CHECK(rows.rows[2].decision == DecisionRow::kRerunFailedBeforeViolation);
  CHECK(rows.rows[2].cls == RunClass::kInconclusive);
  CHECK(rows.rows[3].decision == DecisionRow::kHolds);
  CHECK_FALSE(rows.rows[3].rerun);
}

TEST_CASE("A long horizon ends with honest statuses, never a violation made by round-off",
          "[runner]") {
  // Example 2 with σ1 = 0.3, σ2 = 0.4 over 40 s: the gain θ̂²f²e^{2σ2 t}/l of (21) passes 1e9
  // before t = 25 s and B(t) falls to 1e-4. Runs end where the integration breaks down; a first
  // run whose last accepted steps already show ‖e‖ > B is never counted as a violation without a
  // rerun that reproduces it (decision table rows 8, 9, 12).
  StudySpec spec = SmallStudy(8);
  spec.base.controller.sigma1 = 0.3;
  spec.base.controller.sigma2 = 0.4;
  spec.simulation.horizon = 40.0;
  spec.simulation.integrator = IntegratorOptions{};
  spec.envelope_points = 0;
  const auto check = [](const std::vector<SampleResult>& rows) {
    for (const SampleResult& r : rows) {
      INFO("sample " << r.index << ": class " << ToString(r.cls) << ", row " << Describe(r.decision));
      CHECK(r.cls != RunClass::kViolatesCertified);
      CHECK(r.cls != RunClass::kViolatesEmpiricalOnly);
      if (r.cls == RunClass::kHolds) CHECK(r.summary.status.ok());
      if (NeedsRerun(r.checks.cls)) CHECK(r.rerun);
      if (!r.summary.status.ok()) CHECK_FALSE(r.summary.status.message.empty());
    }
  };
  Collect at_defaults;
  RunStudy(spec, RunnerOptions{}, at_defaults);
  REQUIRE(at_defaults.rows.size() == 8);
  check(at_defaults.rows);
  // With atol 1e-4 the floor of ‖e‖ is at least φ = kFloorFactor · atol = 1: once B(t) =
  // B(0) e^{−σ1 t} is below it (34) cannot be decided, and no first run may claim it holds over
  // the whole horizon. ‖e‖ itself is below 1e-2 there, so the span starts between the times B
  // reaches 2φ and φ (to within one 0.05 s output window).
  spec.simulation.integrator.atol = 1e-4;
  const double phi = kFloorFactor * 1e-4;
  Collect loose;
  RunStudy(spec, RunnerOptions{}, loose);
  check(loose.rows);
  int unresolved = 0;
  for (const SampleResult& r : loose.rows) {
    CHECK(r.checks.cls != RunClass::kHolds);
    if (r.checks.cls == RunClass::kInconclusive) {
      ++unresolved;
      const double B0 = r.checks.certified.bound0;
      CHECK(r.checks.certified.t_unresolved >= std::log(B0 / (2.0 * phi)) / 0.3 - 0.05);
      CHECK(r.checks.certified.t_unresolved <= std::log(B0 / phi) / 0.3 + 0.05);
    }
  }
  CHECK(unresolved >= 4);
}
