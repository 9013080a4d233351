// The NDF integrator (the default) and CVODE, both at the study's tolerances, against CVODE at
// rtol 1e-10, atol 1e-13 on up to SAMPLES runs of every shipped study (issue 13's cross-check):
// the distribution of the differences in θ̂(T), ‖e(T)‖ and every sup a reading rests on, each
// against a stated tolerance, and the verdict each run would get on its own against the
// reference's. One thread; prints figures, asserts nothing. A study with more runs than SAMPLES
// gives its first SAMPLES (random designs: the same points a study of SAMPLES runs draws) or, for
// the structured designs (grid, centered, saltelli, morris), SAMPLES runs spread evenly over all
// of them. A sample is compared only if all three runs reach the end; the reference is skipped
// where a run at the study's tolerances did not, and taken at rtol 1e-9 where 1e-10 fails.
//
//   build/bench_crosscheck [SAMPLES] [STUDY.toml ...]   (default 1000, every studies/*.toml)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/bounds.hpp"
#include "io/study_file.hpp"
#include "sim/sampled.hpp"
#include "sim/simulate.hpp"
#include "study/runner.hpp"
#include "study/study.hpp"
#include "study/verdict.hpp"

using namespace trackbound;

namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

double Rel(double a, double b) {
  if (a == b) return 0.0;  // both zero (a sup never raised), or equal
  return std::abs(a - b) / std::max(std::abs(b), 1e-300);
}

// One compared quantity: its differences per sample and the tolerance it is read against.
struct Column {
  const char* name;
  double tolerance;
  std::vector<double> values;
  std::vector<std::uint64_t> samples;
};

void Print(const Column& c) {
  std::uint64_t over = 0, worst = 0;
  double largest = -1.0;
  for (std::size_t i = 0; i < c.values.size(); ++i) {
    if (c.values[i] > c.tolerance) ++over;
    if (c.values[i] > largest) {
      largest = c.values[i];
      worst = c.samples[i];
    }
  }
  std::printf("  %-34s %10.2e %10.2e %10.2e %10.2e %9.0e %6llu", c.name, Quantile(c.values, 0.5),
              Quantile(c.values, 0.95), Quantile(c.values, 0.99), Quantile(c.values, 1.0), c.tolerance,
              static_cast<unsigned long long>(over));
  if (largest > c.tolerance) std::printf("  (largest: sample %llu)", static_cast<unsigned long long>(worst));
  std::printf("\n");
}

// The class of one run judged alone (no reference run), as the study path first sees it; the two
// violations are one. A run alone within a factor 1 + kSingleRunMargin below the bound is
// inconclusive (study/verdict.hpp), the reference judged alone too.
std::string Short(RunClass c) {
  if (c == RunClass::kViolatesCertified || c == RunClass::kViolatesEmpiricalOnly) return "violates";
  return ToString(c);
}

std::vector<std::string> ShippedStudies() {
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(TRACKBOUND_SOURCE_DIR "/studies")) {
    if (entry.path().extension() == ".toml") files.push_back(entry.path().string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

int main(int argc, char** argv) {
  const std::uint64_t limit = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 1000;
  std::vector<std::string> files;
  for (int i = 2; i < argc; ++i) files.emplace_back(argv[i]);
  if (files.empty()) files = ShippedStudies();
  for (const std::string& path : files) {
    StudySpec spec;
    try {
      spec = io::LoadStudyFile(path);
    } catch (const std::exception& e) {
      std::printf("study %s: not read: %s\n", path.c_str(), e.what());
      continue;
    }
    const bool structured = IsStructured(spec.design);
    const std::uint64_t total = spec.samples;
    if (!structured) spec.samples = std::min(spec.samples, limit);
    const Design design = MakeDesign(spec);
    std::vector<std::uint64_t> indices;
    const std::uint64_t count = std::min(total, limit);
    for (std::uint64_t j = 0; j < count; ++j) {
      indices.push_back(structured ? static_cast<std::uint64_t>(static_cast<double>(j) * static_cast<double>(total) /
                                                                static_cast<double>(count))
                                   : j);
    }
    SimulationOptions ref = spec.simulation;
    ref.integrator.method = Method::kCvode;
    ref.integrator.rtol = 1e-10;
    ref.integrator.atol = 1e-13;
    // The defaults' budget (2e6 steps, 2e7 evaluations), 80 times what Example 1's reference takes:
    // a reference that needs more (a boundary layer of (21) thinner than its resolution, where
    // CVODE at rtol 1e-10 crawls) leaves its sample not compared rather than taking minutes.
    ref.integrator.max_steps = IntegratorOptions{}.max_steps;
    ref.integrator.max_rhs_evals = IntegratorOptions{}.max_rhs_evals;
    // Tolerances: θ̂(T) within 100 rtol; ‖e(T)‖ within its floor (the margin every window of
    // (34) is judged with); the sups within 1e-3, relative, and the one-integration rule of
    // study/verdict.hpp (a hold needs a factor 1 + kSingleRunMargin to spare) read directly: the
    // reference's sup of ‖e‖e^{σ1t} may not exceed a first run's by that factor.
    const double rtol = spec.simulation.integrator.rtol;
    struct Differences {
      Method method;
      SimulationOptions options;
      std::vector<Column> columns;
      double sup_over_first = 0.0, first_over_sup = 0.0;  // largest ref/first and first/ref
      std::uint64_t sup_over_first_sample = 0, first_over_sup_sample = 0;
      std::map<std::pair<std::string, std::string>, long> verdicts;  // (alone, reference) → count
      double wall = 0.0;
      long steps = 0;
    };
    std::vector<Differences> methods;
    for (Method m : {Method::kNdf, Method::kCvode}) {
      Differences d{m, spec.simulation, {}};
      d.options.integrator.method = m;
      d.columns = {{"theta_hat(T), relative", 100.0 * rtol, {}, {}},
                   {"|e(T)|, in units of the floor", 1.0, {}, {}},
                   {"max ratio (34), relative", 1e-3, {}, {}},
                   {"max ratio after transient, rel.", 1e-3, {}, {}},
                   {"max |e| after transient, rel.", 1e-3, {}, {}},
                   {"max |v|, relative", 1e-3, {}, {}},
                   {"max |u|, relative", 1e-3, {}, {}},
                   {"max ratio (36), relative", 1e-3, {}, {}},
                   {"empirical d0, relative", 1e-3, {}, {}}};
      methods.push_back(d);
    }
    double t_ref = 0.0;
    long steps_ref = 0, failed = 0, ref_failed = 0, ref_looser = 0, compared = 0;
    for (std::uint64_t i : indices) {
      std::vector<double> values;
      const ClosedLoopConfig config = SampleConfig(spec, design, i, &values);
      const SampleLoop sample(config, spec.simulation.horizon);  // as the runner sets it up
      const std::string& assumptions = sample.assumptions;
      const ClosedLoop& loop = sample.loop;
      const double d0 = sample.d0;
      const TheoremBound& bound = sample.bound;
      std::vector<RunSummary> runs;
      bool ok = true;
      for (Differences& d : methods) {
        const auto t0 = std::chrono::steady_clock::now();
        runs.push_back(Simulate(loop, bound, d.options));
        const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        d.wall += dt;
        ok = ok && runs.back().status.ok();
      }
      if (!ok) {
        ++failed;
        continue;
      }
      const auto t0 = std::chrono::steady_clock::now();
      RunSummary b = Simulate(loop, bound, ref);
      if (!b.status.ok()) {
        // A jump of the right-hand side (a d(t) with sign(), as in pendulum_friction) that CVODE
        // cannot step over at rtol 1e-10 (its error test fails at h ~ 1e-11): 1e-9, still 1000
        // times the study's tolerance, before the sample is given up.
        SimulationOptions looser = ref;
        looser.integrator.rtol = 1e-9;
        looser.integrator.atol = 1e-12;
        b = Simulate(loop, bound, looser);
        if (b.status.ok()) ++ref_looser;
      }
      t_ref += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (!b.status.ok()) {
        ++ref_failed;
        continue;
      }
      ++compared;
      steps_ref += b.stats.steps;
      const RunChecks ref_checks = CheckRun(loop, b, d0, assumptions);
      const bool outside = config.implementation.Active();
      for (std::size_t k = 0; k < methods.size(); ++k) {
        Differences& d = methods[k];
        const RunSummary& a = runs[k];
        const TrajectoryRecord &x = a.trajectory, &y = b.trajectory;
        d.steps += a.stats.steps;
        const double diffs[] = {Rel(a.theta_hat_final, b.theta_hat_final),
                                std::abs(a.e_norm_final - b.e_norm_final) / x.floor_final,
                                Rel(x.e_scaled.value, y.e_scaled.value),
                                Rel(x.e_scaled_after_transient.value, y.e_scaled_after_transient.value),
                                Rel(x.e_norm_after_transient.value, y.e_norm_after_transient.value),
                                Rel(x.v_abs.value, y.v_abs.value),
                                Rel(x.u_abs.value, y.u_abs.value),
                                Rel(x.v_ratio.value, y.v_ratio.value),
                                Rel(x.d0.value, y.d0.value)};
        for (std::size_t c = 0; c < d.columns.size(); ++c) {
          if (c == 1 && !(x.floor_final > 0.0)) continue;  // the sampled path keeps no floor
          d.columns[c].values.push_back(diffs[c]);
          d.columns[c].samples.push_back(i);
        }
        for (const auto& [p, q] : {std::pair{x.e_scaled.value, y.e_scaled.value},
                                   std::pair{x.e_scaled_after_transient.value, y.e_scaled_after_transient.value}}) {
          if (!(p > 0.0 && q > 0.0)) continue;
          if (q / p > d.sup_over_first) {
            d.sup_over_first = q / p;
            d.sup_over_first_sample = i;
          }
          if (p / q > d.first_over_sup) {
            d.first_over_sup = p / q;
            d.first_over_sup_sample = i;
          }
        }
        const RunChecks alone = CheckRun(loop, a, d0, assumptions);
        const std::string first = outside ? std::string("outside_theorem") : Short(alone.cls);
        const std::string reference = outside ? std::string("outside_theorem") : Short(ref_checks.cls);
        ++d.verdicts[{first, reference}];
      }
    }
    const double n = static_cast<double>(std::max(compared, 1L));
    const double runs = static_cast<double>(indices.size());
    std::printf("study %s: %zu of %llu runs%s, horizon %g s; not compared: %ld (a run at the study's"
                " tolerances not reaching the end), %ld (the reference not reaching it)\n",
                spec.name.c_str(), indices.size(), static_cast<unsigned long long>(total),
                structured && count < total ? " (spread over the design)" : "", spec.simulation.horizon, failed,
                ref_failed);
    // With an [implementation] the runs take the sampled path, whose integrator between samples is
    // SampledMethod's (explicit Runge–Kutta): the NDF and CVODE are not involved there.
    const bool sampled = HasImplementation(spec);
    const auto label = [&](Method m) { return sampled ? SampledMethod(m) + " (sampled path)" : ToString(m); };
    std::printf("  reference %s rtol 1e-10: %.3f ms, %.0f steps per compared run", label(Method::kCvode).c_str(),
                compared > 0 ? 1e3 * t_ref / n : 0.0, static_cast<double>(steps_ref) / n);
    if (ref_looser > 0) std::printf(" (%ld of them at rtol 1e-9: 1e-10 did not reach the end)", ref_looser);
    std::printf("\n");
    for (const Differences& d : methods) {
      std::printf("  %s rtol %g: %.3f ms per run, %.0f steps per compared run\n", label(d.method).c_str(),
                  d.options.integrator.rtol, 1e3 * d.wall / runs, static_cast<double>(d.steps) / n);
      std::printf("  %-34s %10s %10s %10s %10s %9s %6s\n", ("  " + label(d.method) + " - reference").c_str(),
                  "median", "95%", "99%", "max", "tolerance", "over");
      for (const Column& c : d.columns) Print(c);
      std::printf("  sup of |e|e^(s1 t), reference / this run: largest %.4f (sample %llu; the rule allows %.1f);"
                  " this run / reference: largest %.4f (sample %llu)\n",
                  d.sup_over_first, static_cast<unsigned long long>(d.sup_over_first_sample),
                  1.0 + kSingleRunMargin, d.first_over_sup,
                  static_cast<unsigned long long>(d.first_over_sup_sample));
      std::printf("  reading of (34) on this run alone -> on the reference:");
      for (const auto& [key, c] : d.verdicts) std::printf(" %s->%s %ld;", key.first.c_str(), key.second.c_str(), c);
      std::printf("\n");
    }
    std::fflush(stdout);
  }
  return 0;
}
