#include "study/checks.hpp"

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
  }
  return "?";
}

RunClass Classify(bool assumptions_ok, bool reached_end, double ratio_certified,
                  double ratio_empirical) {
  if (!assumptions_ok) return RunClass::kAssumptionNotMet;
  if (ratio_certified > 1.0) return RunClass::kViolatesCertified;
  if (ratio_empirical > 1.0) return RunClass::kViolatesEmpiricalOnly;
  if (!reached_end || std::isnan(ratio_certified)) return RunClass::kNumericalFailure;
  return RunClass::kHolds;
}

RunChecks CheckRun(const ClosedLoop& loop, const RunSummary& s, double d0_certified,
                   const std::string& assumptions) {
  RunChecks c;
  c.assumptions = assumptions;
  c.d0_certified = d0_certified;
  c.d0_empirical = s.d0_empirical;
  const double lambda = loop.controller().lambda_min_P();
  const auto ratio = [&](const TheoremBound& b) {
    return b.C > 0.0 ? s.e_scaled_max / std::sqrt(b.C / lambda) : kNaN;
  };
  const TheoremBound cert = MakeTheoremBound(loop, d0_certified);
  const TheoremBound emp = MakeTheoremBound(loop, s.d0_empirical);
  c.ratio_certified = ratio(cert);
  c.bound0_certified = cert.ErrorBound(0.0);
  c.ratio_empirical = ratio(emp);
  if (!std::isnan(s.theta_hat_min)) {
    const double dev = std::max(std::abs(cert.theta_star - s.theta_hat_min),
                                std::abs(s.theta_hat_max - cert.theta_star));
    c.theta_tilde_ratio = dev / cert.theta_tilde_bound;  // (35)
  }
  c.v_ratio = s.v_bound_ratio_max;  // (36)
  // A non-finite ratio (no output reached) cannot be a pass.
  if (!std::isfinite(c.ratio_certified)) c.ratio_certified = kNaN;
  c.cls = Classify(assumptions.empty(), s.status.ok(), c.ratio_certified, c.ratio_empirical);
  return c;
}

}  // namespace trackbound
