// Study files: the shipped ones parse, and every kind of bad input is named precisely.

#include <algorithm>
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "core/validate.hpp"
#include "io/study_file.hpp"
#include "sim/simulate.hpp"
#include "study/study.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
const std::string kMinimal = R"([study]
samples = 10
seed = 1

[plant]
example = 2
)";

std::string With(const std::string& extra) { return kMinimal + extra; }

// A complete general plant: Example 2 written out key by key. The line numbers the checks below
// expect are those of this text (regressors on lines 8-10, [actuator] 15, [controller] 21).
const std::string kGeneral = R"([study]
samples = 2
seed = 1

[plant]
order = 2
regressors = [
  { kind = "sigmoid", i = 1 },
  { kind = "quadratic_sine", i = 1, j = 2 },
  { kind = "state_sin_time", i = 1, gain = 0.5, omega = 3 },
]
a = [-1, 1, 1]
b = 1

[actuator]
kind = "deadzone"
m = 1
b_r = 0.5
b_l = -0.6

[controller]
sigma1 = 0.01
sigma2 = 0.1
gamma = 4
l = 100
k = [-1, -1.1]
Q = [[6, 3], [3, 6]]
h_i = [1, 1, 1]
h = 1
theta_hat0 = 0

[initial]
x0 = [-2.5, 3.5]

[reference]
amplitude = 2.5
omega = 1

[disturbance]
kind = "none"
)";

// kGeneral with the first `from` replaced by `to` (which must be there, or the case tests nothing).
std::string General(const std::string& from, const std::string& to) {
  std::string text = kGeneral;
  const std::size_t at = text.find(from);
  REQUIRE(at != std::string::npos);
  return text.replace(at, from.size(), to);
}

StudySpec Parse(const std::string& text) { return io::ParseStudy(text, "bad.toml"); }
ClosedLoopConfig Nominal(const std::string& text) { return NominalConfig(Parse(text), nullptr); }

void Rejects(const std::string& text, const std::string& a, const std::string& b = "") {
  INFO(text);
  try {
    io::ParseStudy(text, "bad.toml");
    FAIL("accepted");
  } catch (const InvalidInput& e) {
    const std::string m = e.what();
    CHECK_THAT(m, Contains("bad.toml"));
    CHECK_THAT(m, Contains(a));
    if (!b.empty()) CHECK_THAT(m, Contains(b));
  }
}
}  // namespace

TEST_CASE("Every shipped study parses", "[study_file]") {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(TRACKBOUND_STUDIES_DIR)) {
    if (entry.path().extension() != ".toml") continue;
    INFO(entry.path());
    const StudySpec spec = io::LoadStudyFile(entry.path().string());
    CHECK(spec.samples >= 1);
    ++count;
  }
  CHECK(count >= 5);
}

TEST_CASE("The paper's Example 2 study has the documented uncertain parameters", "[study_file]") {
  const StudySpec spec =
      io::LoadStudyFile(std::string(TRACKBOUND_STUDIES_DIR) + "/example2_uncertain.toml");
  CHECK(spec.samples == 10000);
  CHECK(spec.design == DesignKind::kSobol);
  const std::vector<std::string> names = ParameterNames(spec);
  for (const char* n : {"a1", "a2", "a3", "b", "m", "b_r", "b_l", "theta_hat0", "x0_1", "x0_2",
                        "reference_amplitude_1", "reference_omega_1"}) {
    CHECK(std::find(names.begin(), names.end(), n) != names.end());
  }
  // The nominal point is the paper's Example 2 (medians of ±50% ranges).
  std::vector<double> v;
  const ClosedLoopConfig nominal = NominalConfig(spec, &v);
  CHECK(nominal.plant.b == Approx(1.0));
  CHECK(nominal.actuator.dead_zone.b_r == Approx(0.5));
  CHECK(nominal.actuator.dead_zone.b_l == Approx(-0.6));
  CHECK(nominal.reference.terms.at(0).amplitude == Approx(2.5));
}

TEST_CASE("Bad study files are rejected with file, key, line and constraint", "[study_file]") {
  Rejects("[study]\nsamples = = 3\n", "bad.toml:2", "syntax error");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nslope = 1\n"), "bad.toml:9", "actuator.slope");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = \"one\"\n"), "actuator.m", "expected a number");
  Rejects("[study]\nsamples = 0\nseed = 1\n[plant]\nexample = 2\n", "study.samples", "1 <= samples <= 100000000");
  Rejects("[study]\nsamples = 2.5\nseed = 1\n[plant]\nexample = 2\n", "study.samples", "integer");
  Rejects(With("[controller]\nsigma2 = 0.005\n"), "sigma2", "sigma2 > sigma1");
  Rejects(With("[plant.x]\n"), "plant.x", "unknown key");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { uniform = [1.5, 0.5] }\n"), "actuator.m", "lo < hi");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { uniform = [1.0, 1.0] }\n"), "actuator.m", "lo < hi");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { gamma = [1.0, 1.0] }\n"), "unknown distribution");
  Rejects(With("[simulation]\nrtol = -1e-6\n"), "rtol", "rtol > 0");
  Rejects(With("[simulation]\nnewton_coefficient = 0\n"), "newton_coefficient", "0 < newton_coefficient <= 1");
  Rejects(With("[simulation]\nnewton_coefficient = 1.5\n"), "newton_coefficient", "0 < newton_coefficient <= 1");
  Rejects("[study]\nsamples = 5\nseed = 1\n[plant]\nexample = 3\n", "plant.example", "1 and 2");
  Rejects(With("[actuator]\nkind = \"backlash\"\n"), "actuator.kind", "hysteresis, deadzone, none");
  Rejects(With("[controller]\nk = [1.0, -1.1]\n"), "Hurwitz");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nalpha = 1\n"), "actuator.alpha", "does not apply");
  Rejects(With("[initial]\nx0 = [1.0]\n"), "initial.x0", "n = 2");
  Rejects("[plant]\nexample = 2\n", "[study]", "missing");
  Rejects(With("[disturbance]\nkind = \"wind\"\n"), "disturbance.kind");
  Rejects(With("[study2]\n"), "study2", "unknown key");
  // A study file over 1 MiB (300 MB of comments was read, parsed and stored in every results file).
  const std::string padded = With(std::string(io::kMaxStudyBytes, '#') + "\n");
  Rejects(padded, "bad.toml: the study file is " + std::to_string(padded.size()) + " bytes",
          "at most 1048576 bytes (1 MiB)");
  CHECK_NOTHROW(io::ParseStudy(With("#" + std::string(io::kMaxStudyBytes - kMinimal.size() - 2, 'x') + "\n"), "ok.toml"));
  const std::string path = (std::filesystem::temp_directory_path() / "trackbound_big_study.toml").string();
  {
    std::ofstream out(path);
    out << padded;
  }
  CHECK_THROWS_WITH(io::LoadStudyFile(path), Contains("the study file is " + std::to_string(padded.size()) + " bytes"));
  std::filesystem::remove(path);
}

TEST_CASE("A general plant written out in full is Example 2", "[study_file]") {
  const ClosedLoopConfig c = Nominal(kGeneral);
  const ClosedLoopConfig e = Example2();
  REQUIRE(c.plant.regressors.size() == 3);
  for (std::size_t k = 0; k < 3; ++k) {
    CHECK(c.plant.regressors[k].Describe() == e.plant.regressors[k].Describe());
    CHECK(c.plant.a[k] == e.plant.a[k]);
  }
  CHECK(c.actuator.dead_zone.b_l == e.actuator.dead_zone.b_l);
  CHECK(c.controller.Q == e.controller.Q);
  CHECK(c.x0 == e.x0);
}

// Example 2 with its regressors written as expressions (lines 8-10 as in kGeneral).
std::string Expressions() {
  std::string text = General("  { kind = \"sigmoid\", i = 1 },\n", "  \"sigmoid(x1)\",\n");
  const auto swap = [&](const std::string& from, const std::string& to) {
    const std::size_t at = text.find(from);
    REQUIRE(at != std::string::npos);
    text.replace(at, from.size(), to);
  };
  swap("{ kind = \"quadratic_sine\", i = 1, j = 2 }", "\"(x2^2 + 2*x1)*sin(x2)\"");
  swap("{ kind = \"state_sin_time\", i = 1, gain = 0.5, omega = 3 }", "\"0.5*x1*sin(3*t)\"");
  return text;
}

TEST_CASE("Regressors written as expressions are Example 2", "[study_file][expression]") {
  const ClosedLoopConfig c = Nominal(Expressions());
  REQUIRE(c.plant.regressors.size() == 3);
  CHECK(c.plant.regressors[0].kind == RegressorKind::kExpression);
  CHECK(c.plant.regressors[1].Describe() == "(x2^2 + 2*x1)*sin(x2)");
  // The same closed loop: θ̂(20) and every sup agree with the built-in regressors to 1e-12
  // (the programs round as the built-in formulas do; measured: bit for bit).
  const ClosedLoop a(c), b(Example2());
  const SimulationOptions o;
  const RunSummary ra = Simulate(a, MakeTheoremBound(a, CertifiedD0(a)), o);
  const RunSummary rb = Simulate(b, MakeTheoremBound(b, CertifiedD0(b)), o);
  REQUIRE(ra.status.ok());
  CHECK(ra.theta_hat_final == Approx(rb.theta_hat_final).epsilon(1e-12));
  CHECK(ra.trajectory.e_scaled.value == Approx(rb.trajectory.e_scaled.value).epsilon(1e-12));
  CHECK(ra.trajectory.v_abs.value == Approx(rb.trajectory.v_abs.value).epsilon(1e-12));
  CHECK(ra.trajectory.v_ratio.value == Approx(rb.trajectory.v_ratio.value).epsilon(1e-12));
  CHECK(ra.trajectory.d0.value == Approx(rb.trajectory.d0.value).epsilon(1e-12));
  CHECK(ra.stats.steps == rb.stats.steps);
}

TEST_CASE("A bad expression is refused at its file, line and column", "[study_file][expression]") {
  // Line 8 is `  "sigmoid(x1)",`: the string's quote is at column 3, so the expression's column c
  // is the line's column 3 + c.
  const auto bad = [](const std::string& expression) {
    return Parse(General("  { kind = \"sigmoid\", i = 1 },\n", "  \"" + expression + "\",\n"));
  };
  REQUIRE_THROWS_WITH(bad("sigmoid(x3)"),
                      Contains("bad.toml:8:12: plant.regressors[0]: unknown symbol 'x3': the plant's states are x1..x2"));
  REQUIRE_THROWS_WITH(bad("sin(x1"), Contains("bad.toml:8:10: plant.regressors[0]: missing ')'"));
  REQUIRE_THROWS_WITH(bad("cos(x1, x2)"), Contains("bad.toml:8:4: plant.regressors[0]: cos takes 1 argument, got 2"));
  REQUIRE_THROWS_WITH(bad("x1/(1 - 1)"), Contains("bad.toml:8:8: plant.regressors[0]: division by a constant zero"));
  REQUIRE_THROWS_WITH(bad("x1 ** 2"), Contains("bad.toml:8:8: plant.regressors[0]: unexpected '*'"));
  REQUIRE_THROWS_WITH(Parse(General("  { kind = \"sigmoid\", i = 1 },\n", "  42,\n")),
                      Contains("bad.toml:8: plant.regressors[0]: each regressor is an expression"));
}

TEST_CASE("A reference and a disturbance written as expressions", "[study_file][expression]") {
  // Example 2's reference 2.5 sin t as an expression: the same loop to round-off, and a certified
  // d0 within the sup's tolerance above the closed form's.
  const std::string text = General("amplitude = 2.5\nomega = 1\n", "x_d = \"2.5*sin(t)\"\n");
  const ClosedLoopConfig c = Nominal(text);
  REQUIRE(c.reference.function);
  const ClosedLoop a(c), b(Example2());
  const SimulationOptions o;
  const double d0a = CertifiedD0(a, o.horizon), d0b = CertifiedD0(b, o.horizon);
  CHECK(d0a >= d0b);
  CHECK(d0a <= d0b * (1.0 + kSupRelativeTolerance));
  const RunSummary ra = Simulate(a, MakeTheoremBound(a, d0a), o);
  const RunSummary rb = Simulate(b, MakeTheoremBound(b, d0b), o);
  REQUIRE(ra.status.ok());
  // x_d and its derivatives by Taylor series differ from the closed form by round-off, so the
  // runs agree to the integration's sensitivity to it, far inside 1e-9.
  CHECK(ra.theta_hat_final == Approx(rb.theta_hat_final).epsilon(1e-9));
  CHECK(ra.trajectory.e_scaled.value == Approx(rb.trajectory.e_scaled.value).epsilon(1e-9));

  // A disturbance with a jump: its sup enters d0 exactly.
  const std::string dist = General("kind = \"none\"", "d = \"0.2*sign(sin(0.5*t))\"");
  const ClosedLoop ld(Nominal(dist));
  CHECK(CertifiedD0(ld, 20.0) == Approx(CertifiedD0(b, 20.0) + 0.2).epsilon(1e-12));
  CHECK(ld.config().plant.disturbance(1.0) == 0.2);

  // Refusals, at their line and column (x_d is on line 36 of kGeneral).
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\nomega = 1\n", "x_d = \"2.5*sin(x1)\"\n")),
                      Contains("bad.toml:36:16: reference.x_d: unknown symbol 'x1': no state is allowed here"));
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\nomega = 1\n", "x_d = \"abs(sin(t))\"\n")),
                      Contains("bad.toml:36: reference.x_d:") && Contains("abs, sign, min and max are not allowed"));
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\nomega = 1\n", "x_d = \"sin(t)\"\nomega = 1\n")),
                      Contains("reference.omega: give x_d or the sinusoid keys, not both"));
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\nomega = 1\n", "x_d = \"log(t - 1)\"\n")),
                      Contains("reference.x_d: x_d^(2) at the nominal point is not finite somewhere on [0, horizon = 20]"));
  REQUIRE_THROWS_WITH(Parse(General("kind = \"none\"", "d = \"1/(t - 3)\"")),
                      Contains("disturbance.d: at the nominal point not finite somewhere on [0, horizon = 20]"));
  REQUIRE_THROWS_WITH(Parse(General("kind = \"none\"", "kind = \"expression\"")),
                      Contains("disturbance.d: missing"));
}

TEST_CASE("Named constants in regressor expressions, fixed or uncertain", "[study_file][expression]") {
  // 0.5*x1*sin(3*t) written with two constants: g fixed at 0.5, w uncertain around 3.
  const std::string fixed = "[constants]\ng = 0.5\nw = 3\n\n" +
                            General("{ kind = \"state_sin_time\", i = 1, gain = 0.5, omega = 3 }", "\"g*x1*sin(w*t)\"");
  const ClosedLoopConfig c = Nominal(fixed);
  REQUIRE(c.plant.constants == std::vector<double>{0.5, 3.0});  // g, w (in the order of their names)
  CHECK(c.plant.regressors[2].expression->Canonical() == "((g * x1) * sin(w * t))");
  const ClosedLoop a(c), b(Example2());
  const SimulationOptions o;
  const RunSummary ra = Simulate(a, MakeTheoremBound(a, CertifiedD0(a, o.horizon)), o);
  const RunSummary rb = Simulate(b, MakeTheoremBound(b, CertifiedD0(b, o.horizon)), o);
  CHECK(ra.theta_hat_final == Approx(rb.theta_hat_final).epsilon(1e-12));
  CHECK_THAT(DescribeModel(c), Contains("with g = 0.5, w = 3"));

  // Uncertain: a parameter named as the constant, sampled like any other.
  std::string uncertain = fixed;
  uncertain.replace(uncertain.find("w = 3"), 5, "w = { uniform = [2.5, 3.5] }");
  const StudySpec spec = Parse(uncertain);
  bool found = false;
  for (const UncertainParameter& q : spec.parameters) found = found || (q.name == "w" && q.key == "constants.w");
  CHECK(found);
  std::vector<double> values;
  CHECK(NominalConfig(spec, &values).plant.constants[1] == 3.0);

  // Refusals.
  const auto with_constants = [&](const std::string& table, const std::string& regressor) {
    return Parse("[constants]\n" + table + "\n\n" +
                 General("{ kind = \"state_sin_time\", i = 1, gain = 0.5, omega = 3 }", "\"" + regressor + "\""));
  };
  REQUIRE_THROWS_WITH(with_constants("sin = 2", "x1"), Contains("constants.sin: 'sin' is reserved"));
  REQUIRE_THROWS_WITH(with_constants("x2 = 2", "x1"), Contains("constants.x2: 'x2' is reserved"));
  REQUIRE_THROWS_WITH(with_constants("t = 2", "x1"), Contains("'t' is reserved"));
  REQUIRE_THROWS_WITH(with_constants("w = 2", "q*x1"), Contains("unknown symbol 'q'") && Contains("known: x1..x2, t, w, pi"));
  REQUIRE_THROWS_WITH(with_constants("w = \"fast\"", "w*x1"), Contains("constants.w: wrong type"));
  REQUIRE_THROWS_WITH(Parse("[constants]\nb = { uniform = [1, 2] }\n\n" +
                            General("b = 1\n", "b = { uniform = [0.5, 1.5] }\n")),
                      Contains("the parameter name 'b' is already used"));
}

TEST_CASE("Named constants in x_d and d: each sample's certified d0 is its own", "[study_file][expression]") {
  const std::string text = "[constants]\nA = 2.5\nw = { uniform = [0.8, 1.2] }\nq = 0.1\n\n" +
                           General("amplitude = 2.5\nomega = 1\n", "x_d = \"A*sin(w*t)\"\n");
  const std::string with_d = [&] {
    std::string t = text;
    t.replace(t.find("kind = \"none\""), 13, "d = \"q*sign(sin(w*t))\"");
    return t;
  }();
  const StudySpec spec = Parse(with_d);
  // The nominal point (w = 1) is Example 2's reference, with d = 0.1 sign(sin t).
  const ClosedLoopConfig nominal = NominalConfig(spec, nullptr);
  const ClosedLoop example(Example2());
  const double d0_example = CertifiedD0(example, 20.0);
  const ClosedLoop at_nominal(nominal);
  CHECK(CertifiedD0(at_nominal, 20.0) >= d0_example + 0.1);
  CHECK(CertifiedD0(at_nominal, 20.0) <= (d0_example + 0.1) * (1.0 + kSupRelativeTolerance));
  // Another w: sup |x_d''| = A w² and sup |d| = q, computed for this sample.
  ClosedLoopConfig other = nominal;
  const auto w = std::find(other.plant.constant_names.begin(), other.plant.constant_names.end(), "w");
  REQUIRE(w != other.plant.constant_names.end());
  other.plant.constants[static_cast<std::size_t>(w - other.plant.constant_names.begin())] = 1.2;
  const ClosedLoop at_other(other);
  const double expected = 0.6 * 1.0 + 0.1 + 2.5 * 1.2 * 1.2;  // |b| |m| max(b_r, -b_l) + q + A w^2
  CHECK(CertifiedD0(at_other, 20.0) >= expected);
  CHECK(CertifiedD0(at_other, 20.0) <= expected * (1.0 + kSupRelativeTolerance));
  double xd[3];
  other.reference.Derivatives(1.0, 2, xd, other.plant.constants.data());
  CHECK(xd[2] == Approx(-2.5 * 1.44 * std::sin(1.2)).epsilon(1e-14));
}

TEST_CASE("A regressor gives exactly the keys its kind uses", "[study_file]") {
  // Without omega, state_sin_time would be gain x_i sin(0 t) = 0 while its |a_i| still enters θ.
  REQUIRE_THROWS_WITH(Parse(General(", omega = 3 }", " }")),
                      Contains("bad.toml:10: plant.regressors[2].omega: missing") &&
                          Contains("takes i, gain, omega"));
  REQUIRE_THROWS_WITH(Parse(General("gain = 0.5, ", "")),
                      Contains("bad.toml:10: plant.regressors[2].gain: missing"));
  REQUIRE_THROWS_WITH(Parse(General("\"sigmoid\", i = 1", "\"sigmoid\"")),
                      Contains("bad.toml:8: plant.regressors[0].i: missing"));
  REQUIRE_THROWS_WITH(Parse(General("i = 1, j = 2", "i = 1")),
                      Contains("bad.toml:9: plant.regressors[1].j: missing") &&
                          Contains("'quadratic_sine' takes i, j"));
  REQUIRE_THROWS_WITH(Parse(General("{ kind = \"sigmoid\", i = 1 }", "{ i = 1 }")),
                      Contains("bad.toml:8: plant.regressors[0].kind: missing"));
  REQUIRE_THROWS_WITH(
      Parse(General("\"sigmoid\", i = 1", "\"sigmoid\", i = 1, omega = 2")),
      Contains(
          "bad.toml:8: plant.regressors[0].omega: does not apply to regressor kind 'sigmoid'"));
  REQUIRE_THROWS_WITH(Parse(General("i = 1, j = 2", "i = 1, j = 2, power = 2")),
                      Contains("bad.toml:9: plant.regressors[1].power: does not apply"));
  REQUIRE_THROWS_WITH(
      Parse(General("\"sigmoid\", i = 1", "\"sigmoid\", i = 3")),
      Contains("bad.toml:8: plant.regressors[0].i = 3. Violated constraint: 1 <= i <= n = 2"));
}

TEST_CASE("A power regressor needs an integer power in 1..16", "[study_file]") {
  const auto with_power = [](const std::string& keys) {
    return Parse(General("{ kind = \"sigmoid\", i = 1 }", "{ kind = \"power\", " + keys + " }"));
  };
  CHECK(NominalConfig(with_power("i = 2, power = 3"), nullptr).plant.regressors[0].power == 3);
  REQUIRE_THROWS_WITH(with_power("i = 2"),
                      Contains("bad.toml:8: plant.regressors[0].power: missing"));
  REQUIRE_THROWS_WITH(
      with_power("i = 2, power = 0"),
      Contains("bad.toml:8: plant.regressors[0].power = 0. Violated constraint: 1 <= power <= 16"));
  REQUIRE_THROWS_WITH(with_power("i = 2, power = 4294967297"),  // 2^32 + 1 would wrap to an int 1
                      Contains("power = 4294967297. Violated constraint"));
  REQUIRE_THROWS_WITH(with_power("i = 2, power = 2.5"),
                      Contains("plant.regressors[0].power: wrong type"));
}

TEST_CASE("A general plant gives order, regressors, a and b", "[study_file]") {
  REQUIRE_THROWS_WITH(Parse(General("b = 1\n", "")), Contains("bad.toml:5: plant.b: missing"));
  REQUIRE_THROWS_WITH(Parse(General("a = [-1, 1, 1]\n", "")),
                      Contains("bad.toml:5: plant.a: missing (one a_i per regressor)"));
  REQUIRE_THROWS_WITH(Parse(General("order = 2\n", "")),
                      Contains("bad.toml:5: plant.order: missing"));
}

TEST_CASE("A general plant without regressors says so", "[study_file]") {
  const std::string text = "[study]\nsamples = 1\nseed = 1\n[plant]\norder = 1\na = []\nb = 1\n";
  REQUIRE_THROWS_WITH(Parse(text), Contains("bad.toml:4: plant.regressors: missing"));
}

TEST_CASE("A general plant gives every controller constant", "[study_file]") {
  // Each one left out used to take Example 1's value from ControllerParams.
  for (const std::string line :
       {"sigma1 = 0.01", "sigma2 = 0.1", "gamma = 4", "l = 100", "k = [-1, -1.1]",
        "Q = [[6, 3], [3, 6]]", "h_i = [1, 1, 1]", "h = 1", "theta_hat0 = 0"}) {
    const std::string key = line.substr(0, line.find(' '));
    INFO(key);
    REQUIRE_THROWS_WITH(Parse(General("\n" + line + "\n", "\n")),
                        Contains("bad.toml:21: controller." + key + ": missing"));
  }
}

TEST_CASE("A general plant gives [initial] x0, [disturbance] kind and a reference",
          "[study_file]") {
  // The line of a missing table is that of [plant], which makes it required.
  REQUIRE_THROWS_WITH(Parse(General("[initial]\nx0 = [-2.5, 3.5]\n", "")),
                      Contains("bad.toml:5: [initial]: missing"));
  REQUIRE_THROWS_WITH(Parse(General("x0 = [-2.5, 3.5]\n", "")),
                      Contains("bad.toml:32: initial.x0: missing"));
  REQUIRE_THROWS_WITH(Parse(General("[disturbance]\nkind = \"none\"\n", "")),
                      Contains("bad.toml:5: [disturbance]: missing"));
  REQUIRE_THROWS_WITH(Parse(General("kind = \"none\"\n", "")),
                      Contains("bad.toml:39: disturbance.kind: missing"));
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\nomega = 1\n", "")),
                      Contains("bad.toml:35: reference: missing (at least one of offset"));
  REQUIRE_THROWS_WITH(Parse(General("omega = 1\n", "")),
                      Contains("bad.toml:35: reference.omega: missing"));
  REQUIRE_THROWS_WITH(Parse(General("amplitude = 2.5\n", "phase = 1\n")),
                      Contains("bad.toml:35: reference.amplitude: missing"));
  // offset and phase are the two neutral defaults (0) that may be left out.
  const ClosedLoopConfig offset_only =
      Nominal(General("amplitude = 2.5\nomega = 1\n", "offset = 1\n"));
  CHECK(offset_only.reference.offset == 1.0);
  CHECK(offset_only.reference.terms.empty());
  CHECK(Nominal(kGeneral).reference.terms.at(0).phase == 0.0);
}

TEST_CASE("An actuator gives every parameter of its kind unless it is the example's own",
          "[study_file]") {
  const std::string dead_zone = "kind = \"deadzone\"\nm = 1\nb_r = 0.5\nb_l = -0.6\n";
  const std::string hysteresis =
      "kind = \"hysteresis\"\nalpha = 1\nc = 3.1635\nB1 = 0.345\nu0 = 0\n";
  REQUIRE_THROWS_WITH(Parse(General("kind = \"deadzone\"\n", "")),
                      Contains("bad.toml:15: actuator.kind: missing"));
  for (const std::string line : {"m = 1", "b_r = 0.5", "b_l = -0.6"}) {
    const std::string key = line.substr(0, line.find(' '));
    INFO(key);
    REQUIRE_THROWS_WITH(Parse(General("\n" + line + "\n", "\n")),
                        Contains("bad.toml:15: actuator." + key + ": missing") &&
                            Contains("'deadzone' takes m, b_r, b_l"));
  }
  CHECK(Nominal(General(dead_zone, hysteresis)).actuator.hysteresis.c == 3.1635);
  for (const std::string line : {"alpha = 1", "c = 3.1635", "B1 = 0.345", "u0 = 0"}) {
    const std::string key = line.substr(0, line.find(' '));
    INFO(key);
    std::string without = hysteresis;
    without.erase(without.find("\n" + line + "\n") + 1, line.size() + 1);
    REQUIRE_THROWS_WITH(Parse(General(dead_zone, without)),
                        Contains("bad.toml:15: actuator." + key + ": missing") &&
                            Contains("'hysteresis' takes alpha, c, B1, u0"));
  }
  REQUIRE_THROWS_WITH(Parse(General(dead_zone, "kind = \"none\"\nm = 1\n")),
                      Contains("bad.toml:17: actuator.m: does not apply to actuator kind 'none'"));
  CHECK(Nominal(General(dead_zone, "kind = \"none\"\n")).actuator.kind == ActuatorKind::kNone);

  // Example 1's actuator is a hysteresis: a dead zone there has no values to fall back on.
  const std::string example1 = "[study]\nsamples = 1\nseed = 1\n[plant]\nexample = 1\n[actuator]\n";
  REQUIRE_THROWS_WITH(Parse(example1 + "kind = \"deadzone\"\n"),
                      Contains("bad.toml:6: actuator.m: missing") &&
                          Contains("only the example's own actuator kind has its values"));
  REQUIRE_THROWS_WITH(Parse(example1 + "kind = \"deadzone\"\nm = 1\nb_r = 0.5\n"),
                      Contains("bad.toml:6: actuator.b_l: missing"));
  CHECK(Nominal(example1 + dead_zone).actuator.dead_zone.b_l == -0.6);
  // The example's own kind keeps the example's values for what is not given.
  CHECK(Nominal(example1 + "kind = \"hysteresis\"\nc = 4\n").actuator.hysteresis.B1 == 0.345);
  REQUIRE_THROWS_WITH(Parse(With("[actuator]\nkind = \"hysteresis\"\nalpha = 2\n")),
                      Contains("bad.toml:7: actuator.c: missing"));
  CHECK(Nominal(With("[actuator]\nkind = \"none\"\n")).actuator.kind == ActuatorKind::kNone);
}

TEST_CASE("With example = N the other tables only override", "[study_file]") {
  const StudySpec s =
      Parse(With("[controller]\ntheta_hat0 = 1\n[initial]\n[reference]\noffset = 1\n"));
  const ClosedLoopConfig c = NominalConfig(s, nullptr);
  CHECK(c.controller.gamma == Example2().controller.gamma);
  CHECK(c.x0 == Example2().x0);
  CHECK(c.reference.terms.at(0).amplitude == 2.5);
  CHECK(c.plant.disturbance.terms.empty());  // no [disturbance]: the example's d = 0
}

TEST_CASE("The nominal value of a choice is the median of its sorted values", "[study_file]") {
  // Listed out of order on purpose: the middle of the list (1, then 1 or 3) is not the median.
  const auto nominal = [](const std::string& choice) {
    const StudySpec s = io::ParseStudy(With("[controller]\ntheta_hat0 = " + choice + "\n"), "c.toml");
    return NominalConfig(s, nullptr).controller.theta_hat0;
  };
  CHECK(nominal("{ choice = [3, 1, 2] }") == 2.0);
  CHECK(nominal("{ choice = [4, 1, 3, 2] }") == 2.5);
}

TEST_CASE("A missing study file is named", "[study_file]") {
  REQUIRE_THROWS_WITH(io::LoadStudyFile("/nonexistent/study.toml"),
                      Contains("/nonexistent/study.toml") && Contains("cannot read"));
}

TEST_CASE("The study hash is stable", "[study_file]") {
  CHECK(io::StudyHash("") == "cbf29ce484222325");  // FNV-1a 64 offset basis
  CHECK(io::StudyHash("a") == "af63dc4c8601ec8c");  // published FNV-1a test vector
}

TEST_CASE("A step or noise disturbance gives every key that defines d(t)", "[study_file]") {
  const std::string base = "[study]\nsamples = 1\nseed = 1\n[plant]\nexample = 2\n[disturbance]\n";
  REQUIRE_THROWS_WITH(io::ParseStudy(base + "kind = \"step\"\namplitude = 1\n", "d.toml"),
                      Contains("d.toml:") && Contains("disturbance.time") && Contains("missing"));
  CHECK(io::ParseStudy(base + "kind = \"step\"\namplitude = 1\ntime = 2\n", "d.toml").base.plant.disturbance.step_time == 2.0);
  REQUIRE_THROWS_WITH(io::ParseStudy(base + "kind = \"noise\"\nrms = 0.1\ncomponents = 8\n", "d.toml"),
                      Contains("disturbance.bandwidth") && Contains("missing"));
  REQUIRE_THROWS_WITH(io::ParseStudy(base + "kind = \"noise\"\nrms = 0.1\nbandwidth = 5\n", "d.toml"),
                      Contains("disturbance.components") && Contains("missing"));
  const StudySpec ok = io::ParseStudy(base + "kind = \"noise\"\nrms = 0.1\nbandwidth = 5\ncomponents = 8\n", "d.toml");
  CHECK(ok.noise.components == 8);
  CHECK(ok.noise.bandwidth == 5.0);
}

TEST_CASE("[simulation] reads every integrator key, newton_coefficient included", "[study_file]") {
  const StudySpec defaults = Parse(kMinimal);
  CHECK(defaults.simulation.integrator.newton_coefficient == 1e-3);
  const StudySpec s = Parse(With("[simulation]\nrtol = 1e-7\natol = 1e-11\nmax_step = 0.5\n"
                                 "max_steps = 1234\nnewton_coefficient = 0.1\n"));
  CHECK(s.simulation.integrator.rtol == 1e-7);
  CHECK(s.simulation.integrator.atol == 1e-11);
  CHECK(s.simulation.integrator.max_step == 0.5);
  CHECK(s.simulation.integrator.max_steps == 1234);
  CHECK(s.simulation.integrator.newton_coefficient == 0.1);
}

TEST_CASE("[simulation] method and max_order: ndf by default, cvode (or bdf) and dopri5", "[study_file]") {
  const StudySpec defaults = Parse(kMinimal);
  CHECK(defaults.simulation.integrator.method == Method::kNdf);
  CHECK(defaults.simulation.integrator.max_order == 5);
  CHECK(Parse(With("[simulation]\nmethod = \"cvode\"\n")).simulation.integrator.method == Method::kCvode);
  // The name CVODE had before the NDF: older study files keep their meaning.
  CHECK(Parse(With("[simulation]\nmethod = \"bdf\"\n")).simulation.integrator.method == Method::kCvode);
  CHECK(Parse(With("[simulation]\nmethod = \"dopri5\"\n")).simulation.integrator.method == Method::kDopri5);
  CHECK(Parse(With("[simulation]\nmax_order = 2\n")).simulation.integrator.max_order == 2);
  Rejects(With("[simulation]\nmethod = \"rk4\"\n"), "simulation.method", "not one of ndf, cvode");
  Rejects(With("[simulation]\nmax_order = 0\n"), "simulation.max_order", "not in 1..5");
  Rejects(With("[simulation]\nmax_order = 6\n"), "simulation.max_order", "not in 1..5");
  // Not wrapped into range by a narrowing conversion.
  Rejects(With("[simulation]\nmax_order = 4294967299\n"), "simulation.max_order", "not in 1..5");
}

TEST_CASE("A study's name is one safe path component", "[study_file]") {
  const std::string body = "samples = 2\nseed = 1\n[plant]\nexample = 2\n";
  // From the file name when not given, made safe.
  CHECK(io::ParseStudy("[study]\n" + body, "dir/my study!.toml").name == "my_study_");
  CHECK(io::ParseStudy("[study]\n" + body, "dir/..toml").name == "study");
  CHECK(io::ParseStudy("[study]\nname = \"ok-1.2_x\"\n" + body, "a.toml").name == "ok-1.2_x");
  for (const char* bad : {"\"../../../etc/evil\"", "\"\"", "\"a\\u0000b\"", "\".hidden\"", "\"-x\"",
                          "\"a/b\"", "\"sp ace\""}) {
    REQUIRE_THROWS_WITH(io::ParseStudy(std::string("[study]\nname = ") + bad + "\n" + body, "n.toml"),
                        Contains("n.toml:2: study.name") && Contains("Violated constraint"));
  }
}

namespace {
// Example 2 with a [study] of the given lines (design, samples, ...) and the given extra tables.
std::string Designed(const std::string& study_lines, const std::string& extra) {
  return "[study]\nseed = 1\n" + study_lines + "\n[plant]\nexample = 2\n" + extra;
}
const std::string kTwoUncertain = "[initial]\nx0 = [{ uniform = [-3, -2] }, { uniform = [2, 3] }]\n";
}  // namespace

TEST_CASE("Design constants may be uncertain; each sample solves its own (15)", "[study_file][design]") {
  const StudySpec s = io::ParseStudy(
      With("[controller]\nsigma1 = { uniform = [0.005, 0.2] }\nl = { log_uniform = [1, 1000] }\n"
           "k = [{ uniform = [-1.5, -0.5] }, -1.1]\nh_i = [1, { uniform = [0.5, 2] }, 1]\n"),
      "dc.toml");
  const std::vector<std::string> names = ParameterNames(s);
  for (const char* name : {"sigma1", "l", "k1", "h_i2"}) {
    CHECK(std::find(names.begin(), names.end(), name) != names.end());
  }
  CHECK(std::find(names.begin(), names.end(), "k2") == names.end());  // fixed entries stay in base
  CHECK(s.base.controller.k(1) == -1.1);
  // Samples with sigma1 >= sigma2 = 0.1 are assumption_not_met, not a refused file.
  const ClosedLoopConfig c = ConfigAt(s, std::vector<double>{0.15, 10.0, -1.0, 1.0});
  CHECK(c.controller.sigma1 == 0.15);
  CHECK_THAT(CheckAssumptions(c), Contains("sigma2 > sigma1"));
}

TEST_CASE("Uncertain design constants: refused only when no design of the box is well posed",
          "[study_file][design]") {
  Rejects(With("[controller]\nsigma1 = { uniform = [0.2, 0.3] }\n"), "sigma2 > sigma1",
          "every design of the box tried");
  Rejects(With("[controller]\ngamma = { normal = [4, 1] }\n"), "controller.gamma", "gamma > 0 for every sample");
  Rejects(With("[controller]\nl = { uniform = [-1, 100] }\n"), "controller.l", "l > 0 for every sample");
  Rejects(With("[controller]\nk = [{ uniform = [1, 2] }, -1.1]\n"), "Hurwitz");
  // A range of which only a part is well posed is accepted.
  CHECK_NOTHROW(io::ParseStudy(With("[controller]\nsigma1 = { uniform = [0.05, 0.2] }\n"), "ok.toml"));
}

TEST_CASE("Grid, centered, saltelli and morris designs: runs and bad input", "[study_file][design]") {
  const StudySpec g = io::ParseStudy(
      Designed("design = \"grid\"\nsamples = 3",
               "[controller]\nsigma2 = { grid = [0.02, 2], levels = 3, scale = \"log\" }\n"
               "l = { grid = [1, 1000], levels = 4 }\n" + kTwoUncertain),
      "g.toml");
  CHECK(g.samples == 3u * 4u * 3u);
  CHECK(g.design_samples == 3u);
  CHECK(g.layout.grid_levels == std::vector<int>{3, 4, 0, 0});
  const StudySpec c = io::ParseStudy(Designed("design = \"centered\"\nsteps = 3", kTwoUncertain), "c.toml");
  CHECK(c.samples == 1u + 2u * 3u * 2u);
  const StudySpec sa = io::ParseStudy(Designed("design = \"saltelli\"\nsamples = 16", kTwoUncertain), "s.toml");
  CHECK(sa.samples == 16u * 4u);
  const StudySpec mo = io::ParseStudy(Designed("design = \"morris\"\nsamples = 5\nlevels = 6", kTwoUncertain), "m.toml");
  CHECK(mo.samples == 5u * 3u);
  CHECK(mo.layout.morris_levels == 6);

  Rejects(Designed("design = \"saltelli\"\nsamples = 16", "[initial]\nx0 = [{ uniform = [-3, -2] }, 2]\n"),
          "study.design", "at least 2 uncertain quantities; the study has 1");
  Rejects(Designed("design = \"grid\"\nsamples = 2", kTwoUncertain), "study.design", "at least one grid axis");
  Rejects(Designed("samples = 2", "[controller]\nl = { grid = [1, 1000], levels = 4 }\n"), "controller.l",
          "grid axes need [study] design = \"grid\"");
  Rejects(Designed("design = \"grid\"", "[controller]\nl = { grid = [1, 1000], levels = 1 }\n"), "controller.l.levels",
          "2 <= levels");
  Rejects(Designed("design = \"grid\"", "[controller]\nl = { grid = [1, 1000] }\n"), "controller.l.levels", "missing");
  Rejects(Designed("design = \"grid\"", "[controller]\nl = { grid = [-1, 1000], levels = 3, scale = \"log\" }\n"),
          "controller.l", "0 < lo");
  Rejects(Designed("design = \"grid\"", "[controller]\nl = { grid = [1, 1000], levels = 3, scale = \"ln\" }\n"),
          "controller.l.scale", "linear, log");
  Rejects(Designed("design = \"grid\"", "[actuator]\nkind = { grid = [1, 2], levels = 2 }\n"), "actuator.kind",
          "expected a string");
  Rejects(Designed("design = \"morris\"\nsamples = 4\nlevels = 3", kTwoUncertain), "study.levels", "even");
  Rejects(Designed("design = \"centered\"\nsamples = 4", kTwoUncertain), "study.samples", "study.steps instead");
  Rejects(Designed("samples = 4\nsteps = 2", kTwoUncertain), "study.steps", "only for design = \"centered\"");
  Rejects(Designed("design = \"saltelli\"\nsamples = 1", kTwoUncertain), "study.samples", "2 <= samples");
  Rejects(Designed("design = \"grid\"\nsamples = 100000000",
                   "[controller]\nl = { grid = [1, 1000], levels = 1000 }\n"),
          "study.samples", "at most 100000000");
  Rejects(Designed("design = \"latin\"\nsamples = 4", kTwoUncertain), "study.design", "grid, centered, saltelli, morris");
}

TEST_CASE("The sensitivity command's design: one line set in [study], everything else kept", "[study_file][design]") {
  const std::string with = "# c\n[study]\nsamples = 4\ndesign = \"lhs\"  # x\nseed = 1\n[plant]\nexample = 2\n"
                           "b = { uniform = [0.5, 1.5] }\n";
  const std::string a = io::WithStudyDesign(with, "saltelli");
  CHECK(a == "# c\n[study]\nsamples = 4\ndesign = \"saltelli\"  # set by trackbound sensitivity\nseed = 1\n[plant]\nexample = 2\n"
             "b = { uniform = [0.5, 1.5] }\n");
  const std::string without = "[study]\nsamples = 4\nseed = 1\n[plant]\nexample = 2\n[falsify]\ndesign = 3\n";
  const std::string b = io::WithStudyDesign(without, "morris");
  CHECK(b.find("[study]\ndesign = \"morris\"  # set by trackbound sensitivity\nsamples = 4") == 0);
  CHECK(b.find("[falsify]\ndesign = 3\n") != std::string::npos);  // only [study] is touched
  CHECK_THROWS_WITH(io::ParseStudy(a, "a.toml"), Contains("at least 2 uncertain quantities; the study has 1"));
  CHECK(io::ParseStudy(io::WithStudyDesign(a, "morris"), "a.toml").design == DesignKind::kMorris);
  CHECK_THROWS_WITH(io::WithStudyDesign("[plant]\nexample = 2\n", "saltelli"), Contains("no [study] table"));
}

TEST_CASE("A study value set from the command line: replaced in its table, or the table added", "[study_file]") {
  const std::string text = "[study]\nsamples = 4  # few\nseed = 1\n[plant]\nexample = 2\n[simulation.x]\n";
  const std::string a = io::WithStudyValue(text, "study", "samples", "12", "set by --samples");
  CHECK(a == "[study]\nsamples = 12  # set by --samples\nseed = 1\n[plant]\nexample = 2\n[simulation.x]\n");
  // [simulation.x] is not [simulation]: the table is added at the end.
  const std::string b = io::WithStudyValue(text, "simulation", "horizon", "5", "set by --horizon");
  CHECK(b.find("[simulation.x]\n\n[simulation]  # set by --horizon\nhorizon = 5  # set by --horizon\n") !=
        std::string::npos);
  const std::string c = io::WithStudyValue(a, "study", "seed_x", "3", "n");  // not the key seed
  CHECK(c.find("[study]\nseed_x = 3  # n\nsamples = 12") == 0);
}
