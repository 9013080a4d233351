#include "io/sensitivity_io.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <sstream>

#include "study/metrics.hpp"
#include "study/sensitivity.hpp"
#include "study/verdict.hpp"

namespace trackbound::io {

namespace {
nlohmann::json Numbers(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr));
  return a;
}

std::string Join(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ",") + n;
  return out;
}

double Num(const nlohmann::json& v) { return v.is_number() ? v.get<double>() : std::nan(""); }
}  // namespace

const std::vector<std::string>& SensitivityMetrics() {
  static const std::vector<std::string> names = {
      "ratio_certified", "ratio_certified_after_transient", "e_norm_max_after_transient",
      "e_norm_final",    "decay_rate",                      "v_abs_max",
      "theta_hat_final", "itae",                            "rms"};
  return names;
}

nlohmann::json WriteSensitivity(const h5::File& file, const h5::Group& samples, const StudySpec& spec,
                                int threads) {
  if (spec.design != DesignKind::kSaltelli && spec.design != DesignKind::kMorris) return nullptr;
  const std::vector<std::string> parameters = ParameterNames(spec);
  const int d = spec.dims();
  const std::vector<double> status = samples.ReadDataset("status");
  const std::vector<double> cls = samples.ReadDataset("class");
  const double failure = static_cast<double>(static_cast<int>(RunClass::kNumericalFailure));
  const double stopped = static_cast<double>(static_cast<int>(SimStatusCode::kNonFiniteState));
  // A run counts when it reached the end; for the divergence indicator of an implementation
  // study (below) a run the simulation stopped as diverging counts too: its 1 is its outcome.
  std::vector<bool> counts(status.size()), counts_diverged(status.size());
  std::uint64_t excluded = 0;
  for (std::size_t i = 0; i < status.size(); ++i) {
    counts[i] = status[i] == 0.0 && cls[i] != failure;
    counts_diverged[i] = (status[i] == 0.0 || status[i] == stopped) && cls[i] != failure;
    excluded += counts[i] ? 0 : 1;
  }
  // With an [implementation] a diverging loop is an outcome, not a failed run: the Sobol' indices
  // (or Morris effects) of `diverged` say which quantity decides whether the loop survives.
  std::vector<std::string> names = SensitivityMetrics();
  if (HasImplementation(spec)) names.push_back("diverged");
  const bool saltelli = spec.design == DesignKind::kSaltelli;
  const h5::Group g = file.CreateGroup("sensitivity");
  g.SetAttribute("method", saltelli ? "saltelli" : "morris");
  g.SetAttribute("parameters", Join(parameters));
  g.SetAttribute("base_samples", static_cast<long>(spec.design_samples));
  g.SetAttribute("runs", static_cast<long>(spec.samples));
  g.SetAttribute("runs_excluded", static_cast<long>(excluded));
  nlohmann::json out = {{"method", saltelli ? "saltelli" : "morris"},
                        {"parameters", parameters},
                        {"base_samples", spec.design_samples},
                        {"runs", spec.samples},
                        {"runs_excluded", excluded}};
  std::unique_ptr<MorrisPlan> morris;
  SobolOptions options;
  if (saltelli) {
    options.bootstrap_resamples = spec.bootstrap;
    options.bootstrap_seed = spec.seed;
    options.threads = threads;
    g.SetAttribute("bootstrap_resamples", static_cast<long>(spec.bootstrap));
    g.SetAttribute("confidence", options.confidence);
    out["bootstrap_resamples"] = spec.bootstrap;
    out["confidence"] = options.confidence;
  } else {
    morris = std::make_unique<MorrisPlan>(d, spec.design_samples, spec.layout.morris_levels, spec.seed);
    g.SetAttribute("levels", static_cast<long>(spec.layout.morris_levels));
    out["levels"] = spec.layout.morris_levels;
  }
  nlohmann::json metrics = nlohmann::json::object();
  for (const std::string& name : names) {
    std::vector<double> y = samples.ReadDataset(name);
    const std::vector<bool>& use = name == "diverged" ? counts_diverged : counts;
    for (std::size_t i = 0; i < y.size(); ++i) {
      if (!use[i]) y[i] = std::nan("");
    }
    const h5::Group mg = g.CreateGroup(name);
    nlohmann::json j;
    if (saltelli) {
      const SobolResult s = EstimateSobol(d, y, options);
      mg.WriteDataset("first", s.first, "1", "first-order Sobol' index S_i (Saltelli et al. 2010), one per parameter");
      mg.WriteDataset("first_lo", s.first_lo, "1", "lower end of the bootstrap percentile interval of S_i");
      mg.WriteDataset("first_hi", s.first_hi, "1", "upper end of the bootstrap percentile interval of S_i");
      mg.WriteDataset("total", s.total, "1", "total Sobol' index ST_i (Jansen 1999), one per parameter");
      mg.WriteDataset("total_lo", s.total_lo, "1", "lower end of the bootstrap percentile interval of ST_i");
      mg.WriteDataset("total_hi", s.total_hi, "1", "upper end of the bootstrap percentile interval of ST_i");
      mg.SetAttribute("rows_used", static_cast<long>(s.rows_used));
      mg.SetAttribute("rows_dropped", static_cast<long>(s.rows_dropped));
      mg.SetAttribute("variance", s.variance);
      mg.SetAttribute("valid", static_cast<long>(s.valid ? 1 : 0));
      mg.SetAttribute("message", s.message);
      j = {{"first", Numbers(s.first)},       {"first_lo", Numbers(s.first_lo)}, {"first_hi", Numbers(s.first_hi)},
           {"total", Numbers(s.total)},       {"total_lo", Numbers(s.total_lo)}, {"total_hi", Numbers(s.total_hi)},
           {"rows_used", s.rows_used},        {"rows_dropped", s.rows_dropped},  {"valid", s.valid},
           {"message", s.message}};
    } else {
      const MorrisResult mr = EstimateMorris(*morris, y);
      mg.WriteDataset("mu", mr.mu, "metric per unit of u", "mean elementary effect, one per parameter (u: the design's (0, 1) coordinate)");
      mg.WriteDataset("mu_star", mr.mu_star, "metric per unit of u", "mean |elementary effect| (Campolongo et al. 2007)");
      mg.WriteDataset("sigma", mr.sigma, "metric per unit of u", "standard deviation of the elementary effects");
      mg.SetAttribute("trajectories_used", static_cast<long>(mr.trajectories_used));
      mg.SetAttribute("trajectories_dropped", static_cast<long>(mr.trajectories_dropped));
      j = {{"mu", Numbers(mr.mu)},
           {"mu_star", Numbers(mr.mu_star)},
           {"sigma", Numbers(mr.sigma)},
           {"trajectories_used", mr.trajectories_used},
           {"trajectories_dropped", mr.trajectories_dropped}};
    }
    metrics[name] = j;
  }
  out["metrics"] = metrics;
  return out;
}

std::string FormatSensitivity(const nlohmann::json& s) {
  if (s.is_null()) return "";
  std::ostringstream os;
  const std::vector<std::string> names = s["parameters"].get<std::vector<std::string>>();
  const bool saltelli = s["method"] == "saltelli";
  os << "  sensitivity (" << s["method"].get<std::string>() << ", " << s["base_samples"]
     << (saltelli ? " base rows, " : " trajectories, ") << s["runs"] << " runs, " << s["runs_excluded"]
     << " excluded: not at the horizon or numerical_failure)\n";
  for (const auto& [metric, m] : s["metrics"].items()) {
    // Ranked by the total index (Saltelli) or by mu* (Morris).
    const nlohmann::json& key = saltelli ? m["total"] : m["mu_star"];
    std::vector<std::size_t> order(names.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      const double x = Num(key[a]), y = Num(key[b]);
      return (std::isnan(y) && !std::isnan(x)) || x > y;
    });
    char line[200];
    if (saltelli) {
      os << "    " << metric << " (" << m["rows_used"] << " rows used, " << m["rows_dropped"] << " dropped"
         << (m["valid"].get<bool>() ? "" : "; " + m["message"].get<std::string>()) << ")\n";
      os << "      parameter                      S1 [95% CI]                      ST [95% CI]\n";
      for (std::size_t i : order) {
        std::snprintf(line, sizeof line, "      %-26s %8.4f [%7.4f, %7.4f]   %8.4f [%7.4f, %7.4f]\n", names[i].c_str(),
                      Num(m["first"][i]), Num(m["first_lo"][i]), Num(m["first_hi"][i]), Num(m["total"][i]),
                      Num(m["total_lo"][i]), Num(m["total_hi"][i]));
        os << line;
      }
    } else {
      os << "    " << metric << " (" << m["trajectories_used"] << " trajectories used, " << m["trajectories_dropped"]
         << " dropped)\n";
      os << "      parameter                         mu*          mu       sigma\n";
      for (std::size_t i : order) {
        std::snprintf(line, sizeof line, "      %-26s %11.4g %11.4g %11.4g\n", names[i].c_str(), Num(m["mu_star"][i]),
                      Num(m["mu"][i]), Num(m["sigma"][i]));
        os << line;
      }
    }
  }
  return os.str();
}

}  // namespace trackbound::io
