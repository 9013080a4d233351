// `trackbound falsify`: search the study's uncertainty box for the worst case.

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <thread>

#include "cli/commands.hpp"
#include "core/validate.hpp"
#include "io/falsify_io.hpp"
#include "io/h5.hpp"
#include "io/study_file.hpp"

namespace trackbound::cli {

namespace {
// The figures at 6 significant digits (Figure); the point's coordinates below keep every digit,
// to be copied.
std::string Describe(const nlohmann::json& method) {
  char line[256];
  const auto num = [](const nlohmann::json& v) { return v.is_null() ? std::string("-") : Figure(v.get<double>()); };
  std::snprintf(line, sizeof line, "falsified %d of %d runs (rate %s), simulations to falsify: mean %s, median %s; best %s",
                method["falsified"].get<int>(), method["runs"].get<int>(),
                Figure(method["falsification_rate"].get<double>()).c_str(),
                num(method["mean_simulations_to_falsify"]).c_str(), num(method["median_simulations_to_falsify"]).c_str(),
                num(method["best_measure"]).c_str());
  return line;
}
}  // namespace

int RunFalsifyCommand(const FalsifyArgs& args) {
  StudySpec spec;
  FalsifySpec falsify;
  std::vector<std::vector<double>> warm;
  try {
    spec = ApplyOverrides(io::LoadStudyFile(args.study), args.overrides, args.study);
    falsify = io::ParseFalsify(spec, args.study);
    if (!args.measure.empty()) {
      const std::optional<Measure> m = ParseMeasure(args.measure);
      if (!m) throw InvalidInput("--measure '" + args.measure + "' is not one of " + MeasureNames());
      if (!IsBoundRatio(*m) && IsBoundRatio(falsify.measure)) {
        throw InvalidInput("--measure " + args.measure + " needs a threshold: set [falsify] threshold in the study");
      }
      falsify.measure = *m;
    }
    if (args.repeat < 0) ThrowViolation("--repeat", static_cast<long>(args.repeat), ">= 1");
    if (args.budget < 0) ThrowViolation("--budget", args.budget, ">= 1");
    if (args.warm < 1) ThrowViolation("--warm", static_cast<long>(args.warm), ">= 1");
    if (args.repeat > 0) falsify.repeat = args.repeat;
    if (args.budget > 0) falsify.budget = args.budget;
    MakeSearchBox(spec, falsify.tail);  // rejects a study with nothing to search before any work
    if (!args.from.empty()) {
      // Every measure is a per-sample column of a study file under the same name.
      warm = io::ReadWarmStarts(args.from, spec, ToString(falsify.measure), args.warm);
    }
  } catch (const InvalidInput& e) {
    return BadInput("falsify", e.what());
  } catch (const h5::Error& e) {
    return BadInput("falsify", e.what());
  }
  const std::string output = args.output.empty() ? "results/" + spec.name + "_falsify.h5" : args.output;
  const std::string stem = (std::filesystem::path(output).parent_path() /
                            std::filesystem::path(output).stem()).string();
  // A confirmed falsifying point is written under the name of what it is (FalsifiedKind): only
  // a certified reading of (34) at bound_scale 1 gives a "counterexample" to Theorem 1, and a
  // study with an [implementation] never does (its runs are outside the theorem).
  const bool outside = HasImplementation(spec);
  const std::string kind = FalsifiedKind(falsify.measure, falsify.bound_scale, outside);
  const std::string falsified_file = stem + "_" + kind + ".toml";
  const std::string worst_file = stem + "_worst.toml";
  std::error_code ec;
  // Under MPI, rank 0 alone checks and writes the outputs; the runs are shared out.
  if (Root()) {
    const bool refuse = RefuseOverwrite("falsify", output, args.force, {args.study, args.from}) ||
                        RefuseOverwrite("falsify", falsified_file, args.force, {args.study, args.from}) ||
                        RefuseOverwrite("falsify", worst_file, args.force, {args.study, args.from});
    if (Announce(refuse ? kExitBadInput : kExitOk) != kExitOk) return kExitBadInput;
    const auto parent = std::filesystem::path(output).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  } else if (const int go = AwaitRoot(); go != 0) {
    return go;
  }
  const int threads = args.threads > 0 ? args.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  FalsifyOutcome outcome;
  nlohmann::json j;
  const std::string what = kind == "counterexample"    ? "counterexample to Theorem 1"
                           : kind == "suspected"       ? "suspected violation (empirical d0)"
                           : kind == "outside_theorem" ? "falsifying point of the implemented loop (outside Theorem 1)"
                                                       : "falsifying point";
  const EndOnInterrupt interrupt(
      "falsify", "A falsify does not resume: run it again (a smaller --budget or --repeat ends sooner).");
  try {
    Progress progress(0, "simulations", args.quiet || Distributed());
    outcome = Falsify(spec, falsify, warm, threads, Dist(), [&](long done, long total) { progress.Update(done, total); });
    if (!Root()) return kExitOk;
    j = io::FalsifyJson(spec, falsify, outcome);
    j["warm_starts"] = warm.size();
    j["falsified_file"] = nullptr;
    // The worst point found, whatever it is, as a study file of fixed values to look at it again.
    const std::string worst_note =
        std::string(outcome.best.confirmed ? "The confirmed " + what : "Not a confirmed " + what) +
        ": the largest " + ToString(falsify.measure) + " found, " + FormatValue(outcome.best.measure) +
        (outcome.best.diverged ? " (the loop diverged)" : "") +
        " (threshold " + FormatValue(falsify.threshold) + "); ratio_certified = " +
        FormatValue(outcome.best.ratio_certified) + ", ratio_certified_after_transient = " +
        FormatValue(outcome.best.ratio_certified_after_transient) + ", ratio_empirical = " +
        FormatValue(outcome.best.ratio_empirical) + "; class " + ToString(outcome.best.cls) + ".";
    const std::string worst_text = io::PointToml(spec, outcome.box, outcome.best, worst_note, "worst");
    j["worst_file"] = worst_file;
    std::string falsified_text;
    if (outcome.best.confirmed) {
      const std::string note =
          "A " + what + ": " + ToString(falsify.measure) + " = " + FormatValue(outcome.best.measure) +
          (outcome.best.diverged ? " (the loop diverged)" : "") + " > " + FormatValue(falsify.threshold) +
          (falsify.bound_scale != 1.0 ? " against bound_scale " + FormatValue(falsify.bound_scale) + " x B" : "") +
          ", reproduced by a second integration at 100x tighter tolerances (" +
          FormatValue(outcome.best.confirm_measure) + "); ratio_certified = " +
          FormatValue(outcome.best.ratio_certified) + ", class " + ToString(outcome.best.cls) + ".";
      falsified_text = io::PointToml(spec, outcome.box, outcome.best, note, kind);
      j["falsified_file"] = falsified_file;
    }
    // The results file first; the study files only once it is complete.
    const EndOnInterrupt::FinalWrite writing;
    io::WriteFalsifyFile(output, spec, falsify, outcome, j);
    io::WriteTextAtomically(worst_file, worst_text);
    if (!falsified_text.empty()) {
      io::WriteTextAtomically(falsified_file, falsified_text);
    } else if (std::filesystem::exists(falsified_file, ec)) {
      std::filesystem::remove(falsified_file, ec);  // --force: a stale one would contradict this run
    }
  } catch (const InvalidInput& e) {
    return BadInput("falsify", e.what());
  } catch (const h5::Error& e) {
    return Error("falsify", e.what(), kExitRunFailed);
  }
  j["output"] = output;
  if (args.json) {
    std::cout << j.dump(2) << std::endl;
    return kExitOk;
  }
  std::printf("falsify %s: maximise %s over a %zu-parameter box, %s then %s, budget %ld simulations x %d repeat(s)\n",
              spec.name.c_str(), ToString(falsify.measure).c_str(), outcome.box.names.size(),
              ToString(falsify.optimizer.global).c_str(), j["local"].get<std::string>().c_str(), falsify.budget,
              falsify.repeat);
  std::printf("  threshold %s%s; %zu warm start(s)\n", FormatValue(falsify.threshold).c_str(),
              falsify.bound_scale != 1.0 ? (", bounds scaled by " + FormatValue(falsify.bound_scale)).c_str() : "",
              warm.size());
  if (outside) {
    std::printf("  outside Theorem 1 (implementation: %s): a diverging loop falsifies too; no point is a counterexample\n",
                DescribeImplementation(spec).c_str());
  }
  std::printf("  search: %s\n", Describe(j["search"]).c_str());
  if (j.contains("random")) std::printf("  random: %s\n", Describe(j["random"]).c_str());
  const FalsifyEvaluation& b = outcome.best;
  std::printf("  best (%s): %s = %s%s; ratio_certified %s, ratio_certified_after_transient %s, ratio_empirical %s; class %s\n",
              outcome.best_method.c_str(), ToString(falsify.measure).c_str(), Figure(b.measure).c_str(),
              b.diverged ? " (diverged)" : "", Figure(b.ratio_certified).c_str(), Figure(b.ratio_certified_after_transient).c_str(),
              Figure(b.ratio_empirical).c_str(), ToString(b.cls).c_str());
  std::string params;
  for (std::size_t i = 0; i < outcome.box.names.size(); ++i) {
    params += (i ? " " : "") + outcome.box.names[i] + "=" + FormatValue(b.x[i]);
  }
  std::printf("    at %s\n", params.c_str());
  if (b.confirmed) {
    std::printf("  %s, reproduced at 100x tighter tolerances (%s): written %s\n", what.c_str(),
                Figure(b.confirm_measure).c_str(), falsified_file.c_str());
  } else if (b.candidate) {
    std::printf("  the best point exceeds the threshold but a second integration does NOT reproduce it (%s): "
                "not a %s\n", Figure(b.confirm_measure).c_str(), what.c_str());
  } else {
    std::printf("  no %s: no simulated point exceeds the threshold\n", what.c_str());
  }
  std::printf("  the worst point as a study file: %s (trackbound simulate %s)\n", worst_file.c_str(), worst_file.c_str());
  std::printf("  %ld simulations (+%ld confirmation reruns), written %s (%.1f s)\n", j["simulations"].get<long>(),
              j["confirmation_simulations"].get<long>(), output.c_str(), outcome.wall_s);
  return kExitOk;
}

}  // namespace trackbound::cli
