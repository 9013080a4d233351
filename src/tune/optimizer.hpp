#pragma once
// A thin, exception-safe layer over NLopt's C API for the tuning and worst-case searches: box
// bounds with optional log scaling, a global search followed by a local polish, and minimax
// problems either directly (derivative-free on max_i J_i) or in epigraph form
// (minimise t subject to J_i(x) − t ≤ 0, with an algorithm that takes vector constraints).

#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace trackbound {

enum class Algorithm {
  kDirectL,  // NLOPT_GN_DIRECT_L: global, deterministic, bounds only
  kCrs2,     // NLOPT_GN_CRS2_LM: global, controlled random search (seeded)
  kIsres,    // NLOPT_GN_ISRES: global, evolutionary, takes inequality constraints (seeded)
  kBobyqa,   // NLOPT_LN_BOBYQA: local, quadratic models, bounds only
  kCobyla,   // NLOPT_LN_COBYLA: local, linear models, takes inequality constraints
  kSbplx,    // NLOPT_LN_SBPLX: local, subplex (Nelder–Mead variant), bounds only
};
std::string ToString(Algorithm a);                          // "direct_l", "crs2", ...
std::optional<Algorithm> ParseAlgorithm(std::string_view name);
bool TakesConstraints(Algorithm a);                          // ISRES, COBYLA

struct DesignVariable {
  std::string name;
  double lo = 0.0, hi = 1.0;  // bounds in the variable's own units, lo < hi
  bool log_scale = false;     // search log(x) (bounds spanning decades); needs lo > 0
};

struct OptimizerOptions {
  Algorithm global = Algorithm::kDirectL;
  std::optional<Algorithm> local = Algorithm::kSbplx;  // polish from the global best; none: skip
  long max_evaluations = 200;   // total budget (global + local), ≥ 1
  double local_share = 0.3;     // fraction of the budget given to the polish
  double max_seconds = 0.0;     // wall-clock budget for each phase, 0: none
  double xtol_rel = 1e-4;       // relative step tolerance of the local phase
  unsigned seed = 1;            // NLopt's random seed (CRS2, ISRES): same seed, same search
  bool epigraph = false;        // minimax in epigraph form (needs TakesConstraints algorithms)
  // Where the global phase starts (user units, inside the bounds); empty: the centre of the box.
  // The first evaluation is always this point.
  std::vector<double> start;
};

// One evaluation of the problem at x (user units): the scenario values J_i(x) whose maximum is
// minimised, and constraint values g_j(x) that must be ≤ 0. A failed evaluation sets failed;
// it is then infeasible, never dropped.
struct EvaluationResult {
  std::vector<double> values;       // J_i(x), i = 1..m (m ≥ 1)
  std::vector<double> constraints;  // g_j(x) ≤ 0
  bool failed = false;
  std::string message;
  bool stop = false;  // end the whole search after this evaluation (e.g. a confirmed counterexample)
  // Simulations run for it on this rank (informational: with stop_at_failure and more than one
  // thread it depends on timing, so nothing stored depends on it).
  long runs = 0;
};
using MinimaxProblem = std::function<EvaluationResult(const std::vector<double>& x)>;

struct EvaluationRecord {
  std::vector<double> x;
  double objective = 0.0;  // max_i J_i, +inf if failed
  double max_constraint = 0.0;
  bool feasible = true;
  std::string phase;       // "global" or "local"
  double seconds = 0.0;    // wall time of the evaluation (informational: not reproducible)
  std::string failure;     // why the evaluation failed ("" if it did not)
};

struct OptimizationResult {
  std::vector<double> best_x;
  double best_objective = 0.0;  // max_i J_i at best_x
  bool feasible = false;        // best_x satisfies every constraint and did not fail
  std::string global_result;    // NLopt's result code as text, e.g. "NLOPT_MAXEVAL_REACHED"
  std::string local_result;     // "" if no polish ran
  bool stopped = false;         // an evaluation asked the search to stop
  std::vector<EvaluationRecord> history;
};

// Minimises max_i J_i(x) over the box subject to g_j(x) ≤ 0. Infeasible or failed points get a
// value above every feasible one (direct form) or violate a constraint (epigraph form), so the
// returned best is the best feasible point evaluated. Exceptions thrown by the problem never
// cross NLopt's C callback: the search is force-stopped and the exception rethrown here.
// Throws InvalidInput for invalid variables or options.
OptimizationResult MinimizeMax(const std::vector<DesignVariable>& variables,
                               const MinimaxProblem& problem, const OptimizerOptions& options);

}  // namespace trackbound
