// The paper's Examples 1 and 2 end to end: tracking, bound (34), agreement across tolerances and
// integrators, and why (21) needs its minus sign.

#include <catch2/catch.hpp>
#include <cmath>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;

namespace {
RunSummary RunExample(int example, IntegratorOptions o, ControlSign sign = ControlSign::kCorrected,
                      Trace* trace = nullptr) {
  ClosedLoopConfig c = ExampleByNumber(example);
  c.controller.sign = sign;
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.integrator = o;
  return Simulate(loop, MakeTheoremBound(loop, CertifiedD0(loop)), s, trace);
}
}  // namespace

TEST_CASE("Both examples track and respect bound (34) over 20 s", "[examples]") {
  const int example = GENERATE(1, 2);
  INFO("example " << example);
  Trace trace;
  const RunSummary s = RunExample(example, {}, ControlSign::kCorrected, &trace);
  REQUIRE(s.status.ok());
  CHECK(s.status.t_reached == 20.0);
  CHECK(s.e_norm_final < 1e-3);
  CHECK(s.bound_ratio_max < 1.0);
  // NOTES.md §7: the largest ‖e‖/B is about 0.28 (Example 1) and 0.13 (Example 2).
  CHECK(s.bound_ratio_max == Approx(example == 1 ? 0.28 : 0.13).margin(0.01));
  CHECK(s.theta_tilde_ratio_max < 1.0);  // (35)
  CHECK(s.v_bound_ratio_max <= 1.0);     // (36)
  CHECK(s.d0_empirical <= (example == 1 ? 31.5685 : 3.1) + 1e-9);  // the certified d0 holds
  REQUIRE(trace.size() == 2001);
  for (std::size_t i = 0; i < trace.size(); ++i) CHECK(trace.e_norm[i] <= trace.bound[i]);
}

TEST_CASE("theta_hat(T) agrees with 100x tighter tolerances and with the other integrators",
          "[examples][slow]") {
  const int example = GENERATE(1, 2);
  INFO("example " << example);
  const IntegratorOptions base;
  const RunSummary ref = RunExample(example, base);
  REQUIRE(ref.status.ok());

  IntegratorOptions tight = base;
  tight.rtol /= 100.0;
  tight.atol /= 100.0;
  const RunSummary t = RunExample(example, tight);
  REQUIRE(t.status.ok());
  // The acceptance criterion of the core issue: 1e-4 relative.
  CHECK(ref.theta_hat_final == Approx(t.theta_hat_final).epsilon(1e-4));

  IntegratorOptions explicit_rk = base;
  explicit_rk.method = Method::kDopri5;
  explicit_rk.max_steps = 50'000'000;
  const RunSummary e = RunExample(example, explicit_rk);
  REQUIRE(e.status.ok());
  CHECK(ref.theta_hat_final == Approx(e.theta_hat_final).epsilon(1e-4));
  CHECK(ref.e_norm_final == Approx(e.e_norm_final).epsilon(0.05));  // ‖e(T)‖ ~ 1e−4: 5% of it
}

TEST_CASE("The printed sign of (21) makes both examples diverge", "[examples]") {
  const int example = GENERATE(1, 2);
  INFO("example " << example);
  IntegratorOptions o;
  o.max_steps = 20000;  // the diverging loop stalls the solver; do not wait for 2e6 steps
  const RunSummary printed = RunExample(example, o, ControlSign::kPrinted);
  const ClosedLoop loop(ExampleByNumber(example));
  const double e0 = loop.Evaluate(0.0, loop.InitialState().data()).e_norm;
  // With v of the printed sign, V̇ gains +2ρ|s|θ̂f instead of losing it: ‖e‖ grows away from
  // its initial value and the simulation cannot reach 20 s.
  CHECK_FALSE(printed.status.ok());
  CHECK(printed.e_norm_final > 1.5 * e0);
  const RunSummary corrected = RunExample(example, o);
  CHECK(corrected.status.ok());
  CHECK(corrected.e_norm_final < 1e-3);
}

TEST_CASE("A long run stays finite and says when (21) becomes a switching law", "[examples]") {
  ClosedLoopConfig c = Example2();
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.horizon = 200.0;  // ε = 100 e^{−0.2 t} falls below the resolution of s near t ≈ 190 s
  s.output_dt = 0.5;
  s.integrator.max_steps = 200000;
  const RunSummary r = Simulate(loop, MakeTheoremBound(loop, CertifiedD0(loop)), s);
  // Whatever the solver manages, the summary is finite and the status honest.
  CHECK(std::isfinite(r.theta_hat_final));
  CHECK(std::isfinite(r.e_norm_final));
  if (r.status.t_reached > 195.0) {
    REQUIRE(std::isfinite(r.t_switching));
    CHECK(r.t_switching > 150.0);
    CHECK(r.t_switching < 200.0);
  }
}
