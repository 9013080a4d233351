#pragma once
// The checks of Theorem 1 on one run (NOTES.md §3–6) and the class each run gets.

#include <string>

#include "core/bounds.hpp"
#include "sim/simulate.hpp"

namespace trackbound {

enum class RunClass : int {
  kHolds = 0,                  // every bound held and the run reached the end
  kViolatesCertified = 1,      // ‖e‖ > (34) with θ from the certified d0 (contradicts Theorem 1)
  kViolatesEmpiricalOnly = 2,  // ‖e‖ > (34) only with θ from the empirical d0 (suspected)
  kAssumptionNotMet = 3,       // Theorem 1 does not apply to this sample
  kNumericalFailure = 4,       // ended early with no bound violated before that
};
inline constexpr int kNumRunClasses = 5;
std::string ToString(RunClass c);  // "holds", "violates_certified", ...

struct RunChecks {
  std::string assumptions;        // violated assumptions, "" if all hold
  double d0_certified = 0.0;      // NOTES.md §4
  double d0_empirical = 0.0;      // sup over the simulated horizon
  // max_t ‖e(t)‖ / B(t) for (34) with θ from the certified d0 and from the empirical d0. Both
  // share the argmax time e_scaled_argmax_t.
  double ratio_certified = kNaN, ratio_empirical = kNaN;
  double bound0_certified = kNaN;   // B(0) of (34), certified θ: B(t) = B(0) e^{−σ1 t}
  double theta_tilde_ratio = kNaN;  // max |θ* − θ̂| / bound (35), certified θ
  double v_ratio = kNaN;            // max |v| / (θ̂f + κθ̂²f²), (36)
  RunClass cls = RunClass::kHolds;
};

// Precedence: an unmet assumption, then a violated bound (the trace up to the failure is valid,
// so a violation before a numerical failure still counts), then a numerical failure.
RunClass Classify(bool assumptions_ok, bool reached_end, double ratio_certified,
                  double ratio_empirical);

RunChecks CheckRun(const ClosedLoop& loop, const RunSummary& summary, double d0_certified,
                   const std::string& assumptions);

}  // namespace trackbound
