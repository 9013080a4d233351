#include "io/study_file.hpp"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <type_traits>
#include <sstream>
#include <toml++/toml.h>

#include "core/controller.hpp"
#include "core/examples.hpp"
#include "core/validate.hpp"
#include "io/toml_reader.hpp"
#include "study/design.hpp"

namespace trackbound::io {

using detail::Reader;

std::string StudyHash(const std::string& text) {
  std::uint64_t h = 14695981039346656037ULL;  // FNV-1a 64 offset basis
  for (unsigned char ch : text) {
    h ^= ch;
    h *= 1099511628211ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

namespace {
// The characters of a study name (it names results/NAME.h5).
bool SafeNameChar(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.';
}
}  // namespace

namespace {


// Adds q as a parameter (uncertain) or applies it to the base config (fixed).
void Add(StudySpec& spec, const std::string& name, const std::string& key, const Uncertain& q,
         std::function<void(ClosedLoopConfig&, double)> apply) {
  if (IsFixed(q)) {
    apply(spec.base, std::get<double>(q));
  } else {
    spec.parameters.push_back(UncertainParameter{name, q, std::move(apply), key});
  }
}

// The largest exponent of a `power` regressor: x^16 is still finite for |x| < 1e19, and the
// exponent is stored as an int, so an arbitrary 64-bit value cannot be taken as written.
constexpr std::int64_t kMaxPower = 16;

// A regressor kind and the keys its formula (RegressorKind in core/plant.hpp) reads besides kind.
// Each is required and no other key is allowed: a key left out would otherwise be evaluated with
// the struct's default (state_sin_time without omega is Y = 0 while its |a_i| still enters θ).
struct RegressorForm {
  const char* name;
  RegressorKind kind;
  std::vector<std::string> keys;
};

const std::vector<RegressorForm>& RegressorForms() {
  static const std::vector<RegressorForm> forms = {
      {"sigmoid", RegressorKind::kSigmoid, {"i"}},
      {"quadratic_sine", RegressorKind::kQuadraticSine, {"i", "j"}},
      {"state_sin_time", RegressorKind::kStateSinTime, {"i", "gain", "omega"}},
      {"state", RegressorKind::kState, {"i"}},
      {"power", RegressorKind::kPower, {"i", "power"}},
      {"abs_times", RegressorKind::kAbsTimes, {"i", "j"}},
      {"sine", RegressorKind::kSine, {"i"}}};
  return forms;
}

std::string Join(const std::vector<std::string>& items) {
  std::string out;
  for (const std::string& s : items) out += (out.empty() ? "" : ", ") + s;
  return out;
}

Regressor ParseRegressor(const Reader& r, const toml::node& n, const std::string& key, int order,
                         const std::vector<std::string>& constants) {
  if (n.is_string()) {
    // An expression of x1..xn, t and the [constants] (docs/study-files.md, "Expressions").
    ExpressionSymbols symbols;
    symbols.states = order;
    symbols.constants = constants;
    Regressor y;
    y.kind = RegressorKind::kExpression;
    y.expression = std::make_shared<const Expression>(r.ParseExpression(n, key, symbols));
    return y;
  }
  const toml::table* t = n.as_table();
  if (t == nullptr) {
    r.Fail(&n, key, "each regressor is an expression such as \"sin(x1)\" or a table such as { kind = \"sigmoid\", i = 1 }");
  }
  r.CheckKeys(*t, key + ".", {"kind", "i", "j", "power", "gain", "omega"});
  std::vector<std::string> kind_names;
  for (const RegressorForm& f : RegressorForms()) kind_names.push_back(f.name);
  const toml::node* kind = t->get("kind");
  if (kind == nullptr) r.Fail(&n, key + ".kind", "missing (" + Join(kind_names) + ")");
  const std::string k = r.String(*kind, key + ".kind");
  const auto& forms = RegressorForms();
  const auto form =
      std::find_if(forms.begin(), forms.end(), [&](const RegressorForm& f) { return k == f.name; });
  if (form == forms.end()) {
    r.Fail(kind, key + ".kind", "'" + k + "' is not one of " + Join(kind_names));
  }
  const std::vector<std::string>& keys = form->keys;
  for (const auto& [name, v] : *t) {
    const std::string used(name.str());
    if (used != "kind" && std::find(keys.begin(), keys.end(), used) == keys.end()) {
      r.Fail(&v, key + "." + used,
             "does not apply to regressor kind '" + k + "' (it takes " + Join(keys) + ")");
    }
  }
  for (const std::string& name : keys) {
    if (t->get(name) == nullptr) {
      r.Fail(&n, key + "." + name, "missing (regressor kind '" + k + "' takes " + Join(keys) + ")");
    }
  }
  Regressor y;
  y.kind = form->kind;
  const auto index = [&](const char* name, int* out) {
    if (const toml::node* v = t->get(name)) {
      const std::int64_t i = r.Integer(*v, key + "." + name);
      if (i < 1 || i > order) {
        r.Fail(v, key + "." + name,
               key + "." + name + " = " + std::to_string(i) + ". Violated constraint: 1 <= " +
                   name + " <= n = " + std::to_string(order) + " (a state index)");
      }
      *out = static_cast<int>(i - 1);
    }
  };
  index("i", &y.i);
  index("j", &y.j);
  if (const toml::node* v = t->get("power")) {
    const std::int64_t p = r.Integer(*v, key + ".power");
    if (p < 1 || p > kMaxPower) {
      r.Fail(v, key + ".power",
             key + ".power = " + std::to_string(p) +
                 ". Violated constraint: 1 <= power <= " + std::to_string(kMaxPower));
    }
    y.power = static_cast<int>(p);
  }
  if (const toml::node* v = t->get("gain")) y.gain = r.Number(*v, key + ".gain");
  if (const toml::node* v = t->get("omega")) y.omega = r.Number(*v, key + ".omega");
  return y;
}

void ParseSinusoids(const Reader& r, StudySpec& spec, const toml::node& n, const std::string& key,
                    const std::string& prefix, bool reference) {
  const toml::array& a = r.Array(n, key);
  std::vector<Sinusoid>& terms = reference ? spec.base.reference.terms : spec.base.plant.disturbance.terms;
  terms.assign(a.size(), Sinusoid{});
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::string k = key + "[" + std::to_string(i) + "]";
    const toml::table* t = a.get(i)->as_table();
    if (t == nullptr) r.Fail(a.get(i), k, "each term is a table { amplitude = ..., omega = ..., phase = ... }");
    r.CheckKeys(*t, k + ".", {"amplitude", "omega", "phase"});
    const std::string idx = std::to_string(i + 1);
    const auto term = [reference, i](ClosedLoopConfig& c) -> Sinusoid& {
      return reference ? c.reference.terms[i] : c.plant.disturbance.terms[i];
    };
    if (const toml::node* v = t->get("amplitude")) {
      Add(spec, prefix + "_amplitude_" + idx, k + ".amplitude", r.GetUncertain(*v, k + ".amplitude"),
          [term](ClosedLoopConfig& c, double x) { term(c).amplitude = x; });
    } else {
      r.Fail(a.get(i), k + ".amplitude", "missing");
    }
    if (const toml::node* v = t->get("omega")) {
      Add(spec, prefix + "_omega_" + idx, k + ".omega", r.GetUncertain(*v, k + ".omega"),
          [term](ClosedLoopConfig& c, double x) { term(c).omega = x; });
    } else {
      r.Fail(a.get(i), k + ".omega", "missing");
    }
    if (const toml::node* v = t->get("phase")) {
      Add(spec, prefix + "_phase_" + idx, k + ".phase", r.GetUncertain(*v, k + ".phase"),
          [term](ClosedLoopConfig& c, double x) { term(c).phase = x; });
    }
  }
}

}  // namespace

namespace {
// A design constant of [controller] (theta_hat0, an initial condition, is not one).
bool IsDesignParameter(const UncertainParameter& p) {
  return p.key.rfind("controller.", 0) == 0 && p.key != "controller.theta_hat0";
}

// Theorem 1's design conditions and (15): sigma2 > sigma1 > 0, A + sigma1 I + B k Hurwitz, P > 0.
void CheckDesign(const ClosedLoopConfig& c, int n, std::size_t nr) {
  ControllerParams design = c.controller;
  design.theta_hat0 = 0.0;
  design.Validate(n, static_cast<int>(nr), true);
  const Controller controller(design, n);
}

// A point of the study (uncertain values in ParameterNames order) whose design is well posed:
// the nominal point, else the corners of the uncertain design constants' search ranges (up to
// 2^10), else 256 points of the box (Philox, seed-independent). nullopt if none is.
std::optional<std::vector<double>> WellPosedDesign(const StudySpec& spec, const std::vector<double>& nominal) {
  const int n = spec.base.plant.order;
  const std::size_t nr = spec.base.plant.regressors.size();
  const auto ok = [&](const std::vector<double>& values) {
    try {
      CheckDesign(ConfigAt(spec, values), n, nr);
      return true;
    } catch (const InvalidInput&) {
      return false;
    }
  };
  if (ok(nominal)) return nominal;
  std::vector<std::size_t> dims;
  for (std::size_t i = 0; i < spec.parameters.size(); ++i) {
    if (IsDesignParameter(spec.parameters[i])) dims.push_back(i);
  }
  if (dims.empty()) return std::nullopt;
  std::vector<double> values = nominal;
  const std::size_t corner_dims = std::min<std::size_t>(dims.size(), 10);
  for (std::uint64_t mask = 0; mask < (std::uint64_t{1} << corner_dims); ++mask) {
    for (std::size_t j = 0; j < corner_dims; ++j) {
      const auto [lo, hi] = SearchRange(spec.parameters[dims[j]].distribution);
      values[dims[j]] = (mask >> j) & 1 ? hi : lo;
    }
    if (ok(values)) return values;
  }
  for (std::uint64_t k = 0; k < 256; ++k) {
    for (std::size_t j = 0; j < dims.size(); ++j) {
      const auto [lo, hi] = SearchRange(spec.parameters[dims[j]].distribution);
      values[dims[j]] = lo + (hi - lo) * StreamUniform(0, k, kStreamDesign, j);
    }
    if (ok(values)) return values;
  }
  return std::nullopt;
}
}  // namespace

namespace {
[[noreturn]] void StudyTooLarge(const std::string& source_name, std::uintmax_t bytes) {
  throw InvalidInput(source_name + ": the study file is " + std::to_string(bytes) + " bytes. Violated constraint: at most " +
                     std::to_string(kMaxStudyBytes) + " bytes (1 MiB)");
}
}  // namespace

StudySpec ParseStudy(const std::string& text, const std::string& source_name) {
  if (text.size() > kMaxStudyBytes) StudyTooLarge(source_name, text.size());
  const Reader r(source_name);
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << source_name << ":" << e.source().begin.line << ": syntax error: " << e.description();
    throw InvalidInput(os.str());
  }
  r.CheckKeys(root, "", {"study", "constants", "plant", "actuator", "controller", "initial", "reference",
                         "disturbance", "implementation", "simulation", "tune", "falsify"});
  StudySpec spec;
  spec.source_text = text;
  // The default name comes from the file name, made safe the way an explicit one must be.
  spec.name = std::filesystem::path(source_name).stem().string();
  for (char& c : spec.name) {
    if (!SafeNameChar(c)) c = '_';
  }
  while (!spec.name.empty() && (spec.name.front() == '.' || spec.name.front() == '-')) spec.name.erase(0, 1);
  if (spec.name.size() > kMaxNameLength) spec.name.resize(kMaxNameLength);
  if (spec.name.empty()) spec.name = "study";

  // [study]
  const toml::table* st = r.Table(root, "study");
  if (st == nullptr) r.Fail(nullptr, "[study]", "missing (it holds samples and seed)");
  r.CheckKeys(*st, "study.", {"name", "samples", "seed", "design", "scramble", "keep_worst",
                              "envelope_points", "steps", "levels", "bootstrap"});
  if (const toml::node* v = st->get("name")) {
    spec.name = r.String(*v, "study.name");
    // The name becomes results/NAME.h5 when no -o is given: one path component, nothing that a
    // shell or a file system could read otherwise.
    const auto safe = SafeNameChar;
    const bool ok = !spec.name.empty() && spec.name.size() <= kMaxNameLength && spec.name.front() != '.' &&
                    spec.name.front() != '-' && std::all_of(spec.name.begin(), spec.name.end(), safe);
    if (!ok) {
      std::string shown;
      for (char c : spec.name) shown += (c >= 32 && c < 127) ? std::string(1, c) : "?";
      r.Fail(v, "study.name",
             "= \"" + shown + "\". Violated constraint: 1 to " + std::to_string(kMaxNameLength) +
                 " of the characters A-Z a-z 0-9 _ - . , not starting with . or - (it names results/NAME.h5)");
    }
  }
  if (const toml::node* v = st->get("design")) {
    const std::string d = r.String(*v, "study.design");
    if (d == "mc") spec.design = DesignKind::kMonteCarlo;
    else if (d == "lhs") spec.design = DesignKind::kLatinHypercube;
    else if (d == "sobol") spec.design = DesignKind::kSobol;
    else if (d == "grid") spec.design = DesignKind::kGrid;
    else if (d == "centered") spec.design = DesignKind::kCentered;
    else if (d == "saltelli") spec.design = DesignKind::kSaltelli;
    else if (d == "morris") spec.design = DesignKind::kMorris;
    else r.Fail(v, "study.design", "'" + d + "' is not one of mc, lhs, sobol, grid, centered, saltelli, morris");
  }
  // samples: the design's own count (docs/study-files.md): the runs of mc, lhs and sobol, the
  // points per grid cell (default 1), the base rows N of saltelli, the trajectories of morris.
  // A centered design's runs follow from its steps alone.
  if (const toml::node* v = st->get("samples")) {
    if (spec.design == DesignKind::kCentered) {
      r.Fail(v, "study.samples", "a centered design runs 1 + 2 steps d points; give study.steps instead");
    }
    const std::int64_t n = r.Integer(*v, "study.samples");
    const std::int64_t lo = spec.design == DesignKind::kSaltelli ? 2 : 1;
    if (n < lo || n > kMaxSamples) {
      r.Fail(v, "study.samples", "= " + std::to_string(n) + ". Violated constraint: " + std::to_string(lo) +
                                     " <= samples <= " + std::to_string(kMaxSamples));
    }
    spec.design_samples = static_cast<std::uint64_t>(n);
  } else if (spec.design != DesignKind::kCentered && spec.design != DesignKind::kGrid) {
    r.Fail(st, "study.samples", "missing");
  }
  const auto only_for = [&](const char* key, DesignKind kind) {
    if (st->get(key) != nullptr && spec.design != kind) {
      r.Fail(st->get(key), std::string("study.") + key, "only for design = \"" + ToString(kind) + "\"");
    }
  };
  only_for("steps", DesignKind::kCentered);
  only_for("levels", DesignKind::kMorris);
  only_for("bootstrap", DesignKind::kSaltelli);
  if (const toml::node* v = st->get("steps")) {
    const std::int64_t k = r.Integer(*v, "study.steps");
    if (k < 1 || k > 1000) r.Fail(v, "study.steps", "= " + std::to_string(k) + ". Violated constraint: 1 <= steps <= 1000");
    spec.layout.centered_steps = static_cast<int>(k);
  }
  if (const toml::node* v = st->get("levels")) {
    const std::int64_t k = r.Integer(*v, "study.levels");
    if (k < 2 || k > 1000 || k % 2 != 0) {
      r.Fail(v, "study.levels", "= " + std::to_string(k) + ". Violated constraint: an even number of Morris levels, 2 <= levels <= 1000");
    }
    spec.layout.morris_levels = static_cast<int>(k);
  }
  if (const toml::node* v = st->get("bootstrap")) {
    const std::int64_t k = r.Integer(*v, "study.bootstrap");
    if (k < 0 || k > 100000) r.Fail(v, "study.bootstrap", "= " + std::to_string(k) + ". Violated constraint: 0 <= bootstrap <= 100000");
    spec.bootstrap = static_cast<std::uint64_t>(k);
  }
  if (const toml::node* v = st->get("seed")) {
    const std::int64_t s = r.Integer(*v, "study.seed");
    if (s < 0) r.Fail(v, "study.seed", "= " + std::to_string(s) + ". Violated constraint: seed >= 0");
    spec.seed = static_cast<std::uint64_t>(s);
  } else {
    r.Fail(st, "study.seed", "missing");
  }
  if (const toml::node* v = st->get("scramble")) spec.scramble = r.Bool(*v, "study.scramble");
  if (const toml::node* v = st->get("keep_worst")) {
    const std::int64_t k = r.Integer(*v, "study.keep_worst");
    if (k < 0 || k > 1000) r.Fail(v, "study.keep_worst", "= " + std::to_string(k) + ". Violated constraint: 0 <= keep_worst <= 1000");
    spec.keep_worst = static_cast<int>(k);
  }
  if (const toml::node* v = st->get("envelope_points")) {
    const std::int64_t k = r.Integer(*v, "study.envelope_points");
    if (k < 2 || k > 100000) r.Fail(v, "study.envelope_points", "= " + std::to_string(k) + ". Violated constraint: 2 <= envelope_points <= 100000");
    spec.envelope_points = static_cast<int>(k);
  }

  // [constants]: named constants of the regressor expressions, each a number or uncertain. Their
  // names are read first, for the expressions; their values are set once the plant exists.
  std::vector<std::string> constant_names;
  std::vector<const toml::node*> constant_nodes;
  const toml::table* constants_table = r.Table(root, "constants");
  if (constants_table != nullptr) {
    for (const auto& [k, v] : *constants_table) {
      const std::string name(k.str());
      const std::string key = "constants." + name;
      const bool identifier = !name.empty() && (std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_') &&
                              std::all_of(name.begin(), name.end(), [](char c) {
                                return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
                              });
      if (!identifier) r.Fail(&v, key, "a constant's name is a letter or _ followed by letters, digits or _");
      const bool state = name.size() >= 2 && name[0] == 'x' &&
                         std::all_of(name.begin() + 1, name.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; });
      if (state || name == "t" || name == "pi" || IsExpressionFunction(name)) {
        r.Fail(&v, key, "'" + name + "' is reserved in expressions (x1..xn, t, pi and the functions)");
      }
      if (constant_names.size() >= 64) r.Fail(&v, "constants", "at most 64 constants");
      constant_names.push_back(name);
      constant_nodes.push_back(&v);
    }
  }

  // [plant]
  const toml::table* pl = r.Table(root, "plant");
  if (pl == nullptr) r.Fail(nullptr, "[plant]", "missing");
  r.CheckKeys(*pl, "plant.", {"example", "order", "regressors", "a", "b"});
  // Only example = N supplies values (the paper's). A general plant gives every key that defines
  // the loop: the structs' defaults are Example 1's constants or zeros, never what the file meant.
  const bool general = pl->get("example") == nullptr;
  if (const toml::node* v = pl->get("example")) {
    const std::int64_t e = r.Integer(*v, "plant.example");
    if (e != 1 && e != 2) r.Fail(v, "plant.example", "= " + std::to_string(e) + ": the paper's examples are 1 and 2");
    spec.base = ExampleByNumber(static_cast<int>(e));
    if (pl->get("order") || pl->get("regressors")) {
      r.Fail(pl->get("order") ? pl->get("order") : pl->get("regressors"), "plant.order",
             "give either example or order and regressors, not both");
    }
  } else {
    const toml::node* o = pl->get("order");
    const toml::node* rg = pl->get("regressors");
    if (o == nullptr && rg == nullptr) {
      r.Fail(pl, "plant", "needs example = 1|2, or order, regressors, a and b");
    }
    static const std::vector<std::pair<const char*, const char*>> plant_keys = {
        {"order", "the plant order n"},
        {"regressors", "the Y_i of (1), e.g. [ { kind = \"sigmoid\", i = 1 } ]"},
        {"a", "one a_i per regressor"},
        {"b", "the control gain b of (1)"}};
    for (const auto& [key, what] : plant_keys) {
      if (pl->get(key) == nullptr) {
        r.Fail(pl, std::string("plant.") + key, std::string("missing (") + what + ")");
      }
    }
    const std::int64_t n = r.Integer(*o, "plant.order");
    if (n < 1 || n > kMaxOrder) r.Fail(o, "plant.order", "= " + std::to_string(n) + ". Violated constraint: 1 <= order <= 8");
    spec.base = ClosedLoopConfig{};
    spec.base.name = spec.name;
    spec.base.plant.name = "general plant of order " + std::to_string(n);
    spec.base.plant.order = static_cast<int>(n);
    const toml::array& ra = r.Array(*rg, "plant.regressors");
    for (std::size_t i = 0; i < ra.size(); ++i) {
      spec.base.plant.regressors.push_back(ParseRegressor(r, *ra.get(i), "plant.regressors[" + std::to_string(i) + "]",
                                                          static_cast<int>(n), constant_names));
    }
    // Storage only: plant.a and initial.x0 are required and write every entry.
    spec.base.plant.a.assign(ra.size(), 0.0);
    spec.base.x0 = Eigen::VectorXd::Zero(n);
    // A missing table has no line of its own; [plant]'s is the one that makes it required.
    for (const char* req : {"actuator", "controller", "initial", "reference", "disturbance"}) {
      if (root.get(req) == nullptr) {
        r.Fail(pl, std::string("[") + req + "]",
               "missing (required for a general plant; only plant.example supplies values)");
      }
    }
  }
  spec.base.name = spec.name;
  const int n = spec.base.plant.order;
  const std::size_t nr = spec.base.plant.regressors.size();
  if (const toml::node* v = pl->get("a")) {
    const toml::array& a = r.Array(*v, "plant.a");
    if (a.size() != nr) r.Fail(v, "plant.a", "has " + std::to_string(a.size()) + " entries; one per regressor, r = " + std::to_string(nr));
    for (std::size_t i = 0; i < a.size(); ++i) {
      Add(spec, "a" + std::to_string(i + 1), "plant.a[" + std::to_string(i) + "]", r.GetUncertain(*a.get(i), "plant.a[" + std::to_string(i) + "]"),
          [i](ClosedLoopConfig& c, double x) { c.plant.a[i] = x; });
    }
  }
  if (const toml::node* v = pl->get("b")) {
    Add(spec, "b", "plant.b", r.GetUncertain(*v, "plant.b"), [](ClosedLoopConfig& c, double x) { c.plant.b = x; });
  }

  // The constants' values, each a fixed number or an uncertain parameter named as the constant.
  spec.base.plant.constant_names = constant_names;
  spec.base.plant.constants.assign(constant_names.size(), 0.0);
  for (std::size_t i = 0; i < constant_names.size(); ++i) {
    const std::string key = "constants." + constant_names[i];
    Add(spec, constant_names[i], key, r.GetUncertain(*constant_nodes[i], key),
        [i](ClosedLoopConfig& c, double x) { c.plant.constants[i] = x; });
  }

  // [actuator]
  if (const toml::table* ac = r.Table(root, "actuator")) {
    r.CheckKeys(*ac, "actuator.", {"kind", "alpha", "c", "B1", "u0", "m", "b_r", "b_l"});
    const ActuatorKind example_kind = spec.base.actuator.kind;
    if (general && ac->get("kind") == nullptr) {
      r.Fail(ac, "actuator.kind", "missing (hysteresis, deadzone, none)");
    }
    if (const toml::node* v = ac->get("kind")) {
      const std::string k = r.String(*v, "actuator.kind");
      if (k == "hysteresis") spec.base.actuator.kind = ActuatorKind::kBacklashHysteresis;
      else if (k == "deadzone") spec.base.actuator.kind = ActuatorKind::kDeadZone;
      else if (k == "none") spec.base.actuator.kind = ActuatorKind::kNone;
      else r.Fail(v, "actuator.kind", "'" + k + "' is not one of hysteresis, deadzone, none");
    }
    const ActuatorKind kind = spec.base.actuator.kind;
    static const std::vector<std::string> hys = {"alpha", "c", "B1", "u0"},
                                          dz = {"m", "b_r", "b_l"}, none = {};
    const std::vector<std::string>& params = kind == ActuatorKind::kBacklashHysteresis ? hys
                                             : kind == ActuatorKind::kDeadZone         ? dz
                                                                                       : none;
    for (const auto& [k, v] : *ac) {
      const std::string key(k.str());
      if (key == "kind") continue;
      if (std::find(params.begin(), params.end(), key) == params.end()) {
        r.Fail(&v, "actuator." + key, "does not apply to actuator kind '" + ToString(kind) + "'");
      }
      const Uncertain q = r.GetUncertain(v, "actuator." + key);
      std::function<void(ClosedLoopConfig&, double)> apply;
      if (key == "alpha") apply = [](ClosedLoopConfig& c, double x) { c.actuator.hysteresis.alpha = x; };
      if (key == "c") apply = [](ClosedLoopConfig& c, double x) { c.actuator.hysteresis.c = x; };
      if (key == "B1") apply = [](ClosedLoopConfig& c, double x) { c.actuator.hysteresis.B1 = x; };
      if (key == "u0") apply = [](ClosedLoopConfig& c, double x) { c.actuator.hysteresis.u0 = x; };
      if (key == "m") apply = [](ClosedLoopConfig& c, double x) { c.actuator.dead_zone.m = x; };
      if (key == "b_r") apply = [](ClosedLoopConfig& c, double x) { c.actuator.dead_zone.b_r = x; };
      if (key == "b_l") apply = [](ClosedLoopConfig& c, double x) { c.actuator.dead_zone.b_l = x; };
      Add(spec, key, "actuator." + key, q, apply);
    }
    // The structs' defaults are the examples' values (a dead zone m = 1, b_r = 0.5, b_l = -0.6),
    // so they stand only for an example's own actuator: a general plant, or an example given an
    // actuator of another kind, gives every parameter of its kind.
    if (general || kind != example_kind) {
      for (const std::string& key : params) {
        if (ac->get(key) == nullptr) {
          r.Fail(ac, "actuator." + key,
                 "missing (actuator kind '" + ToString(kind) + "' takes " + Join(params) +
                     (general ? ")" : "; only the example's own actuator kind has its values)"));
        }
      }
    }
  }

  // [controller]: every design constant but Q may be uncertain (a study dimension like any
  // unknown quantity); each sample then solves its own P of (15).
  if (const toml::table* ct = r.Table(root, "controller")) {
    static const std::vector<std::string> keys = {"sigma1", "sigma2", "gamma", "l", "k", "Q",
                                                  "h_i", "h", "theta_hat0"};
    r.CheckKeys(*ct, "controller.", std::set<std::string>(keys.begin(), keys.end()));
    if (general) {
      // ControllerParams' defaults are Example 1's design, not one made for this plant.
      for (const std::string& key : keys) {
        if (ct->get(key) == nullptr) {
          r.Fail(ct, "controller." + key, "missing (a general plant gives " + Join(keys) + ")");
        }
      }
    }
    // A positive design constant: every value its distribution can take must be > 0 (a sample
    // outside the design's domain is not a controller of (21)-(22) at all).
    const auto positive = [&](const toml::node& v, const std::string& key) {
      const Uncertain q = r.GetUncertain(v, key);
      if (!IsFixed(q) && Support(q).first <= 0.0) {
        r.Fail(&v, key, Describe(q) + " takes values <= 0. Violated constraint: " +
                            key.substr(key.find('.') + 1) + " > 0 for every sample (a fixed value, or " +
                            "uniform, log_uniform, truncated_normal or choice above 0)");
      }
      return q;
    };
    using Apply = std::function<void(ClosedLoopConfig&, double)>;
    const std::vector<std::pair<std::string, Apply>> scalars = {
        {"sigma1", [](ClosedLoopConfig& c, double x) { c.controller.sigma1 = x; }},
        {"sigma2", [](ClosedLoopConfig& c, double x) { c.controller.sigma2 = x; }},
        {"gamma", [](ClosedLoopConfig& c, double x) { c.controller.gamma = x; }},
        {"l", [](ClosedLoopConfig& c, double x) { c.controller.l = x; }},
        {"h", [](ClosedLoopConfig& c, double x) { c.controller.h = x; }}};
    for (const auto& [key, apply] : scalars) {
      if (const toml::node* v = ct->get(key)) Add(spec, key, "controller." + key, positive(*v, "controller." + key), apply);
    }
    if (const toml::node* v = ct->get("k")) {
      const toml::array& a = r.Array(*v, "controller.k");
      if (static_cast<int>(a.size()) != n) r.Fail(v, "controller.k", "has " + std::to_string(a.size()) + " entries; n = " + std::to_string(n));
      spec.base.controller.k = Eigen::RowVectorXd::Zero(n);
      for (int i = 0; i < n; ++i) {
        const std::string key = "controller.k[" + std::to_string(i) + "]";
        Add(spec, "k" + std::to_string(i + 1), key, r.GetUncertain(*a.get(static_cast<std::size_t>(i)), key),
            [i](ClosedLoopConfig& c, double x) { c.controller.k(i) = x; });
      }
    }
    ControllerParams& p = spec.base.controller;
    if (const toml::node* v = ct->get("Q")) {
      p.Q.resize(n, n);
      if (v->is_number() && n == 1) {
        p.Q(0, 0) = r.Number(*v, "controller.Q");
      } else {
        const toml::array& rows = r.Array(*v, "controller.Q");
        if (static_cast<int>(rows.size()) != n) r.Fail(v, "controller.Q", "needs n = " + std::to_string(n) + " rows");
        for (int i = 0; i < n; ++i) {
          const std::vector<double> row = r.Numbers(*rows.get(static_cast<std::size_t>(i)), "controller.Q[" + std::to_string(i) + "]");
          if (static_cast<int>(row.size()) != n) r.Fail(rows.get(static_cast<std::size_t>(i)), "controller.Q[" + std::to_string(i) + "]", "needs n = " + std::to_string(n) + " entries");
          for (int j = 0; j < n; ++j) p.Q(i, j) = row[static_cast<std::size_t>(j)];
        }
      }
    }
    if (const toml::node* v = ct->get("h_i")) {
      const toml::array& a = r.Array(*v, "controller.h_i");
      p.h_i.assign(a.size(), 0.0);
      for (std::size_t i = 0; i < a.size(); ++i) {
        const std::string key = "controller.h_i[" + std::to_string(i) + "]";
        Add(spec, "h_i" + std::to_string(i + 1), key, positive(*a.get(i), key),
            [i](ClosedLoopConfig& c, double x) { c.controller.h_i[i] = x; });
      }
    }
    if (const toml::node* v = ct->get("theta_hat0")) {
      Add(spec, "theta_hat0", "controller.theta_hat0", r.GetUncertain(*v, "controller.theta_hat0"),
          [](ClosedLoopConfig& c, double x) { c.controller.theta_hat0 = x; });
    }
  }

  // [initial]
  if (const toml::table* in = r.Table(root, "initial")) {
    r.CheckKeys(*in, "initial.", {"x0"});
    if (general && in->get("x0") == nullptr) {
      r.Fail(in, "initial.x0", "missing (X(0), n = " + std::to_string(n) + " values)");
    }
    if (const toml::node* v = in->get("x0")) {
      const toml::array& a = r.Array(*v, "initial.x0");
      if (static_cast<int>(a.size()) != n) r.Fail(v, "initial.x0", "has " + std::to_string(a.size()) + " entries; n = " + std::to_string(n));
      for (std::size_t i = 0; i < a.size(); ++i) {
        Add(spec, "x0_" + std::to_string(i + 1), "initial.x0[" + std::to_string(i) + "]", r.GetUncertain(*a.get(i), "initial.x0[" + std::to_string(i) + "]"),
            [i](ClosedLoopConfig& c, double x) { c.x0[static_cast<Eigen::Index>(i)] = x; });
      }
    }
  }

  // [reference]
  if (const toml::table* rf = r.Table(root, "reference")) {
    r.CheckKeys(*rf, "reference.", {"offset", "terms", "amplitude", "omega", "phase", "x_d"});
    if (const toml::node* xd = rf->get("x_d")) {
      // x_d(t) as an expression of t (docs/study-files.md, "Expressions"): its derivatives are
      // exact (Taylor series) and its sup certified over the horizon, below.
      for (const char* other : {"offset", "terms", "amplitude", "omega", "phase"}) {
        if (const toml::node* o = rf->get(other)) {
          r.Fail(o, std::string("reference.") + other, "give x_d or the sinusoid keys, not both");
        }
      }
      ExpressionSymbols symbols;  // t and the named constants
      symbols.constants = constant_names;
      Expression e = r.ParseExpression(*xd, "reference.x_d", symbols);
      spec.base.reference = Reference{};
      try {
        spec.base.reference.function = std::make_shared<const TimeFunction>(std::move(e), /*smooth=*/true);
      } catch (const InvalidInput& ex) {
        r.Fail(xd, "reference.x_d", ex.what());
      }
    }
    if (general && rf->empty()) {
      // An empty table would leave x_d = 0; only the offset (0) and phases (0) may be left out.
      r.Fail(rf, "reference",
             "missing (at least one of offset, amplitude and omega, terms: "
             "x_d = offset + sum of amplitude sin(omega t + phase))");
    }
    if (const toml::node* v = rf->get("offset")) {
      Add(spec, "reference_offset", "reference.offset", r.GetUncertain(*v, "reference.offset"),
          [](ClosedLoopConfig& c, double x) { c.reference.offset = x; });
    }
    if (const toml::node* v = rf->get("terms")) {
      if (rf->get("amplitude") || rf->get("omega")) r.Fail(v, "reference.terms", "give terms or amplitude/omega, not both");
      ParseSinusoids(r, spec, *v, "reference.terms", "reference", true);
    } else if (rf->get("amplitude") || rf->get("omega") || rf->get("phase")) {
      toml::array one;
      toml::table term;
      for (const char* k : {"amplitude", "omega", "phase"}) {
        if (const toml::node* x = rf->get(k)) term.insert(k, *x);
      }
      one.push_back(std::move(term));
      // Keep line numbers of the originals for errors.
      for (const char* req : {"amplitude", "omega"}) {
        if (rf->get(req) == nullptr) {
          r.Fail(rf, std::string("reference.") + req,
                 "missing (a single sinusoid needs amplitude and omega)");
        }
      }
      ParseSinusoids(r, spec, one, "reference", "reference", true);
    }
  }

  // [disturbance]
  if (const toml::table* ds = r.Table(root, "disturbance")) {
    const toml::node* kv = ds->get("kind");
    if (kv == nullptr && ds->get("d") == nullptr) {
      r.Fail(ds, "disturbance.kind", "missing (none, sinusoids, step, noise, or d = \"an expression of t\")");
    }
    const std::string kind = kv == nullptr ? "expression" : r.String(*kv, "disturbance.kind");
    spec.base.plant.disturbance = Disturbance{};
    if (kind == "expression") {
      // d(t) as an expression of t: bounded, not necessarily smooth (sign() is allowed); its sup
      // is certified over the horizon, below.
      r.CheckKeys(*ds, "disturbance.", {"kind", "d"});
      const toml::node* d = ds->get("d");
      if (d == nullptr) r.Fail(ds, "disturbance.d", "missing (kind = \"expression\" needs d = \"...\")");
      ExpressionSymbols symbols;  // t and the named constants
      symbols.constants = constant_names;
      spec.base.plant.disturbance.function =
          std::make_shared<const TimeFunction>(r.ParseExpression(*d, "disturbance.d", symbols), /*smooth=*/false);
    } else if (kind == "none") {
      r.CheckKeys(*ds, "disturbance.", {"kind"});
    } else if (kind == "sinusoids") {
      r.CheckKeys(*ds, "disturbance.", {"kind", "terms"});
      const toml::node* t = ds->get("terms");
      if (t == nullptr) r.Fail(ds, "disturbance.terms", "missing");
      ParseSinusoids(r, spec, *t, "disturbance.terms", "disturbance", false);
    } else if (kind == "step") {
      r.CheckKeys(*ds, "disturbance.", {"kind", "amplitude", "time"});
      const toml::node* a = ds->get("amplitude");
      if (a == nullptr) r.Fail(ds, "disturbance.amplitude", "missing");
      Add(spec, "step_amplitude", "disturbance.amplitude", r.GetUncertain(*a, "disturbance.amplitude"),
          [](ClosedLoopConfig& c, double x) { c.plant.disturbance.step_amplitude = x; });
      // The step's time defines d(t) as much as its amplitude: no default.
      const toml::node* t = ds->get("time");
      if (t == nullptr) r.Fail(ds, "disturbance.time", "missing (a step needs amplitude and time)");
      Add(spec, "step_time", "disturbance.time", r.GetUncertain(*t, "disturbance.time"),
          [](ClosedLoopConfig& c, double x) { c.plant.disturbance.step_time = x; });
    } else if (kind == "noise") {
      r.CheckKeys(*ds, "disturbance.", {"kind", "rms", "bandwidth", "components"});
      const toml::node* rms = ds->get("rms");
      if (rms == nullptr) r.Fail(ds, "disturbance.rms", "missing");
      spec.noise.rms = r.GetUncertain(*rms, "disturbance.rms");
      if (!(SearchRange(spec.noise.rms).first >= 0.0)) r.Fail(rms, "disturbance.rms", "must be >= 0 over its whole range");
      // The noise's bandwidth and number of components define d(t) (and its certified sup
      // rms sqrt(2M)): no defaults.
      const toml::node* mc = ds->get("components");
      if (mc == nullptr) r.Fail(ds, "disturbance.components", "missing (noise needs rms, bandwidth and components)");
      const std::int64_t m = r.Integer(*mc, "disturbance.components");
      if (m < 1 || m > 4096) r.Fail(mc, "disturbance.components", "= " + std::to_string(m) + ". Violated constraint: 1 <= components <= 4096");
      spec.noise.components = static_cast<int>(m);
      const toml::node* bw = ds->get("bandwidth");
      if (bw == nullptr) r.Fail(ds, "disturbance.bandwidth", "missing (noise needs rms, bandwidth and components)");
      spec.noise.bandwidth = r.Number(*bw, "disturbance.bandwidth");
      // The integrator has to resolve the fastest component: beyond 1e4 rad/s a 20 s run would
      // need millions of steps, each summing every component.
      if (!(spec.noise.bandwidth > 0.0 && spec.noise.bandwidth <= 1e4)) {
        r.Fail(bw, "disturbance.bandwidth",
               "= " + FormatValue(spec.noise.bandwidth) + ". Violated constraint: 0 < bandwidth <= 1e4 (rad/s)");
      }
    } else {
      r.Fail(kv, "disturbance.kind", "'" + kind + "' is not one of none, sinusoids, step, noise");
    }
  }

  // [simulation]
  if (const toml::table* sm = r.Table(root, "simulation")) {
    r.CheckKeys(*sm, "simulation.", {"horizon", "output_dt", "transient", "method", "rtol", "atol",
                                     "max_steps", "max_rhs_evals", "max_step", "newton_coefficient",
                                     "max_order"});
    SimulationOptions& o = spec.simulation;
    if (const toml::node* v = sm->get("horizon")) o.horizon = r.Number(*v, "simulation.horizon");
    if (const toml::node* v = sm->get("output_dt")) o.output_dt = r.Number(*v, "simulation.output_dt");
    if (const toml::node* v = sm->get("transient")) o.transient = r.Number(*v, "simulation.transient");
    if (const toml::node* v = sm->get("rtol")) o.integrator.rtol = r.Number(*v, "simulation.rtol");
    if (const toml::node* v = sm->get("atol")) o.integrator.atol = r.Number(*v, "simulation.atol");
    if (const toml::node* v = sm->get("max_step")) o.integrator.max_step = r.Number(*v, "simulation.max_step");
    if (const toml::node* v = sm->get("newton_coefficient")) {
      o.integrator.newton_coefficient = r.Number(*v, "simulation.newton_coefficient");
    }
    if (const toml::node* v = sm->get("max_order")) {
      const std::int64_t order = r.Integer(*v, "simulation.max_order");
      if (order < 1 || order > 5) r.Fail(v, "simulation.max_order", std::to_string(order) + ": not in 1..5");
      o.integrator.max_order = static_cast<int>(order);
    }
    if (const toml::node* v = sm->get("max_steps")) o.integrator.max_steps = r.Integer(*v, "simulation.max_steps");
    if (const toml::node* v = sm->get("max_rhs_evals")) {
      o.integrator.max_rhs_evals = r.Integer(*v, "simulation.max_rhs_evals");
    }
    if (const toml::node* v = sm->get("method")) {
      const std::string m = r.String(*v, "simulation.method");
      const std::optional<Method> method = ParseMethod(m);
      if (!method) r.Fail(v, "simulation.method", "'" + m + "' is not one of ndf, cvode (or bdf), dopri5");
      o.integrator.method = *method;
    }
    try {
      o.Validate();
    } catch (const InvalidInput& e) {
      r.Fail(sm, "simulation", e.what());
    }
  }

  // [implementation]: the digital controller and its actuator (docs/study-files.md,
  // "Implementation"); every run of such a study is outside Theorem 1.
  if (const toml::table* im = r.Table(root, "implementation")) {
    r.CheckKeys(*im, "implementation.", {"sample_period", "input_delay", "saturation", "rate_limit",
                                         "actuator_lag", "measurement_noise"});
    using Apply = std::function<void(ClosedLoopConfig&, double)>;
    // lowest: every value the quantity can take must be above it (strict) or at least it.
    const auto quantity = [&](const toml::node& v, const std::string& key, double lowest, bool strict,
                              const std::string& constraint, Apply apply) {
      const Uncertain q = r.GetUncertain(v, key);
      const double low = IsFixed(q) ? std::get<double>(q) : Support(q).first;
      if (strict ? !(low > lowest) : !(low >= lowest)) {
        r.Fail(&v, key, (IsFixed(q) ? "= " + FormatValue(low) : Describe(q) + " takes values down to " + FormatValue(low)) +
                            ". Violated constraint: " + constraint + (IsFixed(q) ? "" : " for every sample"));
      }
      if (!IsFixed(q) && !std::isfinite(Support(q).second)) {
        r.Fail(&v, key, Describe(q) + " is unbounded above. Violated constraint: a bounded distribution");
      }
      Add(spec, key.substr(std::string("implementation.").size()), key, q, std::move(apply));
      return low;
    };
    const toml::node* period = im->get("sample_period");
    if (period == nullptr) {
      r.Fail(im, "implementation.sample_period", "missing (every effect is simulated on the digital controller, which needs its sample period)");
    }
    const double shortest = quantity(*period, "implementation.sample_period", 0.0, true, "sample_period > 0 (s)",
                                     [](ClosedLoopConfig& c, double x) { c.implementation.sample_period = x; });
    // One step per sample at least: bounded by the step budget, so that no run can take hours.
    const double samples_per_run = spec.simulation.horizon / shortest;
    if (samples_per_run > static_cast<double>(spec.simulation.integrator.max_steps)) {
      r.Fail(period, "implementation.sample_period",
             "= " + FormatValue(shortest) + " s gives " + FormatValue(samples_per_run) + " samples over the horizon. " +
                 "Violated constraint: horizon / sample_period <= simulation.max_steps (" +
                 std::to_string(spec.simulation.integrator.max_steps) + ")");
    }
    // The optional effects: key, whether it must be strictly above 0, the constraint, the field.
    struct Effect {
      const char* key;
      bool strict;
      const char* constraint;
      double Implementation::*field;
    };
    for (const Effect& e : {Effect{"input_delay", false, "input_delay >= 0 (s)", &Implementation::input_delay},
                            Effect{"saturation", true, "saturation > 0 (the largest |v|)", &Implementation::saturation},
                            Effect{"rate_limit", true, "rate_limit > 0 (the largest |dv/dt|, per s)",
                                   &Implementation::rate_limit},
                            Effect{"actuator_lag", false, "actuator_lag >= 0 (s)", &Implementation::actuator_lag}}) {
      if (const toml::node* v = im->get(e.key)) {
        const auto field = e.field;
        quantity(*v, std::string("implementation.") + e.key, 0.0, e.strict, e.constraint,
                 [field](ClosedLoopConfig& c, double x) { c.implementation.*field = x; });
      }
    }
    if (const toml::node* v = im->get("measurement_noise")) {
      const toml::table* nt = v->as_table();
      if (nt == nullptr) r.Fail(v, "implementation.measurement_noise", "must be a table { rms = ..., bandwidth = ... }");
      r.CheckKeys(*nt, "implementation.measurement_noise.", {"rms", "bandwidth", "components"});
      const toml::node* rms = nt->get("rms");
      const toml::node* bw = nt->get("bandwidth");
      if (rms == nullptr || bw == nullptr) {
        r.Fail(v, "implementation.measurement_noise", "needs rms and bandwidth (rad/s)");
      }
      const double bandwidth = r.Number(*bw, "implementation.measurement_noise.bandwidth");
      if (!(bandwidth > 0.0 && bandwidth <= 1e6)) {
        r.Fail(bw, "implementation.measurement_noise.bandwidth",
               "= " + FormatValue(bandwidth) + ". Violated constraint: 0 < bandwidth <= 1e6 (rad/s)");
      }
      spec.base.implementation.noise_bandwidth = bandwidth;
      if (const toml::node* mc = nt->get("components")) {
        const std::int64_t m = r.Integer(*mc, "implementation.measurement_noise.components");
        if (m < 1 || m > kMaxNoiseComponents) {
          r.Fail(mc, "implementation.measurement_noise.components",
                 "= " + std::to_string(m) + ". Violated constraint: 1 <= components <= " + std::to_string(kMaxNoiseComponents));
        }
        spec.base.implementation.noise_components = static_cast<int>(m);
      }
      // Named measurement_noise_rms in the results file (a sample column when uncertain).
      const Uncertain q = r.GetUncertain(*rms, "implementation.measurement_noise.rms");
      const double low = IsFixed(q) ? std::get<double>(q) : Support(q).first;
      if (!(low >= 0.0)) {
        r.Fail(rms, "implementation.measurement_noise.rms",
               "takes values down to " + FormatValue(low) + ". Violated constraint: rms >= 0");
      }
      Add(spec, "measurement_noise_rms", "implementation.measurement_noise.rms", q,
          [](ClosedLoopConfig& c, double x) { c.implementation.noise_rms = x; });
    }
    try {
      // The fixed values, with an uncertain sample period at its smallest (each sample's own
      // values are checked again when its loop is built).
      Implementation check = spec.base.implementation;
      if (check.sample_period == 0.0) check.sample_period = shortest;
      check.Validate();
    } catch (const InvalidInput& e) {
      r.Fail(im, "implementation", e.what());
    }
  }

  // Noise costs one sinusoid per component at every right-hand side, and the integrator must
  // follow its fastest one: bounded so that one run stays within seconds.
  if (spec.noise.components > 0) {
    const double work = spec.noise.components * spec.noise.bandwidth * spec.simulation.horizon;
    if (work > 1e7) {
      r.Fail(nullptr, "disturbance",
             "components * bandwidth * horizon = " + FormatValue(work) +
                 ". Violated constraint: components * bandwidth (rad/s) * horizon (s) <= 1e7");
    }
  }

  // The design's dimensions are known now: its grid axes and its number of runs.
  {
    std::vector<std::pair<std::string, const Uncertain*>> dims;
    for (const UncertainParameter& p : spec.parameters) dims.emplace_back(p.key, &p.distribution);
    if (spec.noise.components > 0 && !IsFixed(spec.noise.rms)) dims.emplace_back("disturbance.rms", &spec.noise.rms);
    spec.layout.grid_levels.clear();
    for (const auto& [key, q] : dims) {
      const Grid* g = std::get_if<Grid>(q);
      if (g != nullptr && spec.design != DesignKind::kGrid) {
        r.Fail(nullptr, key, "is a grid axis (" + Describe(*q) + "); grid axes need [study] design = \"grid\"");
      }
      spec.layout.grid_levels.push_back(g != nullptr ? g->levels : 0);
    }
    const int d = static_cast<int>(dims.size());
    const bool any_axis = std::any_of(spec.layout.grid_levels.begin(), spec.layout.grid_levels.end(),
                                      [](int L) { return L > 0; });
    if (spec.design == DesignKind::kGrid && !any_axis) {
      r.Fail(st->get("design"), "study.design", "\"grid\" needs at least one grid axis, e.g. sigma2 = { grid = [0.02, 2], levels = 8, scale = \"log\" }");
    }
    if (spec.design == DesignKind::kSaltelli && d < 2) {
      r.Fail(st->get("design"), "study.design", "\"saltelli\" needs at least 2 uncertain quantities; the study has " + std::to_string(d));
    }
    if ((spec.design == DesignKind::kMorris || spec.design == DesignKind::kCentered) && d < 1) {
      r.Fail(st->get("design"), "study.design", "\"" + ToString(spec.design) + "\" needs at least 1 uncertain quantity");
    }
    spec.layout.base = spec.design_samples;
    std::uint64_t runs = 0;
    try {
      runs = DesignRuns(spec.design, d, spec.layout);
    } catch (const InvalidInput&) {
      runs = std::numeric_limits<std::uint64_t>::max();
    }
    if (runs > static_cast<std::uint64_t>(kMaxSamples)) {
      r.Fail(st->get("samples") != nullptr ? st->get("samples") : st, "study.samples",
             "the " + ToString(spec.design) + " design would run " +
                 (runs == std::numeric_limits<std::uint64_t>::max() ? std::string("more than 2^62") : std::to_string(runs)) +
                 " simulations. Violated constraint: at most " + std::to_string(kMaxSamples));
    }
    spec.samples = runs;
  }

  // Every uncertain parameter has its own name (a constant may not take a parameter's name).
  for (std::size_t i = 0; i < spec.parameters.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (spec.parameters[i].name == spec.parameters[j].name) {
        r.Fail(nullptr, spec.parameters[i].key,
               "the parameter name '" + spec.parameters[i].name + "' is already used by " + spec.parameters[j].key);
      }
    }
  }

  // Functions of t written as expressions: their certified sups over the horizon, once for the
  // study at the nominal values of the named constants. Every sample copies them; a sample whose
  // constants differ, where the expression uses them, computes its own (CertifiedD0).
  const std::vector<double> nominal_constants = NominalConfig(spec, nullptr).plant.constants;
  if (spec.base.reference.function) {
    spec.base.reference.Certify(n, spec.simulation.horizon, nominal_constants);
    if (!std::isfinite(spec.base.reference.certified_sup)) {
      r.Fail(root.get("reference"), "reference.x_d",
             "x_d^(" + std::to_string(n) + ") at the nominal point is not finite somewhere on [0, horizon = " +
                 FormatValue(spec.simulation.horizon) + "] (x_d must be " + std::to_string(n + 1) +
                 " times differentiable, Assumption 1)");
    }
  }
  if (spec.base.plant.disturbance.function) {
    spec.base.plant.disturbance.Certify(spec.simulation.horizon, nominal_constants);
    if (!std::isfinite(spec.base.plant.disturbance.certified_sup)) {
      r.Fail(root.get("disturbance"), "disturbance.d",
             "at the nominal point not finite somewhere on [0, horizon = " + FormatValue(spec.simulation.horizon) + "]");
    }
  }

  // The design constants and the nominal loop must be well posed before anything runs. Where
  // design constants are uncertain, a sample whose design breaks sigma2 > sigma1 or (15) is
  // assumption_not_met; the file is refused only when no design of the box is well posed.
  try {
    std::vector<double> values;
    NominalConfig(spec, &values);
    const std::optional<std::vector<double>> design = WellPosedDesign(spec, values);
    if (!design) {
      CheckDesign(ConfigAt(spec, values), n, nr);  // throws the nominal point's reason
    }
    ConfigAt(spec, *design).Validate(/*enforce_assumptions=*/false);
  } catch (const InvalidInput& e) {
    const bool uncertain_design = std::any_of(spec.parameters.begin(), spec.parameters.end(), IsDesignParameter);
    throw InvalidInput(source_name + ": " + e.what() +
                       (uncertain_design ? " (and at every design of the box tried: the nominal point, the "
                                           "corners of the design constants' ranges and 256 points inside)"
                                         : ""));
  }
  return spec;
}

std::string WithStudyValue(const std::string& text, const std::string& table, const std::string& key,
                           const std::string& value, const std::string& note) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  const auto starts = [](const std::string& l, const std::string& word) {
    const auto first = l.find_first_not_of(" \t");
    return first != std::string::npos && l.compare(first, word.size(), word) == 0;
  };
  const auto is_key = [&](const std::string& l) {
    if (!starts(l, key)) return false;
    const auto next = l.find_first_not_of(" \t", l.find(key) + key.size());
    return next != std::string::npos && l[next] == '=';
  };
  const std::string line = key + " = " + value + "  # " + note;
  const std::string head = "[" + table + "]";
  const auto header = std::find_if(lines.begin(), lines.end(), [&](const std::string& l) {
    if (!starts(l, head)) return false;
    const auto rest = l.find_first_not_of(" \t", l.find(head) + head.size());
    return rest == std::string::npos || l[rest] == '#';
  });
  if (header == lines.end()) {
    lines.push_back("");
    lines.push_back(head + "  # " + note);
    lines.push_back(line);
  } else {
    const auto end = std::find_if(header + 1, lines.end(), [&](const std::string& l) { return starts(l, "["); });
    const auto own = std::find_if(header + 1, end, is_key);
    if (own != end) *own = line;
    else lines.insert(header + 1, line);
  }
  std::string out;
  for (const std::string& l : lines) out += l + "\n";
  return out;
}

std::string WithStudyDesign(const std::string& text, const std::string& design) {
  if (text.find("[study]") == std::string::npos) throw InvalidInput("the study has no [study] table");
  return WithStudyValue(text, "study", "design", "\"" + design + "\"", "set by trackbound sensitivity");
}

StudySpec LoadStudyFile(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InvalidInput(path + ": cannot read the study file (no such file, or not a regular file)");
  }
  // Said before it is read, not after 300 MB of it.
  if (const std::uintmax_t bytes = std::filesystem::file_size(path, ec); !ec && bytes > kMaxStudyBytes) {
    StudyTooLarge(path, bytes);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InvalidInput(path + ": cannot read the study file (permission denied?)");
  std::ostringstream os;
  os << in.rdbuf();
  return ParseStudy(os.str(), path);
}

}  // namespace trackbound::io
