#pragma once
// What the user is told about a run, in one place (docs/study-files.md, "Verdicts"):
//   - the two readings of bound (34), each judged window by window against the resolution floor
//     of ‖e‖ and, for a rerun, against its difference to the run it checks;
//   - the class of one simulation;
//   - the decision table that turns a first run and its reruns into the sample's class.

#include <array>
#include <string>
#include <vector>

#include "core/bounds.hpp"
#include "sim/simulate.hpp"

namespace trackbound {

enum class RunClass : int {
  kHolds = 0,                  // (34) held, resolved, over the whole run, which reached the end
  kViolatesCertified = 1,      // ‖e‖ > (34) with θ from the certified d0 (contradicts Theorem 1)
  kViolatesEmpiricalOnly = 2,  // ‖e‖ > (34) only with θ from the empirical d0 (suspected)
  kAssumptionNotMet = 3,       // Theorem 1 does not apply to this sample
  kNumericalFailure = 4,       // ended early with nothing decided against (34) before that
  kInaccurate = 5,             // broke an invariant a correct simulation cannot break
  kInconclusive = 6,           // (34) could not be decided: below the resolution of the
                               // simulation, or a rerun that could not check a violation
  kOutsideTheorem = 7,         // simulated with an [implementation] (sampling, delay, ...):
                               // Theorem 1 says nothing; its metrics are reported, never a verdict
};
inline constexpr int kNumRunClasses = 8;
std::string ToString(RunClass c);  // "holds", "violates_certified", ...
// The three groups the summary reports apart: the runs the theorem covers and that were decided
// (holds, violates_*), those it does not cover (assumption_not_met), and the rest.
// Runs with an implementation are a fourth group of their own.
enum class ClassGroup : int { kTheoremApplies = 0, kAssumptionsNotMet = 1, kUndecided = 2, kOutsideTheorem = 3 };
inline constexpr int kNumClassGroups = 4;
ClassGroup GroupOf(RunClass c);
std::string ToString(ClassGroup g);  // "theorem_applies", "assumptions_not_met", "undecided", "outside_theorem"

// One reading of (34): ‖e(t)‖ ≤ B(0) e^{−σ1 t} with B(0) = sqrt(C / λmin(P)).
enum class Judgement { kHolds, kViolates, kUnresolved };
std::string ToString(Judgement j);
struct Reading {
  double bound0 = kNaN;          // B(0)
  double ratio = kNaN;           // max over the trajectory of ‖e(t)‖ / B(t)
  double ratio_argmax_t = kNaN;
  double ratio_after_transient = kNaN;  // the same for t ≥ transient (NaN if never reached)
  double ratio_after_transient_argmax_t = kNaN;
  Judgement judgement = Judgement::kHolds;
  double t_violation = kNaN;     // start of the first window with a resolved violation
  double t_unresolved = kNaN;    // start of the first window that is neither
};

// A first run is one integration, and the floor bounds its error only where the flow is well
// conditioned. Where the trajectory grazes a switching surface of the right-hand side (v̇ = 0 of
// (2) lingering at zero after a reversal), which side it leaves on is decided by the
// integration error, and the two branches differ by a fraction of ‖e‖ itself: sample 937 of
// studies/example1_uncertain.toml, at the defaults, has its sup of ‖e‖e^{σ1t} after the transient
// 50% above that of a run at rtol 1e−10, with either stiff implementation (docs/theory.md,
// "Resolution floor"). So on a first run a window holds only if (1 + kSingleRunMargin) M_k ≤ B(0)
// too: a hold within a factor 2 of the bound is left to a rerun, which is judged against its
// difference to the first run. The factor is a stated rule, not a proven bound: over up to 1 000
// samples of every shipped study Theorem 1 covers (bench_crosscheck, docs/performance.md), the
// largest ratio between a sup of ‖e‖e^{σ1t} at the study's tolerances and the reference's was that
// sample's 1.50, and the largest by which a run read it below the reference's 1.16.
inline constexpr double kSingleRunMargin = 1.0;

// (34) with constant B(0) = bound0 for one simulation. Window k of the output grid violates if
// its largest ‖e‖ exceeds B by more than the floor (and, with a reference run, by more than the
// difference between the two runs there), holds if its largest ‖e‖ plus that margin is ≤ B (and,
// without a reference run, if (1 + kSingleRunMargin) times it is), and is unresolved otherwise
// (docs/theory.md, "Resolution floor").
// With t_from > 0 only the windows that start at or after t_from count (the readings after the
// transient).
Reading JudgeBound(const RunSummary& s, double sigma1, double bound0,
                   const std::vector<double>* reference = nullptr, double t_from = 0.0);

// The checks of Theorem 1 on one simulation.
struct RunChecks {
  std::string assumptions;     // violated assumptions, "" if all hold
  double d0_certified = 0.0;   // docs/theory.md, "The certified d0"
  double d0_empirical = 0.0;   // sup over the simulated trajectory of |D| + |x_d^{(n)}| (18)
  Reading certified, empirical;
  double theta_tilde_ratio = kNaN;  // max |θ* − θ̂| / bound (35), certified θ
  double v_ratio = kNaN;            // max |v| / (θ̂f + κθ̂²f²), (36)
  // The floor of ‖e‖ at the last step: the tolerance-based floor, and for a rerun at least its
  // difference to the run it checks at the last output time both reached.
  double error_floor_final = kNaN;
  RunClass cls = RunClass::kHolds;  // of this simulation alone
};

// Judges one simulation. reference: ‖e‖ on the output grid of the less accurate run this one
// checks (RunSummary::grid_e_norm), whose difference widens the floor; null for a first run.
RunChecks CheckRun(const ClosedLoop& loop, const RunSummary& summary, double d0_certified,
                   const std::string& assumptions, const std::vector<double>* reference = nullptr);

// The rows of the decision table (docs/study-files.md), in the order documented there.
enum class DecisionRow : int {
  kNone = 0,
  kHolds = 1,                      // first run holds: no rerun
  kAssumptionNotMet = 2,           // no rerun
  kCertifiedConfirmed = 3,         // violates_certified, rerun violates_certified
  kCertifiedThenEmpirical = 4,     // violates_certified, rerun violates_empirical_only
  kEmpiricalThenCertified = 5,     // violates_empirical_only, rerun violates_certified
  kEmpiricalConfirmed = 6,         // violates_empirical_only, rerun violates_empirical_only
  kRerunHolds = 7,                 // any rerun that holds
  kRerunFailedBeforeViolation = 8, // violation, rerun ended before the violation's time
  kRerunFailedAfter = 9,           // violation, rerun ended after it without violating
  kRerunInaccurate = 10,           // rerun broke an invariant
  kRerunInconclusive = 11,         // rerun below its resolution
  kFailedAgain = 12,               // failure / inaccurate / inconclusive, rerun failed too
  kThirdRun = 13,                  // failure / inaccurate / inconclusive, rerun violates: a third
                                   // run, 100x tighter again, decides by rows 3–11
};
inline constexpr int kNumDecisionRows = 14;
std::string Describe(DecisionRow r);  // "violates_certified, rerun violates_certified"
// The table as documented: per row the first run's class, the rerun's, the final class and
// where the sample is counted.
struct DecisionRowInfo {
  DecisionRow row;
  const char* first;
  const char* rerun;
  const char* final_class;
  const char* counted;
};
const std::vector<DecisionRowInfo>& DecisionTable();

struct Decision {
  RunClass cls = RunClass::kHolds;
  DecisionRow row = DecisionRow::kNone;
  bool needs_third_run = false;  // row 13: decide again with (rerun, third run)
};
// first: the run being checked (its class is neither holds nor assumption_not_met); rerun: the
// more accurate one, which ended at rerun_t_reached (rows 8 and 9 compare it with the time of
// first's violation).
Decision Decide(const RunChecks& first, const RunChecks& rerun, double rerun_t_reached);
// Whether a first run of this class is rerun at all.
bool NeedsRerun(RunClass first);

}  // namespace trackbound
