// The paper's Examples 1 and 2 end to end: tracking, bound (34), agreement across tolerances and
// integrators, and why (21) needs its minus sign.

#include <catch2/catch.hpp>
#include <cmath>
#include <memory>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "core/expression.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;

namespace {
RunSummary RunExample(int example, IntegratorOptions o, ControlSign sign = ControlSign::kMinus,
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
  const RunSummary s = RunExample(example, {}, ControlSign::kMinus, &trace);
  REQUIRE(s.status.ok());
  CHECK(s.status.t_reached == 20.0);
  CHECK(s.e_norm_final < 1e-3);
  const ClosedLoop loop(ExampleByNumber(example));
  const TheoremBound b = MakeTheoremBound(loop, CertifiedD0(loop));
  const double ratio = s.trajectory.e_scaled.value / b.ErrorBound(0.0);
  // The largest ‖e‖/B over the trajectory: 0.2799 (Example 1) and 0.1346 (Example 2), both at
  // t ≈ 0.1 s; on a 0.05 s grid Example 1 read 0.2740.
  CHECK(ratio == Approx(example == 1 ? 0.27986 : 0.13464).epsilon(1e-4));
  CHECK(s.trajectory.v_ratio.value <= 1.0);  // (36); Example 1 peaks at 0.864 near t = 0
  // The certified d0 holds along the whole trajectory (Lemma 1 and Lemma 2).
  CHECK(s.d0_empirical() <= CertifiedD0(loop));
  CHECK(s.trajectory.broken == InvariantBreak::kNone);
  REQUIRE(trace.size() == 2001);
  for (std::size_t i = 0; i < trace.size(); ++i) CHECK(trace.e_norm[i] <= trace.bound[i]);
}

TEST_CASE("Both examples with their regressors written as expressions are the examples", "[examples][expression]") {
  // The programs round as the built-in formulas do: θ̂(20), every sup and the step count are the
  // same, bit for bit (acceptance: 1e-12). With x_d = "12.5*sin(2.3*t)" too, Example 1 differs by
  // 4e-6 (its Taylor derivatives differ from the closed form's in the last bits, and the step
  // control of Example 1 amplifies that to its integration error); Example 2 stays identical.
  const int example = GENERATE(1, 2);
  ClosedLoopConfig written = ExampleByNumber(example);
  ExpressionSymbols symbols;
  symbols.states = written.plant.order;
  const std::vector<std::string> texts = example == 1
      ? std::vector<std::string>{"sigmoid(x1)"}
      : std::vector<std::string>{"sigmoid(x1)", "(x2^2 + 2*x1)*sin(x2)", "0.5*x1*sin(3*t)"};
  written.plant.regressors.clear();
  for (const std::string& text : texts) {
    Regressor y;
    y.kind = RegressorKind::kExpression;
    y.expression = std::make_shared<const Expression>(Expression::Parse(text, symbols));
    written.plant.regressors.push_back(y);
  }
  const ClosedLoop a(written), b(ExampleByNumber(example));
  const SimulationOptions o;
  const RunSummary ra = Simulate(a, MakeTheoremBound(a, CertifiedD0(a, o.horizon)), o);
  const RunSummary rb = Simulate(b, MakeTheoremBound(b, CertifiedD0(b, o.horizon)), o);
  REQUIRE(ra.status.ok());
  CHECK(ra.theta_hat_final == rb.theta_hat_final);
  CHECK(ra.trajectory.e_scaled.value == rb.trajectory.e_scaled.value);
  CHECK(ra.trajectory.e_scaled_after_transient.value == rb.trajectory.e_scaled_after_transient.value);
  CHECK(ra.trajectory.v_ratio.value == rb.trajectory.v_ratio.value);
  CHECK(ra.trajectory.d0.value == rb.trajectory.d0.value);
  CHECK(ra.stats.steps == rb.stats.steps);
}

TEST_CASE("An expression that is not finite ends the run with a status", "[examples][expression]") {
  // sqrt(x1) with x1(0) = -2.5, and log(x1 + 2.6) once x1 falls below -2.6: NaN in the
  // right-hand side is a run status, never a crash or an exception.
  for (const char* text : {"sqrt(x1)", "log(x1 + 2.6)"}) {
    INFO(text);
    ClosedLoopConfig c = Example2();
    ExpressionSymbols symbols;
    symbols.states = 2;
    c.plant.regressors[0].kind = RegressorKind::kExpression;
    c.plant.regressors[0].expression = std::make_shared<const Expression>(Expression::Parse(text, symbols));
    const ClosedLoop loop(c);
    RunSummary s;
    REQUIRE_NOTHROW(s = Simulate(loop, MakeTheoremBound(loop, CertifiedD0(loop, 20.0)), SimulationOptions{}));
    CHECK(!s.status.ok());
    CHECK(!s.status.message.empty());
  }
}

TEST_CASE("The sups do not depend on the output grid", "[examples]") {
  // Acceptance of the verdict issue: Example 1's max ratio with output_dt 0.05 within 0.2% of
  // the value on a 0.001 s grid. Every accepted step and every located interior maximum is
  // counted whatever the grid, so the values agree to the rounding of the refinement.
  const int example = GENERATE(1, 2);
  const ClosedLoop loop(ExampleByNumber(example));
  const TheoremBound b = MakeTheoremBound(loop, CertifiedD0(loop));
  SimulationOptions coarse, fine;
  coarse.output_dt = 0.05;
  fine.output_dt = 0.001;
  const RunSummary c = Simulate(loop, b, coarse), f = Simulate(loop, b, fine);
  CHECK(c.stats.steps == f.stats.steps);  // one-step mode: the steps ignore the output grid
  CHECK(c.trajectory.e_scaled.value == Approx(f.trajectory.e_scaled.value).epsilon(1e-9));
  CHECK(c.trajectory.e_scaled_after_transient.value ==
        Approx(f.trajectory.e_scaled_after_transient.value).epsilon(1e-9));
  // The control's quantities are evaluated at the steps only, never at the output times: the
  // same, bit for bit, whatever the grid (and so is the control effort over the steps).
  CHECK(c.trajectory.v_ratio.value == f.trajectory.v_ratio.value);
  CHECK(c.trajectory.d0.value == f.trajectory.d0.value);
  CHECK(c.trajectory.v_abs.value == f.trajectory.v_abs.value);
  CHECK(c.trajectory.u_abs.value == f.trajectory.u_abs.value);
  CHECK(c.v2_integral == f.v2_integral);
}

TEST_CASE("The control effort over the steps agrees with a fine grid's trapezoid", "[examples]") {
  // ∫ v² dt is taken over the accepted steps (StepSquareIntegral). A trace on a 1e-4 s
  // grid gives the trapezoid rule's value to O(1e-8 |d²(v²)/dt²|), far below the tolerance:
  // 1e-4 relative (measured 1.4e-6 on Example 1 and 4.7e-7 on Example 2; the 0.01 s output
  // grid's trapezoid, used before, is coarser than the steps of either example).
  const int example = GENERATE(1, 2);
  const ClosedLoop loop(ExampleByNumber(example));
  const TheoremBound b = MakeTheoremBound(loop, CertifiedD0(loop));
  SimulationOptions fine;
  fine.output_dt = 1e-4;
  Trace trace;
  const RunSummary s = Simulate(loop, b, fine, &trace);
  REQUIRE(s.status.ok());
  double trapezoid = 0.0;
  for (std::size_t i = 1; i < trace.size(); ++i) {
    trapezoid += 0.5 * (trace.t[i] - trace.t[i - 1]) * (trace.v[i] * trace.v[i] + trace.v[i - 1] * trace.v[i - 1]);
  }
  CHECK(s.v2_integral == Approx(trapezoid).epsilon(1e-4));
}

TEST_CASE("Lemma 1's band holds along Example 1 at the default tolerances", "[examples]") {
  // The loop integrates w = u − c v (ClosedLoop), so the band is a property of the integrated
  // variable: |w| ≤ (c − B1)/α = 2.8185 to within BDF's overshoot at the band's edge. That
  // overshoot depends on the step sequence: 3.9e-6 of the band here (3.9 rtol), at most 44 rtol
  // over the 10 000 samples of the Example 1 study (docs/theory.md, section 10), which is the
  // bound asserted; the invariant's tolerance, kInvariantFactor (rtol · band + atol), is 1e-4 of it.
  const ClosedLoop loop(Example1());
  const RunSummary s = RunExample(1, {});
  CHECK(s.trajectory.deviation_band == Approx(2.8185).epsilon(1e-12));
  CHECK(s.trajectory.deviation_max <= 2.8185 * (1.0 + 44e-6));
  CHECK(s.trajectory.deviation_max >= 2.8185 * (1.0 - 1e-6));  // it reaches the band's edge
  CHECK(s.trajectory.theta_hat_drop_max <= 100.0 * (1e-6 * 7.0 + 1e-9));
}

TEST_CASE("The loop is integrated in the error coordinates", "[examples]") {
  const ClosedLoop loop(Example1());
  const Eigen::VectorXd z0 = loop.InitialState();
  CHECK(z0[0] == 1.05);  // e(0) = x(0) − x_d(0) = 1.05 − 12.5 sin 0
  const LoopSignals sig = loop.Evaluate(0.0, z0.data());
  CHECK(sig.X[0] == 1.05);
  CHECK(sig.e[0] == z0[0]);
  CHECK(sig.u == 0.0);  // u(0) = c v(0) + w(0) = u0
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
  const RunSummary minus = RunExample(example, o);
  CHECK(minus.status.ok());
  CHECK(minus.e_norm_final < 1e-3);
}

TEST_CASE("A long run stays finite and says when (21) becomes a switching law", "[examples]") {
  ClosedLoopConfig c = Example2();
  const ClosedLoop loop(c);
  SimulationOptions s;
  s.horizon = 200.0;  // ε = 100 e^{−0.2 t} falls below the resolution of s within the horizon
  s.output_dt = 0.5;
  s.integrator.max_steps = 200000;
  const RunSummary r = Simulate(loop, MakeTheoremBound(loop, CertifiedD0(loop)), s);
  // Whatever the solver manages, the summary is finite and the status honest.
  CHECK(std::isfinite(r.theta_hat_final));
  CHECK(std::isfinite(r.e_norm_final));
  if (r.status.t_reached > 195.0) {
    REQUIRE(std::isfinite(r.t_switching));
    // Once e is far below atol/rtol the resolution of s is ‖PB‖ sqrt(n) atol, so ε = l e^{−2σ2 t}
    // crosses it at t* = log(l / (‖PB‖ sqrt(n) atol)) / (2σ2) (≈ 116 s): at the first output
    // time after t*, or earlier by the rtol |e| part of the allowance (negligible there: |e| is
    // below 1e-6 after 100 s, 1e-12 of the allowance).
    const double t_star = std::log(c.controller.l / (loop.controller().PB().norm() *
                                                     std::sqrt(2.0) * s.integrator.atol)) /
                          (2.0 * c.controller.sigma2);
    CHECK(r.t_switching >= t_star - 1.0);
    CHECK(r.t_switching <= t_star + s.output_dt);
  }
}

TEST_CASE("One step's integral of v squared is exact for a cubic v and never negative", "[examples]") {
  // v(t) = 1 + 2t − 3t² + 0.5t³ on [0.2, 0.5]: ∫ v² dt in closed form, the polynomial's square
  // integrated term by term. Exact but for rounding: 1e-13 relative.
  const auto v = [](double t) { return 1.0 + 2.0 * t - 3.0 * t * t + 0.5 * t * t * t; };
  const auto dv = [](double t) { return 2.0 - 6.0 * t + 1.5 * t * t; };
  const double c[4] = {1.0, 2.0, -3.0, 0.5};
  double exact = 0.0;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      const int p = i + j + 1;
      exact += c[i] * c[j] * (std::pow(0.5, p) - std::pow(0.2, p)) / p;
    }
  }
  CHECK(StepSquareIntegral(0.3, Dual(v(0.2), dv(0.2)), Dual(v(0.5), dv(0.5))) == Approx(exact).epsilon(1e-13));
  // v through zero with its slope (a straight line, h |v̇| = 2 max |v|): h/3 of v(a)², the exact value.
  CHECK(StepSquareIntegral(0.1, Dual(1.0, -20.0), Dual(-1.0, -20.0)) == Approx(0.1 / 3.0).epsilon(1e-14));
  // Slopes far beyond what the step's values allow, and slopes that are not finite: the trapezoid.
  CHECK(StepSquareIntegral(0.1, Dual(2.0, 1e9), Dual(1.0, -3e9)) == 0.5 * 0.1 * (4.0 + 1.0));
  CHECK(StepSquareIntegral(0.1, Dual(2.0, kNaN), Dual(1.0, 0.0)) == 0.5 * 0.1 * (4.0 + 1.0));
  // Never negative, whatever the ends. The trapezoid with its end-slope correction h²/6 (v v̇(a) −
  // v v̇(b)), used before, gave 0.25 + 0.01/6 (2·(−160) − (−1)·160) = −0.0167 at slopes −160, 160.
  for (double sa : {-160.0, -80.0, -1.0, 0.0, 1.0, 80.0, 160.0}) {
    for (double sb : {-160.0, -80.0, -1.0, 0.0, 1.0, 80.0, 160.0}) {
      INFO("slopes " << sa << ", " << sb);
      CHECK(StepSquareIntegral(0.1, Dual(2.0, sa), Dual(-1.0, sb)) >= 0.0);
    }
  }
}

TEST_CASE("The control effort is not negative where the boundary layer is thinner than the steps",
          "[examples]") {
  // The corner of studies/example2_design_box.toml that its falsification finds (σ1 = 0.005,
  // σ2 = 0.5, l = 10, γ = 16, b = m = 0.5, the largest initial error; the rest at the box's
  // medians): ε(20 s) = 10 e^{−20} = 2e-8, and dv/dt at a step's end measures how far the state
  // is off the layer. With CVODE at rtol 1e-6 the trapezoid with its end-slope correction gave
  // ∫ v² dt = −8.0e12. Any ∫ v² dt lies in [0, T sup|v|²]; and the value agrees with the NDF at
  // rtol 1e-8 (measured: 9 536 against 9 467, 0.7%; CVODE at 1e-8 9 574): within 5%.
  ClosedLoopConfig c = Example2();
  c.controller.sigma1 = 0.005;
  c.controller.sigma2 = 0.5;
  c.controller.l = 10.0;
  c.controller.gamma = 16.0;
  c.controller.theta_hat0 = 1.0;
  c.plant.b = 0.5;
  c.actuator.dead_zone.m = 0.5;
  c.x0 << -3.75, 5.25;
  const ClosedLoop loop(c);
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
  SimulationOptions s;
  s.output_dt = 0.05;
  s.integrator.method = Method::kCvode;
  const RunSummary a = Simulate(loop, bound, s);
  REQUIRE(a.status.ok());
  CHECK(a.v2_integral >= 0.0);
  CHECK(a.v2_integral <= 20.0 * a.trajectory.v_abs.value * a.trajectory.v_abs.value);
  s.integrator.method = Method::kNdf;
  s.integrator.rtol = 1e-8;
  s.integrator.atol = 1e-11;
  const RunSummary b = Simulate(loop, bound, s);
  REQUIRE(b.status.ok());
  CHECK(a.v2_integral == Approx(b.v2_integral).epsilon(0.05));
}
