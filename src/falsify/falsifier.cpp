#include "falsify/falsifier.hpp"

#include <tbb/parallel_for.h>

#include <atomic>
#include <functional>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <new>

#include "core/validate.hpp"
#include "study/design.hpp"
#include "study/metrics.hpp"
#include "study/runner.hpp"
#include "study/stats.hpp"

namespace trackbound {

namespace {
constexpr std::uint32_t kStreamFalsifyRandom = 4;  // after the study's own streams (design.hpp)

constexpr Measure kMeasures[] = {
    Measure::kRatioCertified, Measure::kRatioCertifiedAfterTransient, Measure::kRatioEmpirical,
    Measure::kRatioEmpiricalAfterTransient, Measure::kThetaTildeRatio, Measure::kVRatio,
    Measure::kENormMaxAfterTransient, Measure::kENormFinal, Measure::kItae, Measure::kRms,
    Measure::kVAbsMax, Measure::kUAbsMax,
};

const char* MetricName(Measure m) {
  switch (m) {
    case Measure::kRatioCertified: return "ratio_certified";
    case Measure::kRatioCertifiedAfterTransient: return "ratio_certified_after_transient";
    case Measure::kRatioEmpirical: return "ratio_empirical";
    case Measure::kRatioEmpiricalAfterTransient: return "ratio_empirical_after_transient";
    case Measure::kThetaTildeRatio: return "theta_tilde_ratio";
    case Measure::kVRatio: return "v_ratio";
    case Measure::kENormMaxAfterTransient: return "e_norm_max_after_transient";
    case Measure::kENormFinal: return "e_norm_final";
    case Measure::kItae: return "itae";
    case Measure::kRms: return "rms";
    case Measure::kVAbsMax: return "v_abs_max";
    case Measure::kUAbsMax: return "u_abs_max";
  }
  return "?";
}

// The searched value: bound ratios against bound_scale · B; NaN (nothing simulated) counts as 0.
double Value(const FalsifySpec& spec, const SampleResult& r) {
  double v = FindMetric(MetricName(spec.measure))->get(r);
  if (IsBoundRatio(spec.measure)) v /= spec.bound_scale;
  return std::isfinite(v) ? v : 0.0;
}

// A run of SimulateSampled stopped by its divergence test (or a state that was not finite).
bool Diverged(const RunSummary& run) { return run.status.code == SimStatusCode::kNonFiniteState; }

bool Certified(Measure m) {
  return m == Measure::kRatioCertified || m == Measure::kRatioCertifiedAfterTransient;
}
bool AfterTransient(Measure m) {
  return m == Measure::kRatioCertifiedAfterTransient || m == Measure::kRatioEmpiricalAfterTransient;
}

// (34) for one run against bound_scale · B of the measure's reading, beyond the floor.
// sigma1: the point's own (a design constant may be a dimension of the box).
bool Violates(const StudySpec& study, double sigma1, const FalsifySpec& spec, const RunSummary& run, const RunChecks& checks, const std::vector<double>* reference) {
  if (run.trajectory.broken != InvariantBreak::kNone) return false;
  const double bound0 = (Certified(spec.measure) ? checks.certified : checks.empirical).bound0;
  const Reading j = JudgeBound(run, sigma1, spec.bound_scale * bound0, reference,
                               AfterTransient(spec.measure) ? study.simulation.transient : 0.0);
  return j.judgement == Judgement::kViolates;
}
}  // namespace

std::optional<Measure> ParseMeasure(const std::string& name) {
  for (Measure m : kMeasures) {
    if (name == MetricName(m)) return m;
  }
  return std::nullopt;
}

std::string ToString(Measure m) { return MetricName(m); }

std::string MeasureNames() {
  std::string names;
  for (Measure m : kMeasures) names += (names.empty() ? "" : ", ") + std::string(MetricName(m));
  return names;
}

bool IsReadingOf34(Measure m) {
  return m == Measure::kRatioCertified || m == Measure::kRatioCertifiedAfterTransient ||
         m == Measure::kRatioEmpirical || m == Measure::kRatioEmpiricalAfterTransient;
}

bool IsBoundRatio(Measure m) {
  return IsReadingOf34(m) || m == Measure::kThetaTildeRatio || m == Measure::kVRatio;
}

std::string FalsifiedKind(Measure m, double bound_scale, bool outside_theorem) {
  if (outside_theorem) return "outside_theorem";
  if (bound_scale != 1.0 || !IsReadingOf34(m)) return "falsified";
  return Certified(m) ? "counterexample" : "suspected";
}

SearchBox MakeSearchBox(const StudySpec& study, double tail) {
  if (!(tail > 0.0 && tail < 0.5)) ThrowViolation("falsify.tail", tail, "0 < tail < 0.5");
  SearchBox box;
  const auto add = [&](const std::string& name, const Uncertain& q) {
    const auto [lo, hi] = SearchRange(q, tail);
    if (!(lo < hi)) ThrowViolation(name, Describe(q), "a range lo < hi to search");
    box.names.push_back(name);
    const Grid* grid = std::get_if<Grid>(&q);  // a grid axis is searched over its whole range
    box.variables.push_back(DesignVariable{name, lo, hi, std::holds_alternative<LogUniform>(q) || (grid && grid->log)});
  };
  for (const UncertainParameter& p : study.parameters) add(p.name, p.distribution);
  if (study.noise.components > 0 && !IsFixed(study.noise.rms)) add("noise_rms", study.noise.rms);
  if (box.names.empty()) {
    ThrowViolation("study", "no uncertain parameter", "at least one distribution to search over");
  }
  return box;
}

FalsifyEvaluation EvaluatePoint(const StudySpec& study, const FalsifySpec& spec,
                                const std::vector<double>& x, long* confirmation_simulations) {
  FalsifyEvaluation e;
  e.x = x;
  StudySpec s = study;
  s.envelope_points = 0;
  const auto run = [&](const StudySpec& with, bool confirm) {
    ClosedLoopConfig config;
    try {
      config = ConfigAt(with, x);
    } catch (const std::bad_alloc&) {
      throw OutOfMemory(OutOfMemoryMessage("a falsification point", with.simulation));
    } catch (const std::exception& err) {
      SampleResult r;
      r.checks.cls = RunClass::kAssumptionNotMet;
      r.checks.assumptions = err.what();
      return r;
    }
    try {
      return RunLoop(with, config, 0, x, nullptr, confirm, /*keep_grids=*/true);
    } catch (const OutOfMemory&) {  // RunLoop names a sample; here it is a point of the search
      throw OutOfMemory(OutOfMemoryMessage("a falsification point", with.simulation));
    }
  };
  const SampleResult r = run(s, /*confirm=*/true);
  e.ratio_certified = r.checks.certified.ratio;
  e.ratio_certified_after_transient = r.checks.certified.ratio_after_transient;
  e.ratio_empirical = r.checks.empirical.ratio;
  e.cls = r.cls;
  e.measure = Value(spec, r);
  // Outside Theorem 1 (an implementation): there is no verdict to take from the decision table,
  // and a loop the simulation stopped as diverging falsifies any requirement.
  const bool outside = r.cls == RunClass::kOutsideTheorem;
  e.diverged = outside && Diverged(r.summary);
  confirmation_simulations[0] += (r.rerun ? 1 : 0) + (r.third ? 1 : 0);
  e.candidate = r.checks.cls != RunClass::kAssumptionNotMet && (e.measure > spec.threshold || e.diverged);
  if (!e.candidate) return e;
  if (!outside && spec.bound_scale == 1.0 &&
      (spec.measure == Measure::kRatioCertified || spec.measure == Measure::kRatioEmpirical)) {
    // Exactly the study's verdict: the decision table's class.
    e.confirmed = spec.measure == Measure::kRatioCertified
                      ? r.cls == RunClass::kViolatesCertified
                      : (r.cls == RunClass::kViolatesCertified || r.cls == RunClass::kViolatesEmpiricalOnly);
    e.confirm_measure = r.rerun ? Value(spec, SampleResult{.summary = r.rerun_summary, .checks = r.rerun_checks}) : kNaN;
    return e;
  }
  // A second integration at 100x tighter tolerances: the study's own rerun when it made one,
  // else one made here.
  SampleResult second;
  if (r.rerun) {
    second.summary = r.rerun_summary;
    second.checks = r.rerun_checks;
  } else {
    StudySpec tight = s;
    tight.simulation = ConfirmationOptions(s.simulation);
    const SampleResult c = run(tight, /*confirm=*/false);
    ++*confirmation_simulations;
    second.summary = c.summary;
    second.checks = c.checks;
  }
  e.confirm_measure = Value(spec, second);
  if (outside) {
    // Both integrations show it: the bound (34) is a comparison here (no floor, no invariants),
    // so the measure itself is compared, or both runs diverged.
    e.confirmed = e.confirm_measure > spec.threshold || Diverged(second.summary);
  } else if (IsReadingOf34(spec.measure)) {
    const double sigma1 = ConfigAt(s, x).controller.sigma1;
    e.confirmed = Violates(s, sigma1, spec, r.summary, r.checks, nullptr) &&
                  Violates(s, sigma1, spec, second.summary, second.checks, &r.summary.grid_e_norm);
  } else {
    e.confirmed = e.confirm_measure > spec.threshold &&
                  r.summary.trajectory.broken == InvariantBreak::kNone &&
                  second.summary.trajectory.broken == InvariantBreak::kNone;
  }
  return e;
}

namespace {

// The better of two points: a confirmed one before any unconfirmed, then a diverged loop before
// one that did not diverge, then the larger measure.
bool Better(const FalsifyEvaluation& e, const FalsifyEvaluation& b) {
  if (e.confirmed != b.confirmed) return e.confirmed;
  if (e.diverged != b.diverged) return e.diverged;
  return e.measure > b.measure;
}

void Finish(FalsifyRun& run) {
  run.simulations = static_cast<long>(run.history.size());
  run.best = 0;
  for (std::size_t i = 0; i < run.history.size(); ++i) {
    if (!run.simulations_to_falsify && run.history[i].confirmed) run.simulations_to_falsify = static_cast<long>(i) + 1;
    if (Better(run.history[i], run.history[run.best])) run.best = i;
  }
}

// The optimizer hands back its start point through log/exp for log-scale variables.
bool SamePoint(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!(std::abs(a[i] - b[i]) <= 1e-12 * std::max(std::abs(a[i]), std::abs(b[i])))) return false;
  }
  return true;
}

FalsifyRun SearchRun(const StudySpec& study, const FalsifySpec& spec, const SearchBox& box,
                     const std::vector<std::vector<double>>& warm_starts, int repeat,
                     const std::function<void()>& tick) {
  FalsifyRun run;
  run.repeat = repeat;
  run.seed = spec.optimizer.seed + static_cast<unsigned>(repeat);
  const auto stop_now = [&](const FalsifyEvaluation& e) {
    return static_cast<long>(run.history.size()) >= spec.budget ||
           (spec.stop_at_falsification && e.confirmed);
  };
  // Warm start: the given points first, then the global phase from the best of them.
  std::optional<FalsifyEvaluation> start;
  for (const std::vector<double>& w : warm_starts) {
    FalsifyEvaluation e = EvaluatePoint(study, spec, w, &run.confirmation_simulations);
    tick();
    e.phase = "warm";
    run.history.push_back(e);
    if (!start || e.measure > start->measure) start = e;
    if (stop_now(e)) {
      Finish(run);
      return run;
    }
  }
  // Rounds of global search + local polish until the budget is spent or a counterexample stops
  // the search: a polish that converges early (XTOL_REACHED) leaves budget for a restart, which
  // starts from the best point so far with the next seed.
  bool reuse_start = start.has_value();  // a round's first evaluation is its start point
  for (int round = 0; static_cast<long>(run.history.size()) < spec.budget; ++round) {
    OptimizerOptions o = spec.optimizer;
    // Seeds of repeat r: seed + r, then + R, + 2R, ... in later rounds (never another repeat's).
    o.seed = run.seed + static_cast<unsigned>(round * std::max(spec.repeat, 1));
    o.max_evaluations = spec.budget - static_cast<long>(run.history.size()) + (reuse_start ? 1 : 0);
    o.epigraph = false;
    if (start) o.start = start->x;
    const std::size_t first_record = run.history.size();
    const bool reused = reuse_start;
    bool stop = false;
    const MinimaxProblem problem = [&](const std::vector<double>& x) {
      EvaluationResult r;
      if (reuse_start && start && SamePoint(x, start->x)) {
        reuse_start = false;  // already simulated and counted
        r.values = {-start->measure};
        return r;
      }
      reuse_start = false;
      FalsifyEvaluation e = EvaluatePoint(study, spec, x, &run.confirmation_simulations);
      tick();
      e.phase = "search";
      run.history.push_back(e);
      r.values = {-e.measure};  // maximise the measure
      stop = stop_now(e);
      r.stop = stop;
      return r;
    };
    const OptimizationResult opt = MinimizeMax(box.variables, problem, o);
    run.global_result += (round ? "; " : "") + opt.global_result;
    run.local_result += (round ? "; " : "") + opt.local_result;
    // Label this round's simulations with the optimizer's phases (one record per problem call;
    // a reused start point is the round's first record and has no simulation of its own).
    std::size_t record = reused ? 1 : 0;
    for (std::size_t i = first_record; i < run.history.size(); ++i) {
      run.history[i].phase = record < opt.history.size() ? opt.history[record].phase : "global";
      ++record;
    }
    if (stop) break;
    if (run.history.size() == first_record) {
      // The round only re-evaluated its start point (a budget too small for a population):
      // one last round from the centre of the box, which always simulates.
      if (!start) break;
      start.reset();
      reuse_start = false;
      continue;
    }
    // The next round starts from the best point so far.
    std::size_t best = 0;
    for (std::size_t i = 0; i < run.history.size(); ++i) {
      if (run.history[i].measure > run.history[best].measure) best = i;
    }
    start = run.history[best];
    reuse_start = true;
  }
  Finish(run);
  return run;
}

FalsifyRun RandomRun(const StudySpec& study, const FalsifySpec& spec, const SearchBox& box, int repeat,
                     const std::function<void()>& tick) {
  FalsifyRun run;
  run.repeat = repeat;
  run.seed = spec.optimizer.seed + static_cast<unsigned>(repeat);
  const std::size_t d = box.variables.size();
  for (long k = 0; k < spec.budget; ++k) {
    std::vector<double> x(d);
    for (std::size_t j = 0; j < d; ++j) {
      const DesignVariable& v = box.variables[j];
      const double u = StreamUniform(study.seed ^ (0x9e3779b97f4a7c15ULL * (run.seed + 1ULL)),
                                     static_cast<std::uint64_t>(k), kStreamFalsifyRandom, j);
      x[j] = v.log_scale ? std::exp(std::log(v.lo) + u * (std::log(v.hi) - std::log(v.lo)))
                         : v.lo + u * (v.hi - v.lo);
    }
    FalsifyEvaluation e = EvaluatePoint(study, spec, x, &run.confirmation_simulations);
    tick();
    e.phase = "random";
    run.history.push_back(e);
    if (spec.stop_at_falsification && e.confirmed) break;
  }
  Finish(run);
  return run;
}

}  // namespace

MethodStats Summarise(const std::vector<FalsifyRun>& runs) {
  MethodStats m;
  m.runs = static_cast<int>(runs.size());
  std::vector<double> sims;
  for (const FalsifyRun& r : runs) {
    if (r.simulations_to_falsify) sims.push_back(static_cast<double>(*r.simulations_to_falsify));
    if (!r.history.empty()) {
      const double b = r.history[r.best].measure;
      if (!(b <= m.best_measure)) m.best_measure = b;  // NaN start
    }
  }
  m.falsified = static_cast<int>(sims.size());
  m.rate = m.runs > 0 ? static_cast<double>(m.falsified) / m.runs : 0.0;
  if (!sims.empty()) {
    double sum = 0.0;
    for (double s : sims) sum += s;
    m.mean_simulations = sum / static_cast<double>(sims.size());
    m.median_simulations = Quantile(sims, 0.5);
  }
  return m;
}

namespace {
std::string PackRun(const FalsifyRun& r) {
  Packer p;
  p.Put(r.repeat);
  p.Put(r.seed);
  p.Put(r.simulations);
  p.Put(r.confirmation_simulations);
  p.Put(r.simulations_to_falsify.has_value());
  p.Put(r.simulations_to_falsify.value_or(0));
  p.Put(r.best);
  p.PutString(r.global_result);
  p.PutString(r.local_result);
  p.Put<std::uint64_t>(r.history.size());
  for (const FalsifyEvaluation& e : r.history) {
    p.PutDoubles(e.x);
    for (double v : {e.measure, e.ratio_certified, e.ratio_certified_after_transient, e.ratio_empirical,
                     e.confirm_measure}) {
      p.Put(v);
    }
    p.Put(static_cast<int>(e.cls));
    p.Put(e.diverged);
    p.Put(e.candidate);
    p.Put(e.confirmed);
    p.PutString(e.phase);
  }
  return std::move(p.bytes());
}

FalsifyRun UnpackRun(const std::string& bytes) {
  Unpacker u(bytes);
  FalsifyRun r;
  r.repeat = u.Get<int>();
  r.seed = u.Get<unsigned>();
  r.simulations = u.Get<long>();
  r.confirmation_simulations = u.Get<long>();
  const bool falsified = u.Get<bool>();
  const long to_falsify = u.Get<long>();
  if (falsified) r.simulations_to_falsify = to_falsify;
  r.best = u.Get<std::size_t>();
  r.global_result = u.GetString();
  r.local_result = u.GetString();
  r.history.resize(static_cast<std::size_t>(u.Get<std::uint64_t>()));
  for (FalsifyEvaluation& e : r.history) {
    e.x = u.GetDoubles();
    for (double* v : {&e.measure, &e.ratio_certified, &e.ratio_certified_after_transient, &e.ratio_empirical,
                      &e.confirm_measure}) {
      *v = u.Get<double>();
    }
    e.cls = static_cast<RunClass>(u.Get<int>());
    e.diverged = u.Get<bool>();
    e.candidate = u.Get<bool>();
    e.confirmed = u.Get<bool>();
    e.phase = u.GetString();
  }
  return r;
}
}  // namespace

FalsifyOutcome Falsify(const StudySpec& study, const FalsifySpec& spec,
                       const std::vector<std::vector<double>>& warm_starts, int threads, Distributor* dist,
                       const ProgressFn& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (spec.budget < 1) ThrowViolation("falsify.budget", spec.budget, ">= 1 simulation");
  if (spec.repeat < 1) ThrowViolation("falsify.repeat", static_cast<long>(spec.repeat), ">= 1");
  if (!(spec.bound_scale > 0.0)) ThrowViolation("falsify.bound_scale", spec.bound_scale, "> 0");
  if (!std::isfinite(spec.threshold)) ThrowViolation("falsify.threshold", spec.threshold, "finite");
  FalsifyOutcome out;
  out.box = MakeSearchBox(study, spec.tail);
  for (const std::vector<double>& w : warm_starts) {
    if (w.size() != out.box.names.size()) {
      ThrowViolation("warm start", static_cast<long>(w.size()), std::to_string(out.box.names.size()) + " parameter values");
    }
  }
  const int R = spec.repeat;
  out.search.resize(static_cast<std::size_t>(R));
  if (spec.random_baseline) out.random.resize(static_cast<std::size_t>(R));
  const int tasks = spec.random_baseline ? 2 * R : R;
  // One run per task, each serial (NLopt's random state is thread-local and nothing inside a run
  // is parallel), so every run is the same for any thread count.
  const std::vector<std::size_t> mine = LocalItems(dist, static_cast<std::size_t>(tasks));
  const auto slot = [&](std::size_t t) -> FalsifyRun& {
    const auto r = static_cast<std::size_t>(R);
    return t < r ? out.search[t] : out.random[t - r];
  };
  // Progress: simulations of this process's runs (warm starts included), from any worker.
  std::atomic<long> done{0};
  const long total = static_cast<long>(mine.size()) * spec.budget;
  const std::function<void()> tick = [&] {
    const long d = ++done;
    if (progress) progress(std::min(d, total), total);
  };
  tbb::task_arena arena(threads > 0 ? threads : tbb::info::default_concurrency());
  arena.execute([&] {
    tbb::parallel_for(std::size_t{0}, mine.size(), [&](std::size_t k) {
      const int t = static_cast<int>(mine[k]);
      slot(mine[k]) = t < R ? SearchRun(study, spec, out.box, warm_starts, t, tick)
                            : RandomRun(study, spec, out.box, t - R, tick);
    }, tbb::simple_partitioner{});
  });
  ShareItems(dist, static_cast<std::size_t>(tasks), /*to_all=*/false,
             [&](std::size_t t) { return PackRun(slot(t)); },
             [&](std::size_t t, const std::string& bytes) { slot(t) = UnpackRun(bytes); });
  if (dist != nullptr && !dist->root()) return out;  // rank 0 reports
  out.search_stats = Summarise(out.search);
  if (spec.random_baseline) out.random_stats = Summarise(out.random);
  bool have = false;
  const auto consider = [&](const std::vector<FalsifyRun>& runs, const char* method) {
    for (const FalsifyRun& r : runs) {
      if (r.history.empty()) continue;
      const FalsifyEvaluation& e = r.history[r.best];
      // A confirmed point beats any unconfirmed one (Better); the search is preferred on ties.
      const bool better = !have || Better(e, out.best);
      if (better) {
        out.best = e;
        out.best_method = method;
        have = true;
      }
    }
  };
  consider(out.search, "search");
  consider(out.random, "random");
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace trackbound
