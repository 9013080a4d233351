#include "cli/commands.hpp"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "core/validate.hpp"
#include "io/h5.hpp"
#include "io/simulate_io.hpp"
#include "io/study_io.hpp"
#include "io/study_file.hpp"
#include "sim/hysteresis_demo.hpp"
#include "sim/simulate.hpp"
#include "study/runner.hpp"

namespace trackbound::cli {

namespace {
bool g_json_errors = false;
}  // namespace

Progress::Progress(std::uint64_t total, const char* unit, bool quiet)
    : total_(total), unit_(unit), on_(!quiet && isatty(fileno(stderr)) != 0) {}

void Progress::Update(long done, long total) {
  if (total > 0) {
    const std::lock_guard<std::mutex> lock(mutex_);
    total_ = static_cast<std::uint64_t>(total);
  }
  Update(static_cast<std::uint64_t>(std::max(0L, done)));
}

void Progress::Update(std::uint64_t done) {
  if (!on_ || total_ == 0) return;
  const std::lock_guard<std::mutex> lock(mutex_);
  if (done < last_done_) return;  // a worker that reports late
  const auto now = std::chrono::steady_clock::now();
  const bool last = done >= total_;
  // At most 10 redraws a second, and always the last one.
  if (!last && now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_done_ = done;
  last_draw_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - std::min(done, total_)) / rate : 0.0;
  const int width = 30;
  const int filled = static_cast<int>(width * std::min(1.0, static_cast<double>(done) / static_cast<double>(total_)));
  std::fprintf(stderr, "\r[%.*s%*s] %llu/%llu %s  %.3g/s  ETA %.0f s ", filled, "##############################",
               width - filled, "", static_cast<unsigned long long>(done), static_cast<unsigned long long>(total_), unit_,
               rate, eta);
  if (last) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

void SetJsonErrors(bool on) { g_json_errors = on; }

int Error(const std::string& command, const std::string& message, int code) {
  std::fprintf(stderr, "trackbound%s%s: error: %s\n", command.empty() ? "" : " ", command.c_str(), message.c_str());
  if (g_json_errors && Root()) {  // under mpirun, one object on stdout: rank 0's
    const nlohmann::json j = {{"error", message}, {"exit_code", code}, {"command", command}};
    std::printf("%s\n", j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
    std::fflush(stdout);
  }
  return code;
}

StudySpec ApplyOverrides(const StudySpec& spec, const StudyOverrides& o, const std::string& path) {
  if (!o.any()) return spec;
  if (o.samples && *o.samples < 1) {
    throw InvalidInput("--samples = " + std::to_string(*o.samples) + ". Violated constraint: samples >= 1");
  }
  if (o.seed && *o.seed < 0) throw InvalidInput("--seed = " + std::to_string(*o.seed) + ". Violated constraint: seed >= 0");
  std::string text = spec.source_text;
  if (o.samples) text = io::WithStudyValue(text, "study", "samples", std::to_string(*o.samples), "set by --samples");
  if (o.seed) text = io::WithStudyValue(text, "study", "seed", std::to_string(*o.seed), "set by --seed");
  if (o.horizon) {
    if (!(*o.horizon > 0.0) || !std::isfinite(*o.horizon)) {
      throw InvalidInput("--horizon = " + FormatValue(*o.horizon) + ". Violated constraint: horizon > 0 (s)");
    }
    char value[40];
    std::snprintf(value, sizeof value, "%.17g", *o.horizon);
    text = io::WithStudyValue(text, "simulation", "horizon", value, "set by --horizon");
  }
  StudySpec out = io::ParseStudy(text, path);
  const bool took = (!o.samples || out.design_samples == static_cast<std::uint64_t>(*o.samples)) &&
                    (!o.seed || out.seed == static_cast<std::uint64_t>(*o.seed)) &&
                    (!o.horizon || out.simulation.horizon == *o.horizon);
  if (!took) {
    throw InvalidInput(path + ": --samples, --horizon or --seed could not be written into this study file "
                              "(give the key as a plain `key = value` line of its table)");
  }
  return out;
}

int BadInput(const std::string& command, const std::string& message) {
  return Error(command, message, kExitBadInput);
}

void EnsureParentDirectory(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
}

namespace {

void PrintHuman(const ClosedLoop& loop, const TheoremBound& bound, const SimulationOptions& o,
                const SampleResult& r, const std::string& output) {
  const RunSummary& s = r.summary;
  const RunChecks& c = r.checks;
  std::printf("%s, %s actuator, %s integrator (rtol %.1e, atol %.1e), horizon %g s\n",
              loop.config().name.c_str(), ToString(loop.config().actuator.kind).c_str(),
              ToString(o.integrator.method).c_str(), o.integrator.rtol, o.integrator.atol,
              o.horizon);
  // The loop as read (DescribeModel), indented: the signs and numbers the run used.
  std::istringstream model(DescribeModel(loop.config()));
  for (std::string line; std::getline(model, line);) std::printf("  %s\n", line.c_str());
  std::printf("  class             %s  (decision table row %d: %s)\n", ToString(r.cls).c_str(),
              static_cast<int>(r.decision), Describe(r.decision).c_str());
  std::printf("  status            %s%s%s\n", ToString(s.status.code).c_str(),
              s.status.message.empty() ? "" : ": ", s.status.message.c_str());
  std::printf("  ||e(T)||          %.4e   (e_norm_max_after_transient, t >= %g s: %.4e)\n", s.e_norm_final,
              o.transient, s.e_norm_max_after_transient());
  std::printf("  theta_hat(T)      %.8g   (theta* = %.6g)\n", s.theta_hat_final, bound.theta_star);
  std::printf("  v_abs_max         %.4g   (u_abs_max %.4g)\n", s.v_abs_max(), s.u_abs_max());
  std::printf("  bound (34)        ratio_certified = %.4f at t = %.4g s (d0_certified = %.6g)\n",
              c.certified.ratio, c.certified.ratio_argmax_t, c.d0_certified);
  std::printf("                    ratio_certified_after_transient = %.4g at t = %.4g s\n",
              c.certified.ratio_after_transient, c.certified.ratio_after_transient_argmax_t);
  // Outside Theorem 1 the bound is the continuous loop's, drawn for comparison: no judgement.
  const std::string reading = r.cls != RunClass::kOutsideTheorem ? ToString(c.empirical.judgement)
                              : c.empirical.ratio > 1.0 ? "above the continuous loop's bound (a comparison, not a verdict)"
                                                        : "within the continuous loop's bound (a comparison, not a verdict)";
  std::printf("                    ratio_empirical = %.4f (d0_empirical = %.6g), %s\n", c.empirical.ratio,
              c.d0_empirical, reading.c_str());
  std::printf("  bound (35), (36)  theta_tilde_ratio %.4f, v_ratio %.4f\n", c.theta_tilde_ratio, c.v_ratio);
  const TrajectoryRecord& tr = s.trajectory;
  if (std::isfinite(tr.deviation_band)) {
    std::printf("  %s      max %s = %.9g, band %.9g",
                loop.config().actuator.kind == ActuatorKind::kBacklashHysteresis ? "Lemma 1 band" : "Lemma 2 band",
                loop.config().actuator.kind == ActuatorKind::kBacklashHysteresis ? "|u - c v|" : "|N(v) - m v|",
                tr.deviation_max, tr.deviation_band);
    // A maximum a little above the band, with no break: the overshoot the integration is allowed
    // (docs/theory.md §10). Said, so that max > band is not read as a break.
    const double over = tr.deviation_max - tr.deviation_band;
    if (over > 0.0 && tr.broken == InvariantBreak::kNone) {
      std::printf(" (above it by %.2g, %.2g of the band: within the check's tolerance (docs/theory.md §10), not a break)", over,
                  over / tr.deviation_band);
    }
    std::printf("\n");
  }
  if (tr.broken != InvariantBreak::kNone) {
    std::printf("  INVARIANT BROKEN  %s\n", tr.broken_message.c_str());
  }
  std::printf("  resolution        floor of ||e|| at the end %.3g", c.error_floor_final);
  if (std::isfinite(c.certified.t_unresolved)) {
    // Unresolved: within the floor of the bound, or, on one integration, within the factor
    // 1 + kSingleRunMargin below it (study/verdict.hpp).
    std::printf("; (34) unresolved from t = %.4g s (within the floor of the bound, or within a factor %g below it on one integration: docs/theory.md section 9)",
                c.certified.t_unresolved, 1.0 + kSingleRunMargin);
  }
  std::printf("\n");
  if (std::isfinite(s.t_switching)) {
    std::printf("  switching regime  from t = %.4g s (boundary layer below the resolution of s)\n",
                s.t_switching);
  }
  if (r.rerun) {
    std::printf("  rerun             %s at rtol %.1e: ratio_certified %.6g\n", ToString(r.rerun_checks.cls).c_str(),
                o.integrator.rtol / 100.0, r.rerun_checks.certified.ratio);
  }
  std::printf("  cost              %ld RHS evaluations, %ld steps, %ld points inside steps, %.3f ms\n",
              s.stats.rhs_evals, s.stats.steps, tr.refinements, 1e3 * s.stats.wall_s);
  if (!output.empty()) std::printf("  written           %s\n", output.c_str());
}

}  // namespace

namespace {
Distributor* g_distributor = nullptr;
}  // namespace
void SetDistributor(Distributor* d) { g_distributor = d; }
Distributor* Dist() { return g_distributor; }

int Announce(int code) {
  if (Distributed()) Dist()->Broadcast(static_cast<std::uint64_t>(code));
  return code;
}

int AwaitRoot() { return static_cast<int>(Dist()->Broadcast(0)); }

namespace {
// What EndOnInterrupt's handler writes, prepared before it is installed: a handler may only make
// async-signal-safe calls (write, _exit), so nothing is formatted or allocated there.
struct InterruptLines {
  std::string err[2], out[2];  // [0] SIGINT, [1] SIGTERM
};
std::atomic<InterruptLines*> g_interrupt_lines{nullptr};  // read by the handler
std::atomic<int> g_final_write{0};     // a FinalWrite is in scope
std::atomic<int> g_deferred_signal{0}; // the signal that came during it
struct sigaction g_previous_int {}, g_previous_term {};
std::string g_interrupt_command;

void WriteAll(int fd, const std::string& text) {
  const char* p = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = write(fd, p, left);
    if (n <= 0) return;
    p += n;
    left -= static_cast<std::size_t>(n);
  }
}

extern "C" void EndOnSignal(int sig) {
  if (g_final_write.load() != 0) {
    g_deferred_signal.store(sig);
    return;
  }
  if (const InterruptLines* lines = g_interrupt_lines.load(); lines != nullptr) {
    const int k = sig == SIGTERM ? 1 : 0;
    WriteAll(STDERR_FILENO, lines->err[k]);
    WriteAll(STDOUT_FILENO, lines->out[k]);
  }
  _exit(128 + sig);
}
}  // namespace

EndOnInterrupt::EndOnInterrupt(const std::string& command, const std::string& advice) {
  static InterruptLines lines;
  for (int k = 0; k < 2; ++k) {
    const int sig = k == 0 ? SIGINT : SIGTERM;
    const std::string message = std::string("interrupted (") + (k == 0 ? "SIGINT" : "SIGTERM") +
                                ") before it ended; nothing was written. " + advice;
    // A progress line may be open on a terminal: the message starts on a line of its own.
    const bool progress_line = isatty(STDERR_FILENO) != 0;
    lines.err[k] = Root() ? std::string(progress_line ? "\n" : "") + "trackbound " + command + ": " + message + "\n"
                          : std::string();
    lines.out[k].clear();
    if (g_json_errors && Root()) {
      const nlohmann::json j = {{"error", message}, {"exit_code", 128 + sig}, {"command", command}};
      lines.out[k] = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
    }
  }
  g_interrupt_lines.store(&lines);
  g_interrupt_command = command;
  g_deferred_signal.store(0);
  std::fflush(stdout);  // nothing buffered is lost by _exit, nor written twice
  std::fflush(stderr);
  struct sigaction sa {};
  sa.sa_handler = EndOnSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &g_previous_int);
  sigaction(SIGTERM, &sa, &g_previous_term);
}

EndOnInterrupt::~EndOnInterrupt() {
  sigaction(SIGINT, &g_previous_int, nullptr);
  sigaction(SIGTERM, &g_previous_term, nullptr);
  g_interrupt_lines.store(nullptr);
}

EndOnInterrupt::FinalWrite::FinalWrite() { g_final_write.store(1); }

EndOnInterrupt::FinalWrite::~FinalWrite() {
  g_final_write.store(0);
  if (const int sig = g_deferred_signal.exchange(0); sig != 0 && Root()) {
    std::fprintf(stderr, "trackbound %s: %s came during the final write, which was finished first: the results are complete\n",
                 g_interrupt_command.c_str(), sig == SIGTERM ? "SIGTERM" : "SIGINT");
  }
}

std::string Figure(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string BesideInput(const std::string& file, const std::string& suffix) {
  const std::filesystem::path input(file);
  return (input.parent_path() / (input.stem().string() + suffix)).string();
}

namespace {
// Why the directory of an output could not be made or written, or empty: the nearest existing
// ancestor of the output's directory must be a directory this process may write in. Nothing is
// made here; the command makes the directories when it writes.
std::string UnwritableDirectory(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path dir = fs::path(path).parent_path();
  for (;;) {
    const fs::path probe = dir.empty() ? fs::path(".") : dir;
    const fs::file_status st = fs::status(probe, ec);
    if (fs::exists(st)) {
      if (!fs::is_directory(st)) return "'" + probe.string() + "' is " + h5::KindOf(st) + ", not a directory";
      if (access(probe.c_str(), W_OK | X_OK) != 0) {
        return "the directory '" + probe.string() + "' cannot be written in: " + std::strerror(errno);
      }
      return "";
    }
    if (dir.empty() || dir.parent_path() == dir) return "";
    dir = dir.parent_path();
  }
}
}  // namespace

bool RefuseOverwrite(const std::string& command, const std::string& path, bool force,
                     std::initializer_list<std::string> inputs) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path == "-") {
    return BadInput(command, "-o -: this output cannot go to stdout (an HDF5 file, a page or a study file "
                             "is written to a file and renamed into place): give a file name") != 0;
  }
  // Said before the work, which a failed final write would lose (a tune of an hour, with a file
  // named `results` where the directory should be).
  if (const std::string why = UnwritableDirectory(path); !why.empty()) {
    return BadInput(command, "output '" + path + "' cannot be written: " + why + "; nothing was done") != 0;
  }
  // An input named as the output (however spelled, through a link too) first: the most
  // specific refusal.
  if (fs::exists(path, ec)) {
    for (const std::string& input : inputs) {
      // The same file however it is named (a relative path, a link): equivalent() compares what
      // the paths resolve to, and is false where the input does not exist.
      if (input.empty() || !fs::equivalent(input, path, ec)) continue;
      BadInput(command, "output file '" + path + "' is the file it reads, '" + input +
                            "'; --force replaces an earlier output, never an input: choose another with -o");
      return true;
    }
  }
  // export alone can write to stdout.
  const std::string stdout_hint = command == "export" ? " (-o - writes the table to stdout)" : "";
  const fs::file_status link = fs::symlink_status(path, ec);
  if (fs::is_symlink(link)) {
    const fs::path target = fs::read_symlink(path, ec);
    return BadInput(command, "output '" + path + "' is a symbolic link (to '" + target.string() +
                                 "'): the output is written beside its name and renamed into place, which "
                                 "would replace the link, not what it points to; give the file itself with -o" +
                                 stdout_hint) != 0;
  }
  if (fs::exists(link) && !fs::is_regular_file(link)) {
    return BadInput(command, "output '" + path + "' is " + h5::KindOf(link) +
                                 ": outputs are regular files, written beside their name and renamed into "
                                 "place, so --force would replace it; give a file name with -o" + stdout_hint) != 0;
  }
  if (!fs::exists(link)) return false;
  if (force) return false;
  BadInput(command, "output file '" + path + "' exists; use --force to overwrite it or -o to choose another");
  return true;
}

int RunSimulate(const SimulateArgs& args) {
  SimulationOptions options;
  ClosedLoopConfig config;
  std::string default_output;
  try {
    if (!args.study.empty()) {
      const StudySpec spec = io::LoadStudyFile(args.study);
      options = spec.simulation;
      config = NominalConfig(spec, nullptr);
      default_output = "results/" + spec.name + "_nominal.h5";
    } else {
      config = ExampleByNumber(args.example);
      default_output = "results/example" + std::to_string(args.example) + ".h5";
    }
  } catch (const InvalidInput& e) {
    return BadInput("simulate", e.what());
  }
  const bool from_study = !args.study.empty();
  if (!from_study || args.horizon_set) options.horizon = args.horizon;
  if (!from_study || args.output_dt_set) options.output_dt = args.output_dt;
  if (!from_study || args.rtol_set) options.integrator.rtol = args.integrator.rtol;
  if (!from_study || args.atol_set) options.integrator.atol = args.integrator.atol;
  if (!from_study || args.max_steps_set) options.integrator.max_steps = args.integrator.max_steps;
  if (!from_study || args.max_step_set) options.integrator.max_step = args.integrator.max_step;
  if (!from_study || args.method_set) {
    const std::optional<Method> method = ParseMethod(args.method);
    if (!method) return BadInput("simulate", "--method = " + args.method + ": ndf, cvode or dopri5");
    options.integrator.method = *method;
  }
  try {
    options.Validate();
  } catch (const InvalidInput& e) {
    return BadInput("simulate", e.what());
  }
  std::optional<ClosedLoop> loop;
  try {
    if (args.printed_sign) config.controller.sign = ControlSign::kPrinted;
    loop.emplace(std::move(config), /*enforce_assumptions=*/!from_study);
  } catch (const InvalidInput& e) {
    return BadInput("simulate", e.what());
  }
  std::string output;
  if (!args.no_output) {
    output = args.output.empty() ? default_output : args.output;
    if (RefuseOverwrite("simulate", output, args.force, {args.study})) return kExitBadInput;
  }
  const TheoremBound bound = MakeTheoremBound(*loop, CertifiedD0(*loop, options.horizon));
  // The point goes through the same checks and decision table as a study sample.
  StudySpec spec;
  spec.name = loop->config().name;
  spec.base = loop->config();
  spec.simulation = options;
  spec.envelope_points = 0;
  Trace trace;
  SampleResult result;
  const EndOnInterrupt interrupt("simulate", "A simulate does not resume: run it again.");
  try {
    result = RunLoop(spec, loop->config(), 0, {}, &trace);
  } catch (const OutOfMemory&) {  // RunLoop names a sample; simulate runs one loop
    throw OutOfMemory(OutOfMemoryMessage("the run", options, /*traces=*/true));
  }

  if (!args.no_output) {
    try {
      const EndOnInterrupt::FinalWrite writing;
      EnsureParentDirectory(output);
      io::WriteSimulationFile(output, *loop, bound, options, result, trace);
    } catch (const std::exception& e) {
      return Error("simulate", e.what(), kExitRunFailed);
    }
  }
  if (args.json) {
    nlohmann::json j = io::RunJson(result, bound);
    if (from_study) j["study"] = args.study;
    else j["example"] = args.example;
    j["method"] = ToString(options.integrator.method);
    j["rtol"] = options.integrator.rtol;
    j["atol"] = options.integrator.atol;
    j["horizon"] = options.horizon;
    j["output_dt"] = options.output_dt;
    j["transient"] = options.transient;
    j["output"] = output.empty() ? nlohmann::json(nullptr) : nlohmann::json(output);
    std::cout << j.dump(2) << std::endl;
  } else {
    PrintHuman(*loop, bound, options, result, output);
  }
  return result.summary.status.ok() ? kExitOk : kExitRunFailed;
}

int RunHysteresis(const HysteresisArgs& args) {
  const BacklashHysteresis params{.alpha = args.alpha, .c = args.c, .B1 = args.B1, .u0 = args.u0};
  try {
    Actuator{.kind = ActuatorKind::kBacklashHysteresis, .hysteresis = params}.Validate();
    if (!std::isfinite(args.amplitude)) ThrowViolation("amplitude", args.amplitude, "finite");
    if (!std::isfinite(args.omega)) ThrowViolation("omega", args.omega, "finite");
    // The time grid as a simulation's: horizon > 0, 0 < output_dt <= horizon, at most 1e8 points.
    SimulationOptions grid;
    grid.horizon = args.horizon;
    grid.output_dt = args.output_dt;
    grid.transient = 0.0;
    grid.Validate();
  } catch (const InvalidInput& e) {
    return BadInput("hysteresis", e.what());
  }
  if (RefuseOverwrite("hysteresis", args.output, args.force)) return kExitBadInput;
  IntegratorOptions integrator;
  integrator.rtol = 1e-10;
  integrator.atol = 1e-12;
  const EndOnInterrupt interrupt("hysteresis", "A hysteresis run does not resume: run it again.");
  const HysteresisRun run =
      SimulateHysteresis(params, args.amplitude, args.omega, args.horizon, args.output_dt, integrator);
  io::HysteresisTrace trace{params, args.amplitude, args.omega, run.t, run.v, run.u, ToString(run.status.code),
                            run.status.message, run.status.t_reached};
  try {
    const EndOnInterrupt::FinalWrite writing;
    EnsureParentDirectory(args.output);
    io::WriteHysteresisFile(args.output, trace);
  } catch (const std::exception& e) {
    return Error("hysteresis", e.what(), kExitRunFailed);
  }
  std::string ended = ToString(run.status.code);
  if (!run.status.ok()) ended += " (" + run.status.message + "; the traces stop there)";
  std::printf("hysteresis (2): alpha %g, c %g, B1 %g, v = %g sin(%g t): %s, %zu points -> %s\n", args.alpha,
              args.c, args.B1, args.amplitude, args.omega, ended.c_str(), run.t.size(), args.output.c_str());
  return run.status.ok() ? kExitOk : kExitRunFailed;
}

namespace {

// The format of a trackbound results file ("trackbound/study", ...); empty after the error has
// been reported (exit 2 with the command's name).
std::string ResultsFormat(const char* command, const std::string& file) {
  try {
    h5::File f = h5::File::OpenReadOnly(file);
    if (!f.HasAttribute("format")) {
      BadInput(command, h5::Damaged(file, "no format attribute can be read (damaged, or not a trackbound "
                                          "results file)").what());
      return "";
    }
    const std::string format = f.GetStringAttribute("format");
    if (format.rfind("trackbound/", 0) != 0) {
      BadInput(command, "'" + file + "' is an HDF5 file but not a trackbound result "
                        "(no attribute format = trackbound/...)");
      return "";
    }
    return format;
  } catch (const h5::Error& e) {
    BadInput(command, e.what());
    return "";
  }
}

// The script's process while RunScript waits for it: SIGINT and SIGTERM sent to trackbound are
// passed on, so that the script cleans up and says so (a Ctrl-C at a terminal reaches both; the
// script takes the first and ignores the repeat).
std::atomic<pid_t> g_script_pid{0};
extern "C" void ForwardToScript(int sig) {
  if (const pid_t pid = g_script_pid.load(); pid > 0) kill(pid, sig);
}

// Runs python on script with args and maps its exit: 0 ok, its own 2 (it said why) bad input,
// its 130 and 143 (stopped by SIGINT, SIGTERM; it said so) as they are, anything else a failed
// run.
int RunScript(const char* command, const std::string& python, const std::string& script,
              std::vector<std::string> args) {
  if (!std::filesystem::exists(script)) {
    return BadInput(command, "script '" + script + "' not found (use --script)");
  }
  std::fflush(stdout);
  // SIGINT and SIGTERM are blocked before the forwarding handlers go in (a signal between the two
  // would find no child to pass it to, and be dropped) and stay blocked until the script has its
  // own handlers: the child inherits the mask through exec, and a signal that comes in the
  // meantime stays pending (the parent's is passed on once the child's pid is known) until the
  // script unblocks both in its first lines. Ignoring them instead lost a Ctrl-C during Python's
  // start-up, and the command then finished; leaving them at their default turned it into a
  // KeyboardInterrupt traceback. A script given with --script must unblock them itself, as
  // trackbound_plot.py and trackbound_report.py do.
  sigset_t held, unheld;
  sigemptyset(&held);
  sigaddset(&held, SIGINT);
  sigaddset(&held, SIGTERM);
  sigprocmask(SIG_BLOCK, &held, &unheld);
  struct sigaction forward {}, previous_int {}, previous_term {};
  forward.sa_handler = ForwardToScript;
  sigemptyset(&forward.sa_mask);
  sigaction(SIGINT, &forward, &previous_int);
  sigaction(SIGTERM, &forward, &previous_term);
  struct Restore {
    struct sigaction *i, *t;
    ~Restore() {
      g_script_pid.store(0);
      sigaction(SIGINT, i, nullptr);
      sigaction(SIGTERM, t, nullptr);
    }
  } restore{&previous_int, &previous_term};
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<std::string> argv = {python, script};
    argv.insert(argv.end(), args.begin(), args.end());
    std::vector<char*> c_argv;
    for (std::string& a : argv) c_argv.push_back(a.data());
    c_argv.push_back(nullptr);
    execvp(python.c_str(), c_argv.data());
    std::fprintf(stderr, "trackbound %s: error: cannot run '%s'\n", command, python.c_str());
    _exit(127);
  }
  if (pid < 0) {
    const int fork_errno = errno;
    sigprocmask(SIG_SETMASK, &unheld, nullptr);
    return Error(command, std::string("cannot start '") + python + "': " + std::strerror(fork_errno), kExitInternal);
  }
  g_script_pid.store(pid);
  sigprocmask(SIG_SETMASK, &unheld, nullptr);  // a signal held since the fork is passed on now
  int status = 0;
  pid_t waited;
  do {
    waited = waitpid(pid, &status, 0);
  } while (waited < 0 && errno == EINTR);  // a signal passed on: wait for the script to end
  if (waited < 0) return Error(command, std::string("cannot wait for '") + python + "': " + std::strerror(errno), kExitInternal);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return kExitOk;
  if (WIFEXITED(status) && WEXITSTATUS(status) == kExitBadInput) return kExitBadInput;  // it said why
  if (WIFEXITED(status) && (WEXITSTATUS(status) == 128 + SIGINT || WEXITSTATUS(status) == 128 + SIGTERM)) {
    return WEXITSTATUS(status);  // stopped by the signal; it said so
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 127) return kExitRunFailed;  // "cannot run", said above
  // Anything else may have ended without a word (a crash, a kill, another interpreter): say it.
  const std::string how = WIFSIGNALED(status) ? "was killed by signal " + std::to_string(WTERMSIG(status))
                                              : "ended with exit " + std::to_string(WEXITSTATUS(status));
  return Error(command, "'" + python + " " + script + "' " + how, kExitRunFailed);
}

}  // namespace

int RunPlot(const std::string& file, const std::string& script, const std::string& python, const PlotArgs& args) {
  if (ResultsFormat("plot", file).empty()) return kExitBadInput;
  std::vector<std::string> argv = {file, "--format", args.format, "--dpi", std::to_string(args.dpi)};
  if (!args.directory.empty()) argv.insert(argv.end(), {"-o", args.directory});
  if (!args.size.empty()) argv.insert(argv.end(), {"--size", args.size});
  if (args.force) argv.push_back("--force");
  return RunScript("plot", python, script, argv);
}

int RunReport(const std::string& file, const std::string& script, const std::string& python,
              const std::string& output, bool force) {
  const std::string format = ResultsFormat("report", file);
  if (format.empty()) return kExitBadInput;
  if (format != "trackbound/study" && format != "trackbound/tune" && format != "trackbound/falsify") {
    return BadInput("report", "'" + file + "' is a " + format + " file: a report covers study, tune and "
                              "falsify results (use `trackbound plot` for its figures)");
  }
  if (format == "trackbound/study") {
    try {
      io::ReadStudySummary(file);  // an unfinished or damaged study is said as such, here
    } catch (const InvalidInput& e) {
      return BadInput("report", e.what());
    } catch (const h5::Error& e) {
      return BadInput("report", e.what());
    }
  }
  const std::string page = output.empty() ? BesideInput(file, "_report.html") : output;
  if (RefuseOverwrite("report", page, force, {file})) return kExitBadInput;
  std::vector<std::string> argv = {file, "-o", page};
  if (force) argv.push_back("--force");
  return RunScript("report", python, script, argv);
}

}  // namespace trackbound::cli
