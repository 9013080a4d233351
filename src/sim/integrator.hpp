#pragma once
// The integrators behind one interface: trackbound's own variable-order NDF for small fixed-size
// stiff systems (src/sim/ndf.hpp, the default), and adapters over SUNDIALS: CVODE's variable-order
// BDF (the independent check every confirmation rerun uses) and ARKODE's explicit
// Dormand–Prince 5(4). A run returns a status, never throws.

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace trackbound {

enum class Method {
  kNdf,     // trackbound's NDF/BDF orders 1–5 on a fixed-size state (Shampine & Reichelt 1997)
  kCvode,   // CVODE, BDF orders 1–5, Newton with a dense difference-quotient Jacobian
  kDopri5,  // ARKODE ERKStep, Dormand–Prince 5(4), adaptive explicit
};
std::string ToString(Method m);  // "ndf", "cvode", "dopri5"
std::string SundialsVersion();  // e.g. "6.4.1"
// "ndf", "cvode", "dopri5"; "bdf" (the name CVODE had before trackbound had its own method) is
// read as "cvode", so older study and results files keep their meaning.
std::optional<Method> ParseMethod(std::string_view name);

struct IntegratorOptions {
  Method method = Method::kNdf;
  // Defaults chosen by measurement (docs/performance.md). The loop is integrated in the error
  // coordinates e (ClosedLoop), so atol bounds the error of e itself. At these values θ̂(20 s) of
  // Example 1 is within 1.4e-5 and of Example 2 within 3.7e-7 of a reference at rtol 1e-12
  // (bench_accuracy), at about the step count the previous defaults (1e-7, 1e-10 in X
  // coordinates) had.
  double rtol = 1e-6;         // relative tolerance, > 0
  double atol = 1e-9;         // absolute tolerance, > 0, for every state
  // CVODE's Newton iteration stops when its estimated error is below this fraction of the error
  // test's (CVodeSetNonlinConvCoef). CVODE's 0.1 let the corrector stop before the hysteresis
  // deviation w had converged: w then drifted through Lemma 1's band by up to 0.9% in the
  // Example 1 study; with 1e-3 by at most 4.4e-5 of it, at the same cost (docs/performance.md).
  // The NDF stops its Newton iteration when the estimated remaining correction is below it.
  double newton_coefficient = 1e-3;  // (0, 1]; ndf and cvode
  // Highest order of the multistep methods, 1–5 (NDF and CVODE; ignored by dopri5).
  int max_order = 5;
  long max_steps = 2'000'000; // total step budget over the whole run, ≥ 1
  // Right-hand-side evaluations allowed over the whole run (Jacobian difference quotients
  // included), ≥ 1: with max_steps, a deterministic bound on a run's work, so no single run of
  // a study can take minutes (the steps of a stiff method can each cost many evaluations).
  long max_rhs_evals = 20'000'000;
  double max_step = 0.0;      // largest step size (s); 0 means no limit
  double initial_step = 0.0;  // first step size (s); 0 lets the solver choose
  // Error-test failures allowed in one step before the solver gives up. CVODE's default of 7
  // ended 27 of 10 000 Example 1 study runs with step_size_underflow near the hysteresis
  // reversals late in the horizon; with 20 the one examined (sample 1423) reaches the end, and
  // runs that never fail are unchanged bit for bit.
  int max_error_test_failures = 20;
  // The smallest step at time t is 1e-12 max(1, |t|): far above the few ulps of t below which
  // t + h would be t, and the same at t whatever the horizon (it was 1e-12 max(1, |t_end|), so
  // a long horizon ended runs early: Example 2 over 20 000 s at t = 66.8 s, where over 200 s it
  // passed t = 200 s). A step that fails there ends the run with kStepSizeUnderflow (or
  // kNonFiniteState if the right-hand side was not finite), instead of creeping toward a
  // singularity forever. CVODE gets it as its hmin before every step.
  static constexpr double kRelativeMinStep = 1e-12;
  static double MinStep(double t) { return kRelativeMinStep * std::max(1.0, std::abs(t)); }

  void Validate() const;  // throws InvalidInput naming the field
};

enum class SimStatusCode {
  kReachedEnd,         // integrated to the last output time
  kStepSizeUnderflow,  // error or convergence test failed with the step at its minimum
  kNonFiniteState,     // the right-hand side or the state became NaN or inf
  kMaxStepsExceeded,   // the step budget max_steps ran out
  kSolverFailure,      // any other solver failure (message says which)
};
std::string ToString(SimStatusCode c);  // "reached_end", "step_size_underflow", ...

struct SimStatus {
  SimStatusCode code = SimStatusCode::kReachedEnd;
  double t_reached = 0.0;  // last time the solution is valid at
  std::string message;     // readable reason, empty when the end was reached
  bool ok() const { return code == SimStatusCode::kReachedEnd; }
};

struct SimStats {
  long rhs_evals = 0;  // all right-hand-side evaluations, Jacobian difference quotients included
  long steps = 0;      // accepted steps
  long jacobian_evals = 0;
  long error_test_failures = 0;
  long nonlinear_failures = 0;
  double wall_s = 0.0;  // integration wall time
};

// An ODE dz/dt = F(t, z). Rhs must be thread-safe if the system is shared between threads.
class OdeSystem {
 public:
  virtual ~OdeSystem() = default;
  virtual int size() const = 0;
  virtual void Rhs(double t, const double* z, double* dz) const = 0;
  // ∂F/∂z at (t, z) into J (size() × size(), row-major: J[i * size() + j] = ∂F_i/∂z_j). Returns
  // false if the system has no Jacobian of its own: the NDF method then takes difference
  // quotients of Rhs (as CVODE always does).
  virtual bool Jacobian(double /*t*/, const double* /*z*/, double* /*J*/) const { return false; }
};

struct IntegrationResult {
  SimStatus status;
  SimStats stats;
};

// The solver's own continuous extension (CVODE's Nordsieck polynomial, ARKODE's Hermite
// interpolant) over the step just accepted, [t_left, t_right]. Valid only inside OnStep.
class DenseOutput {
 public:
  virtual ~DenseOutput() = default;
  // out (size() entries) receives the k-th time derivative of the solution at t, k = 0 or 1,
  // t in [t_left, t_right]. At t_right with k = 0 it is the accepted solution itself.
  virtual void At(double t, int k, double* out) const = 0;
  // Both at once: z(t) into z and dz/dt(t) into z_dot (a method may share the work).
  virtual void AtWithRate(double t, double* z, double* z_dot) const {
    At(t, 0, z);
    At(t, 1, z_dot);
  }
  // If the solver offers its last right-hand-side evaluation at time t, copies it to out and
  // returns true: at t_right that is CVODE's final Newton iterate (one correction from the
  // accepted solution) or the explicit method's last stage; cheaper than At(t, 1, out). The NDF
  // method always returns false: its interpolant does not collocate F at t_right, and the
  // derivative the checks pair with the interpolant's values must be the interpolant's own.
  virtual bool LastDerivative(double t, double* out) const = 0;
};

// Sees the solution at every accepted step, not only at output times: the sups a verdict rests
// on are taken here (src/sim/trajectory.hpp).
class StepObserver {
 public:
  virtual ~StepObserver() = default;
  virtual void OnStart(double t0, const double* z0) = 0;
  // After each accepted step [t_left, t_right]; z is the solution at t_right.
  virtual void OnStep(double t_left, double t_right, const double* z, const DenseOutput& dense) = 0;
};

// Integrates from t0 to t_end (> t0) with z(t0) = z0, one step at a time, until t_end or a
// failure; status.t_reached is the last accepted step. Never throws on numerical failure.
IntegrationResult IntegrateSteps(const OdeSystem& system, const Eigen::VectorXd& z0, double t0,
                                 double t_end, const IntegratorOptions& options,
                                 StepObserver& observer);

// Integrates from t_out[0] with z(t_out[0]) = z0, calling observer(t, z) at every t_out[i]
// (t_out[0] included, each from the dense output) until the end or a failure; status.t_reached
// is then the last output time reached. t_out must be strictly increasing.
IntegrationResult Integrate(const OdeSystem& system, const Eigen::VectorXd& z0,
                            std::span<const double> t_out, const IntegratorOptions& options,
                            const std::function<void(double, const double*)>& observer);

}  // namespace trackbound
