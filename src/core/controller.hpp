#pragma once
// The adaptive controller: Lyapunov equation (15), f (17), control law (21), adaptive law (22).

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/dual.hpp"

namespace trackbound {

// Which sign (21) is evaluated with. The paper prints (21) without a leading minus; the proof's
// step (30) only follows with it (docs/theory.md, "The sign of (21)"), and the printed sign makes
// the loop diverge.
enum class ControlSign { kMinus, kPrinted };

// Design constants of (15), (17), (21), (22). All are chosen by the designer, none is unknown.
struct ControllerParams {
  double sigma1 = 0.01;   // σ1 > 0, guaranteed decay rate of ‖e‖ (1/s), (15) and (22)
  double sigma2 = 0.05;   // σ2 > σ1, rate at which the boundary layer of (21) shrinks (1/s)
  double gamma = 3.0;     // γ > 0, adaptation gain of (22)
  double l = 0.1;         // l > 0, boundary-layer width of (21) at t = 0
  Eigen::RowVectorXd k;   // k, 1×n state-feedback row making A + σ1 I + B k Hurwitz, (15)
  Eigen::MatrixXd Q;      // Q = Qᵀ > 0, n×n, right-hand side of (15)
  std::vector<double> h_i;  // h_i > 0, one per regressor, (17)
  double h = 0.01;        // h > 0, (17)
  double theta_hat0 = 0.0;  // θ̂(0) ≥ 0
  ControlSign sign = ControlSign::kMinus;

  // Throws std::invalid_argument naming the field, value and violated constraint.
  // theta_hat0 >= 0 is checked only when enforce_assumptions (a study may sample it).
  void Validate(int order, int num_regressors, bool enforce_assumptions = true) const;
};

// Solves Mᵀ P + P M = −Q for P by the Kronecker form (n is small). Throws std::invalid_argument
// if M is not Hurwitz or the solution is not symmetric positive definite.
Eigen::MatrixXd SolveLyapunov(const Eigen::MatrixXd& M, const Eigen::MatrixXd& Q);

// The companion matrices (14).
Eigen::MatrixXd CompanionA(int n);
Eigen::VectorXd CompanionB(int n);

// Immutable after construction, so one Controller can be shared by threads.
class Controller {
 public:
  Controller(const ControllerParams& params, int order);

  const ControllerParams& params() const { return params_; }
  const Eigen::MatrixXd& P() const { return P_; }
  const Eigen::VectorXd& PB() const { return PB_; }
  double lambda_min_P() const { return lambda_min_P_; }

  // Below this log ε (ε ≈ 1e−261) the boundary layer is evaluated in the y = |s|/ε form.
  static constexpr double kLogEpsilonDirect = -600.0;
  // exp() arguments are clipped here (e^700 ≈ 1e304) so that no value overflows to inf.
  static constexpr double kMaxExponent = 700.0;

  // (17): f = Σ_i sqrt(Y_i² + h_i) + sqrt(‖e‖² + h) + 1.
  template <class T>
  T F(const T* Y, int num_regressors, const T* e, int n) const {
    using std::sqrt;
    T f = T(1.0);
    for (int i = 0; i < num_regressors; ++i) f += sqrt(Y[i] * Y[i] + params_.h_i[i]);
    T e2 = T(0.0);
    for (int i = 0; i < n; ++i) e2 += e[i] * e[i];
    return f + sqrt(e2 + params_.h);
  }

  // (21) with the leading minus (docs/theory.md), a = θ̂ f ≥ 0, ε = l e^{−2σ2 t}:
  //   v = −s a² / (s tanh(s/ε) a + ε),   s = eᵀPB.
  // Finite for every t, s (0 included) and a (0 included): where ε would underflow the same
  // value is computed as v = −sgn(s) a R(y, a), y = |s|/ε, R = y a / (y tanh(y) a + 1).
  template <class T>
  T ControlV(const T& s, const T& a, const T& t) const {
    using std::exp;
    const T log_eps = log_l_ - 2.0 * params_.sigma2 * t;
    return ControlV(s, a, log_eps, Value(log_eps) > kLogEpsilonDirect ? exp(log_eps) : T(0.0));
  }
  // The same with log ε and ε = l e^{−2σ2 t} given (ε only used where log ε > kLogEpsilonDirect):
  // they depend on t alone, and the loop computes them once per time (ClosedLoop::TimeTerms).
  template <class T>
  T ControlV(const T& s, const T& a, const T& log_eps, const T& eps) const {
    using std::exp, std::log, std::abs;
    const double sign = (params_.sign == ControlSign::kMinus) ? -1.0 : 1.0;
    if (Value(s) == 0.0 || Value(a) == 0.0) {
      // v vanishes; its derivative (needed by (2)) is that of the linear part −s a²/ε.
      if (Value(log_eps) <= kLogEpsilonDirect) return T(0.0) * s;
      return sign * s * a * a / eps;
    }
    if (Value(log_eps) > kLogEpsilonDirect) {
      return sign * s * a * a / (s * Tanh(s / eps) * a + eps);
    }
    // Switching regime: ε < 1e−261, far below the resolution of s.
    const double sgn_s = Value(s) > 0.0 ? 1.0 : -1.0;
    T log_y = log(abs(s)) - log_eps;
    if (Value(log_y) > 69.0) return sign * sgn_s * a;  // y > 1e30: R = 1 to 1e−30
    const T y = exp(log_y);
    const T R = y * a / (y * Tanh(y) * a + 1.0);
    return sign * sgn_s * a * R;
  }

  // (22): dθ̂/dt = γ e^{2σ1 t} |s| f, evaluated as exp(2σ1 t + log|s| + log(γ f)) so that the
  // product stays finite when e^{2σ1 t} alone would overflow; clipped at e^700.
  double ThetaHatRate(double s, double f, double t) const {
    const double exponent = 2.0 * params_.sigma1 * t;
    return ThetaHatRate(s, f, t, exponent < 600.0 ? std::exp(exponent) : 0.0);
  }
  // The same with e^{2σ1 t} given (0 where 2σ1 t ≥ 600: then the logarithmic form is used).
  // T = double for the right-hand side, a dual number for ClosedLoop::Jacobian: at s = 0 the
  // rate is 0 and its derivative that of the branch s ≥ 0, γ e^{2σ1 t} f ds (s df vanishes),
  // with e^{2σ1 t} γ f clipped as below; where the exponent is clipped the rate is constant.
  template <class T>
  T ThetaHatRate(const T& s, const T& f, double t, double growth) const {
    using std::abs, std::exp, std::log;
    if (Value(s) == 0.0) {
      const double gf = params_.gamma * Value(f);
      const double scale = growth > 0.0 ? gf * growth
          : std::exp(std::min(2.0 * params_.sigma1 * t + std::log(gf), kMaxExponent));
      return s * scale;  // (22) on s ≥ 0
    }
    const T base = abs(s) * params_.gamma * f;
    // Far from overflow (e^600 · 1e40 < e^700) the product needs no logarithm.
    if (growth > 0.0 && Value(base) < 1e40) return base * growth;  // (22)
    const T exponent = 2.0 * params_.sigma1 * t + log(base);
    if (Value(exponent) > kMaxExponent) return T(std::exp(kMaxExponent));
    return exp(exponent);  // (22)
  }

  // The boundary layer ε(t) = l e^{−2σ2 t} of (21), 0 where it underflows.
  double BoundaryLayer(double t) const {
    return std::exp(log_l_ - 2.0 * params_.sigma2 * t);
  }
  double LogBoundaryLayer(double t) const { return log_l_ - 2.0 * params_.sigma2 * t; }

 private:
  ControllerParams params_;
  Eigen::MatrixXd P_;
  Eigen::VectorXd PB_;  // P B: s = eᵀ P B = PB · e
  double lambda_min_P_ = 0.0;
  double log_l_ = 0.0;  // log l, used by (21) in the overflow-free form
};

}  // namespace trackbound
