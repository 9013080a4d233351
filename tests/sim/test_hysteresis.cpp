// The backlash-like hysteresis (2) integrated by the ODE library against Lemma 1's closed form
// (4)–(5), and the paper's Fig. 1 setting.

#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "sim/hysteresis_demo.hpp"

using namespace trackbound;

namespace {
IntegratorOptions Tight() {
  IntegratorOptions o;
  o.rtol = 1e-10;
  o.atol = 1e-12;
  return o;
}
}  // namespace

TEST_CASE("Hysteresis (2) matches Lemma 1 on monotone inputs", "[hysteresis]") {
  const BacklashHysteresis h{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.0};
  const double A = 6.5, w = 2.3;
  const double quarter = std::numbers::pi / (2.0 * w);
  // v = A sin(w t) rises on [0, T/4] and falls on [T/4, 3T/4].
  const HysteresisRun run = SimulateHysteresis(h, A, w, 3.0 * quarter, quarter / 200.0, Tight());
  REQUIRE(run.status.ok());
  double u_peak = 0.0;
  double worst_rise = 0.0, worst_fall = 0.0;
  for (std::size_t i = 0; i < run.t.size(); ++i) {
    if (run.t[i] <= quarter) {
      worst_rise = std::max(worst_rise, std::abs(run.u[i] - h.ClosedFormMonotone(0.0, run.v[i])));
      u_peak = run.u[i];
    }
  }
  BacklashHysteresis from_peak = h;
  from_peak.u0 = u_peak;
  for (std::size_t i = 0; i < run.t.size(); ++i) {
    if (run.t[i] >= quarter) {
      worst_fall = std::max(worst_fall, std::abs(run.u[i] - from_peak.ClosedFormMonotone(A, run.v[i])));
    }
  }
  // rtol 1e-10 on |u| ≤ 25: 1e-7 absolute leaves a factor of ~40 for global error growth.
  CHECK(worst_rise < 1e-7);
  CHECK(worst_fall < 1e-7);
  CHECK(u_peak > h.c * A - (h.c - h.B1) / h.alpha - 1e-3);  // close to its rising asymptote
}

TEST_CASE("Fig. 1: the hysteresis loop is bounded and periodic", "[hysteresis]") {
  const BacklashHysteresis h{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.0};
  const double A = 6.5, w = 2.3;
  const double period = 2.0 * std::numbers::pi / w;
  const HysteresisRun run = SimulateHysteresis(h, A, w, 4.0 * period, period / 400.0, Tight());
  REQUIRE(run.status.ok());
  // Lemma 1 (docs/theory.md §4): |u − c v| ≤ max(|u(0) − c v(0)|, (c − B1)/α) = 2.8185.
  for (std::size_t i = 0; i < run.t.size(); ++i) {
    CHECK(std::abs(run.u[i] - h.c * run.v[i]) <= (h.c - h.B1) / h.alpha + 1e-9);
  }
  // After the first cycle the loop repeats: u(t + T) = u(t) to integration accuracy
  // (the memory of u(0) decays like e^{−2αA} per half-cycle, ≈ 2e−6 here, then vanishes).
  const std::size_t per = 400;
  for (std::size_t i = 2 * per; i + per < run.t.size(); i += 37) {
    CHECK(run.u[i + per] == Approx(run.u[i]).margin(1e-6));
  }
  // Rising through v = 0 after a full fall from −A, u = d1 ≈ −(c − B1)/α = −2.82 (Lemma 1).
  double u_at_zero_rising = 0.0;
  for (std::size_t i = 2 * per; i < 3 * per; ++i) {
    if (run.v[i] <= 0.0 && run.v[i + 1] > 0.0) u_at_zero_rising = run.u[i];
  }
  CHECK(u_at_zero_rising < -2.0);
}

TEST_CASE("Fig. 1's loop over a long horizon at rtol 1e-10 reaches its end", "[hysteresis]") {
  // The NDF, after three error-test failures at one step, dropped to order 1 but kept the old
  // differences, rescaled: their first difference carried the curvature of the longer step, so
  // the error estimate fell only like h and the step reached its minimum (1e-12 T) first. Here it
  // stopped at t = 1921.89 s of 5000 s with "step size underflow". It now restarts at order 1
  // from a fresh f(t_n, y_n), as CVODE does, and runs to the end (0.6 s, 1.1e6 steps).
  const BacklashHysteresis h{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.0};
  const HysteresisRun run = SimulateHysteresis(h, 6.5, 2.3, 5000.0, 1.0, Tight());
  CHECK(run.status.ok());
  CHECK(run.status.t_reached == 5000.0);
  REQUIRE(run.t.size() == 5001);
  // Lemma 1 to the end: the restart does not spoil the integration.
  for (std::size_t i = 0; i < run.t.size(); ++i) {
    CHECK(std::abs(run.u[i] - h.c * run.v[i]) <= (h.c - h.B1) / h.alpha + 1e-9);
  }
}
