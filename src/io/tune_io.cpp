#include "io/tune_io.hpp"

#include <cmath>
#include <filesystem>
#include <limits>

#include "io/h5.hpp"
#include "io/simulate_io.hpp"
#include "io/study_file.hpp"

namespace trackbound::io {

namespace {
nlohmann::json NumberOrNull(double x) { return std::isfinite(x) ? nlohmann::json(x) : nullptr; }
}  // namespace

nlohmann::json TuneJson(const StudySpec& study, const TuneSpec& spec, const TuneOutcome& o) {
  nlohmann::json j;
  j["study"] = study.name;
  j["objective"] = ToString(spec.metric);
  j["effort"] = ToString(spec.effort);
  j["effort_weight"] = spec.effort_weight;
  j["v_max"] = spec.v_max ? nlohmann::json(*spec.v_max) : nlohmann::json(nullptr);
  j["algorithm"] = ToString(spec.optimizer.global);
  j["local"] = spec.optimizer.local ? ToString(*spec.optimizer.local) : "none";
  j["epigraph"] = spec.optimizer.epigraph;
  j["budget_evaluations"] = spec.optimizer.max_evaluations;
  j["evaluations"] = o.optimization.history.size();
  j["simulations"] = o.optimization.history.size() * static_cast<std::size_t>(spec.scenarios);
  j["scenarios"] = spec.scenarios;
  j["global_result"] = o.optimization.global_result;
  j["local_result"] = o.optimization.local_result;
  j["feasible"] = o.optimization.feasible;
  const ControllerParams tuned = o.optimization.feasible
                                     ? ApplyDesign(study.base.controller, spec, o.optimization.best_x)
                                     : study.base.controller;
  j["tuned"] = {{"sigma1", tuned.sigma1}, {"sigma2", tuned.sigma2}, {"l", tuned.l}, {"gamma", tuned.gamma}};
  j["paper"] = {{"sigma1", study.base.controller.sigma1}, {"sigma2", study.base.controller.sigma2},
                {"l", study.base.controller.l}, {"gamma", study.base.controller.gamma}};
  j["in_sample_worst"] = {{"tuned", NumberOrNull(o.in_sample_worst)}, {"paper", NumberOrNull(o.paper_in_sample_worst)}};
  // A design that failed on a fresh scenario has no worst case there (the scenario's value is
  // unknown), so neither has the ratio nor the gap.
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  const double tuned_worst = o.tuned_out_of_sample_failed ? kNaN : o.tuned_out_of_sample_worst;
  const double paper_worst = o.paper_out_of_sample_failed ? kNaN : o.paper_out_of_sample_worst;
  j["out_of_sample"] = {
      {"scenarios", o.out_of_sample_count},
      {"seed", spec.out_of_sample_seed},
      {"tuned_worst", NumberOrNull(tuned_worst)},
      {"paper_worst", NumberOrNull(paper_worst)},
      {"tuned_failed", o.tuned_out_of_sample_failed},
      {"paper_failed", o.paper_out_of_sample_failed},
      {"tuned_failure", o.tuned_out_of_sample_message},
      {"paper_failure", o.paper_out_of_sample_message},
      {"ratio_tuned_to_paper", NumberOrNull(tuned_worst / paper_worst)},
      {"gap_out_minus_in_sample", NumberOrNull(tuned_worst - o.in_sample_worst)}};
  j["wall_s"] = o.wall_s;
  return j;
}

void WriteTuneFile(const std::string& path, const StudySpec& study, const TuneSpec& spec,
                   const TuneOutcome& o) {
  WriteAtomically(path, [&](h5::File& f) {
    WriteProvenance(f, "trackbound/tune");
    f.SetAttribute("study_name", study.name);
    f.SetAttribute("study_text", study.source_text);
    f.SetAttribute("study_hash", StudyHash(study.source_text));
    f.SetAttribute("summary_json", TuneJson(study, spec, o).dump());
    const h5::Group h = f.CreateGroup("history");
    const std::vector<EvaluationRecord>& hist = o.optimization.history;
    for (std::size_t v = 0; v < spec.variables.size(); ++v) {
      std::vector<double> col;
      for (const EvaluationRecord& e : hist) col.push_back(e.x[v]);
      const std::string name = spec.variables[v].name == "sigma2" ? "sigma2_gap" : spec.variables[v].name;
      h.WriteDataset(name, col, "", "design variable " + name + " of each evaluation (sigma2_gap = sigma2 - sigma1)");
    }
    std::vector<double> objective, constraint, feasible, phase, sigma1, sigma2, index, seconds;
    nlohmann::json failures = nlohmann::json::array();
    for (std::size_t i = 0; i < hist.size(); ++i) {
      const EvaluationRecord& e = hist[i];
      const ControllerParams p = ApplyDesign(study.base.controller, spec, e.x);
      index.push_back(static_cast<double>(i));
      objective.push_back(e.objective);
      constraint.push_back(e.max_constraint);
      feasible.push_back(e.feasible ? 1.0 : 0.0);
      phase.push_back(e.phase == "global" ? 0.0 : 1.0);
      sigma1.push_back(p.sigma1);
      sigma2.push_back(p.sigma2);
      seconds.push_back(e.seconds);
      if (!e.failure.empty()) failures.push_back({{"evaluation", i}, {"message", e.failure}});
    }
    h.WriteDataset("evaluation", index, "1", "evaluation number");
    h.WriteDataset("objective", objective, "", "worst case over the scenarios of the objective (inf: failed)");
    h.WriteDataset("max_constraint", constraint, "", "largest constraint value (<= 0 feasible; inf: failed)");
    h.WriteDataset("feasible", feasible, "0/1", "1 if every scenario succeeded and every limit held");
    h.WriteDataset("phase", phase, "0/1", "0 global search, 1 local polish");
    h.WriteDataset("candidate_sigma1", sigma1, "1/s", "sigma1 of the candidate");
    h.WriteDataset("candidate_sigma2", sigma2, "1/s", "sigma2 of the candidate (always > sigma1)");
    h.WriteDataset("seconds", seconds, "s", "wall time of the evaluation (the one column that is not reproducible)");
    h.SetAttribute("failures_json", failures.dump());
  });
}

}  // namespace trackbound::io
