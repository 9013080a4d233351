// The cross-check of bench_crosscheck (docs/performance.md), in small: the first runs of shipped
// studies at their own tolerances against CVODE at rtol 1e-10, with the tolerances the benchmark
// states. The benchmark measures the distribution over 1 000 samples of every study; this keeps
// a regression of the default integrator's accuracy, or a verdict that a run alone would get
// wrong, from passing unnoticed.

#include <catch2/catch.hpp>
#include <cmath>
#include <string>

#include "core/bounds.hpp"
#include "io/study_file.hpp"
#include "sim/simulate.hpp"
#include "study/runner.hpp"
#include "study/study.hpp"
#include "study/verdict.hpp"

using namespace trackbound;

namespace {
double Rel(double a, double b) { return a == b ? 0.0 : std::abs(a - b) / std::abs(b); }
}  // namespace

TEST_CASE("The first runs of shipped studies agree with CVODE at rtol 1e-10, verdicts included",
          "[crosscheck]") {
  // Per study: how many runs, and the tolerance on θ̂(T) (relative). The sups of ‖e‖e^{σ1 t},
  // over the whole run and after the transient, within 1e-4 relative: over 1 000 samples their
  // largest differences were 4.0e-6 and 6.3e-6 on Example 2, and 4.4e-6 (whole run) on Example 1,
  // whose sup after the transient can move by far more at a grazing contact (sample 937, 0.50),
  // so it is not asserted there. θ̂(T): 1e-4 (100 rtol) on Example 2, where 1 000 samples stayed
  // below 2.2e-5; 1e-3 on Example 1, whose 99% quantile is 1.7e-4 (measured on these runs: at most
  // 1.2e-5 on quick and Example 2, 5.5e-6 on Example 1).
  struct Case {
    const char* file;
    std::uint64_t runs;
    double theta_tolerance;
    bool after_transient;
  };
  const Case c = GENERATE(Case{"quick.toml", 40, 1e-4, true}, Case{"example2_uncertain.toml", 20, 1e-4, true},
                          Case{"example1_uncertain.toml", 8, 1e-3, false});
  INFO(c.file);
  StudySpec spec = io::LoadStudyFile(std::string(TRACKBOUND_STUDIES_DIR) + "/" + c.file);
  spec.samples = c.runs;
  const Design design = MakeDesign(spec);
  SimulationOptions ref = spec.simulation;
  ref.integrator.method = Method::kCvode;
  ref.integrator.rtol = 1e-10;
  ref.integrator.atol = 1e-13;
  for (std::uint64_t i = 0; i < c.runs; ++i) {
    INFO("sample " << i);
    std::vector<double> values;
    const SampleLoop s(SampleConfig(spec, design, i, &values), spec.simulation.horizon);
    const RunSummary a = Simulate(s.loop, s.bound, spec.simulation);
    const RunSummary b = Simulate(s.loop, s.bound, ref);
    REQUIRE(a.status.ok());
    REQUIRE(b.status.ok());
    CHECK(Rel(a.theta_hat_final, b.theta_hat_final) < c.theta_tolerance);
    CHECK(Rel(a.trajectory.e_scaled.value, b.trajectory.e_scaled.value) < 1e-4);
    if (c.after_transient) {
      CHECK(Rel(a.trajectory.e_scaled_after_transient.value, b.trajectory.e_scaled_after_transient.value) < 1e-4);
    }
    // Judged alone, as a study's first run is: the same class as the reference judged alone.
    CHECK(CheckRun(s.loop, a, s.d0, s.assumptions).cls == CheckRun(s.loop, b, s.d0, s.assumptions).cls);
  }
}
