#include "tune/tuner.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <new>

#include "core/bounds.hpp"
#include "core/validate.hpp"
#include "study/runner.hpp"

namespace trackbound {

std::string ToString(TuneMetric m) {
  switch (m) {
    case TuneMetric::kMaxErrorAfterTransient: return "e_norm_max_after_transient";
    case TuneMetric::kItae: return "itae";
    case TuneMetric::kRms: return "rms";
  }
  return "?";
}

std::string ToString(EffortMetric e) {
  switch (e) {
    case EffortMetric::kNone: return "none";
    case EffortMetric::kMaxV: return "v_abs_max";
    case EffortMetric::kV2Integral: return "v2_integral";
  }
  return "?";
}

ControllerParams ApplyDesign(const ControllerParams& base, const TuneSpec& spec,
                             const std::vector<double>& x) {
  ControllerParams p = base;
  double gap = base.sigma2 - base.sigma1;
  bool gap_tuned = false;
  for (std::size_t i = 0; i < spec.variables.size(); ++i) {
    const std::string& n = spec.variables[i].name;
    if (n == "sigma1") p.sigma1 = x[i];
    else if (n == "sigma2") {
      gap = x[i];
      gap_tuned = true;
    } else if (n == "l") p.l = x[i];
    else if (n == "gamma") p.gamma = x[i];
  }
  // σ2 = σ1 + Δ with Δ > 0: σ2 > σ1 by construction. With σ2 fixed, the σ1 bounds stay below it.
  p.sigma2 = gap_tuned ? p.sigma1 + gap : base.sigma2;
  return p;
}

std::vector<double> BaseDesign(const ControllerParams& base, const TuneSpec& spec) {
  std::vector<double> x;
  for (const DesignVariable& v : spec.variables) {
    if (v.name == "sigma1") x.push_back(base.sigma1);
    else if (v.name == "sigma2") x.push_back(base.sigma2 - base.sigma1);
    else if (v.name == "l") x.push_back(base.l);
    else x.push_back(base.gamma);
  }
  return x;
}

ScenarioSet MakeScenarios(const StudySpec& study, std::uint64_t count, std::uint64_t seed) {
  StudySpec s = study;
  s.samples = count;
  s.seed = seed;
  const Design design = MakeDesign(s);
  ScenarioSet set;
  for (std::uint64_t i = 0; i < count; ++i) set.configs.push_back(SampleConfig(s, design, i, nullptr));
  return set;
}

namespace {
struct ScenarioValue {
  double value = 0.0;
  double v_abs_max = 0.0;
  bool failed = false;
  std::string message;
};

ScenarioValue RunScenario(const StudySpec& study, const TuneSpec& spec, const ClosedLoopConfig& base,
                          const ControllerParams& design) {
  ScenarioValue out;
  try {
    ClosedLoopConfig c = base;
    c.controller = design;
    const ClosedLoop loop(c, /*enforce_assumptions=*/false);
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop, study.simulation.horizon));
    SimulationOptions options = study.simulation;
    if (spec.scenario_max_steps > 0) options.integrator.max_steps = spec.scenario_max_steps;
    RunSummary s = Simulate(loop, bound, options);
    const bool broken = s.trajectory.broken != InvariantBreak::kNone;
    if ((!s.status.ok() && s.status.code != SimStatusCode::kMaxStepsExceeded) || broken) {
      // As in a study: a run that fails, or breaks an invariant a correct simulation cannot
      // break, at the study's tolerances is retried with the confirmation settings before it
      // counts as a failure.
      s = Simulate(loop, bound, ConfirmationOptions(options));
    }
    if (!s.status.ok()) {
      out.failed = true;
      out.message = ToString(s.status.code) + ": " + s.status.message;
      return out;
    }
    if (s.trajectory.broken != InvariantBreak::kNone) {
      out.failed = true;
      out.message = "inaccurate: " + s.trajectory.broken_message;
      return out;
    }
    switch (spec.metric) {
      case TuneMetric::kMaxErrorAfterTransient: out.value = s.e_norm_max_after_transient(); break;
      case TuneMetric::kItae: out.value = s.itae; break;
      case TuneMetric::kRms: out.value = s.rms; break;
    }
    if (spec.effort == EffortMetric::kMaxV) out.value += spec.effort_weight * s.v_abs_max();
    if (spec.effort == EffortMetric::kV2Integral) out.value += spec.effort_weight * s.v2_integral;
    out.v_abs_max = s.v_abs_max();
    if (!std::isfinite(out.value)) {
      out.failed = true;
      out.message = "metric not finite";
    }
  } catch (const std::bad_alloc&) {
    // The machine's limit, not the design's: never an infeasible design (study/runner.hpp).
    throw OutOfMemory(OutOfMemoryMessage("a tuning scenario", study.simulation));
  } catch (const std::exception& e) {
    out.failed = true;  // e.g. A + σ1 I + B k not Hurwitz for this σ1
    out.message = e.what();
  }
  return out;
}
}  // namespace

EvaluationResult EvaluateDesign(const StudySpec& study, const TuneSpec& spec, const ScenarioSet& set,
                                const std::vector<double>& x, int threads, Distributor* dist,
                                bool stop_at_failure) {
  const ControllerParams design = ApplyDesign(study.base.controller, spec, x);
  const std::size_t n = set.configs.size();
  std::vector<ScenarioValue> values(n);
  const std::vector<std::size_t> mine = LocalItems(dist, n);
  // The lowest scenario index that failed on this rank so far (n: none).
  std::atomic<std::size_t> lowest_failed{n};
  std::atomic<long> runs{0};
  tbb::task_arena arena(threads > 0 ? threads : tbb::info::default_concurrency());
  arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, mine.size(), [&](std::size_t k) {
      const std::size_t i = mine[k];
      if (stop_at_failure && i > lowest_failed.load()) {
        values[i].failed = true;
        values[i].message = "not run: a scenario before it failed";
        return;
      }
      ControllerParams p = design;
      p.theta_hat0 = set.configs[i].controller.theta_hat0;  // a sampled θ̂(0) stays the scenario's
      values[i] = RunScenario(study, spec, set.configs[i], p);
      ++runs;
      if (values[i].failed) {
        std::size_t seen = lowest_failed.load();
        while (i < seen && !lowest_failed.compare_exchange_weak(seen, i)) {
        }
      }
    });
  });
  // Every rank needs every value: each rank's optimizer takes the same step.
  ShareItems(
      dist, n, /*to_all=*/true,
      [&](std::size_t i) {
        Packer p;
        p.Put(values[i].value);
        p.Put(values[i].v_abs_max);
        p.Put(values[i].failed);
        p.PutString(values[i].message);
        return std::move(p.bytes());
      },
      [&](std::size_t i, const std::string& bytes) {
        Unpacker u(bytes);
        values[i].value = u.Get<double>();
        values[i].v_abs_max = u.Get<double>();
        values[i].failed = u.Get<bool>();
        values[i].message = u.GetString();
      });
  EvaluationResult r;
  r.runs = runs.load();
  for (const ScenarioValue& v : values) {
    if (v.failed) {
      r.failed = true;
      if (r.message.empty()) r.message = v.message;
    }
    r.values.push_back(v.value);
    if (spec.v_max) r.constraints.push_back(v.v_abs_max - *spec.v_max);
  }
  return r;
}

TuneOutcome Tune(const StudySpec& study, const TuneSpec& spec, int threads, Distributor* dist,
                 const std::function<void(long done, long total)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (dist != nullptr && dist->size() > 1 && spec.optimizer.max_seconds > 0.0) {
    ThrowViolation("tune.max_seconds", spec.optimizer.max_seconds,
                   "0 under MPI (a wall-clock limit would stop the ranks at different evaluations; use max_evaluations)");
  }
  TuneOutcome out;
  const ScenarioSet in_sample = MakeScenarios(study, static_cast<std::uint64_t>(spec.scenarios), study.seed);
  long evaluations = 0;
  const long total = spec.optimizer.max_evaluations + 2;
  out.optimization = MinimizeMax(
      spec.variables,
      [&](const std::vector<double>& x) {
        EvaluationResult r = EvaluateDesign(study, spec, in_sample, x, threads, dist, /*stop_at_failure=*/true);
        if (progress) progress(std::min(++evaluations, total), total);
        return r;
      },
      spec.optimizer);
  out.paper_x = BaseDesign(study.base.controller, spec);
  // The out-of-sample check gives both designs the study's own step budget: the tuning budget
  // scenario_max_steps is a cost limit of the search, not a property of the designs.
  TuneSpec unlimited = spec;
  unlimited.scenario_max_steps = 0;
  const auto worst = [&](const ScenarioSet& set, const std::vector<double>& x, bool* failed,
                         std::string* message, const TuneSpec& with) {
    const EvaluationResult r = EvaluateDesign(study, with, set, x, threads, dist);
    *failed = r.failed;
    *message = r.message;
    return r.values.empty() ? kNaN : *std::max_element(r.values.begin(), r.values.end());
  };
  bool ignored = false;
  std::string ignored_message;
  if (progress) progress(total - 2, total);  // the search may stop before its budget
  out.in_sample_worst = out.optimization.best_objective;
  out.paper_in_sample_worst = worst(in_sample, out.paper_x, &ignored, &ignored_message, spec);
  out.out_of_sample_count = static_cast<std::uint64_t>(spec.scenarios) * static_cast<std::uint64_t>(spec.out_of_sample_factor);
  const ScenarioSet fresh = MakeScenarios(study, out.out_of_sample_count, spec.out_of_sample_seed);
  if (out.optimization.feasible) {
    out.tuned_out_of_sample_worst = worst(fresh, out.optimization.best_x, &out.tuned_out_of_sample_failed,
                                          &out.tuned_out_of_sample_message, unlimited);
  } else {
    out.tuned_out_of_sample_failed = true;
    out.tuned_out_of_sample_worst = kNaN;
  }
  if (progress) progress(total - 1, total);
  out.paper_out_of_sample_worst = worst(fresh, out.paper_x, &out.paper_out_of_sample_failed,
                                        &out.paper_out_of_sample_message, unlimited);
  if (progress) progress(total, total);
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace trackbound
