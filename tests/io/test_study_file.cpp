// Study files: the shipped ones parse, and every kind of bad input is named precisely.

#include <catch2/catch.hpp>
#include <filesystem>

#include "core/validate.hpp"
#include "io/study_file.hpp"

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
  Rejects("[study]\nsamples = 0\nseed = 1\n[plant]\nexample = 2\n", "study.samples", "samples >= 1");
  Rejects("[study]\nsamples = 2.5\nseed = 1\n[plant]\nexample = 2\n", "study.samples", "integer");
  Rejects(With("[controller]\nsigma2 = 0.005\n"), "sigma2", "sigma2 > sigma1");
  Rejects(With("[plant.x]\n"), "plant.x", "unknown key");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { uniform = [1.5, 0.5] }\n"), "actuator.m", "lo < hi");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { uniform = [1.0, 1.0] }\n"), "actuator.m", "lo < hi");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nm = { gamma = [1.0, 1.0] }\n"), "unknown distribution");
  Rejects(With("[simulation]\nrtol = -1e-6\n"), "rtol", "rtol > 0");
  Rejects("[study]\nsamples = 5\nseed = 1\n[plant]\nexample = 3\n", "plant.example", "1 and 2");
  Rejects(With("[actuator]\nkind = \"backlash\"\n"), "actuator.kind", "hysteresis, deadzone, none");
  Rejects(With("[controller]\nk = [1.0, -1.1]\n"), "Hurwitz");
  Rejects(With("[actuator]\nkind = \"deadzone\"\nalpha = 1\n"), "actuator.alpha", "does not apply");
  Rejects(With("[initial]\nx0 = [1.0]\n"), "initial.x0", "n = 2");
  Rejects("[plant]\nexample = 2\n", "[study]", "missing");
  Rejects(With("[disturbance]\nkind = \"wind\"\n"), "disturbance.kind");
  Rejects(With("[study2]\n"), "study2", "unknown key");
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
