#pragma once
// Tuning σ1, σ2, l and γ for the worst case over a fixed scenario set (common random numbers),
// and the out-of-sample check of the tuned design against the paper's.

#include <optional>
#include <functional>
#include <string>
#include <vector>

#include "study/distribute.hpp"
#include "study/study.hpp"
#include "tune/optimizer.hpp"

namespace trackbound {

enum class TuneMetric { kMaxErrorAfterTransient, kItae, kRms };
enum class EffortMetric { kNone, kMaxV, kV2Integral };

struct TuneSpec {
  // Design variables, in this order when present: sigma1, sigma2 (searched as the gap
  // Δ = σ2 − σ1 > 0, so σ2 > σ1 holds for every candidate), l, gamma.
  std::vector<DesignVariable> variables;
  TuneMetric metric = TuneMetric::kMaxErrorAfterTransient;
  EffortMetric effort = EffortMetric::kNone;
  double effort_weight = 0.0;        // J = metric + effort_weight · effort
  std::optional<double> v_max;       // hard limit max |v| ≤ v_max on every scenario
  int scenarios = 32;                // N, drawn once from the study (its design and seed)
  int out_of_sample_factor = 10;     // the fresh set has factor · N scenarios
  std::uint64_t out_of_sample_seed = 0;
  // Step budget of each scenario's simulation (0: the study's [simulation] max_steps). A candidate
  // whose loop needs more steps than this on any scenario is infeasible: a budget in steps, not
  // seconds, keeps the search identical for every thread count and machine. A scenario that runs
  // out of it is not retried at tighter tolerances (which would need more steps still).
  long scenario_max_steps = 0;
  OptimizerOptions optimizer;
};

std::string ToString(TuneMetric m);
std::string ToString(EffortMetric e);

// The controller of `base` with the design x (order of spec.variables) applied.
ControllerParams ApplyDesign(const ControllerParams& base, const TuneSpec& spec, const std::vector<double>& x);
// The paper's design (the study's own constants) in the order of spec.variables.
std::vector<double> BaseDesign(const ControllerParams& base, const TuneSpec& spec);

struct ScenarioSet {
  std::vector<ClosedLoopConfig> configs;
};
ScenarioSet MakeScenarios(const StudySpec& study, std::uint64_t count, std::uint64_t seed);

// J_i for every scenario (and the v_max constraints); a scenario whose simulation fails, or a
// design whose (15) has no solution, fails the whole evaluation, and its message is that of the
// lowest failed scenario. Parallel over scenarios. With a Distributor, scenario i runs on rank
// i % size and every rank gets every value, so each rank's optimizer takes the same steps.
//
// With stop_at_failure (the search), a scenario is not run once one of a lower index has failed
// on the same rank; it is marked failed, "not run". The optimizer treats a failed evaluation the
// same whatever its values (optimizer.hpp), and the lowest failed scenario is run in any case
// (nothing below it fails, so nothing stops it), so the result is the same for any thread count
// and any number of ranks. The checks of the outcome (Tune) run every scenario.
EvaluationResult EvaluateDesign(const StudySpec& study, const TuneSpec& spec, const ScenarioSet& set,
                                const std::vector<double>& x, int threads, Distributor* dist = nullptr,
                                bool stop_at_failure = false);

struct TuneOutcome {
  OptimizationResult optimization;
  std::vector<double> paper_x;
  double in_sample_worst = 0.0;       // tuned design, tuning scenarios
  double paper_in_sample_worst = 0.0;
  double tuned_out_of_sample_worst = 0.0;
  double paper_out_of_sample_worst = 0.0;
  bool tuned_out_of_sample_failed = false, paper_out_of_sample_failed = false;
  std::string tuned_out_of_sample_message, paper_out_of_sample_message;  // first failure, if any
  std::uint64_t out_of_sample_count = 0;
  double wall_s = 0.0;
};

// Every rank of `dist` runs the same search in lockstep (the scenarios of each evaluation are
// shared out); a wall-clock limit (max_seconds) is refused there, as ranks would stop apart.
// progress(done, total): evaluations of the search so far against max_evaluations, then the two
// out-of-sample checks (total = max_evaluations + 2).
TuneOutcome Tune(const StudySpec& study, const TuneSpec& spec, int threads, Distributor* dist = nullptr,
                 const std::function<void(long done, long total)>& progress = {});

}  // namespace trackbound
