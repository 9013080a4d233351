// The NDF integrator (the default) and CVODE, both at the study's tolerances, against CVODE at
// rtol 1e-10, atol 1e-13 on the first samples of shipped studies: the distribution of the
// differences in θ̂(T), ‖e(T)‖ and the sups a verdict rests on, and each method's work. One
// thread; prints figures, asserts nothing.
//
//   build/bench_crosscheck [SAMPLES] [STUDY.toml ...]   (default 1000, the four uncertain and
//                                                         disturbed example studies)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/bounds.hpp"
#include "io/study_file.hpp"
#include "sim/simulate.hpp"
#include "study/runner.hpp"
#include "study/study.hpp"

using namespace trackbound;

namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

void Print(const char* name, const std::vector<double>& v) {
  std::printf("  %-34s %10.2e %10.2e %10.2e %10.2e\n", name, Quantile(v, 0.5), Quantile(v, 0.95),
              Quantile(v, 0.99), Quantile(v, 1.0));
}

double Rel(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); }

}  // namespace

int main(int argc, char** argv) {
  const std::uint64_t samples = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 1000;
  std::vector<std::string> files;
  for (int i = 2; i < argc; ++i) files.emplace_back(argv[i]);
  if (files.empty()) {
    for (const char* s : {"example1_uncertain", "example2_uncertain", "example1_disturbed",
                          "example2_disturbed"}) {
      files.push_back(std::string(TRACKBOUND_SOURCE_DIR "/studies/") + s + ".toml");
    }
  }
  for (const std::string& path : files) {
    StudySpec spec = io::LoadStudyFile(path);
    spec.samples = std::min(spec.samples, samples);
    const Design design = MakeDesign(spec);
    SimulationOptions ref = spec.simulation;
    ref.integrator.method = Method::kCvode;
    ref.integrator.rtol = 1e-10;
    ref.integrator.atol = 1e-13;
    ref.integrator.max_steps = 20'000'000;
    ref.integrator.max_rhs_evals = 200'000'000;
    struct Differences {
      Method method;
      SimulationOptions options;
      std::vector<double> theta, e_abs, e_floor, ratio, ratio_after, v_abs, d0;
      double wall = 0.0;
      long steps = 0;
    };
    std::vector<Differences> methods;
    for (Method m : {Method::kNdf, Method::kCvode}) {
      Differences d{m, spec.simulation, {}, {}, {}, {}, {}, {}, {}};
      d.options.integrator.method = m;
      methods.push_back(d);
    }
    double t_ref = 0.0;
    long steps_ref = 0, failed = 0, compared = 0;
    for (std::uint64_t i = 0; i < spec.samples; ++i) {
      std::vector<double> values;
      const ClosedLoopConfig config = SampleConfig(spec, design, i, &values);
      const ClosedLoop loop(config, /*enforce_assumptions=*/false);
      const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
      auto t0 = std::chrono::steady_clock::now();
      const RunSummary b = Simulate(loop, bound, ref);
      t_ref += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::vector<RunSummary> runs;
      for (Differences& d : methods) {
        t0 = std::chrono::steady_clock::now();
        runs.push_back(Simulate(loop, bound, d.options));
        d.wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      }
      bool ok = b.status.ok();
      for (const RunSummary& a : runs) ok = ok && a.status.ok();
      if (!ok) {
        ++failed;
        continue;
      }
      ++compared;
      steps_ref += b.stats.steps;
      for (std::size_t k = 0; k < methods.size(); ++k) {
        Differences& d = methods[k];
        const RunSummary& a = runs[k];
        d.steps += a.stats.steps;
        d.theta.push_back(Rel(a.theta_hat_final, b.theta_hat_final));
        d.e_abs.push_back(std::abs(a.e_norm_final - b.e_norm_final));
        d.e_floor.push_back(std::abs(a.e_norm_final - b.e_norm_final) / a.trajectory.floor_final);
        d.ratio.push_back(Rel(a.trajectory.e_scaled.value, b.trajectory.e_scaled.value));
        d.ratio_after.push_back(Rel(a.trajectory.e_scaled_after_transient.value,
                                    b.trajectory.e_scaled_after_transient.value));
        d.v_abs.push_back(Rel(a.trajectory.v_abs.value, b.trajectory.v_abs.value));
        d.d0.push_back(Rel(a.trajectory.d0.value, b.trajectory.d0.value));
      }
    }
    const double n = static_cast<double>(std::max(compared, 1L));
    const double runs = static_cast<double>(spec.samples);
    std::printf("study %s: %llu samples (%ld not reaching the end in some run), horizon %g s\n",
                spec.name.c_str(), static_cast<unsigned long long>(spec.samples), failed,
                spec.simulation.horizon);
    std::printf("  reference cvode rtol 1e-10: %.3f ms, %.0f steps per run\n", 1e3 * t_ref / runs,
                static_cast<double>(steps_ref) / n);
    for (const Differences& d : methods) {
      std::printf("  %s rtol %g: %.3f ms, %.0f steps per run\n", ToString(d.method).c_str(),
                  d.options.integrator.rtol, 1e3 * d.wall / runs, static_cast<double>(d.steps) / n);
      std::printf("  %-34s %10s %10s %10s %10s\n", ("  " + ToString(d.method) + " - reference").c_str(),
                  "median", "95%", "99%", "max");
      Print("theta_hat(T), relative", d.theta);
      Print("|e(T)|, absolute", d.e_abs);
      Print("|e(T)|, in units of the floor", d.e_floor);
      Print("max ratio (34), relative", d.ratio);
      Print("max ratio after transient, rel.", d.ratio_after);
      Print("max |v|, relative", d.v_abs);
      Print("empirical d0, relative", d.d0);
    }
    std::fflush(stdout);
  }
  return 0;
}
