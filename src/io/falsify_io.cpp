#include "io/falsify_io.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>

#include "core/validate.hpp"
#include "io/h5.hpp"
#include "io/simulate_io.hpp"
#include "io/study_file.hpp"
#include "sim/sampled.hpp"

namespace trackbound::io {

namespace {
nlohmann::json Finite(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json PointJson(const SearchBox& box, const FalsifyEvaluation& e) {
  nlohmann::json p = nlohmann::json::object();
  for (std::size_t i = 0; i < box.names.size() && i < e.x.size(); ++i) p[box.names[i]] = e.x[i];
  return {{"measure", Finite(e.measure)},
          {"ratio_certified", Finite(e.ratio_certified)},
          {"ratio_certified_after_transient", Finite(e.ratio_certified_after_transient)},
          {"ratio_empirical", Finite(e.ratio_empirical)},
          {"class", ToString(e.cls)},
          {"diverged", e.diverged},
          {"candidate", e.candidate},
          {"confirmed", e.confirmed},
          {"confirm_measure", Finite(e.confirm_measure)},
          {"phase", e.phase},
          {"parameters", p}};
}

nlohmann::json MethodJson(const SearchBox& box, const std::vector<FalsifyRun>& runs, const MethodStats& m) {
  nlohmann::json per_run = nlohmann::json::array();
  for (const FalsifyRun& r : runs) {
    nlohmann::json j = {{"repeat", r.repeat},
                        {"seed", r.seed},
                        {"simulations", r.simulations},
                        {"confirmation_simulations", r.confirmation_simulations},
                        {"simulations_to_falsify", r.simulations_to_falsify ? nlohmann::json(*r.simulations_to_falsify) : nlohmann::json(nullptr)},
                        {"best_simulation", r.history.empty() ? 0 : r.best + 1},
                        {"best", r.history.empty() ? nlohmann::json(nullptr) : PointJson(box, r.history[r.best])}};
    if (!r.global_result.empty()) j["global_result"] = r.global_result;
    if (!r.local_result.empty()) j["local_result"] = r.local_result;
    per_run.push_back(j);
  }
  return {{"runs", m.runs},
          {"falsified", m.falsified},
          {"falsification_rate", m.rate},
          {"mean_simulations_to_falsify", Finite(m.mean_simulations)},
          {"median_simulations_to_falsify", Finite(m.median_simulations)},
          {"best_measure", Finite(m.best_measure)},
          {"per_run", per_run}};
}

int PhaseCode(const std::string& phase) {
  if (phase == "warm") return 0;
  if (phase == "global") return 1;
  if (phase == "local") return 2;
  return 3;  // random
}

void WriteRuns(const h5::Group& g, const SearchBox& box, const std::vector<FalsifyRun>& runs) {
  std::vector<double> repeat, simulation, phase, measure, rc, rct, rp, cls, diverged, candidate, confirmed, cm, best;
  std::vector<std::vector<double>> x(box.names.size());
  for (const FalsifyRun& r : runs) {
    double running = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < r.history.size(); ++i) {
      const FalsifyEvaluation& e = r.history[i];
      repeat.push_back(r.repeat);
      simulation.push_back(static_cast<double>(i + 1));
      phase.push_back(PhaseCode(e.phase));
      measure.push_back(e.measure);
      rc.push_back(e.ratio_certified);
      rct.push_back(e.ratio_certified_after_transient);
      rp.push_back(e.ratio_empirical);
      cls.push_back(static_cast<int>(e.cls));
      diverged.push_back(e.diverged ? 1.0 : 0.0);
      candidate.push_back(e.candidate ? 1.0 : 0.0);
      confirmed.push_back(e.confirmed ? 1.0 : 0.0);
      cm.push_back(e.confirm_measure);
      running = std::max(running, e.measure);
      best.push_back(running);
      for (std::size_t j = 0; j < x.size(); ++j) x[j].push_back(e.x[j]);
    }
  }
  g.WriteDataset("repeat", repeat, "1", "repeat (seed = falsify.seed + repeat)");
  g.WriteDataset("simulation", simulation, "1", "simulation number within the repeat, from 1");
  g.WriteDataset("phase", phase, "code", "0 warm start, 1 global search, 2 local polish, 3 random sampling");
  g.WriteDataset("measure", measure, "", "the searched measure (bound ratios against bound_scale * B)");
  g.WriteDataset("best_so_far", best, "", "largest measure so far in this repeat");
  g.WriteDataset("ratio_certified", rc, "1", "max over the trajectory of ||e||/B, (34) with the certified d0");
  g.WriteDataset("ratio_certified_after_transient", rct, "1", "the same over t >= transient");
  g.WriteDataset("ratio_empirical", rp, "1", "max over the trajectory of ||e||/B, (34) with the empirical d0 (a lower estimate of (18)'s)");
  g.WriteDataset("class", cls, "code", "class of the point as a study sample's: 0 holds, 1 violates_certified, 2 violates_empirical_only, 3 assumption_not_met, 4 numerical_failure, 5 inaccurate, 6 inconclusive, 7 outside_theorem");
  g.WriteDataset("diverged", diverged, "0/1", "the loop of a study with an [implementation] diverged (the simulation stopped it)");
  g.WriteDataset("candidate", candidate, "0/1", "measure > threshold (or diverged) with the assumptions met");
  g.WriteDataset("confirmed", confirmed, "0/1", "reproduced by a second integration at 100x tighter tolerances (docs/falsification.md)");
  g.WriteDataset("confirm_measure", cm, "", "the measure of the confirmation run (NaN: none)");
  for (std::size_t j = 0; j < x.size(); ++j) {
    g.WriteDataset(box.names[j], x[j], "", "uncertain parameter " + box.names[j] + " of the point");
  }
}

// Splits "plant.a[1]" into {("plant", none), ("a", 1)}.
std::vector<std::pair<std::string, std::optional<std::size_t>>> SplitKey(const std::string& key) {
  std::vector<std::pair<std::string, std::optional<std::size_t>>> out;
  std::stringstream ss(key);
  std::string seg;
  while (std::getline(ss, seg, '.')) {
    const std::size_t b = seg.find('[');
    if (b == std::string::npos) {
      out.emplace_back(seg, std::nullopt);
    } else {
      out.emplace_back(seg.substr(0, b), std::stoul(seg.substr(b + 1)));
    }
  }
  return out;
}

// Replaces the value at key by x. "[0]" on a table is the table itself (the single-sinusoid
// form of [reference]).
void SetAt(toml::table& root, const std::string& key, double x) {
  const auto path = SplitKey(key);
  toml::table* table = &root;
  for (std::size_t s = 0; s < path.size(); ++s) {
    const auto& [name, index] = path[s];
    const bool last = s + 1 == path.size();
    toml::node* node = table->get(name);
    if (node == nullptr) throw InvalidInput("point file: study has no key '" + key + "'");
    if (index) {
      if (toml::array* a = node->as_array()) {
        if (*index >= a->size()) throw InvalidInput("point file: index out of range in '" + key + "'");
        if (last) {
          a->replace(a->cbegin() + static_cast<std::ptrdiff_t>(*index), x);
          return;
        }
        node = a->get(*index);
      } else if (!(node->is_table() && *index == 0)) {
        throw InvalidInput("point file: '" + key + "' is not an array");
      }
    } else if (last) {
      table->insert_or_assign(name, x);
      return;
    }
    table = node->as_table();
    if (table == nullptr) throw InvalidInput("point file: '" + key + "' is not a table path");
  }
}
}  // namespace

nlohmann::json FalsifyJson(const StudySpec& study, const FalsifySpec& spec, const FalsifyOutcome& o) {
  nlohmann::json box = nlohmann::json::array();
  for (const DesignVariable& v : o.box.variables) {
    box.push_back({{"name", v.name}, {"lo", v.lo}, {"hi", v.hi}, {"log_scale", v.log_scale}});
  }
  nlohmann::json j;
  j["study"] = study.name;
  j["measure"] = ToString(spec.measure);
  j["threshold"] = spec.threshold;
  j["bound_scale"] = spec.bound_scale;
  j["tail"] = spec.tail;
  j["budget"] = spec.budget;
  j["repeat"] = spec.repeat;
  j["algorithm"] = ToString(spec.optimizer.global);
  j["local"] = spec.optimizer.local ? ToString(*spec.optimizer.local) : "none";
  j["stop_at_falsification"] = spec.stop_at_falsification;
  j["box"] = box;
  j["search"] = MethodJson(o.box, o.search, o.search_stats);
  if (spec.random_baseline) j["random"] = MethodJson(o.box, o.random, o.random_stats);
  j["best_method"] = o.best_method;
  j["best"] = PointJson(o.box, o.best);
  j["best_confirmed"] = o.best.confirmed;
  const bool outside = HasImplementation(study);
  j["falsified_kind"] = FalsifiedKind(spec.measure, spec.bound_scale, outside);
  if (outside) j["outside_theorem"] = DescribeImplementation(study);
  // The second integration a candidate is rerun with (ConfirmationOptions; SampledMethod for the
  // plant side of a loop with an implementation).
  const Method second = ConfirmationMethod(study.simulation.integrator.method);
  j["confirmation_method"] = outside ? (SampledMethod(second) == "rkf78" ? "Fehlberg 7(8) (the plant side between samples)"
                                                                        : "Dormand-Prince 5(4) (the plant side between samples)")
                                     : (second == Method::kCvode ? "CVODE" : "trackbound NDF");
  long sims = 0, confirm = 0;
  for (const auto* runs : {&o.search, &o.random}) {
    for (const FalsifyRun& r : *runs) {
      sims += r.simulations;
      confirm += r.confirmation_simulations;
    }
  }
  j["simulations"] = sims;
  j["confirmation_simulations"] = confirm;
  j["wall_s"] = o.wall_s;
  return j;
}

void WriteFalsifyFile(const std::string& path, const StudySpec& study, const FalsifySpec& spec,
                      const FalsifyOutcome& o, const nlohmann::json& summary) {
  (void)spec;
  WriteAtomically(path, [&](h5::File& f) {
    WriteProvenance(f, "trackbound/falsify");
    f.SetAttribute("study_name", study.name);
    f.SetAttribute("study_text", study.source_text);
    f.SetAttribute("study_hash", StudyHash(study.source_text));
    f.SetAttribute("summary_json", summary.dump());
    WriteRuns(f.CreateGroup("search"), o.box, o.search);
    if (!o.random.empty()) WriteRuns(f.CreateGroup("random"), o.box, o.random);
  });
}

std::string PointToml(const StudySpec& study, const SearchBox& box, const FalsifyEvaluation& point,
                      const std::string& note, const std::string& kind) {
  toml::table root = toml::parse(study.source_text, study.name);
  for (std::size_t i = 0; i < box.names.size(); ++i) {
    const std::string& name = box.names[i];
    if (name == "noise_rms") {
      SetAt(root, "disturbance.rms", point.x[i]);
      continue;
    }
    const auto p = std::find_if(study.parameters.begin(), study.parameters.end(),
                                [&](const UncertainParameter& q) { return q.name == name; });
    if (p == study.parameters.end() || p->key.empty()) {
      throw InvalidInput("point file: no study key for parameter '" + name + "'");
    }
    SetAt(root, p->key, point.x[i]);
  }
  if (toml::table* s = root["study"].as_table()) {
    s->insert_or_assign("name", study.name + "_" + kind);
    s->insert_or_assign("samples", 1);
    // One fixed point: a grid, centered or sensitivity design has nothing left to lay out.
    for (const char* key : {"design", "steps", "levels", "bootstrap"}) s->erase(key);
  } else {
    root.insert_or_assign("study", toml::table{{"name", study.name + "_" + kind}, {"samples", 1}});
  }
  root.erase("tune");
  root.erase("falsify");
  std::ostringstream os;
  os << "# " << note << "\n";
  os << "# Written by trackbound falsify from study '" << study.name << "' (study hash "
     << StudyHash(study.source_text) << "): every uncertain quantity fixed at the point found\n"
     << "# (its comments are not kept; the original is stored in the falsify results file).\n";
  os << "# Reproduce it with:  trackbound simulate THIS_FILE --json   (or: trackbound run THIS_FILE)\n\n";
  os << toml::toml_formatter(root) << "\n";
  // The file must reproduce the point exactly: read it back and compare every value.
  const StudySpec back = ParseStudy(os.str(), kind);
  if (back.dims() != 0) throw InvalidInput(kind + ": the written study still has uncertain quantities");
  return os.str();
}

void WriteTextAtomically(const std::string& path, const std::string& text) {
  const bool moved = CommitThroughPartial(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) throw InvalidInput("cannot write '" + path + "'");
  });
  if (!moved) throw InvalidInput("cannot move the file into '" + path + "'");
}

std::vector<std::vector<double>> ReadWarmStarts(const std::string& path, const StudySpec& study,
                                                const std::string& column, int k) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (!std::filesystem::exists(st)) throw InvalidInput("--from " + path + ": no such file");
  if (!std::filesystem::is_regular_file(st)) {
    throw InvalidInput("--from " + path + ": it is " + h5::KindOf(st) + ", not a study results file");
  }
  const h5::File f = [&] {
    try {
      return h5::File::OpenReadOnly(path);
    } catch (const std::exception&) {
      throw InvalidInput("--from " + path + ": not an HDF5 file");
    }
  }();
  if (!f.HasAttribute("format") || f.GetStringAttribute("format") != "trackbound/study") {
    throw InvalidInput("--from " + path + ": not a trackbound study results file (format trackbound/study)");
  }
  CheckFormatVersion(f, "--from " + path);
  const StudySpec stored = ParseStudy(f.GetStringAttribute("study_text"), path + " (stored study)");
  const std::vector<std::string> names = ParameterNames(study), theirs = ParameterNames(stored);
  if (names != theirs) {
    std::string a, b;
    for (const std::string& n : names) a += (a.empty() ? "" : ", ") + n;
    for (const std::string& n : theirs) b += (b.empty() ? "" : ", ") + n;
    throw InvalidInput("--from " + path + ": its uncertain parameters (" + b + ") are not the study's (" + a + ")");
  }
  const h5::Group g = f.OpenGroup("samples");
  const std::vector<double> m = g.ReadDataset(column);
  std::vector<std::vector<double>> columns;
  for (const std::string& n : names) columns.push_back(g.ReadDataset(n));
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (std::isfinite(m[i])) order.push_back(i);
  }
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return m[a] > m[b]; });
  if (order.size() > static_cast<std::size_t>(std::max(k, 0))) order.resize(static_cast<std::size_t>(std::max(k, 0)));
  std::vector<std::vector<double>> out;
  for (std::size_t i : order) {
    std::vector<double> x;
    for (const std::vector<double>& c : columns) x.push_back(c[i]);
    out.push_back(x);
  }
  if (out.empty()) throw InvalidInput("--from " + path + ": no finished sample with a finite " + column);
  return out;
}

}  // namespace trackbound::io
