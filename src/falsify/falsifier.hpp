#pragma once
// Falsification: search the study's uncertainty box for the worst case of a robustness measure
// (by default the certified ratio max_t ‖e(t)‖/B(t) of (34)) instead of only sampling it, and
// compare with plain random sampling at the same simulation budget (ARCH-COMP style report).

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "study/verdict.hpp"
#include "study/distribute.hpp"
#include "study/study.hpp"
#include "tune/optimizer.hpp"

namespace trackbound {

// The box a search explores: for each uncertain parameter (ParameterNames order) the support of
// its distribution, or the [tail, 1 − tail] quantile range of an unbounded one (SearchRange).
// Log-uniform parameters are searched (and sampled by the random baseline) in log scale.
struct SearchBox {
  std::vector<std::string> names;
  std::vector<DesignVariable> variables;  // bounds in the parameters' own units
};
// Throws InvalidInput if the study has no uncertain parameter or a range is empty.
SearchBox MakeSearchBox(const StudySpec& study, double tail = 1e-3);

// Robustness measures, named as the metrics of study/metrics.hpp. The readings of (34) use θ from
//   ratio_certified[_after_transient]  the certified d0 (docs/theory.md), known before simulating;
//   ratio_empirical[_after_transient]  the sup of |D| + |x_d^{(n)}| over the simulated horizon, a
//                                      lower estimate of (18)'s d0: a violation is only suspected;
// the _after_transient ones over t ≥ transient only, where (34) can be tight (at t = 0 it holds
// by construction). theta_tilde_ratio and v_ratio are the ratios of (35) and (36); the rest are
// run metrics, which need a threshold.
enum class Measure {
  kRatioCertified, kRatioCertifiedAfterTransient, kRatioEmpirical, kRatioEmpiricalAfterTransient,
  kThetaTildeRatio, kVRatio,
  kENormMaxAfterTransient, kENormFinal, kItae, kRms, kVAbsMax, kUAbsMax,
};
std::optional<Measure> ParseMeasure(const std::string& name);
std::string ToString(Measure m);  // its metric name
std::string MeasureNames();  // "ratio_certified, ..., u_abs_max", for messages
bool IsBoundRatio(Measure m);  // a falsifying value is > 1 (the bound broken)
bool IsReadingOf34(Measure m);  // one of the four readings of (34)
// What a confirmed falsifying point is, and the name of the study file written for it:
//   "counterexample"   a certified reading of (34) at bound_scale 1: it contradicts Theorem 1;
//   "suspected"        an empirical reading at bound_scale 1: d0 was only estimated;
//   "outside_theorem"  any point of a study with an [implementation] (HasImplementation): its
//                      runs are outside Theorem 1, so a point beyond the threshold (or a loop
//                      that diverged) says how the implemented loop fares, never that the
//                      theorem fails;
//   "falsified"        anything else (a planted bound, (35), (36), a run metric's threshold).
std::string FalsifiedKind(Measure m, double bound_scale, bool outside_theorem = false);

// CRS2 (seeded, so repeats differ) then Sbplx with 60% of the budget: on the planted problem of
// docs/falsification.md this found the violation in 20 of 20 repeats, 0.3 in 19.
inline OptimizerOptions DefaultFalsifyOptimizer() {
  OptimizerOptions o;
  o.global = Algorithm::kCrs2;
  o.local = Algorithm::kSbplx;
  o.local_share = 0.6;
  return o;
}

struct FalsifySpec {
  Measure measure = Measure::kRatioCertified;
  // A point falsifies when measure > threshold: 1 for the bound ratios (the bound is broken);
  // required for run metrics (e.g. a limit on max ‖e‖ after the transient).
  double threshold = 1.0;
  // Scales every bound: a ratio is ‖e‖ / (bound_scale · B). Below 1 it plants a violation, to
  // check that the search finds what is there.
  double bound_scale = 1.0;
  double tail = 1e-3;          // quantile range of unbounded distributions
  long budget = 1000;          // simulations per repeat (the first confirmed counterexample stops it)
  int repeat = 1;              // R independent searches (seeds seed, seed + 1, ...)
  bool random_baseline = true; // uniform random sampling in the box at the same budget
  bool stop_at_falsification = true;
  OptimizerOptions optimizer = DefaultFalsifyOptimizer();  // max_evaluations is set from budget
};

struct FalsifyEvaluation {
  std::vector<double> x;       // parameter values, SearchBox order
  double measure = 0.0;        // the searched value (bound ratios already divided by bound_scale)
  double ratio_certified = kNaN, ratio_certified_after_transient = kNaN;  // unscaled
  double ratio_empirical = kNaN;
  RunClass cls = RunClass::kHolds;  // the point's class, as a study sample's
  // The loop diverged (a run with an implementation stopped by SimulateSampled's divergence
  // test): it falsifies whatever the threshold, and its measure is the value up to that point.
  bool diverged = false;
  // measure > threshold, or diverged, with Theorem 1's assumptions met (outside_theorem: the
  // loop well posed)
  bool candidate = false;
  // and confirmed by a second integration at 100x tighter tolerances: for a reading of (34) both
  // runs violate bound_scale · B beyond their resolution floors (the study's decision table at
  // bound_scale 1 for the whole-horizon readings); otherwise the rerun exceeds the threshold too;
  // never when either run broke an invariant. With an implementation the second run integrates
  // the plant side with another method too (SampledMethod), and a divergence must be reproduced
  // by it, or its measure exceed the threshold.
  bool confirmed = false;
  double confirm_measure = kNaN;
  std::string phase;           // "warm", "global", "local" or "random"
};

struct FalsifyRun {
  int repeat = 0;
  unsigned seed = 0;
  std::vector<FalsifyEvaluation> history;  // in simulation order
  long simulations = 0;                    // = history.size()
  long confirmation_simulations = 0;       // reruns at tighter tolerances (not in the budget)
  std::optional<long> simulations_to_falsify;  // 1-based simulation of the first counterexample
  std::size_t best = 0;                    // index of the largest measure in history
  std::string global_result, local_result; // NLopt's result codes (search only)
};

struct MethodStats {
  int runs = 0, falsified = 0;
  double rate = 0.0;                  // falsified / runs
  double mean_simulations = kNaN;     // over the falsified runs
  double median_simulations = kNaN;
  double best_measure = kNaN;         // largest over all runs
};

struct FalsifyOutcome {
  SearchBox box;
  std::vector<FalsifyRun> search, random;
  MethodStats search_stats, random_stats;
  // The largest measure seen by either method (the search preferred on ties), and whether it
  // is a confirmed counterexample.
  FalsifyEvaluation best;
  std::string best_method;  // "search" or "random"
  double wall_s = 0.0;
};

// Evaluates one point of the box (one simulation, plus a confirmation rerun when it falsifies).
FalsifyEvaluation EvaluatePoint(const StudySpec& study, const FalsifySpec& spec,
                                const std::vector<double>& x, long* confirmation_simulations);

// Runs spec.repeat searches (and as many random baselines), in parallel over the runs on
// `threads` threads. warm_starts: parameter points (SearchBox order) evaluated first by every
// search, which then starts its global phase from the best of them. Deterministic for any
// thread count. With a Distributor, run t (searches first, then the random baselines) runs on
// rank t % size and the outcome is complete on rank 0 only.
// progress(done, total): simulations of this process's runs so far (called from the workers,
// concurrently; warm starts count against the budget like any evaluation).
using ProgressFn = std::function<void(long done, long total)>;
FalsifyOutcome Falsify(const StudySpec& study, const FalsifySpec& spec,
                       const std::vector<std::vector<double>>& warm_starts, int threads,
                       Distributor* dist = nullptr, const ProgressFn& progress = {});

MethodStats Summarise(const std::vector<FalsifyRun>& runs);

}  // namespace trackbound
