#pragma once
// The parallel study runner: samples in batches, oneTBB inside a batch, results streamed to a sink
// in index order so memory does not grow with the number of samples.

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "study/verdict.hpp"
#include "study/distribute.hpp"
#include "study/study.hpp"

namespace trackbound {

struct SampleResult {
  std::uint64_t index = 0;
  std::vector<double> values;  // uncertain parameters, in ParameterNames order
  // The first run, at the study's settings: every metric of the sample comes from it.
  RunSummary summary;
  RunChecks checks;
  // A first run that does not hold (and meets the assumptions) is simulated again with BDF at
  // 100x tighter tolerances; if that rerun shows a violation the first run did not, a third run
  // 100x tighter again decides (study/verdict.hpp, docs/study-files.md "Decision table").
  bool rerun = false;
  RunSummary rerun_summary;
  RunChecks rerun_checks;
  bool third = false;
  RunSummary third_summary;
  RunChecks third_checks;
  RunClass cls = RunClass::kHolds;  // the sample's class: the decision table's verdict
  DecisionRow decision = DecisionRow::kNone;
  DecisionRow decision_third = DecisionRow::kNone;  // row 13: the row (rerun, third) fell in
  double wall_s = 0.0;  // all runs; not deterministic, kept apart from the per-sample data
};

// Exact packing of a result for Distributor::Exchange (every field, doubles bit for bit).
std::string Pack(const SampleResult& r);
SampleResult UnpackSampleResult(const std::string& bytes);

// The machine ran out of memory during a sample. Not a property of the sample (another machine,
// or fewer threads, would run it), so it is never recorded as one: the study stops, with what
// was finished kept for a resume.
class OutOfMemory : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};
// The message of OutOfMemory for a run of these settings: the output grid it holds, in points
// and bytes, and what to change; traces: the run keeps the traces of every signal (one run of
// simulate or replay, not one of many threads).
std::string OutOfMemoryMessage(const std::string& where, const SimulationOptions& options, bool traces = false);

// One sample's loop as RunLoop simulates it: the assumptions its config does not meet (and, among
// them, a certified d0 that is not finite on [0, horizon]), the loop, its certified d0 over the
// horizon and bound (34) with it. Throws InvalidInput for an ill-posed config, as ClosedLoop does.
struct SampleLoop {
  SampleLoop(const ClosedLoopConfig& config, double horizon);
  std::string assumptions;
  ClosedLoop loop;
  double d0;
  TheoremBound bound;
};

// Simulates and checks one loop; with confirm, a run that does not hold is rerun (see
// SampleResult); without, the first run's own class is the sample's. An ill-posed sample (e.g.
// α ≤ 0 drawn) becomes kAssumptionNotMet, any other exception kNumericalFailure, with the reason
// in the status message; only running out of memory throws (OutOfMemory). The results keep no
// grids (RunSummary::DropGrids) unless trace is given, in which case the first run keeps them.
SampleResult RunLoop(const StudySpec& spec, const ClosedLoopConfig& config, std::uint64_t index,
                     std::vector<double> values, Trace* trace = nullptr, bool confirm = true,
                     bool keep_grids = false);
// Sample i of the study: a function of (study, i) only.
SampleResult RunSample(const StudySpec& spec, const Design& design, std::uint64_t i);

class StudySink {
 public:
  virtual ~StudySink() = default;
  // Consecutive batches in index order, one call at a time, from a thread other than the one
  // that called RunStudy: a batch is written while the next one runs.
  virtual void Write(std::span<const SampleResult> batch) = 0;
};

struct RunnerOptions {
  int threads = 0;             // 0: all cores
  std::size_t batch = 512;     // samples per batch (memory is O(batch))
  std::uint64_t first = 0;     // first sample index to run (a resume goes on from here)
  // Checked between batches: when it turns true the runner returns after the current batch
  // (SIGINT). Null: never stop early.
  const std::atomic<bool>* stop = nullptr;
  std::function<void(std::uint64_t done, std::uint64_t total)> progress;  // after each batch
  // Processes sharing the study (MPI ranks): sample first + j of a batch runs on rank j % size,
  // and only rank 0 writes to its sink, reports progress and decides to stop. Null: one process.
  Distributor* distributor = nullptr;
};

struct StudyOutcome {
  std::uint64_t done = 0;         // samples run by this call
  std::uint64_t next = 0;         // first sample not run (samples when complete)
  bool interrupted = false;
  double wall_s = 0.0;
  std::vector<std::uint64_t> worst;  // the keep_worst largest ratio_certified among the samples
                                     // the theorem covers, largest first
};

StudyOutcome RunStudy(const StudySpec& spec, const RunnerOptions& options, StudySink& sink);

Design MakeDesign(const StudySpec& spec);

// "SUNDIALS x.y.z; oneTBB x.y; Boost x.y.z; Eigen x.y.z" for provenance attributes.
std::string LibraryVersions();

}  // namespace trackbound
