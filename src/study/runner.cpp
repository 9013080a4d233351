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

SampleResult RunLoop(const StudySpec& spec, const ClosedLoopConfig& config, std::uint64_t index,
                     std::vector<double> values, Trace* trace) {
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
    if (r.checks.cls == RunClass::kViolatesCertified ||
        r.checks.cls == RunClass::kViolatesEmpiricalOnly ||
        r.checks.cls == RunClass::kNumericalFailure) {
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
  StudyOutcome out;
  WorstRuns worst(static_cast<std::size_t>(std::max(spec.keep_worst, 0)));
  std::vector<SampleResult> batch;
  for (std::uint64_t first = options.first; first < spec.samples; first += options.batch) {
    const std::uint64_t last = std::min<std::uint64_t>(spec.samples, first + options.batch);
    batch.assign(static_cast<std::size_t>(last - first), SampleResult{});
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<std::uint64_t>(first, last, 1),
                        [&](const tbb::blocked_range<std::uint64_t>& range) {
                          for (std::uint64_t i = range.begin(); i != range.end(); ++i) {
                            SampleResult& slot = batch[static_cast<std::size_t>(i - first)];
                            slot = RunSample(spec, design, i);
                            TRACKBOUND_TSAN_RELEASE(&slot);
                          }
                        });
    });
    for (SampleResult& slot : batch) TRACKBOUND_TSAN_ACQUIRE(&slot);
    sink.Write(batch);
    for (const SampleResult& r : batch) worst.Add(r.checks.ratio_certified, r.index);
    out.done = last - options.first;
    out.next = last;
    if (options.progress) options.progress(last, spec.samples);
    if (options.stop != nullptr && options.stop->load() && last < spec.samples) {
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
