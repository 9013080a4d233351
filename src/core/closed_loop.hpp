#pragma once
// The closed loop: plant (1) behind an actuator (2)/(3), controller (21)–(22), reference x_d.
//
// State z = [e (n entries), θ̂, w (only for the hysteresis (2))], where w = u − c v is the
// deviation of Lemma 1 (d1 of (4)): the actuator output is u = c v + w.
// The loop is integrated in the error coordinates e = X − X_d of (11)–(13), not in X: the
// integrator then controls the error of e itself (rtol |e| + atol) rather than rtol |X|, which
// for |X| ≫ |e| left e, and v = (21)(e) with its large gain, a few percent off
// (docs/theory.md, "Why error coordinates"). Integrating w keeps Lemma 1's band a property of
// the integrated variable; in X coordinates that form was 100x slower, in e coordinates it costs
// about what u does (docs/performance.md).

#include <Eigen/Dense>
#include <limits>
#include <string>

#include "core/actuator.hpp"
#include "core/controller.hpp"
#include "core/implementation.hpp"
#include "core/plant.hpp"
#include "core/reference.hpp"

namespace trackbound {

inline constexpr int kMaxOrder = 8;        // largest plant order n
inline constexpr int kMaxRegressors = 16;  // largest r

// A vector of at most kMaxOrder entries, stored inline: no heap allocation per evaluation.
using StateVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxOrder, 1>;

struct ClosedLoopConfig {
  std::string name;              // e.g. "example1"
  Plant plant;
  Actuator actuator;
  ControllerParams controller;
  Reference reference;
  Eigen::VectorXd x0;            // X(0), n entries
  // How the controller is implemented (sampling, delay, saturation, ...): outside Theorem 1.
  Implementation implementation;

  // Throws InvalidInput naming the field. With enforce_assumptions = false the loop only has to be
  // well posed: sampled parameters that break Assumption 2 or c > B1 are then simulated and
  // reported by CheckAssumptions instead of rejected.
  void Validate(bool enforce_assumptions = true) const;
};

// Theorem 1's assumptions for one loop: ρ = bc or bm > 0, c > B1 and α > 0 (hysteresis),
// σ2 > σ1 > 0, A + σ1 I + B k Hurwitz, θ̂(0) ≥ 0. Returns the violated ones, "; "-separated
// (empty when all hold).
std::string CheckAssumptions(const ClosedLoopConfig& config);

// The loop as trackbound reads it, one line per part: the plant (1) solved for x^{(n)} with its
// signs and numbers and the regressors as understood (expressions fully parenthesized), the
// actuator, x_d(t), d(t), and f of (17). For `trackbound check`, simulate and results files.
std::string DescribeModel(const ClosedLoopConfig& config);

// Every signal of the loop at one instant, for traces and checks.
struct LoopSignals {
  double t = 0.0;
  StateVector X, X_d, e;      // n entries each; e = X − X_d (11)
  double e_norm = 0.0;        // ‖e‖
  double s = 0.0;             // eᵀPB
  double f = 0.0;             // (17)
  double theta_hat = 0.0;     // θ̂
  double theta_hat_rate = 0.0;  // (22)
  double v = 0.0;             // (21), the applied control
  double v_rate = 0.0;        // dv/dt along the flow (exact, forward-mode)
  double u = 0.0;             // actuator output N(v)
  double deviation = 0.0;     // u − c v (hysteresis, = w) or N(v) − m v (dead zone), else 0
  double D = 0.0;             // D(t) of (9)/(10): b u − ρ v + d(t)
  double x_d_n = 0.0;         // x_d^{(n)}(t)
  double epsilon = 0.0;       // boundary layer l e^{−2σ2 t} of (21)
};

// The quantities Theorem 1 is checked on at one instant, with their time derivatives along the
// flow (forward mode, seeded with dz/dt): the sups over the whole trajectory are located from them
// (src/sim/trajectory.hpp).
struct CheckPoint {
  double t = 0.0;
  StateVector e;               // e (the state), for the resolution floor of ‖e‖
  Dual e_norm;                 // ‖e‖
  Dual v;                      // (21)
  Dual a;                      // θ̂ f, the scale of (21) and of (36)
  Dual u;                      // actuator output N(v)
  Dual D;                      // D(t) of (9)/(10)
  Dual x_d_n;                  // x_d^{(n)}
  double theta_hat = 0.0;
  double deviation = 0.0;      // as LoopSignals::deviation
};

// The terms of the right-hand side that depend on t alone: the integrator asks for the
// right-hand side several times at one time (Newton iterations, the Jacobian's difference
// quotients), so a simulation keeps the last ones it computed (ClosedLoopSystem).
struct TimeTerms {
  double t = std::numeric_limits<double>::quiet_NaN();
  double x_d[kMaxOrder + 2] = {};  // x_d^{(k)}(t), k = 0..n+1
  double log_eps = 0.0, eps = 0.0;  // of (21): ε = l e^{−2σ2 t} (eps is 0 where it is not used)
  double growth = 0.0;             // e^{2σ1 t} of (22) (0 where it would overflow)
  double d = 0.0, d_rate = 0.0;    // d(t) and its rate
  // sin(ω t) and cos(ω t) of each regressor of kind kStateSinTime (unset for the others).
  double sin_wt[kMaxRegressors] = {}, cos_wt[kMaxRegressors] = {};
};

// Immutable after construction: Rhs and Evaluate are const and thread-safe, so one ClosedLoop
// may be shared by TBB workers.
class ClosedLoop {
 public:
  // Validates (see ClosedLoopConfig::Validate) and solves (15).
  explicit ClosedLoop(ClosedLoopConfig config, bool enforce_assumptions = true);

  const ClosedLoopConfig& config() const { return config_; }
  const Controller& controller() const { return controller_; }
  int order() const { return config_.plant.order; }
  int state_size() const { return order() + 1 + (config_.actuator.HasState() ? 1 : 0); }
  double rho() const { return config_.actuator.Rho(config_.plant.b); }

  Eigen::VectorXd InitialState() const;
  // dz/dt at (t, z). z and dz have state_size() entries. Never throws.
  void Rhs(double t, const double* z, double* dz) const;
  // The same with the time terms of t, refilled in *cache when it holds another time.
  void Rhs(double t, const double* z, double* dz, TimeTerms* cache) const;
  void FillTimeTerms(double t, TimeTerms* terms) const;
  // ∂(dz/dt)/∂z at (t, z), exact (forward-mode dual numbers), row-major
  // state_size() × state_size(): J[i * state_size() + j] = ∂F_i/∂z_j. Never throws.
  // At a kink it is the derivative of the branch Rhs takes there.
  void Jacobian(double t, const double* z, double* J, TimeTerms* cache) const;
  LoopSignals Evaluate(double t, const double* z) const;
  // z_dot: dz/dt at (t, z), from Rhs or from an integrator's dense output.
  CheckPoint Check(double t, const double* z, const double* z_dot) const;
  CheckPoint Check(double t, const double* z, const double* z_dot, TimeTerms* cache) const;
  // Lemma 1's band of |u − c v| (hysteresis, with α > 0 and c > B1) or Lemma 2's of |N(v) − m v|
  // (dead zone); NaN where neither applies.
  double DeviationBand() const;

 private:
  // (21) at error e and state X = e + X_d (for the regressors); also returns Y, s = eᵀPB, f.
  template <class T>
  T Control(const T* e, const T* X, const T& theta_hat, const T& t, T* Y, T* s, T* f) const;
  // With log ε and ε (time terms) given; with `terms` (of this t) the regressors' factors of t
  // alone are taken from them (T = double and Dual).
  template <class T>
  T Control(const T* e, const T* X, const T& theta_hat, const T& t, const T& log_eps, const T& eps, T* Y,
            T* s, T* f, const TimeTerms* terms = nullptr) const;

  // Jacobian with K = state_size() derivative slots.
  template <int K>
  void SizedJacobian(double t, const double* z, double* J, TimeTerms* cache) const;

  ClosedLoopConfig config_;
  Controller controller_;
};

}  // namespace trackbound
