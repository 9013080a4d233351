// The loop with an implementation (sim/sampled.hpp): a digital controller with zero-order hold,
// delay, saturation, rate limit, actuator lag. What must hold whatever the effects do: the limits
// of vanishing effects, exact equalities, and the step budget.

#include <catch2/catch.hpp>
#include <cmath>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/sampled.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;

namespace {
RunSummary Run(const ClosedLoopConfig& c, double horizon, SampledLog* log = nullptr, Trace* trace = nullptr) {
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.horizon = horizon;
  s.integrator.max_steps = 20'000'000;
  s.integrator.max_rhs_evals = 200'000'000;
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
  if (!c.implementation.Active()) return Simulate(loop, bound, s, trace);
  return SimulateSampled(loop, bound, s, trace, log);
}

ClosedLoopConfig Sampled(int example, double period) {
  ClosedLoopConfig c = ExampleByNumber(example);
  c.implementation.sample_period = period;
  return c;
}

// Every number a summary reports, bit for bit.
void RequireSame(const RunSummary& a, const RunSummary& b) {
  REQUIRE(a.status.code == b.status.code);
  REQUIRE(a.theta_hat_final == b.theta_hat_final);
  REQUIRE(a.e_norm_final == b.e_norm_final);
  REQUIRE(a.trajectory.e_scaled.value == b.trajectory.e_scaled.value);
  REQUIRE(a.trajectory.e_norm_after_transient.value == b.trajectory.e_norm_after_transient.value);
  REQUIRE(a.trajectory.v_abs.value == b.trajectory.v_abs.value);
  REQUIRE(a.trajectory.u_abs.value == b.trajectory.u_abs.value);
  REQUIRE(a.stats.steps == b.stats.steps);
  REQUIRE(a.grid_e_norm == b.grid_e_norm);
}
}  // namespace

TEST_CASE("A vanishing sample period converges to the continuous loop", "[sampled]") {
  // First order in T (forward Euler for θ̂, the hold for v) while the discrete loop is stable:
  // Example 2 over 2 s, the difference of θ̂ shrinks about tenfold per decade of T.
  const double continuous = Run(ExampleByNumber(2), 2.0).theta_hat_final;
  const double d3 = std::abs(Run(Sampled(2, 1e-3), 2.0).theta_hat_final - continuous);
  const double d4 = std::abs(Run(Sampled(2, 1e-4), 2.0).theta_hat_final - continuous);
  CHECK(d3 > 1e-4);
  CHECK(d3 / d4 > 5.0);
  CHECK(d3 / d4 < 20.0);
  // Over the paper's 20 s the gain of (21) grows as e^{2 sigma2 t}/l; at T = 2e-5 s the sampled
  // loop is within 1e-4 of the continuous one in θ̂(20) (at 1e-4 s it diverges near t = 19 s:
  // docs/theory.md §15).
  const RunSummary c20 = Run(ExampleByNumber(2), 20.0);
  const RunSummary s20 = Run(Sampled(2, 2e-5), 20.0);
  REQUIRE(s20.status.ok());
  CHECK(std::abs(s20.theta_hat_final - c20.theta_hat_final) < 1e-4);
  CHECK(std::abs(s20.e_norm_final - c20.e_norm_final) < 1e-3 * c20.e_norm_final);
  const RunSummary fast = Run(Sampled(2, 1e-4), 20.0);
  CHECK(fast.e_norm_final > fast.e_norm_initial);  // diverged
}

TEST_CASE("A delay of one sample period is the hold shifted by one sample", "[sampled]") {
  ClosedLoopConfig c = Sampled(2, 1e-3);
  c.implementation.input_delay = 1e-3;
  SampledLog log;
  const RunSummary delayed = Run(c, 2.0, &log);
  REQUIRE(delayed.status.ok());
  REQUIRE(log.computed.size() == 2001);
  // The last one computed arrives after the horizon (or, rounded, at it).
  REQUIRE(log.applied.size() >= 1999);
  REQUIRE(log.applied.size() <= 2000);
  for (std::size_t k = 0; k < log.applied.size(); ++k) {
    REQUIRE(log.applied[k].v == log.computed[k].v);
    REQUIRE(log.applied[k].t == log.computed[k].t + 1e-3);
  }
  // Without a delay each value is applied when it is computed.
  SampledLog now;
  Run(Sampled(2, 1e-3), 2.0, &now);
  REQUIRE(now.applied.size() == now.computed.size());
  for (std::size_t k = 0; k < now.applied.size(); ++k) REQUIRE(now.applied[k].t == now.computed[k].t);
  // And the delay is continuous in τ: a change of 1e-12 relative moves θ̂ by about as little.
  ClosedLoopConfig d = c;
  d.implementation.input_delay = 1e-3 * (1.0 + 1e-12);
  CHECK(Run(d, 2.0).theta_hat_final == Approx(delayed.theta_hat_final).epsilon(1e-9));
}

TEST_CASE("Limits above what the loop reaches change nothing, bit for bit", "[sampled]") {
  const int example = GENERATE(1, 2);
  INFO("example " << example);
  const ClosedLoopConfig base = Sampled(example, 1e-3);
  const RunSummary free = Run(base, 5.0);
  REQUIRE(free.status.ok());
  ClosedLoopConfig sat = base;
  sat.implementation.saturation = 2.0 * free.trajectory.v_abs.value;
  RequireSame(Run(sat, 5.0), free);
  ClosedLoopConfig rate = base;
  rate.implementation.rate_limit = 1e12;  // |Δv| per sample far above any the loop takes
  RequireSame(Run(rate, 5.0), free);
  ClosedLoopConfig quiet = base;
  quiet.implementation.noise_rms = 0.0;
  quiet.implementation.noise = {{Sinusoid{0.0, 10.0, 0.3}}, {Sinusoid{0.0, 20.0, 0.1}}};
  RequireSame(Run(quiet, 5.0), free);
  // A saturation below what the loop asks for does change it.
  ClosedLoopConfig low = base;
  low.implementation.saturation = 0.5 * free.trajectory.v_abs.value;
  const RunSummary limited = Run(low, 5.0);
  CHECK(limited.trajectory.v_abs.value <= low.implementation.saturation);
  CHECK(limited.theta_hat_final != free.theta_hat_final);
}

TEST_CASE("A vanishing actuator lag converges to no lag", "[sampled]") {
  // Example 2 (dead zone) at T = 1e-3 s: θ̂ approaches the lag-free run in first order of τ_a.
  // (Example 1 at this T is chaotic: a change of 1e-9 in x(0) moves θ̂(0.5 s) by 1e-2, so no
  // limit can be seen there; docs/theory.md §15.)
  const RunSummary none = Run(Sampled(2, 1e-3), 0.5);
  ClosedLoopConfig c = Sampled(2, 1e-3);
  double previous = 0.0;
  for (double lag : {1e-5, 1e-6, 1e-7}) {
    c.implementation.actuator_lag = lag;
    const RunSummary r = Run(c, 0.5);
    REQUIRE(r.status.ok());
    const double d = std::abs(r.theta_hat_final - none.theta_hat_final);
    INFO("lag " << lag << ": |delta theta_hat| " << d);
    CHECK(d < 10.0 * lag);
    if (previous > 0.0) CHECK(d < 0.3 * previous);
    previous = d;
  }
  c.implementation.actuator_lag = 0.05;  // a real lag changes the loop
  CHECK(std::abs(Run(c, 0.5).e_norm_final - none.e_norm_final) > 1e-3 * none.e_norm_final);
}

TEST_CASE("Measurement noise moves the loop; the applied value follows the hold", "[sampled]") {
  ClosedLoopConfig c = Sampled(2, 1e-3);
  c.implementation.noise_rms = 0.05;
  c.implementation.noise = {{Sinusoid{0.05, 50.0, 0.3}}, {Sinusoid{0.05, 70.0, 1.1}}};
  const RunSummary noisy = Run(c, 0.5);
  const RunSummary clean = Run(Sampled(2, 1e-3), 0.5);
  CHECK(noisy.theta_hat_final != clean.theta_hat_final);
  // The trace's v is piecewise constant: on a grid of the sample period it changes at most once
  // per sample.
  Trace trace;
  SampledLog log;
  Run(Sampled(2, 1e-2), 0.5, &log, &trace);
  REQUIRE(trace.t.size() == 51);
  for (std::size_t j = 0; j + 1 < trace.t.size(); ++j) {
    CHECK(trace.v[j] == log.applied[j].v);
  }
}

TEST_CASE("The step budget and divergence end a sampled run with their status", "[sampled]") {
  const ClosedLoopConfig c = Sampled(2, 1e-3);
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.horizon = 20.0;
  s.integrator.max_steps = 5000;
  const RunSummary budget = SimulateSampled(loop, MakeTheoremBound(loop, CertifiedD0(loop)), s);
  CHECK(budget.status.code == SimStatusCode::kMaxStepsExceeded);
  CHECK(budget.status.t_reached < 20.0);
  // T = 0.05 s: the discrete loop diverges within the horizon.
  const RunSummary far = Run(Sampled(2, 5e-2), 20.0);
  CHECK_FALSE(far.status.ok());
  CHECK(far.e_norm_final > far.e_norm_initial);
}

TEST_CASE("A confirmation run integrates the plant side with another method", "[sampled]") {
  // The confirmation method (cvode, ConfirmationOptions) makes SimulateSampled use Fehlberg 7(8)
  // instead of Dormand-Prince 5(4): the same sampled loop from an independent integration.
  CHECK(SampledMethod(Method::kNdf) == "dopri5");
  CHECK(SampledMethod(Method::kDopri5) == "dopri5");
  CHECK(SampledMethod(Method::kCvode) == "rkf78");
  ClosedLoopConfig c = Sampled(2, 1e-3);
  c.implementation.input_delay = 5e-4;
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.horizon = 2.0;
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
  const RunSummary a = SimulateSampled(loop, bound, s);
  const RunSummary b = SimulateSampled(loop, bound, ConfirmationOptions(s));
  REQUIRE(a.status.ok());
  REQUIRE(b.status.ok());
  CHECK(a.stats.rhs_evals != b.stats.rhs_evals);  // another method did run
  // The sampled controller is the same computation in both; they differ by the plant-side error
  // alone, and between two samples 1 ms apart the plant with v held is smooth and both pairs
  // resolve it to round-off: measured 3.8e-16 relative in theta_hat(2) and 1.1e-14 in ||e(2)||
  // (28 006 against 52 013 right-hand sides). The test allows 1e-9, far below the first run's
  // rtol 1e-6: a wrong hold, delay or jump in either would show at the size of its effect.
  CHECK(std::abs(a.theta_hat_final - b.theta_hat_final) < 1e-9 * b.theta_hat_final);
  CHECK(std::abs(a.e_norm_final - b.e_norm_final) < 1e-9 * b.e_norm_final);
}

TEST_CASE("An implementation is validated field by field", "[sampled]") {
  ClosedLoopConfig c = ExampleByNumber(2);
  c.implementation.input_delay = 1e-3;  // without a sample period
  CHECK_THROWS_WITH(c.Validate(), Catch::Matchers::Contains("implementation.sample_period"));
  c.implementation.sample_period = 1e-3;
  CHECK_NOTHROW(c.Validate());
  c.implementation.saturation = 0.0;
  CHECK_THROWS_WITH(c.Validate(), Catch::Matchers::Contains("implementation.saturation"));
  c.implementation.saturation = 10.0;
  c.implementation.actuator_lag = -1.0;
  CHECK_THROWS_WITH(c.Validate(), Catch::Matchers::Contains("implementation.actuator_lag"));
  c.implementation.actuator_lag = 0.0;
  c.implementation.sample_period = std::nan("");
  CHECK_THROWS_WITH(c.Validate(), Catch::Matchers::Contains("implementation.sample_period"));
}

TEST_CASE("The minimum step of a sampled run is set by its time, not by its horizon", "[sampled]") {
  // A lag of 1 ns makes Dormand–Prince step by about 3 ns. With the floor 1e-12 max(1, horizon)
  // of before 2026-12-21, a horizon of 2e4 s made the floor 2e-8 s: the run ended at t = 0 with
  // step_size_underflow, while over 20 s it ran on to its step budget.
  ClosedLoopConfig c = Sampled(2, 1e-3);
  c.implementation.actuator_lag = 1e-9;
  const ClosedLoop loop(c);
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
  const auto run = [&](double horizon) {
    SimulationOptions s;
    s.horizon = horizon;
    s.output_dt = 0.5;  // the same stop points for both horizons
    s.integrator.max_steps = 20000;
    return SimulateSampled(loop, bound, s);
  };
  const RunSummary short_run = run(20.0), long_run = run(2e4);
  CHECK(short_run.status.code == SimStatusCode::kMaxStepsExceeded);
  CHECK(long_run.status.code == SimStatusCode::kMaxStepsExceeded);
  CHECK(long_run.status.t_reached == short_run.status.t_reached);
  CHECK(long_run.stats.steps == short_run.stats.steps);
  CHECK(long_run.e_norm_final == short_run.e_norm_final);
}
