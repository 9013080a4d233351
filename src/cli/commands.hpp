#pragma once
// Subcommands of the trackbound executable. Each returns the process exit code.

#include <chrono>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>

#include "sim/integrator.hpp"
#include "study/distribute.hpp"
#include "study/study.hpp"

namespace trackbound::cli {

// Exit codes: 0 success; 1 the computation ran but did not succeed (e.g. a simulation ended early,
// the file is still written with its status); 2 bad input, nothing written; 3 internal error.
inline constexpr int kExitOk = 0;
inline constexpr int kExitRunFailed = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitInternal = 3;
inline constexpr int kExitInterrupted = 130;  // SIGINT: stopped cleanly, resumable

// The processes of an MPI job (null: one process, the default). Set once by main().
void SetDistributor(Distributor* d);
Distributor* Dist();
inline bool Root() { return Dist() == nullptr || Dist()->root(); }
inline bool Distributed() { return Dist() != nullptr && Dist()->size() > 1; }
// Under MPI, rank 0 alone checks the output paths; it announces whether the others go on (0) or
// which exit code they return. Announce returns code; AwaitRoot (ranks 1..N-1) returns rank 0's.
int Announce(int code);
int AwaitRoot();

// SIGINT and SIGTERM in a command that cannot resume (tune, falsify; simulate, hysteresis and
// replay too, whose one loop can be long): its work ends at once,
// with one line on stderr that says so and what was kept (nothing: the results are written only
// at the end, and atomically), and the exit code 128 + signal (130, 143). With --json the line is
// also the command's one object on stdout, as every error's. The signal's default action would
// end the process as quickly, but without a word. A signal that arrives during the final write
// (a FinalWrite in scope) waits for it: the write is finished, the command ends as it would have,
// and a line on stderr says so. Under MPI, rank 0 alone says it; every rank ends.
class EndOnInterrupt {
 public:
  EndOnInterrupt(const std::string& command, const std::string& advice);
  ~EndOnInterrupt();
  EndOnInterrupt(const EndOnInterrupt&) = delete;
  EndOnInterrupt& operator=(const EndOnInterrupt&) = delete;
  class FinalWrite {
   public:
    FinalWrite();
    ~FinalWrite();
    FinalWrite(const FinalWrite&) = delete;
    FinalWrite& operator=(const FinalWrite&) = delete;
  };
};

// The progress line of a long command: done/total, rate and ETA, redrawn in place on stderr
// when stderr is a terminal; nothing when it is not (piped, redirected) or when quiet.
// Update may be called from several threads.
class Progress {
 public:
  Progress(std::uint64_t total, const char* unit, bool quiet);
  void Update(std::uint64_t done);
  void Update(long done, long total);  // a total that is only known late
 private:
  std::uint64_t total_;
  const char* unit_;
  bool on_;
  std::mutex mutex_;
  std::uint64_t last_done_ = 0;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now(), last_draw_{};
};

// Every error of a command: "trackbound COMMAND: error: MESSAGE" on stderr and, when the command
// was given --json (SetJsonErrors), also {"error": MESSAGE, "exit_code": CODE, "command": COMMAND}
// as the one object on stdout. Returns code.
void SetJsonErrors(bool on);
int Error(const std::string& command, const std::string& message, int code);
// Error(command, message, kExitBadInput).
int BadInput(const std::string& command, const std::string& message);

struct SimulateArgs {
  std::string study;  // if set, the study's nominal point instead of --example
  int example = 1;
  double horizon = 20.0;
  double output_dt = 0.01;
  std::string method = "ndf";
  IntegratorOptions integrator;
  std::string output;  // default results/example<N>.h5
  bool json = false;
  bool printed_sign = false;
  bool no_output = false;
  bool force = false;  // overwrite an existing output file
  // Which of horizon, output_dt, method, rtol, atol, max_steps, max_step were given on the command
  // line (they override a study's [simulation] settings).
  bool horizon_set = false, output_dt_set = false, method_set = false, rtol_set = false,
       atol_set = false, max_steps_set = false, max_step_set = false;
};
int RunSimulate(const SimulateArgs& args);

struct HysteresisArgs {
  double alpha = 1.0, c = 3.1635, B1 = 0.345, u0 = 0.0;
  double amplitude = 6.5, omega = 2.3, horizon = 10.0, output_dt = 0.002;
  std::string output = "results/hysteresis.h5";
  bool force = false;
};
int RunHysteresis(const HysteresisArgs& args);

// --samples, --horizon and --seed of the commands that read a study: they replace the study
// file's [study] samples, [simulation] horizon and [study] seed, and the study as run (its text
// with these lines changed, marked "set by --...") is what the results file stores, so replay and
// --resume see the same study. Empty where not given: no value is taken for "not given", so
// `--horizon nan` is a value, and refused, not an absent option.
struct StudyOverrides {
  std::optional<long long> samples;
  std::optional<double> horizon;
  std::optional<long long> seed;
  bool any() const { return samples || horizon || seed; }
};
// The study of `spec` with the overrides applied; throws InvalidInput (bad value, or a study
// file whose key could not be replaced).
StudySpec ApplyOverrides(const StudySpec& spec, const StudyOverrides& o, const std::string& path);

struct RunArgs {
  std::string study;
  std::string output;  // default results/<study name>.h5
  int threads = 0;     // 0: all cores; the CLI holds --threads to 0..1024 (main.cpp, kMaxThreads)
  bool json = false;
  bool quiet = false;
  bool force = false;       // overwrite an existing result (or discard an interrupted one)
  std::string resume;       // FILE.h5 (or FILE.h5.partial) of an interrupted run of this study
  std::size_t batch = 512;  // samples per batch: the unit of progress, flushing and resume
  StudyOverrides overrides;
  // The sensitivity command: the study runs with a saltelli or morris design (`design`, or the
  // file's own if it is one of them, else saltelli).
  bool sensitivity = false;
  std::string design;
};
int RunStudyCommand(const RunArgs& args);
struct TuneArgs {
  std::string study;
  std::string output;  // default results/<study name>_tune.h5
  int threads = 0;  // as RunArgs::threads
  bool json = false;
  bool quiet = false;
  bool force = false;
  StudyOverrides overrides;
};
int RunTuneCommand(const TuneArgs& args);
struct FalsifyArgs {
  std::string study;
  std::string from;     // a Monte Carlo results file of this study: warm start from its worst samples
  int warm = 5;         // how many of them
  std::string output;   // default results/<study name>_falsify.h5
  int threads = 0;  // as RunArgs::threads
  bool json = false;
  bool quiet = false;
  bool force = false;
  StudyOverrides overrides;
  // Overrides of the [falsify] section (0 / "": keep it).
  int repeat = 0;
  long budget = 0;
  std::string measure;
};
int RunFalsifyCommand(const FalsifyArgs& args);
int RunSummaryCommand(const std::string& file, bool json);
// Creates the directories an output file's path names (like `mkdir -p`); throws
// std::filesystem::filesystem_error where one cannot be made (a file in the way, no permission).
void EnsureParentDirectory(const std::string& path);
// The per-sample table of a study results file as CSV (two header rows: role, name); output
// beside FILE as <stem>.csv unless -o.
int RunExportCommand(const std::string& file, const std::string& format, const std::string& output, bool force);
// The study's nominal loop as trackbound reads it, without simulating: the plant, actuator,
// reference, disturbance and f of (17) (DescribeModel), P of (15), lambda_min(P), the certified
// d0 over the horizon, and which of Theorem 1's assumptions hold at the nominal point.
int RunCheckCommand(const std::string& study_file);
// Output: beside FILE (FILE's directory, <stem>_sample<I>.h5) unless -o; nothing with no_output.
int RunReplayCommand(const std::string& file, long long sample, const std::string& output, bool json,
                     bool force, bool no_output);

// Refuses (exit 2, message on stderr) to overwrite an existing file without --force, and, with or
// without it, to write over one of the files the command reads (`inputs`: the study file, the
// results file): --force replaces an earlier output, never an input. Every output is written
// beside its name and renamed into place, so an output that is not a regular file is refused
// too, --force or not: a rename would replace a device (/dev/full), a FIFO or a symbolic link
// itself, not write through it. "-" (stdout) is refused: the commands that can write there
// (export) handle it before.
bool RefuseOverwrite(const std::string& command, const std::string& path, bool force,
                     std::initializer_list<std::string> inputs = {});
// A figure of a human summary: 6 significant digits (%.6g), as every command prints them; the JSON
// and the results files keep every digit.
std::string Figure(double v);
// The default output of a command that reads a results file: beside it, <stem><suffix>.
std::string BesideInput(const std::string& file, const std::string& suffix);

struct PlotArgs {
  std::string directory;  // empty: beside the results file
  std::string format = "png";
  int dpi = 120;
  std::string size;       // "W,H" in inches, empty: each figure's own
  bool force = false;
};
int RunPlot(const std::string& file, const std::string& script, const std::string& python, const PlotArgs& args);
// `report FILE [-o PAGE] [--force]`: the HTML page of a study, tune or falsify results file,
// drawn by the report script beside the plotting script.
int RunReport(const std::string& file, const std::string& script, const std::string& python,
              const std::string& output, bool force);

}  // namespace trackbound::cli
