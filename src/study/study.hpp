#pragma once
// A study: a closed loop whose unknown quantities are fixed values or distributions, a sampling
// design, and what to keep. Built by the study-file reader (src/io); no file format here.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/closed_loop.hpp"
#include "sim/simulate.hpp"
#include "study/design.hpp"
#include "study/distribution.hpp"
#include "study/verdict.hpp"

namespace trackbound {

// One unknown quantity of the loop: a_i, b, α, c, B1, m, b_r, b_l, X(0)_i, θ̂(0), u(0),
// reference and disturbance parameters.
struct UncertainParameter {
  std::string name;  // dataset name, e.g. "a2", "c", "x0_1", "reference_amplitude_1"
  Uncertain distribution;
  std::function<void(ClosedLoopConfig&, double)> apply;  // writes the value into a config
  std::string key;   // where the study file gives it, e.g. "plant.a[1]", "actuator.c"
};

// Band-limited noise d(t) = Σ_{k=1..M} A sin(ω_k t + φ_k), ω_k = bandwidth (k − ½)/M,
// A = rms √(2/M), phases uniform from the sample's own stream; sup |d| ≤ M A = rms √(2M).
struct NoiseSpec {
  int components = 0;       // M ≥ 1 when present
  Uncertain rms = 0.0;      // root mean square of d
  double bandwidth = 10.0;  // rad/s
};

struct StudySpec {
  std::string name;
  std::string source_text;  // the study file as read (stored in results for provenance)
  ClosedLoopConfig base;    // fixed values; parameters overwrite their fields
  std::vector<UncertainParameter> parameters;  // only the uncertain ones take a design dimension
  NoiseSpec noise;
  DesignKind design = DesignKind::kSobol;
  bool scramble = true;
  // The runs of the study (what the runner iterates over): DesignRuns(design, dims(), layout).
  std::uint64_t samples = 1000;
  // The study file's samples: the design's own count (layout.base; see DesignLayout).
  std::uint64_t design_samples = 1;
  DesignLayout layout;             // grid axes, centered steps, Morris levels
  std::uint64_t bootstrap = 1000;  // saltelli: bootstrap resamples of the Sobol' indices
  std::uint64_t seed = 1;
  int keep_worst = 5;          // full traces of the K worst runs
  int envelope_points = 201;   // common time grid of the ‖e(t)‖ envelope
  SimulationOptions simulation;
  // Tests only (fault injection): called on every simulation of a sample right after its checks,
  // with run 0 (first), 1 (rerun) or 2 (third run), so a test can give the decision table any
  // outcome through the real runner and writer. Never set for a study read from a file.
  std::function<void(std::uint64_t index, int run, RunSummary& summary, RunChecks& checks)> inject;

  int dims() const { return static_cast<int>(parameters.size()) + (noise.components > 0 && !IsFixed(noise.rms) ? 1 : 0); }
};

// The loop of sample i (design point through each inverse CDF, noise phases from the stream);
// values receives the sampled value of each uncertain parameter (then the noise rms, if sampled).
ClosedLoopConfig SampleConfig(const StudySpec& spec, const Design& design, std::uint64_t i,
                              std::vector<double>* values);
// The nominal point: fixed values and each distribution's median (noise phases of sample 0).
ClosedLoopConfig NominalConfig(const StudySpec& spec, std::vector<double>* values);
// The loop at given values of the uncertain parameters (order of ParameterNames; noise phases
// of sample `noise_sample`): the point a worst-case search evaluates.
ClosedLoopConfig ConfigAt(const StudySpec& spec, const std::vector<double>& values,
                          std::uint64_t noise_sample = 0);
// Names of the per-sample parameter datasets, in the order of `values`.
std::vector<std::string> ParameterNames(const StudySpec& spec);

// Whether the study's runs have an [implementation] (fixed, or any of its quantities uncertain):
// they are then all outside Theorem 1 (core/implementation.hpp).
bool HasImplementation(const StudySpec& spec);
// Its effects: the fixed ones, then the uncertain ones with their distributions
// ("sample_period 0.001 s, input_delay uniform [0, 0.02]"); empty without an implementation.
std::string DescribeImplementation(const StudySpec& spec);

}  // namespace trackbound
