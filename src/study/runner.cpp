#include "study/runner.hpp"

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/version.h>

#include <boost/version.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <new>

#include "core/validate.hpp"
#include "study/stats.hpp"

#include "study/tsan.hpp"

namespace trackbound {

std::string LibraryVersions() {
  return "SUNDIALS " + SundialsVersion() + "; oneTBB " + std::to_string(TBB_VERSION_MAJOR) + "." +
         std::to_string(TBB_VERSION_MINOR) + "; Boost " + std::to_string(BOOST_VERSION / 100000) + "." +
         std::to_string(BOOST_VERSION / 100 % 1000) + "." + std::to_string(BOOST_VERSION % 100) +
         "; Eigen " + std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
         "." + std::to_string(EIGEN_MINOR_VERSION);
}

Design MakeDesign(const StudySpec& spec) {
  if (!IsStructured(spec.design)) return Design(spec.design, spec.dims(), spec.samples, spec.seed, spec.scramble);
  DesignLayout layout = spec.layout;
  if (spec.design == DesignKind::kGrid && layout.grid_levels.size() != static_cast<std::size_t>(spec.dims())) {
    layout.grid_levels.assign(static_cast<std::size_t>(spec.dims()), 0);  // a spec built in code
  }
  return Design(spec.design, spec.dims(), spec.seed, spec.scramble, layout);
}

namespace {
void Fail(SampleResult& r, SimStatusCode code, RunClass cls, const std::string& message) {
  r.summary.status.code = code;
  r.summary.status.message = message;
  r.checks.cls = cls;
  r.checks.assumptions = cls == RunClass::kAssumptionNotMet ? message : "";
  r.cls = cls;
  r.decision = cls == RunClass::kAssumptionNotMet ? DecisionRow::kAssumptionNotMet : DecisionRow::kNone;
}

void PutSup(Packer& p, const Sup& s) {
  p.Put(s.value);
  p.Put(s.t);
}
Sup GetSup(Unpacker& u) {
  Sup s;
  s.value = u.Get<double>();
  s.t = u.Get<double>();
  return s;
}

// Everything but the grids and windows, which only the verdict needs (RunLoop decides it
// before results are exchanged).
void PutSummary(Packer& p, const RunSummary& s) {
  p.Put(static_cast<int>(s.status.code));
  p.Put(s.status.t_reached);
  p.PutString(s.status.message);
  p.Put(s.stats.rhs_evals);
  p.Put(s.stats.steps);
  p.Put(s.stats.jacobian_evals);
  p.Put(s.stats.error_test_failures);
  p.Put(s.stats.nonlinear_failures);
  p.Put(s.stats.wall_s);
  const TrajectoryRecord& t = s.trajectory;
  for (const Sup* sup : {&t.e_scaled, &t.e_scaled_after_transient, &t.e_norm_after_transient, &t.v_abs,
                         &t.u_abs, &t.d0, &t.v_ratio}) {
    PutSup(p, *sup);
  }
  for (double v : {t.theta_hat_min, t.theta_hat_max, t.deviation_max, t.deviation_band, t.theta_hat_drop_max,
                   t.t_broken, t.floor_final, t.t_last, t.e_norm_last, t.theta_hat_last}) {
    p.Put(v);
  }
  p.Put(static_cast<int>(t.broken));
  p.PutString(t.broken_message);
  p.Put(t.points);
  p.Put(t.refinements);
  for (double v : {s.e_norm_final, s.theta_hat_final, s.e_norm_initial, s.itae, s.rms, s.v2_integral, s.decay_rate,
                   s.t_switching}) {
    p.Put(v);
  }
  p.PutDoubles(s.envelope);
}

RunSummary GetSummary(Unpacker& u) {
  RunSummary s;
  s.status.code = static_cast<SimStatusCode>(u.Get<int>());
  s.status.t_reached = u.Get<double>();
  s.status.message = u.GetString();
  s.stats.rhs_evals = u.Get<long>();
  s.stats.steps = u.Get<long>();
  s.stats.jacobian_evals = u.Get<long>();
  s.stats.error_test_failures = u.Get<long>();
  s.stats.nonlinear_failures = u.Get<long>();
  s.stats.wall_s = u.Get<double>();
  TrajectoryRecord& t = s.trajectory;
  for (Sup* sup : {&t.e_scaled, &t.e_scaled_after_transient, &t.e_norm_after_transient, &t.v_abs, &t.u_abs,
                   &t.d0, &t.v_ratio}) {
    *sup = GetSup(u);
  }
  for (double* v : {&t.theta_hat_min, &t.theta_hat_max, &t.deviation_max, &t.deviation_band,
                    &t.theta_hat_drop_max, &t.t_broken, &t.floor_final, &t.t_last, &t.e_norm_last,
                    &t.theta_hat_last}) {
    *v = u.Get<double>();
  }
  t.broken = static_cast<InvariantBreak>(u.Get<int>());
  t.broken_message = u.GetString();
  t.points = u.Get<long>();
  t.refinements = u.Get<long>();
  for (double* v : {&s.e_norm_final, &s.theta_hat_final, &s.e_norm_initial, &s.itae, &s.rms, &s.v2_integral,
                    &s.decay_rate, &s.t_switching}) {
    *v = u.Get<double>();
  }
  s.envelope = u.GetDoubles();
  return s;
}

void PutReading(Packer& p, const Reading& r) {
  for (double v : {r.bound0, r.ratio, r.ratio_argmax_t, r.ratio_after_transient,
                   r.ratio_after_transient_argmax_t, r.t_violation, r.t_unresolved}) {
    p.Put(v);
  }
  p.Put(static_cast<int>(r.judgement));
}
Reading GetReading(Unpacker& u) {
  Reading r;
  for (double* v : {&r.bound0, &r.ratio, &r.ratio_argmax_t, &r.ratio_after_transient,
                    &r.ratio_after_transient_argmax_t, &r.t_violation, &r.t_unresolved}) {
    *v = u.Get<double>();
  }
  r.judgement = static_cast<Judgement>(u.Get<int>());
  return r;
}

void PutChecks(Packer& p, const RunChecks& c) {
  p.PutString(c.assumptions);
  for (double v : {c.d0_certified, c.d0_empirical, c.theta_tilde_ratio, c.v_ratio, c.error_floor_final}) p.Put(v);
  PutReading(p, c.certified);
  PutReading(p, c.empirical);
  p.Put(static_cast<int>(c.cls));
}

RunChecks GetChecks(Unpacker& u) {
  RunChecks c;
  c.assumptions = u.GetString();
  for (double* v : {&c.d0_certified, &c.d0_empirical, &c.theta_tilde_ratio, &c.v_ratio, &c.error_floor_final}) {
    *v = u.Get<double>();
  }
  c.certified = GetReading(u);
  c.empirical = GetReading(u);
  c.cls = static_cast<RunClass>(u.Get<int>());
  return c;
}
}  // namespace

std::string Pack(const SampleResult& r) {
  Packer p;
  p.Put(r.index);
  p.PutDoubles(r.values);
  PutSummary(p, r.summary);
  PutChecks(p, r.checks);
  p.Put(r.rerun);
  PutSummary(p, r.rerun_summary);
  PutChecks(p, r.rerun_checks);
  p.Put(r.third);
  PutSummary(p, r.third_summary);
  PutChecks(p, r.third_checks);
  p.Put(static_cast<int>(r.cls));
  p.Put(static_cast<int>(r.decision));
  p.Put(static_cast<int>(r.decision_third));
  p.Put(r.wall_s);
  return std::move(p.bytes());
}

SampleResult UnpackSampleResult(const std::string& bytes) {
  Unpacker u(bytes);
  SampleResult r;
  r.index = u.Get<std::uint64_t>();
  r.values = u.GetDoubles();
  r.summary = GetSummary(u);
  r.checks = GetChecks(u);
  r.rerun = u.Get<bool>();
  r.rerun_summary = GetSummary(u);
  r.rerun_checks = GetChecks(u);
  r.third = u.Get<bool>();
  r.third_summary = GetSummary(u);
  r.third_checks = GetChecks(u);
  r.cls = static_cast<RunClass>(u.Get<int>());
  r.decision = static_cast<DecisionRow>(u.Get<int>());
  r.decision_third = static_cast<DecisionRow>(u.Get<int>());
  r.wall_s = u.Get<double>();
  if (!u.done()) throw std::runtime_error("UnpackSampleResult: trailing bytes");
  return r;
}

std::string OutOfMemoryMessage(const std::string& where, const SimulationOptions& options, bool traces) {
  // Per output point a run keeps t, ‖e‖ and the three window arrays of (34): 5 doubles; the
  // traces of every signal (sim/simulate.hpp, Trace) 12 + 3 n more.
  const std::size_t points = OutputGridSize(options.horizon, options.output_dt);
  const double bytes = 5.0 * sizeof(double) * static_cast<double>(points);
  char size[32];
  if (bytes >= 1e9) std::snprintf(size, sizeof size, "%.1f GB", bytes / 1e9);
  else std::snprintf(size, sizeof size, "%.1f MB", bytes / 1e6);
  char buf[480];
  std::snprintf(buf, sizeof buf,
                "out of memory in %s: every run holds its output grid, here %zu points (horizon / output_dt), "
                "about %s per run%s; raise output_dt (the study's simulation.output_dt, simulate's --output-dt)%s",
                where.c_str(), points, size,
                traces ? " and several times that for the traces of every signal kept"
                       : " and thread, and more while a rerun confirms it",
                traces ? "" : " or run with fewer --threads");
  return buf;
}

SampleLoop::SampleLoop(const ClosedLoopConfig& config, double horizon)
    : assumptions(CheckAssumptions(config)),
      loop(config, /*enforce_assumptions=*/false),
      d0(CertifiedD0(loop, horizon)),
      bound(MakeTheoremBound(loop, d0)) {
  // Assumption 1 and the boundedness of d: an x_d or d written as an expression whose sup is not
  // finite on [0, T] for this sample's constants leaves (34) without a bound.
  if (!std::isfinite(d0)) {
    assumptions += std::string(assumptions.empty() ? "" : "; ") + "sup |d| and sup |x_d^(n)| finite on [0, T]";
  }
}

SampleResult RunLoop(const StudySpec& spec, const ClosedLoopConfig& config, std::uint64_t index,
                     std::vector<double> values, Trace* trace, bool confirm, bool keep_grids) {
  const auto start = std::chrono::steady_clock::now();
  SampleResult r;
  r.index = index;
  r.values = std::move(values);
  try {
    const SampleLoop sample(config, spec.simulation.horizon);
    const std::string& assumptions = sample.assumptions;
    const ClosedLoop& loop = sample.loop;
    const double d0 = sample.d0;
    const TheoremBound& bound = sample.bound;
    SimulationOptions options = spec.simulation;
    options.envelope_points = spec.envelope_points;
    r.summary = Simulate(loop, bound, options, trace);
    r.checks = CheckRun(loop, r.summary, d0, assumptions);
    if (config.implementation.Active()) {
      // Outside Theorem 1: the readings of (34) are kept for comparison, the class says so, and
      // nothing is rerun (there is no verdict to confirm).
      r.checks.cls = RunClass::kOutsideTheorem;
      r.cls = RunClass::kOutsideTheorem;
      r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!keep_grids && trace == nullptr) r.summary.DropGrids();
      return r;
    }
    if (spec.inject) spec.inject(index, 0, r.summary, r.checks);
    r.cls = r.checks.cls;
    if (r.cls == RunClass::kHolds) r.decision = DecisionRow::kHolds;
    if (r.cls == RunClass::kAssumptionNotMet) r.decision = DecisionRow::kAssumptionNotMet;
    if (confirm && NeedsRerun(r.checks.cls)) {
      // The decision table (study/verdict.hpp): the rerun's class is the verdict, a violation
      // needs two runs that show it, and a rerun that shows one the first run did not gets a
      // third run to reproduce it.
      const SimulationOptions tight = ConfirmationOptions(options);
      r.rerun = true;
      r.rerun_summary = Simulate(loop, bound, tight);
      r.rerun_checks = CheckRun(loop, r.rerun_summary, d0, assumptions, &r.summary.grid_e_norm);
      if (spec.inject) spec.inject(index, 1, r.rerun_summary, r.rerun_checks);
      const Decision d = Decide(r.checks, r.rerun_checks, r.rerun_summary.status.t_reached);
      r.cls = d.cls;
      r.decision = d.row;
      if (d.needs_third_run) {
        r.third = true;
        // 100x tighter again, with the rerun's implementation (not the first run's).
        r.third_summary = Simulate(loop, bound, ConfirmationOptions(tight, options.integrator.method));
        r.third_checks = CheckRun(loop, r.third_summary, d0, assumptions, &r.rerun_summary.grid_e_norm);
        if (spec.inject) spec.inject(index, 2, r.third_summary, r.third_checks);
        const Decision d3 = Decide(r.rerun_checks, r.third_checks, r.third_summary.status.t_reached);
        r.cls = d3.cls;
        r.decision_third = d3.row;
      }
    }
  } catch (const InvalidInput& e) {
    Fail(r, SimStatusCode::kSolverFailure, RunClass::kAssumptionNotMet,
         std::string("not simulated: ") + e.what());
  } catch (const std::bad_alloc&) {
    throw OutOfMemory(OutOfMemoryMessage("sample " + std::to_string(index), spec.simulation, trace != nullptr));
  } catch (const std::exception& e) {
    Fail(r, SimStatusCode::kSolverFailure, RunClass::kNumericalFailure,
         std::string("exception: ") + e.what());
  }
  if (!keep_grids) {
    if (trace == nullptr) r.summary.DropGrids();
    r.rerun_summary.DropGrids();
    r.third_summary.DropGrids();
  }
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

SampleResult RunSample(const StudySpec& spec, const Design& design, std::uint64_t i) {
  std::vector<double> values;
  ClosedLoopConfig config;
  try {
    config = SampleConfig(spec, design, i, &values);
  } catch (const std::bad_alloc&) {
    throw OutOfMemory(OutOfMemoryMessage("sample " + std::to_string(i), spec.simulation));
  } catch (const std::exception& e) {
    SampleResult r;
    r.index = i;
    r.values = values;
    Fail(r, SimStatusCode::kSolverFailure, RunClass::kAssumptionNotMet, e.what());
    return r;
  }
  return RunLoop(spec, config, i, std::move(values));
}

StudyOutcome RunStudy(const StudySpec& spec, const RunnerOptions& options, StudySink& sink) {
  const auto start = std::chrono::steady_clock::now();
  const Design design = MakeDesign(spec);
  const int threads = options.threads > 0 ? options.threads : tbb::info::default_concurrency();
  tbb::task_arena arena(threads);
  Distributor* const dist = options.distributor;
  const bool root = dist == nullptr || dist->root();
  StudyOutcome out;
  WorstRuns worst(static_cast<std::size_t>(std::max(spec.keep_worst, 0)));
  // Rank 0 writes a batch while the next one runs: otherwise the sink's Write (HDF5, compression)
  // runs with every other thread idle, 0.25 s of a 5 s Example 2 study on 2 cores
  // (docs/performance.md). Batches still reach the sink one at a time and in index order.
  // `writing` is declared after `written` so that, on an exception, its destructor waits for the
  // write before the rows go.
  std::vector<SampleResult> batch, written;  // the batch being run; the one being written
  std::future<void> writing;
  // Waits for the write in flight (rethrowing its error), then counts and reports its rows.
  const auto finish_write = [&] {
    if (!writing.valid()) return;
    writing.get();
    for (const SampleResult& r : written) {
      if (GroupOf(r.cls) == ClassGroup::kTheoremApplies) worst.Add(r.checks.certified.ratio, r.index);
    }
    if (options.progress) options.progress(written.back().index + 1, spec.samples);
  };
  for (std::uint64_t first = options.first; first < spec.samples; first += options.batch) {
    const std::uint64_t last = std::min<std::uint64_t>(spec.samples, first + options.batch);
    const auto n = static_cast<std::size_t>(last - first);
    batch.assign(n, SampleResult{});
    const std::vector<std::size_t> mine = LocalItems(dist, n);  // slots of the batch this process runs
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mine.size(), 1),
                        [&](const tbb::blocked_range<std::size_t>& range) {
                          for (std::size_t k = range.begin(); k != range.end(); ++k) {
                            SampleResult& slot = batch[mine[k]];
                            slot = RunSample(spec, design, first + mine[k]);
                            TRACKBOUND_TSAN_RELEASE(&slot);
                          }
                        });
    });
    for (SampleResult& slot : batch) TRACKBOUND_TSAN_ACQUIRE(&slot);
    // Every rank's results to rank 0, which writes them in index order.
    ShareItems(dist, n, /*to_all=*/false, [&](std::size_t j) { return Pack(batch[j]); },
               [&](std::size_t j, const std::string& bytes) { batch[j] = UnpackSampleResult(bytes); });
    if (root) {
      finish_write();
      std::swap(batch, written);
      writing = std::async(std::launch::async, [&sink, &written] { sink.Write(written); });
    }
    out.done = last - options.first;
    out.next = last;
    // Rank 0 decides to stop (SIGINT reaches every rank under mpirun, but not at the same batch).
    bool stop = options.stop != nullptr && options.stop->load() && last < spec.samples;
    if (dist != nullptr && dist->size() > 1) stop = dist->Broadcast(stop ? 1 : 0) != 0;
    if (stop) {
      out.interrupted = true;
      break;
    }
  }
  finish_write();  // a stopped run, too, returns once every batch it ran is written
  if (options.first >= spec.samples) out.next = spec.samples;
  out.worst = worst.Indices();
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace trackbound
