// `trackbound run`, `summary`, `replay` and `simulate STUDY.toml`.

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <optional>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <thread>

#include "cli/commands.hpp"
#include "core/validate.hpp"
#include "io/simulate_io.hpp"
#include "io/study_file.hpp"
#include "io/output_lock.hpp"
#include "io/study_io.hpp"
#include "io/tune_io.hpp"
#include "study/runner.hpp"

namespace trackbound::cli {

namespace {


std::atomic<bool> g_stop{false};
std::atomic<int> g_signal{0};
extern "C" void OnSigint(int sig) {
  g_signal.store(sig);
  g_stop.store(true);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

namespace {
class NullSink : public StudySink {
 public:
  void Write(std::span<const SampleResult>) override {}
};

// The part of `run` on ranks 1..N-1: simulate their share of every batch, write nothing.
int FollowStudy(const StudySpec& spec, const RunArgs& args, int threads) {
  // Rank 0 opens (or resumes) the results file, then says whether to go on and from which sample.
  if (const int go = AwaitRoot(); go != 0) return go;
  RunnerOptions options;
  options.threads = threads;
  options.batch = args.batch;
  options.first = Dist()->Broadcast(0);
  options.stop = &g_stop;
  options.distributor = Dist();
  struct sigaction sa {};
  sa.sa_handler = OnSigint;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);  // mpirun forwards both to every rank: all stop at one batch
  NullSink sink;
  const StudyOutcome outcome = RunStudy(spec, options, sink);
  if (!outcome.interrupted) return kExitOk;
  return g_signal.load() == SIGTERM ? 128 + SIGTERM : kExitInterrupted;
}
}  // namespace

int RunStudyCommand(const RunArgs& args) {
  StudySpec spec;
  const char* command = args.sensitivity ? "sensitivity" : "run";
  try {
    spec = io::LoadStudyFile(args.study);
    if (args.sensitivity) {
      const bool own = spec.design == DesignKind::kSaltelli || spec.design == DesignKind::kMorris;
      const std::string method = !args.design.empty() ? args.design : own ? ToString(spec.design) : "saltelli";
      // The study as run, stored in the results file (replay and resume read it back).
      if (method != ToString(spec.design)) {
        spec = io::ParseStudy(io::WithStudyDesign(spec.source_text, method), args.study);
        if (ToString(spec.design) != method) throw InvalidInput(args.study + ": [study] design could not be set to " + method);
      }
    }
    spec = ApplyOverrides(spec, args.overrides, args.study);
  } catch (const InvalidInput& e) {
    return BadInput(command, e.what());  // every rank reads the same file: no need to announce
  }
  if (args.batch < 1 || args.batch > 1000000) {
    return BadInput("run", "--batch = " + std::to_string(args.batch) + ". Violated constraint: 1 <= batch <= 1000000");
  }
  const int threads = args.threads > 0 ? args.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (!Root()) return FollowStudy(spec, args, threads);
  std::error_code ec;
  std::string output = args.output.empty() ? "results/" + spec.name + ".h5" : args.output;
  std::string resume_from;
  std::string resume_final;  // the final name of the study being resumed
  if (!args.resume.empty()) {
    const std::string given = args.resume;
    resume_final = EndsWith(given, ".partial") ? given.substr(0, given.size() - 8) : given;
    if (args.output.empty()) output = resume_final;
  }
  const auto parent = std::filesystem::path(output).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  // One writer per results file, for as long as this process lives (docs/reliability.md).
  std::optional<io::OutputLock> lock;
  std::optional<io::OutputLock> source_lock;
  try {
    lock.emplace(output);
    if (!resume_final.empty() && resume_final != output) source_lock.emplace(resume_final, /*keep_file=*/true);
  } catch (const InvalidInput& e) {
    return Announce(BadInput("run", e.what()));
  }
  if (!resume_final.empty()) {
    const std::string partial = resume_final + ".partial";
    for (const std::string& path : {partial, resume_final}) {
      const std::filesystem::file_status st = std::filesystem::status(path, ec);
      if (std::filesystem::exists(st) && !std::filesystem::is_regular_file(st)) {
        return Announce(BadInput("run", "--resume " + args.resume + ": '" + path + "' is " + h5::KindOf(st) +
                                            ", not a results file"));
      }
    }
    if (std::filesystem::exists(partial, ec)) {
      resume_from = partial;
    } else if (std::filesystem::exists(partial + ".new", ec)) {
      // Killed before its first rows were safe: there is nothing to keep.
      if (!args.quiet) {
        std::fprintf(stderr, "trackbound run: '%s' was interrupted before any finished row was saved; starting over\n",
                     resume_final.c_str());
      }
      std::filesystem::remove(partial + ".new", ec);
    } else if (std::filesystem::exists(resume_final, ec)) {
      return Announce(BadInput("run", "--resume " + args.resume + ": nothing to resume, '" + resume_final + "' is complete"));
    } else {
      return Announce(BadInput("run", "--resume " + args.resume + ": '" + partial + "' not found (no interrupted run there)"));
    }
    if (output != resume_final && RefuseOverwrite("run", output, args.force, {args.study})) return Announce(kExitBadInput);
  } else {
    if (RefuseOverwrite("run", output, args.force, {args.study})) return Announce(kExitBadInput);
    if (!args.force && std::filesystem::exists(output + ".partial", ec)) {
      return Announce(BadInput("run", "'" + output + ".partial' holds an interrupted run; continue it with --resume " +
                                     output + ", or start over with --force"));
    }
  }
  nlohmann::json summary;
  std::string partial_path = output + ".partial";
  bool announced = false;
  // SIGINT and SIGTERM stop the study after the current batch, and never during the final write.
  struct sigaction sa {};
  sa.sa_handler = OnSigint;
  sigemptyset(&sa.sa_mask);
  struct sigaction previous_int {}, previous_term {};
  sigaction(SIGINT, &sa, &previous_int);
  sigaction(SIGTERM, &sa, &previous_term);
  struct RestoreSignals {
    struct sigaction* i;
    struct sigaction* t;
    ~RestoreSignals() {
      sigaction(SIGINT, i, nullptr);
      sigaction(SIGTERM, t, nullptr);
    }
  } restore{&previous_int, &previous_term};
  try {
    std::optional<io::StudyWriter> writer;
    try {
      writer.emplace(output, spec, threads, resume_from);
    } catch (const InvalidInput& e) {
      return Announce(BadInput("run", e.what()));  // the writer left every existing file as it was
    } catch (const h5::Damaged& e) {
      return Announce(BadInput("run", std::string(e.what()) +
                                          "; it cannot be resumed: move it away, or start over with --force"));
    }
    Progress progress(spec.samples, "runs", args.quiet);
    RunnerOptions options;
    options.threads = threads;
    options.batch = args.batch;
    options.first = writer->first_missing();
    options.stop = &g_stop;
    options.distributor = Dist();
    options.progress = [&](std::uint64_t done, std::uint64_t) {
      progress.Update(done);
    };
    Announce(kExitOk);
    if (Distributed()) Dist()->Broadcast(options.first);
    announced = true;
    if (!resume_from.empty() && !args.quiet) {
      std::fprintf(stderr, "resuming: %llu of %llu samples were finished\n",
                   static_cast<unsigned long long>(options.first), static_cast<unsigned long long>(spec.samples));
    }
    if (!resume_from.empty() && writer->rows_unreadable() > 0) {
      // Said even with -q: the partial was damaged, and work is done again.
      std::fprintf(stderr,
                   "resuming: %llu more samples were finished but do not read back (a chunk of the partial "
                   "was left half-written when the run was killed, or damaged since); they are run again\n",
                   static_cast<unsigned long long>(writer->rows_unreadable()));
    }
    if (Distributed() && !args.quiet) {
      std::fprintf(stderr, "MPI: %d ranks x %d threads; rank 0 writes\n", Dist()->size(), threads);
    }
    const StudyOutcome outcome = RunStudy(spec, options, *writer);
    if (outcome.interrupted) {
      writer.reset();  // closes the partial file cleanly
      const int sig = g_signal.load();
      std::fprintf(stderr,
                   "trackbound run: interrupted (%s) after %llu of %llu samples; they are in '%s'.\n"
                   "  resume with: trackbound run %s --resume %s\n",
                   sig == SIGTERM ? "SIGTERM" : "SIGINT", static_cast<unsigned long long>(outcome.next),
                   static_cast<unsigned long long>(spec.samples), partial_path.c_str(), args.study.c_str(),
                   output.c_str());
      return sig == SIGTERM ? 128 + SIGTERM : kExitInterrupted;
    }
    summary = writer->Finish(outcome);
  } catch (const std::exception& e) {
    // h5::Error (a full disk, an unwritable directory) or a filesystem error. Whatever was
    // finished is in the partial, which nothing here has damaged.
    const bool damaged = dynamic_cast<const h5::Damaged*>(&e) != nullptr;
    std::string message = e.what();
    if (std::filesystem::exists(partial_path, ec)) {
      message += "\n  the finished rows are in '" + partial_path + "'; once the cause is fixed, resume with: trackbound " +
                 command + " " + args.study + " --resume " + output;
    }
    Error(command, message, damaged ? kExitBadInput : kExitRunFailed);
    if (announced && Distributed()) Dist()->Abort(kExitRunFailed);  // the others wait for the next batch
    return Announce(damaged ? kExitBadInput : kExitRunFailed);
  }
  summary["output"] = output;
  if (Distributed()) summary["mpi_ranks"] = Dist()->size();
  if (args.json) {
    std::cout << summary.dump(2) << std::endl;
  } else {
    std::cout << io::FormatStudySummary(summary) << "  written " << output << std::endl;
  }
  return kExitOk;
}

int RunTuneCommand(const TuneArgs& args) {
  StudySpec spec;
  std::optional<TuneSpec> tune;
  try {
    spec = ApplyOverrides(io::LoadStudyFile(args.study), args.overrides, args.study);
    tune = io::ParseTune(spec, args.study);
  } catch (const InvalidInput& e) {
    return BadInput("tune", e.what());
  }
  if (!tune) return BadInput("tune", args.study + ": no [tune] section (design variables, bounds, objective, budget)");
  const std::string output = args.output.empty() ? "results/" + spec.name + "_tune.h5" : args.output;
  // Under MPI, rank 0 alone checks and writes the output; every rank runs the same search.
  if (Root()) {
    if (RefuseOverwrite("tune", output, args.force, {args.study})) return Announce(kExitBadInput);
    std::error_code ec;
    const auto parent = std::filesystem::path(output).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent, ec);
    Announce(kExitOk);
  } else if (const int go = AwaitRoot(); go != 0) {
    return go;
  }
  const int threads = args.threads > 0 ? args.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  TuneOutcome outcome;
  const EndOnInterrupt interrupt(
      "tune", "A tune does not resume: run it again (a smaller [tune] max_evaluations, or max_seconds, ends sooner).");
  try {
    Progress progress(static_cast<std::uint64_t>(tune->optimizer.max_evaluations + 2), "evaluations",
                      args.quiet || Distributed());
    outcome = Tune(spec, *tune, threads, Dist(), [&](long done, long total) { progress.Update(done, total); });
    if (!Root()) return outcome.optimization.feasible ? kExitOk : kExitRunFailed;
    const EndOnInterrupt::FinalWrite writing;
    io::WriteTuneFile(output, spec, *tune, outcome);
  } catch (const InvalidInput& e) {
    return BadInput("tune", e.what());  // raised on every rank alike (e.g. max_seconds under MPI)
  } catch (const h5::Error& e) {
    return Error("tune", e.what(), kExitRunFailed);  // rank 0 writes after the last collective call: the others have ended
  }
  nlohmann::json j = io::TuneJson(spec, *tune, outcome);
  j["output"] = output;
  if (args.json) {
    std::cout << j.dump(2) << std::endl;
  } else {
    const auto& oos = j["out_of_sample"];
    std::printf("tune %s: %s over %d scenarios, %s then %s, %zu evaluations (%s; %s)\n",
                spec.name.c_str(), ToString(tune->metric).c_str(), tune->scenarios,
                ToString(tune->optimizer.global).c_str(), j["local"].get<std::string>().c_str(),
                outcome.optimization.history.size(), outcome.optimization.global_result.c_str(),
                outcome.optimization.local_result.c_str());
    std::printf("  tuned  sigma1 %.6g  sigma2 %.6g  l %.6g  gamma %.6g\n", j["tuned"]["sigma1"].get<double>(),
                j["tuned"]["sigma2"].get<double>(), j["tuned"]["l"].get<double>(), j["tuned"]["gamma"].get<double>());
    std::printf("  paper  sigma1 %.6g  sigma2 %.6g  l %.6g  gamma %.6g\n", j["paper"]["sigma1"].get<double>(),
                j["paper"]["sigma2"].get<double>(), j["paper"]["l"].get<double>(), j["paper"]["gamma"].get<double>());
    std::printf("  worst case in sample: tuned %.6g, paper %.6g\n", outcome.in_sample_worst, outcome.paper_in_sample_worst);
    // As the in-sample line (Figure), and a word where the JSON has null (a failed run: said below).
    const auto text = [&](const std::string& key) {
      const nlohmann::json& v = oos[key];
      return v.is_number() ? Figure(v.get<double>()) : v.is_null() ? std::string("none") : v.dump();
    };
    const auto worst = [&](const std::string& who) {
      const bool failed = oos[who + "_worst"].is_null() && oos[who + "_failed"].get<bool>();
      return failed ? std::string("none (a run failed)") : text(who + "_worst");
    };
    std::printf("  worst case on %llu fresh scenarios (seed %llu): tuned %s, paper %s, ratio %s\n",
                static_cast<unsigned long long>(outcome.out_of_sample_count),
                static_cast<unsigned long long>(tune->out_of_sample_seed), worst("tuned").c_str(),
                worst("paper").c_str(), text("ratio_tuned_to_paper").c_str());
    for (const char* who : {"tuned", "paper"}) {  // why a worst case is null
      const std::string failure = oos[std::string(who) + "_failure"].get<std::string>();
      if (oos[std::string(who) + "_failed"].get<bool>() && !failure.empty()) {
        std::printf("  the %s design failed on a fresh scenario: %s\n", who, failure.c_str());
      }
    }
    std::printf("  written %s (%.1f s)\n", output.c_str(), outcome.wall_s);
  }
  return outcome.optimization.feasible ? kExitOk : kExitRunFailed;
}

int RunCheckCommand(const std::string& study_file) {
  StudySpec spec;
  try {
    spec = io::LoadStudyFile(study_file);
    const ClosedLoopConfig nominal = NominalConfig(spec, nullptr);
    const ClosedLoop loop(nominal, /*enforce_assumptions=*/false);
    const double d0 = CertifiedD0(loop, spec.simulation.horizon);
    const TheoremBound bound = MakeTheoremBound(loop, d0);
    std::ostringstream os;
    os << "study " << spec.name << " (" << study_file << "), nominal point";
    if (!spec.parameters.empty()) os << " (medians of " << spec.parameters.size() << " uncertain parameters)";
    os << "\n" << DescribeModel(nominal);
    const Eigen::MatrixXd& P = loop.controller().P();
    os << "P of (15):    [";
    for (int i = 0; i < P.rows(); ++i) {
      os << (i == 0 ? "[" : ", [");
      for (int j = 0; j < P.cols(); ++j) os << (j == 0 ? "" : ", ") << FormatValue(P(i, j));
      os << "]";
    }
    os << "]\n";
    os << "lambda_min(P) = " << FormatValue(loop.controller().lambda_min_P()) << "\n";
    os << "certified d0 = " << FormatValue(d0) << " over [0, " << FormatValue(spec.simulation.horizon)
       << "] (|b| sup|d1 or d2| + sup|d| + sup|x_d^(" << nominal.plant.order << ")|)\n";
    os << "bound (34) at t = 0: B(0) = " << FormatValue(bound.ErrorBound(0.0)) << ", C of (31) = " << FormatValue(bound.C)
       << ", theta* = " << FormatValue(bound.theta_star) << "\n";
    const std::string violated = CheckAssumptions(nominal);
    os << "assumptions of Theorem 1 at the nominal point: "
       << (violated.empty() ? "all hold" : "violated: " + violated) << "\n";
    std::cout << os.str();
  } catch (const InvalidInput& e) {
    return BadInput("check", e.what());
  }
  return kExitOk;
}

int RunSummaryCommand(const std::string& file, bool json) {
  try {
    const nlohmann::json s = io::ReadStudySummary(file);
    if (json) std::cout << s.dump(2) << std::endl;
    else std::cout << io::FormatStudySummary(s);
  } catch (const InvalidInput& e) {
    return BadInput("summary", e.what());
  } catch (const h5::Error& e) {
    return BadInput("summary", e.what());
  } catch (const nlohmann::json::exception&) {
    return BadInput("summary", h5::Damaged(file, "its summary is not what trackbound writes").what());
  }
  return kExitOk;
}

int RunExportCommand(const std::string& file, const std::string& format, const std::string& output_arg,
                     bool force) {
  if (format != "csv") {
    return BadInput("export", "--format = " + format + ": only csv (Debian 12 packages no Parquet writer)");
  }
  const std::string output = output_arg.empty() ? BesideInput(file, ".csv") : output_arg;
  io::SampleTable table;
  try {
    table = io::ReadSampleTable(file);
  } catch (const InvalidInput& e) {
    return BadInput("export", e.what());
  } catch (const h5::Error& e) {
    return BadInput("export", e.what());
  }
  const bool to_stdout = output == "-";
  if (!to_stdout && RefuseOverwrite("export", output, force, {file})) return kExitBadInput;
  try {
    if (to_stdout) {
      io::WriteSampleTableCsv(table, std::cout);
    } else {
      EnsureParentDirectory(output);
      io::WriteSampleTableCsv(table, output);
    }
  } catch (const std::exception& e) {
    return Error("export", to_stdout ? std::string("stdout: ") + e.what() : std::string(e.what()), kExitRunFailed);
  }
  // With -o - the table is stdout: the line that says what was written goes to stderr.
  std::fprintf(to_stdout ? stderr : stdout, "%llu rows x %zu columns (%llu unfinished rows left out) -> %s\n",
              static_cast<unsigned long long>(table.rows), table.names.size(),
              static_cast<unsigned long long>(table.unfinished), to_stdout ? "stdout" : output.c_str());
  return kExitOk;
}

int RunReplayCommand(const std::string& file, long long sample, const std::string& output_arg, bool json,
                     bool force, bool no_output) {
  if (sample < 0) return BadInput("replay", "--sample = " + std::to_string(sample) + ". Violated constraint: sample >= 0");
  io::StoredSample stored;
  StudySpec spec;
  try {
    stored = io::ReadStoredSample(file, static_cast<std::uint64_t>(sample));
    spec = io::ParseStudy(stored.study_text, stored.study_name);
  } catch (const InvalidInput& e) {
    return BadInput("replay", e.what());
  } catch (const h5::Error& e) {
    return BadInput("replay", e.what());
  }
  const Design design = MakeDesign(spec);
  std::vector<double> values;
  const ClosedLoopConfig config = SampleConfig(spec, design, static_cast<std::uint64_t>(sample), &values);
  Trace trace;
  const EndOnInterrupt interrupt("replay", "A replay does not resume: run it again.");
  const SampleResult r = RunLoop(spec, config, static_cast<std::uint64_t>(sample), values, &trace);
  const auto row = io::SampleRow(spec, r);
  std::vector<std::string> differ;
  for (std::size_t i = 0; stored.computed && i < row.size() && i < stored.values.size(); ++i) {
    const double a = row[i].second, b = stored.values[i].second;
    const bool same = (std::isnan(a) && std::isnan(b)) || a == b;
    if (!same) differ.push_back(row[i].first);
  }
  const std::string output = no_output            ? std::string()
                             : output_arg.empty() ? BesideInput(file, "_sample" + std::to_string(sample) + ".h5")
                                                  : output_arg;
  if (!no_output && RefuseOverwrite("replay", output, force, {file})) return kExitBadInput;
  if (!no_output) try {
    const ClosedLoop loop(config, false);
    const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop, spec.simulation.horizon));
    const EndOnInterrupt::FinalWrite writing;
    EnsureParentDirectory(output);
    io::WriteSimulationFile(output, loop, bound, spec.simulation, r, trace);
  } catch (const std::exception& e) {
    return Error("replay", std::string("cannot write the trace of this sample: ") + e.what(), kExitRunFailed);
  }
  nlohmann::json j;
  j["sample"] = sample;
  j["stored_row"] = stored.computed ? "finished" : "not computed yet";
  j["identical"] = stored.computed ? nlohmann::json(differ.empty()) : nlohmann::json(nullptr);
  j["differing"] = differ;
  // A row written by other code can differ because the code changed (a verdict rule, the
  // integrator), not because the run is not reproducible: both revisions are said.
  const std::string revision = io::GitRevision();
  const bool other_code = !stored.git_revision.empty() && stored.git_revision != revision;
  j["written_by_revision"] = stored.git_revision.empty() ? nlohmann::json(nullptr) : nlohmann::json(stored.git_revision);
  j["replayed_by_revision"] = revision;
  j["class"] = ToString(r.cls);
  j["ratio_certified"] = std::isfinite(r.checks.certified.ratio) ? nlohmann::json(r.checks.certified.ratio) : nlohmann::json(nullptr);
  j["output"] = no_output ? nlohmann::json(nullptr) : nlohmann::json(output);
  for (const auto& [name, v] : row) {
    if (std::isfinite(v)) j["row"][name] = v;
  }
  if (json) {
    std::cout << j.dump(2) << std::endl;
  } else {
    std::printf("replay of sample %lld of %s: %s\n", sample, file.c_str(),
                !stored.computed ? "not computed yet in that file (its study stopped before it); nothing to compare"
                : differ.empty() ? "identical to the stored row, bit for bit"
                                 : "DIFFERS from the stored row");
    for (const std::string& d : differ) std::printf("  differs: %s\n", d.c_str());
    if (!differ.empty() && other_code) {
      std::printf("  the file was written by trackbound revision %s and this is revision %s: the\n"
                  "  difference can come from a change of the code between them, not from the run\n",
                  stored.git_revision.c_str(), revision.c_str());
    }
    std::printf("  class %s, ratio_certified %.6g; %s%s\n", ToString(r.cls).c_str(), r.checks.certified.ratio,
                no_output ? "no traces written (--no-output)" : "traces written to ", output.c_str());
  }
  return differ.empty() ? kExitOk : kExitRunFailed;
}

}  // namespace trackbound::cli
