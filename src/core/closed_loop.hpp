#pragma once
// The closed loop: plant (1) behind an actuator (2)/(3), controller (21)–(22), reference x_d.
//
// State z = [X (n entries), θ̂, u (only for the hysteresis (2), whose output is a state)].

#include <Eigen/Dense>
#include <string>

#include "core/actuator.hpp"
#include "core/controller.hpp"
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

  // Throws InvalidInput naming the field. With enforce_assumptions = false the loop only has to be
  // well posed: sampled parameters that break Assumption 2 or c > B1 are then simulated and
  // reported by CheckAssumptions instead of rejected.
  void Validate(bool enforce_assumptions = true) const;
};

// Theorem 1's assumptions for one loop: ρ = bc or bm > 0, c > B1 and α > 0 (hysteresis),
// σ2 > σ1 > 0, A + σ1 I + B k Hurwitz, θ̂(0) ≥ 0. Returns the violated ones, "; "-separated
// (empty when all hold).
std::string CheckAssumptions(const ClosedLoopConfig& config);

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
  double D = 0.0;             // D(t) of (9)/(10): b u − ρ v + d(t)
  double x_d_n = 0.0;         // x_d^{(n)}(t)
  double epsilon = 0.0;       // boundary layer l e^{−2σ2 t} of (21)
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
  LoopSignals Evaluate(double t, const double* z) const;

 private:
  template <class T>
  T ControlFromState(const T* X, const T& theta_hat, const T& t, const T* X_d, T* e, T* Y, T* s,
                     T* f) const;

  ClosedLoopConfig config_;
  Controller controller_;
};

}  // namespace trackbound
