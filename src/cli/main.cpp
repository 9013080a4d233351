// trackbound: does Theorem 1's guarantee hold, and how should the design constants be set?

#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <limits>
#include <string_view>

#include <optional>

#include "io/h5.hpp"
#include "cli/commands.hpp"
#include "io/simulate_io.hpp"
#include "study/runner.hpp"
#ifdef TRACKBOUND_HAVE_MPI
#include "mpi/mpi_distributor.hpp"
#endif

namespace {
int Main(int argc, char** argv);

// CLI11 2.1 reads an integer beyond 64 bits as its type's limit (--seed 10^23 as 2^63 − 1) and a
// negative one into an unsigned option modulo 2^64 (--batch -1 as 2^64 − 1): the value used
// would not be the one given. So every integer option first checks that its text is an integer
// of 64 bits, signed or unsigned as the option (decimal, or CLI11's 0x, 0o and 0b forms). CLI11
// itself refuses a value beyond a narrower type (an int), and any text that is no integer, with
// "Could not convert".
CLI::Validator HeldInteger(bool is_unsigned) {
  return CLI::Validator(
      [is_unsigned](std::string& text) -> std::string {
        std::string_view digits(text);
        const bool negative = !digits.empty() && digits.front() == '-';
        if (!digits.empty() && (digits.front() == '-' || digits.front() == '+')) digits.remove_prefix(1);
        int base = 10;
        if (digits.size() > 2 && digits[0] == '0') {
          const char b = static_cast<char>(digits[1] | 0x20);
          base = b == 'x' ? 16 : b == 'o' ? 8 : b == 'b' ? 2 : 10;
          if (base != 10) digits.remove_prefix(2);
        }
        std::uint64_t magnitude = 0;
        const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), magnitude, base);
        if (digits.empty() || end != digits.data() + digits.size() ||
            (error != std::errc() && error != std::errc::result_out_of_range)) {
          return {};  // not an integer: CLI11 says so
        }
        constexpr std::uint64_t kSignedMax = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
        if (is_unsigned && negative && magnitude != 0) return text + " is negative: give a whole number >= 0";
        if (error == std::errc::result_out_of_range || (!is_unsigned && magnitude > kSignedMax + (negative ? 1 : 0))) {
          return text + " is out of range: give an integer from " +
                 (is_unsigned ? "0 to 18446744073709551615" : "-9223372036854775808 to 9223372036854775807");
        }
        return {};
      },
      "", "held integer");
}

// --threads: more workers than this is a typing error on any machine trackbound runs on (TBB
// would only warn and clamp them).
constexpr int kMaxThreads = 1024;

// HeldInteger on every integer option of every subcommand (CLI11 names their types INT and UINT).
void CheckIntegerTexts(CLI::App& app) {
  for (CLI::App* sub : app.get_subcommands({})) {
    for (CLI::Option* option : sub->get_options({})) {
      const std::string& type = option->get_type_name();
      if (type == "INT" || type == "UINT") option->check(HeldInteger(type == "UINT"));
    }
  }
}
}  // namespace

int main(int argc, char** argv) {
#ifdef TRACKBOUND_HAVE_MPI
  // Under mpirun/srun every rank runs this program; only there is MPI initialised.
  if (trackbound::mpi::LaunchedByMpi()) {
    trackbound::mpi::Session session(&argc, &argv);
    trackbound::mpi::MpiDistributor distributor(session);
    trackbound::cli::SetDistributor(&distributor);
    if (session.rank() != 0) {
      // Rank 0 reports; the others work silently (a failure on them aborts the job).
      if (std::freopen("/dev/null", "w", stdout) == nullptr) distributor.Abort(trackbound::cli::kExitInternal);
      if (std::freopen("/dev/null", "w", stderr) == nullptr) distributor.Abort(trackbound::cli::kExitInternal);
    }
    const int code = Main(argc, argv);
    trackbound::cli::SetDistributor(nullptr);
    return code;
  }
#endif
  return Main(argc, argv);
}

namespace {
int Main(int argc, char** argv) {
  using namespace trackbound;
  CLI::App app{"trackbound: simulate and check the adaptive tracking controller (21)-(22)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", io::ToolVersion() + " (" + io::GitRevision() + ")");

  cli::SimulateArgs sim;
  CLI::App* simulate = app.add_subcommand(
      "simulate", "simulate one closed loop: a paper example, or a study's nominal point");
  simulate->add_option("study", sim.study, "study file (TOML): simulate its nominal point")
      ->check(CLI::ExistingFile);
  simulate->add_option("--example", sim.example, "paper example: 1 (hysteresis) or 2 (dead zone)")
      ->check(CLI::IsMember({1, 2}))
      ->capture_default_str();
  CLI::Option* o_horizon = simulate->add_option("--horizon", sim.horizon, "simulated time T in seconds")
      ->capture_default_str();
  CLI::Option* o_dt = simulate->add_option("--output-dt", sim.output_dt, "spacing of the output grid in seconds")
      ->capture_default_str();
  CLI::Option* o_method = simulate->add_option("--method", sim.method, "integrator: ndf (trackbound's stiff NDF), cvode (SUNDIALS CVODE BDF; also 'bdf') or dopri5 (ARKODE, explicit)")
      ->check(CLI::IsMember({"ndf", "cvode", "bdf", "dopri5"}))
      ->capture_default_str();
  CLI::Option* o_rtol = simulate->add_option("--rtol", sim.integrator.rtol, "relative tolerance")->capture_default_str();
  CLI::Option* o_atol = simulate->add_option("--atol", sim.integrator.atol, "absolute tolerance")->capture_default_str();
  CLI::Option* o_max_steps = simulate->add_option("--max-steps", sim.integrator.max_steps, "step budget for the whole run")
      ->capture_default_str();
  CLI::Option* o_max_step = simulate->add_option("--max-step", sim.integrator.max_step, "largest step in seconds (0: none)")
      ->capture_default_str();
  simulate->add_option("-o,--output", sim.output, "HDF5 file (default results/example<N>.h5)");
  simulate->add_flag("--no-output", sim.no_output, "write no HDF5 file");
  simulate->add_flag("--force", sim.force, "overwrite an existing output file");
  simulate->add_flag("--json", sim.json, "print one JSON object instead of the human summary");
  simulate->add_flag("--printed-sign", sim.printed_sign,
                     "evaluate (21) with the sign as printed (diverges; docs/theory.md section 2)");

  cli::HysteresisArgs hys;
  CLI::App* hysteresis = app.add_subcommand(
      "hysteresis", "Fig. 1: the backlash-like hysteresis (2) driven by v = A sin(omega t)");
  hysteresis->add_option("--alpha", hys.alpha, "alpha of (2)")->capture_default_str();
  hysteresis->add_option("--c", hys.c, "c of (2)")->capture_default_str();
  hysteresis->add_option("--B1", hys.B1, "B1 of (2)")->capture_default_str();
  hysteresis->add_option("--u0", hys.u0, "u(0)")->capture_default_str();
  hysteresis->add_option("--amplitude", hys.amplitude, "A")->capture_default_str();
  hysteresis->add_option("--omega", hys.omega, "omega, rad/s")->capture_default_str();
  hysteresis->add_option("--horizon", hys.horizon, "seconds")
      ->capture_default_str();
  hysteresis->add_option("-o,--output", hys.output, "HDF5 file")->capture_default_str();
  hysteresis->add_flag("--force", hys.force, "overwrite an existing output file");

  cli::RunArgs run;
  CLI::App* run_cmd = app.add_subcommand("run", "run a Monte Carlo study in parallel, results to HDF5");
  run_cmd->add_option("study", run.study, "study file (TOML)")->required();
  run_cmd->add_option("-o,--output", run.output, "HDF5 file (default results/<study name>.h5)");
  run_cmd->add_option("--threads", run.threads, "worker threads (0: all cores)")->check(CLI::Range(0, kMaxThreads))->capture_default_str();
  run_cmd->add_flag("--json", run.json, "print the summary as one JSON object");
  run_cmd->add_flag("-q,--quiet", run.quiet, "no progress line");
  run_cmd->add_option("--samples", run.overrides.samples, "replace the study's [study] samples (recorded in the results)");
  run_cmd->add_option("--horizon", run.overrides.horizon, "replace the study's [simulation] horizon, s (recorded)");
  run_cmd->add_option("--seed", run.overrides.seed, "replace the study's [study] seed (recorded)");
  run_cmd->add_flag("--force", run.force, "overwrite an existing result, or discard an interrupted one");
  run_cmd->add_option("--resume", run.resume,
                      "complete an interrupted or killed run: its FILE.h5 (the .partial beside it is used)");
  run_cmd->add_option("--batch", run.batch, "samples per batch (progress, flush and resume unit)")
      ->capture_default_str();

  cli::TuneArgs tune_args;
  CLI::App* tune_cmd = app.add_subcommand("tune", "tune sigma1, sigma2, l, gamma for the worst case (the study's [tune])");
  tune_cmd->add_option("study", tune_args.study, "study file with a [tune] section")->required();
  tune_cmd->add_option("-o,--output", tune_args.output, "HDF5 file (default results/<study name>_tune.h5)");
  tune_cmd->add_option("--threads", tune_args.threads, "worker threads (0: all cores)")->check(CLI::Range(0, kMaxThreads))->capture_default_str();
  tune_cmd->add_flag("--json", tune_args.json, "print the result as one JSON object");
  tune_cmd->add_flag("-q,--quiet", tune_args.quiet, "no progress line");
  tune_cmd->add_option("--samples", tune_args.overrides.samples, "replace the study's [study] samples (recorded in the results)");
  tune_cmd->add_option("--horizon", tune_args.overrides.horizon, "replace the study's [simulation] horizon, s (recorded)");
  tune_cmd->add_option("--seed", tune_args.overrides.seed, "replace the study's [study] seed (recorded)");
  tune_cmd->add_flag("--force", tune_args.force, "overwrite an existing output file");

  cli::FalsifyArgs fal;
  CLI::App* falsify_cmd = app.add_subcommand("falsify", "search the study's uncertainty box for the worst case of a bound (its [falsify])");
  falsify_cmd->add_option("study", fal.study, "study file: its distributions define the box")->required();
  falsify_cmd->add_option("--from", fal.from, "results of a Monte Carlo run of this study: start from its worst samples");
  falsify_cmd->add_option("--warm", fal.warm, "how many of the worst samples --from gives")->capture_default_str();
  falsify_cmd->add_option("-o,--output", fal.output, "HDF5 file (default results/<study name>_falsify.h5)");
  falsify_cmd->add_option("--threads", fal.threads, "worker threads (0: all cores); runs are parallel, each serial")->check(CLI::Range(0, kMaxThreads))->capture_default_str();
  falsify_cmd->add_option("--repeat", fal.repeat, "independent searches (seeds seed, seed+1, ...), overrides [falsify] repeat");
  falsify_cmd->add_option("--budget", fal.budget, "simulations per search, overrides [falsify] budget");
  falsify_cmd->add_option("--measure", fal.measure, "ratio_certified (default), ratio_certified_after_transient, ratio_empirical, ...");
  falsify_cmd->add_flag("--json", fal.json, "print the result as one JSON object");
  falsify_cmd->add_flag("-q,--quiet", fal.quiet, "no progress line");
  falsify_cmd->add_option("--samples", fal.overrides.samples, "replace the study's [study] samples (recorded in the results)");
  falsify_cmd->add_option("--horizon", fal.overrides.horizon, "replace the study's [simulation] horizon, s (recorded)");
  falsify_cmd->add_option("--seed", fal.overrides.seed, "replace the study's [study] seed (recorded)");
  falsify_cmd->add_flag("--force", fal.force, "overwrite existing output files");

  std::string summary_file;
  bool summary_json = false;
  CLI::App* summary_cmd = app.add_subcommand("summary", "print the summary of a study results file");
  summary_cmd->add_option("file", summary_file, "HDF5 file written by run")->required();
  summary_cmd->add_flag("--json", summary_json, "one JSON object");

  std::string check_file;
  CLI::App* check_cmd = app.add_subcommand(
      "check", "print a study's nominal loop as trackbound reads it (plant, f of (17), P, d0, assumptions), without simulating");
  check_cmd->add_option("study", check_file, "study file (TOML)")->required();

  // sensitivity: run with a Saltelli or Morris design (the study file's own, or --method).
  cli::RunArgs sens;
  CLI::App* sens_cmd = app.add_subcommand(
      "sensitivity", "global sensitivity of every per-sample metric: Sobol' indices (saltelli) or Morris screening");
  sens_cmd->add_option("study", sens.study, "study file (TOML); its samples are the base rows N (saltelli) or trajectories (morris)")->required();
  sens_cmd->add_option("--method", sens.design,
                       "saltelli or morris (default: the study's design if it is one of them, else saltelli)")
      ->check(CLI::IsMember({"saltelli", "morris"}));
  sens_cmd->add_option("-o,--output", sens.output, "HDF5 file (default results/<study name>.h5)");
  sens_cmd->add_option("--threads", sens.threads, "worker threads (0: all cores)")->check(CLI::Range(0, kMaxThreads))->capture_default_str();
  sens_cmd->add_flag("--json", sens.json, "print the summary as one JSON object");
  sens_cmd->add_flag("-q,--quiet", sens.quiet, "no progress line");
  sens_cmd->add_option("--samples", sens.overrides.samples, "replace the study's [study] samples (recorded in the results)");
  sens_cmd->add_option("--horizon", sens.overrides.horizon, "replace the study's [simulation] horizon, s (recorded)");
  sens_cmd->add_option("--seed", sens.overrides.seed, "replace the study's [study] seed (recorded)");
  sens_cmd->add_flag("--force", sens.force, "overwrite an existing result, or discard an interrupted one");
  sens_cmd->add_option("--resume", sens.resume, "FILE.h5 (or FILE.h5.partial) of an interrupted run of this study");
  sens_cmd->add_option("--batch", sens.batch, "samples per batch (progress, flush and resume unit)")->capture_default_str();

  std::string export_file, export_format = "csv", export_output;
  bool export_force = false;
  CLI::App* export_cmd = app.add_subcommand("export", "the per-sample table of a study results file as CSV (roles in the first header row)");
  export_cmd->add_option("file", export_file, "study results file (run, sensitivity)")->required();
  export_cmd->add_option("--format", export_format, "csv")->capture_default_str();
  export_cmd->add_option("-o,--output", export_output, "output file, - for stdout (default: beside FILE, <stem>.csv)");
  export_cmd->add_flag("--force", export_force, "overwrite an existing output file");

  std::string replay_file, replay_output;
  long long replay_sample = -1;
  bool replay_json = false;
  CLI::App* replay_cmd = app.add_subcommand("replay", "re-run one sample of a study exactly, with full traces");
  replay_cmd->add_option("file", replay_file, "HDF5 file written by run")->required();
  replay_cmd->add_option("--sample", replay_sample, "sample index")->required();
  replay_cmd->add_option("-o,--output", replay_output, "HDF5 file for the traces (default: beside FILE, <stem>_sample<I>.h5)");
  replay_cmd->add_flag("--json", replay_json, "one JSON object");
  bool replay_force = false, replay_no_output = false;
  replay_cmd->add_flag("--force", replay_force, "overwrite an existing output file");
  replay_cmd->add_flag("--no-output", replay_no_output, "compare with the stored row only; write no traces");

  std::string plot_file;
  std::string plot_script = TRACKBOUND_PLOT_SCRIPT;
  CLI::App* plot = app.add_subcommand("plot", "draw the figures of a results file (PNG, SVG or PDF)");
  plot->add_option("file", plot_file, "results file (simulate, hysteresis, run, tune or falsify)")->required();
  cli::PlotArgs plot_args;
  plot->add_option("-o,--output", plot_args.directory, "directory for the figures (default: beside the file)");
  plot->add_option("--format", plot_args.format, "png, svg or pdf")
      ->check(CLI::IsMember({"png", "svg", "pdf"}))->capture_default_str();
  plot->add_option("--dpi", plot_args.dpi, "resolution of png figures")->check(CLI::Range(20, 1200))->capture_default_str();
  plot->add_option("--size", plot_args.size, "W,H: every figure's size in inches (default: each figure's own)");
  plot->add_flag("--force", plot_args.force, "replace existing figure files");
  std::string plot_python = TRACKBOUND_PYTHON;
  if (const char* env = std::getenv("TRACKBOUND_PYTHON")) plot_python = env;
  plot->add_option("--script", plot_script, "plotting script")->capture_default_str();
  plot->add_option("--python", plot_python,
                   "python3 with numpy, h5py and matplotlib (env TRACKBOUND_PYTHON)")
      ->capture_default_str();

  std::string report_file, report_output;
  bool report_force = false;
  std::string report_script = TRACKBOUND_REPORT_SCRIPT;
  CLI::App* report = app.add_subcommand(
      "report", "one self-contained HTML page of a study, tune or falsify results file (works offline)");
  report->add_option("file", report_file, "results file (run, sensitivity, tune or falsify)")->required();
  report->add_option("-o,--output", report_output, "the page (default: beside the file, <stem>_report.html)");
  report->add_flag("--force", report_force, "replace an existing page");
  report->add_option("--script", report_script, "report script")->capture_default_str();
  report->add_option("--python", plot_python, "python3 with numpy, h5py and matplotlib (env TRACKBOUND_PYTHON)")
      ->capture_default_str();

  CheckIntegerTexts(app);
  // A bad flag is reported before the flags are known: --json anywhere asks for the JSON form.
  bool json_asked = false;
  for (int i = 1; i < argc; ++i) json_asked = json_asked || std::string(argv[i]) == "--json";
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    cli::SetJsonErrors(json_asked);
    std::string name;
    for (const CLI::App* sub : app.get_subcommands()) name = sub->get_name();
    // One line for every bad flag, in the same form as the other input errors.
    return cli::BadInput(name, std::string(e.what()) + " (run with --help for the usage)");
  }
  cli::SetJsonErrors((*simulate && sim.json) || (*run_cmd && run.json) || (*sens_cmd && sens.json) ||
                     (*tune_cmd && tune_args.json) || (*falsify_cmd && fal.json) ||
                     (*summary_cmd && summary_json) || (*replay_cmd && replay_json));

  if (cli::Distributed() && !(*run_cmd || *sens_cmd || *tune_cmd || *falsify_cmd)) {
    std::fprintf(stderr, "trackbound %s: error: runs in one process; under mpirun only run, tune and falsify are distributed\n",
                 app.get_subcommands().front()->get_name().c_str());
    return cli::kExitBadInput;
  }
  try {
    if (*simulate) {
      sim.horizon_set = o_horizon->count() > 0;
      sim.output_dt_set = o_dt->count() > 0;
      sim.method_set = o_method->count() > 0;
      sim.rtol_set = o_rtol->count() > 0;
      sim.atol_set = o_atol->count() > 0;
      sim.max_steps_set = o_max_steps->count() > 0;
      sim.max_step_set = o_max_step->count() > 0;
      return cli::RunSimulate(sim);
    }
    if (*run_cmd) return cli::RunStudyCommand(run);
    if (*sens_cmd) {
      sens.sensitivity = true;
      return cli::RunStudyCommand(sens);
    }
    if (*tune_cmd) return cli::RunTuneCommand(tune_args);
    if (*falsify_cmd) return cli::RunFalsifyCommand(fal);
    if (*summary_cmd) return cli::RunSummaryCommand(summary_file, summary_json);
    if (*check_cmd) return cli::RunCheckCommand(check_file);
    if (*export_cmd) return cli::RunExportCommand(export_file, export_format, export_output, export_force);
    if (*replay_cmd) return cli::RunReplayCommand(replay_file, replay_sample, replay_output, replay_json, replay_force,
                                                  replay_no_output);
    if (*hysteresis) return cli::RunHysteresis(hys);
    if (*plot) return cli::RunPlot(plot_file, plot_script, plot_python, plot_args);
    if (*report) return cli::RunReport(report_file, report_script, plot_python, report_output, report_force);
  } catch (const h5::Damaged& e) {
    cli::BadInput(app.get_subcommands().front()->get_name(), e.what());
    if (cli::Distributed()) cli::Dist()->Abort(cli::kExitBadInput);
    return cli::kExitBadInput;
  } catch (const OutOfMemory& e) {
    // A limit of this machine, not a fault of the program or of the input (study/runner.hpp).
    cli::Error(app.get_subcommands().front()->get_name(), e.what(), cli::kExitRunFailed);
    if (cli::Distributed()) cli::Dist()->Abort(cli::kExitRunFailed);
    return cli::kExitRunFailed;
  } catch (const std::exception& e) {
    cli::Error(app.get_subcommands().front()->get_name(), std::string("internal error: ") + e.what(), cli::kExitInternal);
    if (cli::Distributed()) cli::Dist()->Abort(cli::kExitInternal);  // the other ranks may be waiting
    return cli::kExitInternal;
  }
  return cli::kExitInternal;
}
}  // namespace
