#include "tune/optimizer.hpp"

#include <nlopt.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <map>

#include "core/validate.hpp"

namespace trackbound {

std::string ToString(Algorithm a) {
  switch (a) {
    case Algorithm::kDirectL: return "direct_l";
    case Algorithm::kCrs2: return "crs2";
    case Algorithm::kIsres: return "isres";
    case Algorithm::kBobyqa: return "bobyqa";
    case Algorithm::kCobyla: return "cobyla";
    case Algorithm::kSbplx: return "sbplx";
  }
  return "?";
}

std::optional<Algorithm> ParseAlgorithm(std::string_view name) {
  for (Algorithm a : {Algorithm::kDirectL, Algorithm::kCrs2, Algorithm::kIsres, Algorithm::kBobyqa,
                      Algorithm::kCobyla, Algorithm::kSbplx}) {
    if (name == ToString(a)) return a;
  }
  return std::nullopt;
}

bool TakesConstraints(Algorithm a) { return a == Algorithm::kIsres || a == Algorithm::kCobyla; }

namespace {

nlopt_algorithm ToNlopt(Algorithm a) {
  switch (a) {
    case Algorithm::kDirectL: return NLOPT_GN_DIRECT_L;
    case Algorithm::kCrs2: return NLOPT_GN_CRS2_LM;
    case Algorithm::kIsres: return NLOPT_GN_ISRES;
    case Algorithm::kBobyqa: return NLOPT_LN_BOBYQA;
    case Algorithm::kCobyla: return NLOPT_LN_COBYLA;
    case Algorithm::kSbplx: return NLOPT_LN_SBPLX;
  }
  return NLOPT_LN_SBPLX;
}

// Above any feasible objective: infeasible points are ranked by how far they are from feasible.
constexpr double kInfeasible = 1e30;

struct Search {
  const std::vector<DesignVariable>* variables = nullptr;
  const MinimaxProblem* problem = nullptr;
  OptimizationResult* result = nullptr;
  std::string phase;
  nlopt_opt opt = nullptr;
  std::exception_ptr error;
  // The last evaluation, reused when NLopt asks for the objective and the constraints of the
  // same point separately (epigraph form).
  std::vector<double> last_z;
  EvaluationResult last;
  std::size_t num_values = 0, num_constraints = 0;
  // Every point evaluated (user units): a point asked for again (the local phase starts at the
  // global phase's best) is not simulated again. The problem is deterministic, so the result is
  // the same; the history records the request with the first result.
  std::map<std::vector<double>, EvaluationResult> evaluated;

  std::vector<double> ToUser(const double* z) const {
    std::vector<double> x(variables->size());
    for (std::size_t i = 0; i < x.size(); ++i) x[i] = (*variables)[i].log_scale ? std::exp(z[i]) : z[i];
    return x;
  }

  const EvaluationResult& Evaluate(const double* z) {
    const std::size_t n = variables->size();
    if (last_z.size() == n && std::equal(last_z.begin(), last_z.end(), z)) return last;
    const std::vector<double> x = ToUser(z);
    const auto start = std::chrono::steady_clock::now();
    const auto seen = evaluated.find(x);
    if (seen != evaluated.end()) {
      last = seen->second;
    } else {
      last = (*problem)(x);
      evaluated.emplace(x, last);
    }
    last_z.assign(z, z + n);
    EvaluationRecord rec;
    rec.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    rec.x = x;
    rec.phase = phase;
    const bool shape_ok = !last.values.empty() &&
                          (num_values == 0 || (last.values.size() == num_values &&
                                               last.constraints.size() == num_constraints));
    bool finite = shape_ok;
    for (double v : last.values) finite = finite && std::isfinite(v);
    for (double g : last.constraints) finite = finite && std::isfinite(g);
    if (!finite) last.failed = true;
    if (last.failed) {
      rec.failure = last.message.empty() ? "non-finite or mis-shaped values" : last.message;
      rec.objective = std::numeric_limits<double>::infinity();
      rec.max_constraint = std::numeric_limits<double>::infinity();
      rec.feasible = false;
    } else {
      rec.objective = *std::max_element(last.values.begin(), last.values.end());
      rec.max_constraint = last.constraints.empty()
                               ? 0.0
                               : *std::max_element(last.constraints.begin(), last.constraints.end());
      rec.feasible = rec.max_constraint <= 0.0;
    }
    if (rec.feasible && (!result->feasible || rec.objective < result->best_objective)) {
      result->feasible = true;
      result->best_objective = rec.objective;
      result->best_x = x;
    }
    result->history.push_back(std::move(rec));
    if (last.stop) {
      result->stopped = true;
      if (opt != nullptr) nlopt_force_stop(opt);
    }
    return last;
  }
};

// Direct form: f = max_i J_i, or kInfeasible + violation.
double DirectObjective(unsigned, const double* z, double*, void* data) {
  auto* s = static_cast<Search*>(data);
  try {
    const EvaluationResult& r = s->Evaluate(z);
    const EvaluationRecord& rec = s->result->history.back();
    if (r.failed) return 2.0 * kInfeasible;
    if (!rec.feasible) return kInfeasible + rec.max_constraint;
    return rec.objective;
  } catch (...) {
    s->error = std::current_exception();
    nlopt_force_stop(s->opt);
    return 2.0 * kInfeasible;
  }
}

// Epigraph form: minimise t (the last variable) subject to J_i − t ≤ 0 and g_j ≤ 0.
double EpigraphObjective(unsigned n, const double* z, double* grad, void*) {
  if (grad != nullptr) std::fill(grad, grad + n, 0.0);
  return z[n - 1];
}

void EpigraphConstraints(unsigned m, double* out, unsigned n, const double* z, double*, void* data) {
  auto* s = static_cast<Search*>(data);
  try {
    const EvaluationResult& r = s->Evaluate(z);
    if (r.failed) {
      std::fill(out, out + m, kInfeasible);
      return;
    }
    std::size_t k = 0;
    for (double v : r.values) out[k++] = v - z[n - 1];
    for (double g : r.constraints) out[k++] = g;
  } catch (...) {
    s->error = std::current_exception();
    nlopt_force_stop(s->opt);
    std::fill(out, out + m, kInfeasible);
  }
}

void Validate(const std::vector<DesignVariable>& variables, const OptimizerOptions& o) {
  if (variables.empty()) ThrowViolation("tune.variables", 0, "at least one design variable");
  for (const DesignVariable& v : variables) {
    const std::string key = "tune." + v.name;
    if (!std::isfinite(v.lo) || !std::isfinite(v.hi) || !(v.lo < v.hi)) {
      ThrowViolation(key, "[" + FormatValue(v.lo) + ", " + FormatValue(v.hi) + "]", "bounds lo < hi, finite");
    }
    if (v.log_scale && !(v.lo > 0.0)) ThrowViolation(key + ".lo", v.lo, "lo > 0 for a log-scale variable");
  }
  if (o.max_evaluations < 1) ThrowViolation("tune.max_evaluations", o.max_evaluations, ">= 1");
  if (!(o.local_share >= 0.0 && o.local_share < 1.0)) ThrowViolation("tune.local_share", o.local_share, "0 <= local_share < 1");
  if (!(o.max_seconds >= 0.0)) ThrowViolation("tune.max_seconds", o.max_seconds, ">= 0 (0: no limit)");
  if (o.epigraph && (!TakesConstraints(o.global) || (o.local && !TakesConstraints(*o.local)))) {
    ThrowViolation("tune.algorithm", ToString(o.global) + (o.local ? "+" + ToString(*o.local) : ""),
                   "the epigraph form needs algorithms that take constraints (isres, cobyla)");
  }
}

}  // namespace

OptimizationResult MinimizeMax(const std::vector<DesignVariable>& variables,
                               const MinimaxProblem& problem, const OptimizerOptions& options) {
  Validate(variables, options);
  OptimizationResult result;
  Search s;
  s.variables = &variables;
  s.problem = &problem;
  s.result = &result;
  const std::size_t n = variables.size();
  if (!options.start.empty() && options.start.size() != n) {
    ThrowViolation("optimizer start", static_cast<long>(options.start.size()), "one value per variable");
  }
  std::vector<double> lo(n), hi(n), z(n);
  for (std::size_t i = 0; i < n; ++i) {
    const DesignVariable& v = variables[i];
    lo[i] = v.log_scale ? std::log(v.lo) : v.lo;
    hi[i] = v.log_scale ? std::log(v.hi) : v.hi;
    z[i] = 0.5 * (lo[i] + hi[i]);
    if (!options.start.empty()) {
      const double x = options.start[i];
      const double zi = v.log_scale ? (x > 0.0 ? std::log(x) : lo[i]) : x;
      z[i] = std::isfinite(zi) ? std::clamp(zi, lo[i], hi[i]) : 0.5 * (lo[i] + hi[i]);
    }
  }

  // The first point (the centre of the box, or options.start) fixes the number of scenario
  // values and constraints.
  s.phase = "global";
  const EvaluationResult first = s.Evaluate(z.data());
  if (s.error) std::rethrow_exception(s.error);
  if (result.stopped) {
    result.global_result = "NLOPT_FORCED_STOP";
    return result;
  }
  s.num_values = first.values.size();
  s.num_constraints = first.constraints.size();
  if (s.num_values == 0) ThrowViolation("tune objective", 0, "at least one scenario value");

  const long local_budget = options.local ? static_cast<long>(std::floor(options.local_share * static_cast<double>(options.max_evaluations))) : 0;
  const long global_budget = std::max(1L, options.max_evaluations - local_budget - 1);
  nlopt_srand(options.seed);

  double t0 = 0.0, t_lo = 0.0, t_hi = 0.0;
  if (options.epigraph) {
    t0 = first.failed ? 1.0 : *std::max_element(first.values.begin(), first.values.end());
    t_lo = t0 - 10.0 * std::abs(t0) - 1.0;
    t_hi = t0 + 10.0 * std::abs(t0) + 1.0;
  }
  const auto run_phase = [&](Algorithm algorithm, long budget, const std::string& phase,
                             std::vector<double>& start) -> std::string {
    const unsigned dim = static_cast<unsigned>(n + (options.epigraph ? 1 : 0));
    nlopt_opt opt = nlopt_create(ToNlopt(algorithm), dim);
    s.opt = opt;
    s.phase = phase;
    std::vector<double> l = lo, h = hi, x = start;
    if (options.epigraph) {
      l.push_back(t_lo);
      h.push_back(t_hi);
      x.push_back(result.feasible ? std::min(std::max(result.best_objective, t_lo), t_hi) : t_hi);
    }
    nlopt_set_lower_bounds(opt, l.data());
    nlopt_set_upper_bounds(opt, h.data());
    nlopt_set_maxeval(opt, static_cast<int>(std::max(1L, budget)));
    if (options.max_seconds > 0.0) nlopt_set_maxtime(opt, options.max_seconds);
    if (phase == "local") nlopt_set_xtol_rel(opt, options.xtol_rel);
    if (options.epigraph) {
      nlopt_set_min_objective(opt, EpigraphObjective, nullptr);
      const auto m = static_cast<unsigned>(s.num_values + s.num_constraints);
      const std::vector<double> tol(m, 0.0);
      nlopt_add_inequality_mconstraint(opt, m, EpigraphConstraints, &s, tol.data());
    } else {
      nlopt_set_min_objective(opt, DirectObjective, &s);
    }
    double f = 0.0;
    const nlopt_result code = nlopt_optimize(opt, x.data(), &f);
    nlopt_destroy(opt);
    s.opt = nullptr;
    if (s.error) std::rethrow_exception(s.error);
    return nlopt_result_to_string(code);
  };
  result.global_result = run_phase(options.global, global_budget, "global", z);
  if (options.local && local_budget > 0 && !result.stopped) {
    std::vector<double> start(n);
    if (result.feasible) {
      for (std::size_t i = 0; i < n; ++i) {
        start[i] = variables[i].log_scale ? std::log(result.best_x[i]) : result.best_x[i];
      }
    } else {
      start = z;
    }
    result.local_result = run_phase(*options.local, local_budget, "local", start);
  }
  return result;
}

}  // namespace trackbound
