#include "study/verdict.hpp"

#include <algorithm>
#include <cmath>

namespace trackbound {

std::string ToString(RunClass c) {
  switch (c) {
    case RunClass::kHolds: return "holds";
    case RunClass::kViolatesCertified: return "violates_certified";
    case RunClass::kViolatesEmpiricalOnly: return "violates_empirical_only";
    case RunClass::kAssumptionNotMet: return "assumption_not_met";
    case RunClass::kNumericalFailure: return "numerical_failure";
    case RunClass::kInaccurate: return "inaccurate";
    case RunClass::kInconclusive: return "inconclusive";
    case RunClass::kOutsideTheorem: return "outside_theorem";
  }
  return "?";
}

ClassGroup GroupOf(RunClass c) {
  switch (c) {
    case RunClass::kHolds:
    case RunClass::kViolatesCertified:
    case RunClass::kViolatesEmpiricalOnly: return ClassGroup::kTheoremApplies;
    case RunClass::kAssumptionNotMet: return ClassGroup::kAssumptionsNotMet;
    case RunClass::kOutsideTheorem: return ClassGroup::kOutsideTheorem;
    default: return ClassGroup::kUndecided;
  }
}

std::string ToString(ClassGroup g) {
  switch (g) {
    case ClassGroup::kTheoremApplies: return "theorem_applies";
    case ClassGroup::kAssumptionsNotMet: return "assumptions_not_met";
    case ClassGroup::kUndecided: return "undecided";
    case ClassGroup::kOutsideTheorem: return "outside_theorem";
  }
  return "?";
}

std::string ToString(Judgement j) {
  switch (j) {
    case Judgement::kHolds: return "holds";
    case Judgement::kViolates: return "violates";
    case Judgement::kUnresolved: return "unresolved";
  }
  return "?";
}

// (34) with constant B(0), window by window. In window k the largest ‖e‖e^{σ1t} is M_k, the
// floor (scaled by e^{σ1t}) at that point φ_k and the largest ‖e‖e^{σ1t} + floor U_k; with a
// reference run, Δ_k is the larger |‖e‖ − ‖e_ref‖| at the window's two output times, scaled
// likewise. Then the window violates if M_k − max(φ_k, Δ_k) > B(0), holds if
// max(U_k, M_k + Δ_k) ≤ B(0) and, on a first run (no reference), (1 + kSingleRunMargin) M_k ≤
// B(0), and is unresolved otherwise.
Reading JudgeBound(const RunSummary& s, double sigma1, double bound0,
                   const std::vector<double>* reference, double t_from) {
  const TrajectoryRecord& tr = s.trajectory;
  Reading r;
  r.bound0 = bound0;
  r.judgement = Judgement::kHolds;
  if (!(r.bound0 > 0.0) || !std::isfinite(r.bound0)) {
    r.judgement = Judgement::kUnresolved;
    return r;
  }
  r.ratio = tr.e_scaled.value / r.bound0;
  r.ratio_argmax_t = tr.e_scaled.t;
  if (!std::isnan(tr.e_scaled_after_transient.t)) {
    r.ratio_after_transient = tr.e_scaled_after_transient.value / r.bound0;
    r.ratio_after_transient_argmax_t = tr.e_scaled_after_transient.t;
  }
  const std::size_t windows = tr.window_max.size();
  for (std::size_t k = 0; k < windows; ++k) {
    const double M = tr.window_max[k];
    if (!std::isfinite(M)) continue;  // nothing seen: past the end of the run
    double delta = 0.0;
    if (reference != nullptr && k + 1 < reference->size() && k + 1 < s.grid_e_norm.size()) {
      for (std::size_t g : {k, k + 1}) {
        const double mine = s.grid_e_norm[g], theirs = (*reference)[g];
        if (std::isfinite(mine) && std::isfinite(theirs)) delta = std::max(delta, std::abs(mine - theirs));
      }
    }
    const double t_k = k < s.grid_t.size() ? s.grid_t[k] : kNaN;
    if (t_from > 0.0 && !(t_k >= t_from)) continue;
    const double t_end = k + 1 < s.grid_t.size() ? s.grid_t[k + 1] : t_k;
    const double scaled_delta = delta * std::exp(sigma1 * t_end);
    const double lower = M - std::max(tr.window_max_floor[k], scaled_delta);
    double upper = std::max(tr.window_upper[k], M + scaled_delta);
    if (reference == nullptr) upper = std::max(upper, (1.0 + kSingleRunMargin) * M);
    if (lower > r.bound0) {
      if (std::isnan(r.t_violation)) r.t_violation = t_k;
      r.judgement = Judgement::kViolates;
    } else if (upper > r.bound0) {
      if (std::isnan(r.t_unresolved)) r.t_unresolved = t_k;
      if (r.judgement == Judgement::kHolds) r.judgement = Judgement::kUnresolved;
    }
  }
  return r;
}

RunChecks CheckRun(const ClosedLoop& loop, const RunSummary& s, double d0_certified,
                   const std::string& assumptions, const std::vector<double>* reference) {
  RunChecks c;
  c.assumptions = assumptions;
  c.d0_certified = d0_certified;
  c.d0_empirical = s.d0_empirical();
  const TheoremBound cert = MakeTheoremBound(loop, d0_certified);
  const TheoremBound emp = MakeTheoremBound(loop, c.d0_empirical);
  const double sigma1 = loop.config().controller.sigma1;
  c.certified = JudgeBound(s, sigma1, cert.ErrorBound(0.0), reference);
  c.empirical = JudgeBound(s, sigma1, emp.ErrorBound(0.0), reference);
  const TrajectoryRecord& tr = s.trajectory;
  if (!std::isnan(tr.theta_hat_min)) {
    // θ̂ is non-decreasing (22) (checked as an invariant), so |θ* − θ̂| is largest at an end of
    // the range [θ̂_min, θ̂_max] the trajectory covered: exact, not sampled.
    const double dev = std::max(std::abs(cert.theta_star - tr.theta_hat_min),
                                std::abs(tr.theta_hat_max - cert.theta_star));
    c.theta_tilde_ratio = dev / cert.theta_tilde_bound;  // (35)
  }
  c.v_ratio = tr.v_ratio.value;  // (36)
  c.error_floor_final = tr.floor_final;
  if (reference != nullptr) {
    for (std::size_t g = std::min(reference->size(), s.grid_e_norm.size()); g-- > 0;) {
      const double mine = s.grid_e_norm[g], theirs = (*reference)[g];
      if (std::isfinite(mine) && std::isfinite(theirs)) {
        c.error_floor_final = std::max(c.error_floor_final, std::abs(mine - theirs));
        break;
      }
    }
  }
  // The class of this simulation alone, in this precedence.
  if (!assumptions.empty()) {
    c.cls = RunClass::kAssumptionNotMet;
  } else if (tr.broken != InvariantBreak::kNone) {
    c.cls = RunClass::kInaccurate;  // never holds, never a violation of the theorem
  } else if (c.certified.judgement == Judgement::kViolates) {
    c.cls = RunClass::kViolatesCertified;  // a violation before a solver failure still counts
  } else if (c.certified.judgement == Judgement::kUnresolved) {
    c.cls = RunClass::kInconclusive;
  } else if (c.empirical.judgement == Judgement::kViolates) {
    c.cls = RunClass::kViolatesEmpiricalOnly;
  } else if (c.empirical.judgement == Judgement::kUnresolved) {
    c.cls = RunClass::kInconclusive;
  } else if (!s.status.ok() || std::isnan(c.certified.ratio)) {
    c.cls = RunClass::kNumericalFailure;
  } else {
    c.cls = RunClass::kHolds;
  }
  return c;
}

bool NeedsRerun(RunClass first) {
  return first != RunClass::kHolds && first != RunClass::kAssumptionNotMet;
}

std::string Describe(DecisionRow r) {
  switch (r) {
    case DecisionRow::kNone: return "none";
    case DecisionRow::kHolds: return "holds (no rerun)";
    case DecisionRow::kAssumptionNotMet: return "assumption_not_met (no rerun)";
    case DecisionRow::kCertifiedConfirmed: return "violates_certified, rerun violates_certified";
    case DecisionRow::kCertifiedThenEmpirical: return "violates_certified, rerun violates_empirical_only";
    case DecisionRow::kEmpiricalThenCertified: return "violates_empirical_only, rerun violates_certified";
    case DecisionRow::kEmpiricalConfirmed: return "violates_empirical_only, rerun violates_empirical_only";
    case DecisionRow::kRerunHolds: return "rerun holds";
    case DecisionRow::kRerunFailedBeforeViolation: return "violation, rerun ended before its time";
    case DecisionRow::kRerunFailedAfter: return "violation, rerun ended after its time without violating";
    case DecisionRow::kRerunInaccurate: return "rerun inaccurate";
    case DecisionRow::kRerunInconclusive: return "rerun inconclusive";
    case DecisionRow::kFailedAgain: return "failure, inaccurate or inconclusive, rerun failed too";
    case DecisionRow::kThirdRun: return "failure, inaccurate or inconclusive, rerun violates: third run";
  }
  return "?";
}

const std::vector<DecisionRowInfo>& DecisionTable() {
  static const std::vector<DecisionRowInfo> rows = {
      {DecisionRow::kHolds, "holds", "(none)", "holds", "conclusive: pass"},
      {DecisionRow::kAssumptionNotMet, "assumption_not_met", "(none)", "assumption_not_met",
       "excluded: theorem does not apply"},
      {DecisionRow::kCertifiedConfirmed, "violates_certified", "violates_certified", "violates_certified",
       "conclusive: counterexample to Theorem 1"},
      {DecisionRow::kCertifiedThenEmpirical, "violates_certified", "violates_empirical_only",
       "violates_empirical_only", "conclusive: suspected violation"},
      {DecisionRow::kEmpiricalThenCertified, "violates_empirical_only", "violates_certified",
       "violates_empirical_only", "conclusive: suspected violation"},
      {DecisionRow::kEmpiricalConfirmed, "violates_empirical_only", "violates_empirical_only",
       "violates_empirical_only", "conclusive: suspected violation"},
      {DecisionRow::kRerunHolds, "any but holds, assumption_not_met", "holds", "holds", "conclusive: pass"},
      {DecisionRow::kRerunFailedBeforeViolation, "violates_*", "numerical_failure before the first run's violation",
       "inconclusive", "excluded: undecided"},
      {DecisionRow::kRerunFailedAfter, "violates_*", "numerical_failure after it", "numerical_failure",
       "excluded: undecided"},
      {DecisionRow::kRerunInaccurate, "any but holds, assumption_not_met", "inaccurate", "inaccurate",
       "excluded: undecided"},
      {DecisionRow::kRerunInconclusive, "any but holds, assumption_not_met", "inconclusive", "inconclusive",
       "excluded: undecided"},
      {DecisionRow::kFailedAgain, "numerical_failure, inaccurate, inconclusive", "numerical_failure",
       "numerical_failure", "excluded: undecided"},
      {DecisionRow::kThirdRun, "numerical_failure, inaccurate, inconclusive", "violates_*",
       "rows 3-11 with (rerun, third run)", "as that row"},
  };
  return rows;
}

namespace {
bool IsViolation(RunClass c) {
  return c == RunClass::kViolatesCertified || c == RunClass::kViolatesEmpiricalOnly;
}
// The time of a run's first resolved violation in the reading its class names.
double ViolationTime(const RunChecks& c) {
  return c.cls == RunClass::kViolatesCertified ? c.certified.t_violation : c.empirical.t_violation;
}
}  // namespace

Decision Decide(const RunChecks& first, const RunChecks& rerun, double rerun_t_reached) {
  Decision d;
  const RunClass a = first.cls, b = rerun.cls;
  if (b == RunClass::kHolds) return {RunClass::kHolds, DecisionRow::kRerunHolds, false};
  if (b == RunClass::kInaccurate) return {RunClass::kInaccurate, DecisionRow::kRerunInaccurate, false};
  if (b == RunClass::kInconclusive) {
    return {RunClass::kInconclusive, DecisionRow::kRerunInconclusive, false};
  }
  if (IsViolation(a)) {
    if (b == RunClass::kViolatesCertified) {
      return a == RunClass::kViolatesCertified
                 ? Decision{RunClass::kViolatesCertified, DecisionRow::kCertifiedConfirmed, false}
                 : Decision{RunClass::kViolatesEmpiricalOnly, DecisionRow::kEmpiricalThenCertified, false};
    }
    if (b == RunClass::kViolatesEmpiricalOnly) {
      return a == RunClass::kViolatesCertified
                 ? Decision{RunClass::kViolatesEmpiricalOnly, DecisionRow::kCertifiedThenEmpirical, false}
                 : Decision{RunClass::kViolatesEmpiricalOnly, DecisionRow::kEmpiricalConfirmed, false};
    }
    // b is a numerical failure: it decides only if it got as far as the violation.
    const double t_violation = ViolationTime(first);
    if (!(rerun_t_reached >= t_violation)) {
      return {RunClass::kInconclusive, DecisionRow::kRerunFailedBeforeViolation, false};
    }
    return {RunClass::kNumericalFailure, DecisionRow::kRerunFailedAfter, false};
  }
  // a is a failure, inaccurate or inconclusive.
  if (IsViolation(b)) return {b, DecisionRow::kThirdRun, true};
  d.cls = RunClass::kNumericalFailure;
  d.row = DecisionRow::kFailedAgain;
  return d;
}

}  // namespace trackbound
