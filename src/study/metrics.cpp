#include "study/metrics.hpp"

#include <algorithm>
#include <cmath>

namespace trackbound {

namespace {
double Flag(bool b) { return b ? 1.0 : 0.0; }
double Code(int c) { return static_cast<double>(c); }
double ClassOrNaN(bool made, RunClass c) { return made ? Code(static_cast<int>(c)) : kNaN; }
double RowOrNaN(DecisionRow r) { return r == DecisionRow::kNone ? kNaN : Code(static_cast<int>(r)); }
double Earliest(double a, double b) { return std::isnan(a) ? b : std::isnan(b) ? a : std::min(a, b); }
double TUnresolved(const RunChecks& c) { return Earliest(c.certified.t_unresolved, c.empirical.t_unresolved); }

const std::vector<Metric> kMetrics = {
    {"index", "1", "sample index", [](const SampleResult& r) { return static_cast<double>(r.index); }, false},
    {"class", "code",
     "the sample's class from the decision table: 0 holds, 1 violates_certified, 2 violates_empirical_only, "
     "3 assumption_not_met, 4 numerical_failure, 5 inaccurate, 6 inconclusive, 7 outside_theorem",
     [](const SampleResult& r) { return Code(static_cast<int>(r.cls)); }, false},
    {"first_class", "code", "class of the first run alone (codes as class)",
     [](const SampleResult& r) { return Code(static_cast<int>(r.checks.cls)); }, false},
    {"rerun_class", "code", "class of the rerun at 100x tighter tolerances alone (NaN: none)",
     [](const SampleResult& r) { return ClassOrNaN(r.rerun, r.rerun_checks.cls); }, false},
    {"third_class", "code", "class of the third run, 10^4x tighter, alone (NaN: none)",
     [](const SampleResult& r) { return ClassOrNaN(r.third, r.third_checks.cls); }, false},
    {"decision", "row", "row of the decision table (docs/study-files.md) that gave the class",
     [](const SampleResult& r) { return RowOrNaN(r.decision); }, false},
    {"decision_third", "row", "for row 13: the row (rerun, third run) fell in (NaN: none)",
     [](const SampleResult& r) { return RowOrNaN(r.decision_third); }, false},
    {"status", "code", "first run: 0 reached_end, 1 step_size_underflow, 2 non_finite_state, 3 max_steps_exceeded, 4 solver_failure",
     [](const SampleResult& r) { return Code(static_cast<int>(r.summary.status.code)); }, false},
    {"t_reached", "s", "last accepted step of the first run", [](const SampleResult& r) { return r.summary.status.t_reached; }, false},
    {"assumptions_met", "0/1", "1 if every assumption of Theorem 1 holds for this sample",
     [](const SampleResult& r) { return Flag(r.checks.assumptions.empty()); }, false},
    {"ratio_certified", "1", "max over the trajectory of ||e(t)||/B(t), (34) with theta from the certified d0",
     [](const SampleResult& r) { return r.checks.certified.ratio; }, true},
    {"ratio_certified_argmax_t", "s", "where ratio_certified is attained",
     [](const SampleResult& r) { return r.checks.certified.ratio_argmax_t; }, false},
    {"ratio_certified_after_transient", "1", "max over t >= transient of ||e(t)||/B(t), certified d0 (where (34) can be tight)",
     [](const SampleResult& r) { return r.checks.certified.ratio_after_transient; }, true},
    {"ratio_certified_after_transient_argmax_t", "s", "where ratio_certified_after_transient is attained",
     [](const SampleResult& r) { return r.checks.certified.ratio_after_transient_argmax_t; }, false},
    {"ratio_empirical", "1", "max over the trajectory of ||e(t)||/B(t), (34) with theta from the empirical d0 (a lower estimate of (18)'s d0)",
     [](const SampleResult& r) { return r.checks.empirical.ratio; }, true},
    {"ratio_empirical_after_transient", "1", "max over t >= transient of ||e(t)||/B(t), empirical d0",
     [](const SampleResult& r) { return r.checks.empirical.ratio_after_transient; }, true},
    {"bound0_certified", "x", "B(0) of (34), certified theta: B(t) = B(0) exp(-sigma1 t)",
     [](const SampleResult& r) { return r.checks.certified.bound0; }, false},
    {"d0_certified", "x^(n)", "certified d0 (docs/theory.md), known before simulating",
     [](const SampleResult& r) { return r.checks.d0_certified; }, false},
    {"d0_empirical", "x^(n)", "sup over the trajectory of |D(t)| + |x_d^(n)(t)|",
     [](const SampleResult& r) { return r.checks.d0_empirical; }, false},
    {"theta_tilde_ratio", "1", "max |theta* - theta_hat| / bound (35), certified theta",
     [](const SampleResult& r) { return r.checks.theta_tilde_ratio; }, true},
    {"v_ratio", "1", "max over the trajectory of |v| / (theta_hat f + 0.2785 theta_hat^2 f^2), (36)",
     [](const SampleResult& r) { return r.checks.v_ratio; }, true},
    {"t_violation", "s", "first run: start of the first output window with a resolved violation of the certified (34) (NaN: none)",
     [](const SampleResult& r) { return r.checks.certified.t_violation; }, false},
    {"t_unresolved", "s", "first run: start of the first output window where (34) is within the resolution floor, or within a factor 2 (kSingleRunMargin) below the bound (NaN: none)",
     [](const SampleResult& r) { return TUnresolved(r.checks); }, false},
    {"error_floor_final", "x", "first run: resolution floor of ||e|| at its last step (docs/theory.md)",
     [](const SampleResult& r) { return r.checks.error_floor_final; }, true},
    {"t_switching", "s", "first output time from which (21) is numerically a switching law (NaN: never)",
     [](const SampleResult& r) { return r.summary.t_switching; }, false},
    {"deviation_max", "u", "max at the accepted steps of |u - c v| (hysteresis) or |N(v) - m v| (dead zone)",
     [](const SampleResult& r) { return r.summary.trajectory.deviation_max; }, true},
    {"deviation_band", "u", "its band: Lemma 1's max(|u0 - c v0|, (c - B1)/alpha) or Lemma 2's m max(b_r, -b_l) (NaN: none)",
     [](const SampleResult& r) { return r.summary.trajectory.deviation_band; }, false},
    {"theta_hat_drop_max", "1", "largest decrease of theta_hat below its running maximum ((22) forbids any)",
     [](const SampleResult& r) { return r.summary.trajectory.theta_hat_drop_max; }, false},
    {"invariant_break", "code", "first run: 0 none, 1 hysteresis band, 2 dead-zone band, 3 theta_hat decreased",
     [](const SampleResult& r) { return Code(static_cast<int>(r.summary.trajectory.broken)); }, false},
    {"t_invariant_break", "s", "where that invariant broke (NaN: none)",
     [](const SampleResult& r) { return r.summary.trajectory.t_broken; }, false},
    {"decay_rate", "1/s", "empirical decay rate of ||e|| (fit to the log of its running envelope), compare sigma1",
     [](const SampleResult& r) { return r.summary.decay_rate; }, true},
    {"e_norm_max_after_transient", "x", "max over t >= transient of ||e(t)||",
     [](const SampleResult& r) { return r.summary.e_norm_max_after_transient(); }, true},
    {"e_norm_final", "x", "||e|| at the last step", [](const SampleResult& r) { return r.summary.e_norm_final; }, true},
    {"diverged", "0/1",
     "1 if the loop diverged: the state became non-finite, ||e|| grew past 1e3 max(1, ||e(0)||) or theta_hat past 1e6 max(1, theta_hat(0)) (a run with an implementation is stopped there: status non_finite_state), or the run ended (at the horizon or earlier) farther from the reference than it started (||e|| at its last step > ||e(0)||)",
     [](const SampleResult& r) {
       const RunSummary& s = r.summary;
       const bool blown = s.status.code == SimStatusCode::kNonFiniteState;
       const bool away = s.e_norm_final > s.e_norm_initial;
       return Code(blown || away ? 1 : 0);
     }, false},
    {"rms", "x", "RMS of ||e|| over the run (output grid)", [](const SampleResult& r) { return r.summary.rms; }, true},
    {"itae", "x s^2", "integral of t ||e(t)|| dt (output grid)", [](const SampleResult& r) { return r.summary.itae; }, true},
    {"v2_integral", "v^2 s", "integral of v^2 dt, control effort (over the accepted steps, never negative)",
     [](const SampleResult& r) { return r.summary.v2_integral; }, false},
    {"v_abs_max", "v", "max over the trajectory of |v|", [](const SampleResult& r) { return r.summary.v_abs_max(); }, true},
    {"u_abs_max", "u", "max over the trajectory of |u|", [](const SampleResult& r) { return r.summary.u_abs_max(); }, true},
    {"theta_hat_final", "1", "theta_hat at the last step", [](const SampleResult& r) { return r.summary.theta_hat_final; }, true},
    {"rhs_evals", "1", "right-hand-side evaluations of the first run",
     [](const SampleResult& r) { return static_cast<double>(r.summary.stats.rhs_evals); }, true},
    {"steps", "1", "accepted steps of the first run", [](const SampleResult& r) { return static_cast<double>(r.summary.stats.steps); }, true},
    {"refinements", "1", "points evaluated inside steps to locate interior maxima",
     [](const SampleResult& r) { return static_cast<double>(r.summary.trajectory.refinements); }, false},
    {"rerun", "0/1", "1 if re-simulated at 100x tighter tolerances by the confirmation method (every first run that neither holds nor misses an assumption)",
     [](const SampleResult& r) { return Flag(r.rerun); }, false},
    {"rerun_status", "code", "status of the rerun (NaN: none)",
     [](const SampleResult& r) { return r.rerun ? Code(static_cast<int>(r.rerun_summary.status.code)) : kNaN; }, false},
    {"rerun_t_reached", "s", "last accepted step of the rerun (NaN: none)",
     [](const SampleResult& r) { return r.rerun ? r.rerun_summary.status.t_reached : kNaN; }, false},
    {"rerun_ratio_certified", "1", "ratio_certified of the rerun",
     [](const SampleResult& r) { return r.rerun ? r.rerun_checks.certified.ratio : kNaN; }, false},
    {"rerun_ratio_empirical", "1", "ratio_empirical of the rerun",
     [](const SampleResult& r) { return r.rerun ? r.rerun_checks.empirical.ratio : kNaN; }, false},
    {"rerun_t_unresolved", "s", "where the rerun's (34) is within its floor (NaN: none, or no rerun)",
     [](const SampleResult& r) { return r.rerun ? TUnresolved(r.rerun_checks) : kNaN; }, false},
    {"rerun_error_floor_final", "x", "the rerun's floor at its last step, at least its difference to the first run",
     [](const SampleResult& r) { return r.rerun ? r.rerun_checks.error_floor_final : kNaN; }, false},
    {"rerun_rhs_evals", "1", "right-hand-side evaluations of the rerun",
     [](const SampleResult& r) { return r.rerun ? static_cast<double>(r.rerun_summary.stats.rhs_evals) : kNaN; }, false},
    {"third_ratio_certified", "1", "ratio_certified of the third run (NaN: none)",
     [](const SampleResult& r) { return r.third ? r.third_checks.certified.ratio : kNaN; }, false},
};
}  // namespace

const std::vector<Metric>& SampleMetrics() { return kMetrics; }

const Metric* FindMetric(std::string_view name) {
  for (const Metric& m : kMetrics) {
    if (name == m.name) return &m;
  }
  return nullptr;
}

}  // namespace trackbound
