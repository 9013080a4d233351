#include "study/runner.hpp"

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/version.h>

#include <boost/version.hpp>

#include <algorithm>
#include <chrono>

#include "core/validate.hpp"
#include "study/stats.hpp"

// Debian's libtbb.so is not built with ThreadSanitizer, so TSan cannot see that parallel_for's join
// orders the workers' writes of batch[i] before the caller reads them. Tell it explicitly.
#if defined(__SANITIZE_THREAD__)
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
#define TRACKBOUND_TSAN_RELEASE(p) __tsan_release(p)
#define TRACKBOUND_TSAN_ACQUIRE(p) __tsan_acquire(p)
#else
#define TRACKBOUND_TSAN_RELEASE(p) static_cast<void>(p)
#define TRACKBOUND_TSAN_ACQUIRE(p) static_cast<void>(p)
#endif

namespace trackbound {

std::string LibraryVersions() {
  return "SUNDIALS " + SundialsVersion() + "; oneTBB " + std::to_string(TBB_VERSION_MAJOR) + "." +
         std::to_string(TBB_VERSION_MINOR) + "; Boost " + std::to_string(BOOST_VERSION / 100000) + "." +
         std::to_string(BOOST_VERSION / 100 % 1000) + "." + std::to_string(BOOST_VERSION % 100) +
         "; Eigen " + std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
         "." + std::to_string(EIGEN_MINOR_VERSION);
}

Design MakeDesign(const StudySpec& spec) {
  return Design(spec.design, spec.dims(), spec.samples, spec.seed, spec.scramble);
}

namespace {
void Fail(SampleResult& r, SimStatusCode code, RunClass cls, const std::string& message) {
  r.summary.status.code = code;
  r.summary.status.message = message;
  r.checks.cls = cls;
  r.checks.assumptions = cls == RunClass::kAssumptionNotMet ? message : "";
}
}  // namespace

namespace {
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
  for (double v : {s.e_norm_final, s.e_norm_max_after_transient, s.theta_hat_final, s.v_abs_max, s.u_abs_max,
                   s.bound_ratio_max, s.bound_ratio_argmax_t, s.theta_tilde_ratio_max, s.v_bound_ratio_max,
                   s.d0_empirical, s.e_scaled_max, s.e_scaled_argmax_t, s.theta_hat_min, s.theta_hat_max,
                   s.itae, s.rms, s.v2_integral, s.decay_rate, s.t_switching}) {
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
  for (double* v : {&s.e_norm_final, &s.e_norm_max_after_transient, &s.theta_hat_final, &s.v_abs_max, &s.u_abs_max,
                    &s.bound_ratio_max, &s.bound_ratio_argmax_t, &s.theta_tilde_ratio_max, &s.v_bound_ratio_max,
                    &s.d0_empirical, &s.e_scaled_max, &s.e_scaled_argmax_t, &s.theta_hat_min,
                    &s.theta_hat_max, &s.itae, &s.rms, &s.v2_integral, &s.decay_rate, &s.t_switching}) {
    *v = u.Get<double>();
  }
  s.envelope = u.GetDoubles();
  return s;
}

void PutChecks(Packer& p, const RunChecks& c) {
  p.PutString(c.assumptions);
  for (double v : {c.d0_certified, c.d0_empirical, c.ratio_certified, c.ratio_empirical,
                   c.bound0_certified, c.theta_tilde_ratio, c.v_ratio}) {
    p.Put(v);
  }
  p.Put(static_cast<int>(c.cls));
}

RunChecks GetChecks(Unpacker& u) {
  RunChecks c;
  c.assumptions = u.GetString();
  for (double* v : {&c.d0_certified, &c.d0_empirical, &c.ratio_certified, &c.ratio_empirical,
                    &c.bound0_certified, &c.theta_tilde_ratio, &c.v_ratio}) {
    *v = u.Get<double>();
  }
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
  PutSummary(p, r.confirm_summary);
  PutChecks(p, r.confirm_checks);
  p.Put(r.confirmed);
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
  r.confirm_summary = GetSummary(u);
  r.confirm_checks = GetChecks(u);
  r.confirmed = u.Get<bool>();
  r.wall_s = u.Get<double>();
  if (!u.done()) throw std::runtime_error("UnpackSampleResult: trailing bytes");
  return r;
}

SampleResult RunLoop(const StudySpec& spec, const ClosedLoopConfig& config, std::uint64_t index,
                     std::vector<double> values, Trace* trace, bool confirm) {
  const auto start = std::chrono::steady_clock::now();
  SampleResult r;
  r.index = index;
  r.values = std::move(values);
  try {
    const std::string assumptions = CheckAssumptions(config);
    const ClosedLoop loop(config, /*enforce_assumptions=*/false);
    const double d0 = CertifiedD0(loop);
    const TheoremBound bound = MakeTheoremBound(loop, d0);
    SimulationOptions options = spec.simulation;
    options.envelope_points = spec.envelope_points;
    r.summary = Simulate(loop, bound, options, trace);
    r.checks = CheckRun(loop, r.summary, d0, assumptions);
    // A violation is confirmed, and a numerical failure is told apart from a loss of tracking, by
    // the same rerun: BDF at 100x tighter tolerances.
    if (confirm && (r.checks.cls == RunClass::kViolatesCertified ||
                    r.checks.cls == RunClass::kViolatesEmpiricalOnly ||
                    r.checks.cls == RunClass::kNumericalFailure)) {
      r.rerun = true;
      r.confirm_summary = Simulate(loop, bound, ConfirmationOptions(options));
      r.confirm_checks = CheckRun(loop, r.confirm_summary, d0, assumptions);
      r.confirmed = (r.checks.cls == RunClass::kNumericalFailure)
                        ? r.confirm_checks.cls == RunClass::kNumericalFailure
                        : (r.confirm_checks.cls == RunClass::kViolatesCertified ||
                           r.confirm_checks.cls == RunClass::kViolatesEmpiricalOnly);
    }
  } catch (const InvalidInput& e) {
    Fail(r, SimStatusCode::kSolverFailure, RunClass::kAssumptionNotMet,
         std::string("not simulated: ") + e.what());
  } catch (const std::exception& e) {
    Fail(r, SimStatusCode::kSolverFailure, RunClass::kNumericalFailure,
         std::string("exception: ") + e.what());
  }
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

SampleResult RunSample(const StudySpec& spec, const Design& design, std::uint64_t i) {
  std::vector<double> values;
  ClosedLoopConfig config;
  try {
    config = SampleConfig(spec, design, i, &values);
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
  std::vector<SampleResult> batch;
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
      sink.Write(batch);
      for (const SampleResult& r : batch) worst.Add(r.checks.ratio_certified, r.index);
    }
    out.done = last - options.first;
    out.next = last;
    if (root && options.progress) options.progress(last, spec.samples);
    // Rank 0 decides to stop (SIGINT reaches every rank under mpirun, but not at the same batch).
    bool stop = options.stop != nullptr && options.stop->load() && last < spec.samples;
    if (dist != nullptr && dist->size() > 1) stop = dist->Broadcast(stop ? 1 : 0) != 0;
    if (stop) {
      out.interrupted = true;
      break;
    }
  }
  if (options.first >= spec.samples) out.next = spec.samples;
  out.worst = worst.Indices();
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace trackbound
