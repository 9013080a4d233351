#pragma once
// The backlash-like hysteresis (2) alone, driven by v(t) = A sin(ω t): Fig. 1 of the paper.

#include <vector>

#include "core/actuator.hpp"
#include "sim/integrator.hpp"

namespace trackbound {

struct HysteresisRun {
  std::vector<double> t, v, u;
  SimStatus status;
  SimStats stats;
};

// Integrates (2) with v = amplitude sin(omega t) from u(0) = params.u0 over [0, horizon].
HysteresisRun SimulateHysteresis(const BacklashHysteresis& params, double amplitude, double omega,
                                 double horizon, double output_dt,
                                 const IntegratorOptions& options);

}  // namespace trackbound
