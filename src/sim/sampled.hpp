#pragma once
// The loop with an implementation (core/implementation.hpp): the controller (21)–(22) runs on a
// computer at t_k = k T, the plant (1) and the actuator run in continuous time between
// (docs/theory.md §15). Outside Theorem 1: nothing here is a verdict.
//
// Numeric core: no I/O.

#include <vector>

#include "sim/simulate.hpp"

namespace trackbound {

// One computed and one applied value of the digital controller, for tests and traces.
struct SampledEvent {
  double t = 0.0;  // when it was computed (t_k) or applied (t_k + τ)
  double v = 0.0;  // the value (after saturation and rate limit)
};

struct SampledLog {
  std::vector<SampledEvent> computed, applied;
};

// Simulates config.implementation (which must be Active()) from the loop's initial state to the
// horizon; the summary is filled as Simulate() fills it, from the sample instants, the delayed
// application instants, the output times and every accepted step between them:
//   - between stop points the state [e, w_h (hysteresis: u − c v_a), w_a (lag)] is integrated by
//     SampledMethod(options.integrator.method) with the run's rtol and atol, v held; no step
//     crosses a stop point;
//   - at t_k: X is measured with its noise, (21) gives v with θ̂_k and t_k, then saturation and
//     the rate limit; θ̂_{k+1} = θ̂_k + T θ̂̇ with θ̂̇ of (22) at the same point (forward Euler, the
//     controller's own rule);
//   - a value computed at t_k is applied at t_k + τ; before the first arrives v_a = 0;
//   - without a lag, a jump of v_a moves the hysteresis (2) along its exact monotone solution
//     (Lemma 1's closed form from the old value to the new one);
//   - ‖e‖ > kDivergedNorm max(1, ‖e(0)‖) or θ̂ > kDivergedThetaHat max(1, θ̂(0)) stops the run
//     (non_finite_state, "diverged"), as does a state that is not finite: a diverging sampled
//     loop otherwise grinds on to the step budget with θ̂ in the 1e13s; options.integrator.max_steps bounds the accepted steps.
// Sups and the windows of (34) are taken over those points (not refined inside steps); the
// floor is 0: (34) is drawn for comparison only.
// The explicit pair that integrates the plant side between stop points (v is held there, so the
// stiffness of (21)'s gain is not in it): "dopri5" (Dormand–Prince 5(4)) for the ndf and dopri5
// methods, "rkf78" (Fehlberg 7(8)) for cvode. A confirmation run (ConfirmationOptions) never has
// the first run's method, so a confirmation of an implementation run is a second, independent
// method too.
std::string SampledMethod(Method method);

RunSummary SimulateSampled(const ClosedLoop& loop, const TheoremBound& bound, const SimulationOptions& options,
                           Trace* trace = nullptr, SampledLog* log = nullptr);

inline constexpr double kDivergedNorm = 1e3;
inline constexpr double kDivergedThetaHat = 1e6;

}  // namespace trackbound
