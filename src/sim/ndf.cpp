#include "sim/ndf.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace trackbound {
namespace {

constexpr int kMaxNdfOrder = 5;
// Newton iterations per attempt (Shampine & Reichelt; ode15s and SciPy use the same).
constexpr int kNewtonMaxIterations = 4;
// Bounds of one step-size change after an error-test failure and after a successful step.
constexpr double kMinFactor = 0.2;
constexpr double kMaxFactor = 10.0;
// After this many error-test failures within one step the order drops to 1 (CVODE's MXNEF1):
// near a kink of the right-hand side the higher-order differences are meaningless.
constexpr int kFailuresToOrderOne = 3;

// The NDF coefficients κ_k (Klopfenstein–Shampine; κ_5 = 0: the order-5 NDF is the BDF, whose
// stability it would otherwise lose), γ_k = Σ_{i≤k} 1/i, α_k = (1 − κ_k) γ_k and the error
// constants κ_k γ_k + 1/(k + 1).
struct Coefficients {
  double gamma[kMaxNdfOrder + 1];
  double alpha[kMaxNdfOrder + 1];
  double error_const[kMaxNdfOrder + 1];
  Coefficients() {
    const double kappa[kMaxNdfOrder + 1] = {0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0};
    gamma[0] = 0.0;
    for (int k = 1; k <= kMaxNdfOrder; ++k) gamma[k] = gamma[k - 1] + 1.0 / k;
    for (int k = 0; k <= kMaxNdfOrder; ++k) {
      alpha[k] = (1.0 - kappa[k]) * gamma[k];
      error_const[k] = kappa[k] * gamma[k] + 1.0 / (k + 1);
    }
  }
};
const Coefficients& Coef() {
  static const Coefficients c;
  return c;
}

// R(k, ρ) of Shampine & Reichelt: the (k+1)×(k+1) matrix that re-interpolates backward
// differences from spacing h to ρ h (R[i][j] = Π_{m=1}^{i} (m − 1 − ρ j)/m, R[0][j] = 1).
// K is the order k, fixed at compile time so that the loops unroll.
template <int K>
constexpr void ComputeR(double factor, double R[kMaxNdfOrder + 1][kMaxNdfOrder + 1]) {
  for (int j = 0; j <= K; ++j) R[0][j] = 1.0;
  for (int i = 1; i <= K; ++i) {
    R[i][0] = 0.0;
    for (int j = 1; j <= K; ++j) R[i][j] = R[i - 1][j] * (i - 1 - factor * j) / i;
  }
}

// U = R(k, 1), U[m][i] = (−1)^m C(i, m), does not depend on the step: its entries for order k are
// the leading block of those for the highest order. As a constant the unrolled rescaling
// multiplies by immediates (and by ±1 not at all: the products are exact, so the bits stay).
constexpr auto kU = [] {
  std::array<std::array<double, kMaxNdfOrder + 1>, kMaxNdfOrder + 1> u{};
  double r[kMaxNdfOrder + 1][kMaxNdfOrder + 1] = {};
  ComputeR<kMaxNdfOrder>(1.0, r);
  for (int i = 0; i <= kMaxNdfOrder; ++i) {
    for (int j = 0; j <= kMaxNdfOrder; ++j) u[i][j] = r[i][j];
  }
  return u;
}();

enum class StepOutcome { kAccepted, kUnderflow, kErrorFailures, kNonFinite, kOverBudget };

template <int N>
class Ndf final : public DenseOutput {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;
  using Mat = Eigen::Matrix<double, N, N>;

  Ndf(const OdeSystem& system, const IntegratorOptions& o)
      : system_(system),
        n_(system.size()),
        o_(o),
        jac_buffer_(static_cast<std::size_t>(n_) * static_cast<std::size_t>(n_)) {
    for (auto& v : D_) v = Vec::Zero(n_);
    for (Vec* v : {&y_, &y_pred_, &y_new_, &d_, &dy_, &f_, &psi_, &inv_scale_, &work_}) {
      *v = Vec::Zero(n_);
    }
    J_ = Mat::Zero(n_, n_);
    inverse_ = Mat::Zero(n_, n_);
    // The Newton iteration stops when the estimated remaining correction is below this fraction
    // of the error tolerance (IntegratorOptions::newton_coefficient), but never asks for less
    // than round-off can give.
    newton_tol_ = std::max(10.0 * std::numeric_limits<double>::epsilon() / o.rtol,
                           o.newton_coefficient);
  }

  // False if F(t0, z0) is not finite (or the budget is gone).
  bool Start(double t0, const Eigen::VectorXd& z0, double t_end) {
    t_ = t0;
    for (int i = 0; i < n_; ++i) y_[i] = z0[i];
    if (!Eval(t0, y_, f_)) return false;
    double h = o_.initial_step > 0.0 ? o_.initial_step : InitialStep(t0, t_end);
    if (o_.max_step > 0.0) h = std::min(h, o_.max_step);
    h = std::min(h, t_end - t0);
    h_abs_ = std::max(h, IntegratorOptions::MinStep(t0));
    D_[0] = y_;
    D_[1] = f_ * h_abs_;
    order_ = 1;
    if (!Jacobian(t0, y_)) return false;
    return true;
  }

  StepOutcome Step(double t_end) {
    const Coefficients& c = Coef();
    // The last step's change of step size and order, kept until now so that its dense output
    // could read D_ as accepted.
    if (rescale_pending_) {
      Rescale(order_, rescale_factor_);
      rescale_pending_ = false;
    }
    // 1e-12 max(1, |t|) at the current time (IntegratorOptions::MinStep): far above the ten units
    // in the last place of t_ (at most 10 |t_| 2⁻⁵² ≈ 2.2e-15 |t_|) that t + h needs to differ
    // from t, and, unlike a floor set by the horizon's end, the same for a time whatever the
    // horizon.
    const double min_step = IntegratorOptions::MinStep(t_);
    double h_abs = h_abs_;
    if (o_.max_step > 0.0 && h_abs > o_.max_step) {
      Rescale(order_, o_.max_step / h_abs);
      h_abs = o_.max_step;
      n_equal_steps_ = 0;
    } else if (h_abs < min_step) {
      Rescale(order_, min_step / h_abs);
      h_abs = min_step;
      n_equal_steps_ = 0;
    }
    int failures = 0;  // error-test failures in this step
    jacobian_current_ = false;  // an older Jacobian may be renewed (again after each failed attempt)
    for (;;) {
      // Never past t_end, and no sliver of a step left before it.
      double t_new = t_ + h_abs;
      if (t_new >= t_end || t_end - t_new < min_step) {
        t_new = t_end;
        const double h_to_end = t_end - t_;
        Rescale(order_, h_to_end / h_abs);
        h_abs = h_to_end;
        n_equal_steps_ = 0;
      }
      // h_abs, not t_new − t_ (ulps apart), so that steps of equal size share one factorization.
      const double h = h_abs;
      y_pred_ = D_[0];
      for (int j = 1; j <= order_; ++j) y_pred_ += D_[j];
      Scale(y_pred_);
      psi_.setZero();
      for (int j = 1; j <= order_; ++j) psi_ += c.gamma[j] * D_[j];
      psi_ /= c.alpha[order_];
      const double cc = h / c.alpha[order_];

      nonfinite_ = false;
      int iterations = 0;
      bool converged = false;
      for (;;) {
        if (!(inverse_c_ == cc)) Factor(cc);
        converged = Newton(t_new, cc, &iterations);
        if (converged || jacobian_current_ || over_budget_) break;
        // The Jacobian is old: renew it where the step predicts the solution, and retry.
        if (!Jacobian(t_new, y_pred_)) break;
      }
      if (over_budget_) return StepOutcome::kOverBudget;
      if (!converged) {
        ++nonlinear_failures_;
        if (h_abs <= min_step) return nonfinite_ ? StepOutcome::kNonFinite : StepOutcome::kUnderflow;
        const double h_next = std::max(0.5 * h_abs, min_step);
        // The loops' Jacobians change fast with the state (near the boundary layer of (21) the
        // e-column of the hysteresis row is ~1e9 and nearly cancels): a Jacobian taken at the
        // predictor of the failed, larger step is not good for the smaller one. Renewing it per
        // attempt instead of per step cut Example 1's convergence failures from 11 914 to 232.
        jacobian_current_ = false;
        Rescale(order_, h_next / h_abs);
        h_abs = h_next;
        n_equal_steps_ = 0;
        continue;
      }
      const double safety =
          0.9 * (2 * kNewtonMaxIterations + 1) / (2 * kNewtonMaxIterations + iterations);
      Scale(y_new_);
      const double error_norm = Norm(c.error_const[order_] * d_);
      if (error_norm > 1.0) {
        ++error_test_failures_;
        ++failures;
        if (failures >= o_.max_error_test_failures) return StepOutcome::kErrorFailures;
        if (h_abs <= min_step) return StepOutcome::kUnderflow;
        double factor = std::max(kMinFactor, safety * std::pow(error_norm, -1.0 / (order_ + 1)));
        const double h_next = std::max(factor * h_abs, min_step);
        if (failures == kFailuresToOrderOne) {
          // Restart at order 1 from y_n and a fresh f(t_n, y_n), as CVODE does after MXNEF1
          // failures. Rescaling the old differences to order 1 keeps their first difference,
          // which carries the curvature of the old, longer step: each later failure scales that
          // error only by the step ratio, so the estimate fell like h instead of h², and at a
          // kink with a tight rtol the step reached its minimum first (the hysteresis of (2) at
          // rtol 1e-10 failed at t = 1921.89 s of a 5000 s horizon). D_1 = h f(t_n, y_n) is exact,
          // and the linear rescaling of the failures after it keeps it so.
          order_ = 1;
          if (!Eval(t_, D_[0], f_)) {
            if (over_budget_) return StepOutcome::kOverBudget;
            return StepOutcome::kNonFinite;
          }
          D_[1] = h_next * f_;
          for (int j = 2; j < kMaxNdfOrder + 3; ++j) D_[j].setZero();
          inverse_c_ = std::numeric_limits<double>::quiet_NaN();
        } else {
          Rescale(order_, h_next / h_abs);
        }
        h_abs = h_next;
        n_equal_steps_ = 0;
        continue;
      }

      // Accepted. The differences of the new interpolant (∇^{k+1} y_{n+1} = d): D_{k+2} ← d −
      // D_{k+1}, D_{k+1} ← d, then D_j += D_{j+1} downward.
      ++steps_;
      ++n_equal_steps_;
      t_ = t_new;
      y_ = y_new_;
      h_abs_ = h_abs;
      D_[order_ + 2] = d_ - D_[order_ + 1];
      D_[order_ + 1] = d_;
      for (int i = order_; i >= 0; --i) D_[i] += D_[i + 1];
      D_[0] = y_;  // the accepted solution itself, not its sum of differences (ulps apart)
      // The dense output of this step: the interpolant through t_new, t_new − h, …, whose
      // differences are D_ itself until the next Step() (the rescaling below waits for it).
      dense_order_ = order_;
      dense_inv_h_ = 1.0 / h_abs;
      dense_t_ = t_new;

      if (n_equal_steps_ < order_ + 1) return StepOutcome::kAccepted;
      // Order and step selection: the order among k − 1, k, k + 1 whose error estimate allows
      // the largest step.
      const double inf = std::numeric_limits<double>::infinity();
      const double error_m = order_ > 1 ? Norm(c.error_const[order_ - 1] * D_[order_]) : inf;
      const double error_p =
          order_ < o_.max_order ? Norm(c.error_const[order_ + 1] * D_[order_ + 2]) : inf;
      const double errors[3] = {error_m, error_norm, error_p};
      int best = 0;
      double best_factor = -1.0;
      for (int m = 0; m < 3; ++m) {
        const double f = errors[m] == 0.0 ? inf : std::pow(errors[m], -1.0 / (order_ + m));
        if (f > best_factor) {
          best_factor = f;
          best = m;
        }
      }
      order_ += best - 1;
      const double factor = std::min(kMaxFactor, safety * best_factor);
      rescale_pending_ = true;  // Rescale(order_, factor) at the next Step()
      rescale_factor_ = factor;
      h_abs_ *= factor;
      n_equal_steps_ = 0;
      return StepOutcome::kAccepted;
    }
  }

  double t() const { return t_; }
  const Vec& y() const { return y_; }

  void At(double t, int k, double* out) const override {
    if (k == 0 && t == dense_t_) {
      for (int i = 0; i < n_; ++i) out[i] = y_[i];
      return;
    }
    Vec z, z_dot;
    Interpolate(t, z, z_dot);
    const Vec& r = k == 0 ? z : z_dot;
    for (int i = 0; i < n_; ++i) out[i] = r[i];
  }
  void AtWithRate(double t, double* z, double* z_dot) const override {
    Vec a, b;
    Interpolate(t, a, b);
    for (int i = 0; i < n_; ++i) {
      z[i] = t == dense_t_ ? y_[i] : a[i];
      z_dot[i] = b[i];
    }
  }
  // Always false: the observer then takes dz/dt at t_right from the interpolant (At(t, 1)), the
  // same polynomial its values inside the step come from. The NDF's interpolant does not
  // collocate F at t_right (unlike the BDF's), so mixing F there with the polynomial inside
  // would let a located maximum depend on how the output grid cuts the step.
  bool LastDerivative(double, double*) const override { return false; }

  void Stats(SimStats* s) const {
    s->rhs_evals = rhs_evals_;
    s->steps = steps_;
    s->jacobian_evals = jacobian_evals_;
    s->error_test_failures = error_test_failures_;
    s->nonlinear_failures = nonlinear_failures_;
  }
  bool over_budget() const { return over_budget_; }

 private:
  // The interpolant of the last accepted step and its derivative at t, in Newton's
  // backward-difference form: y(t) = Σ_j ∇^j y_{n+1} Π_{m<j} (t − t_{n+1} + m h)/((m + 1) h).
  void Interpolate(double t, Vec& z, Vec& z_dot) const {
    // 1/j as constants: the same values as the divisions, without their latency.
    static constexpr double kInverse[kMaxNdfOrder + 1] = {0.0, 1.0, 1.0 / 2, 1.0 / 3, 1.0 / 4, 1.0 / 5};
    z = D_[0];
    z_dot = Vec::Zero(n_);
    const double inv_h = dense_inv_h_;
    const double x0 = (t - dense_t_) * inv_h;  // (t − t_{n+1}) / h
    double p = 1.0, dp = 0.0;
    for (int j = 1; j <= dense_order_; ++j) {
      // x = (t − t_{n+1} + (j − 1) h) / (j h)
      const double inv_j = kInverse[j];
      const double x = (x0 + (j - 1)) * inv_j;
      dp = dp * x + p * inv_j * inv_h;
      p *= x;
      z += p * D_[j];
      z_dot += dp * D_[j];
    }
  }

  // x_i − x_i is 0 for a finite x_i and NaN for an infinite or NaN one, so the sum is 0 exactly
  // when every entry is finite: one test where Eigen's allFinite() tests entry by entry (a test
  // and a branch each, twice per right-hand side).
  static bool AllFinite(const Vec& x) { return (x - x).sum() == 0.0; }

  // F(t, y) into f; false if the budget is used up or F is not finite.
  bool Eval(double t, const Vec& y, Vec& f) {
    if (++rhs_evals_ > o_.max_rhs_evals) {
      over_budget_ = true;
      return false;
    }
    if (!AllFinite(y)) {
      nonfinite_ = true;
      return false;
    }
    system_.Rhs(t, y.data(), f.data());
    if (!AllFinite(f)) {
      nonfinite_ = true;
      return false;
    }
    return true;
  }

  // ∂F/∂z at (t, y): the system's own (exact) Jacobian, else forward difference quotients.
  bool Jacobian(double t, const Vec& y) {
    ++jacobian_evals_;
    jacobian_current_ = true;
    inverse_c_ = std::numeric_limits<double>::quiet_NaN();  // refactor with the new J
    if (system_.Jacobian(t, y.data(), jac_buffer_.data())) {
      for (int i = 0; i < n_; ++i) {
        for (int j = 0; j < n_; ++j) J_(i, j) = jac_buffer_[static_cast<std::size_t>(i * n_ + j)];
      }
      return J_.allFinite();
    }
    if (!Eval(t, y, f_)) return false;
    const double sqrt_eps = std::sqrt(std::numeric_limits<double>::epsilon());
    for (int j = 0; j < n_; ++j) {
      work_ = y;
      const double delta = sqrt_eps * std::max(std::abs(y[j]), o_.atol / o_.rtol);
      work_[j] += delta;
      const double step = work_[j] - y[j];  // the increment actually represented
      if (!Eval(t, work_, dy_)) return false;
      J_.col(j) = (dy_ - f_) / step;
    }
    return true;
  }

  // inverse_ ← A⁻¹ by Gauss–Jordan elimination with partial pivoting (NaN if A is singular, which
  // the Newton iteration then reports as a failure). Each Newton iteration is then one product
  // with inverse_: on a 3×3 system the triangular solves' divisions were the corrector's largest
  // cost. The converged d does not depend on how the correction is solved, only how fast it
  // contracts: the residual is always F's own. Eigen's own PartialPivLU::inverse() solves for the
  // identity through its general blocked triangular solver, which on a 3×3 system cost most of
  // the gain (Example 2: 3% faster against 8% with this, measured 2026-12-18); its fixed-size
  // inverse() for 3×3 and 4×4 is by cofactors, without pivoting.
  void Invert(Mat a) {
    const int n = N == Eigen::Dynamic ? n_ : N;  // a constant for the fixed sizes: loops unrolled
    inverse_.setIdentity(n, n);
    for (int k = 0; k < n; ++k) {
      int p = k;
      for (int i = k + 1; i < n; ++i) {
        if (std::abs(a(i, k)) > std::abs(a(p, k))) p = i;
      }
      if (a(p, k) == 0.0) {  // singular (a NaN pivot propagates by itself)
        inverse_.setConstant(std::numeric_limits<double>::quiet_NaN());
        return;
      }
      if (p != k) {
        a.row(k).swap(a.row(p));
        inverse_.row(k).swap(inverse_.row(p));
      }
      const double r = 1.0 / a(k, k);
      a.row(k) *= r;
      inverse_.row(k) *= r;
      for (int i = 0; i < n; ++i) {
        const double f = a(i, k);
        if (i == k || f == 0.0) continue;
        a.row(i) -= f * a.row(k);
        inverse_.row(i) -= f * inverse_.row(k);
      }
    }
  }

  void Factor(double cc) {
    Invert(Mat::Identity(n_, n_) - cc * J_);
    inverse_c_ = cc;
    have_rate_ = false;  // the contraction rate belongs to the factorization
  }

  // The corrector (Shampine & Reichelt): solve c F(t_new, y) − ψ − d = 0, d = y − y⁰, by modified
  // Newton with the inverted I − c J. The iteration has converged when the estimated remaining
  // correction ρ/(1 − ρ) ‖Δy‖ is below newton_tol_ in the error norm, ρ the contraction rate:
  // observed from the second iteration on, and carried over from the last steps solved with the
  // same factorization, so that a step whose predictor is already good takes one iteration
  // (ode15s's rule). It has failed when ρ > 0.9 or after kNewtonMaxIterations.
  bool Newton(double t_new, double cc, int* iterations) {
    y_new_ = y_pred_;
    d_.setZero();
    double dy_norm_old = -1.0;
    for (int k = 0; k < kNewtonMaxIterations; ++k) {
      *iterations = k + 1;
      if (!Eval(t_new, y_new_, f_)) return false;
      work_ = cc * f_ - psi_ - d_;
      dy_.noalias() = inverse_ * work_;
      const double dy_norm = Norm(dy_);
      if (!std::isfinite(dy_norm)) return false;
      y_new_ += dy_;
      d_ += dy_;
      if (dy_norm == 0.0) return true;
      if (dy_norm_old >= 0.0) {
        rate_ = have_rate_ ? std::max(0.9 * rate_, dy_norm / dy_norm_old) : dy_norm / dy_norm_old;
        have_rate_ = true;
        if (rate_ > 0.9) return false;  // diverging or too slow
      }
      if (have_rate_ && rate_ * dy_norm < newton_tol_ * (1.0 - rate_)) return true;  // ρ ≤ 0.9
      dy_norm_old = dy_norm;
    }
    return false;
  }

  // The weights of the error norm, 1 / (rtol |y_i| + atol), kept as reciprocals: Norm is called
  // at every Newton iteration, and a product is several times cheaper than a division.
  void Scale(const Vec& y) { inv_scale_ = (o_.rtol * y.array().abs() + o_.atol).inverse().matrix(); }
  // Weighted RMS norm with the weights of the last Scale().
  double Norm(const Vec& x) const {
    return std::sqrt((x.array() * inv_scale_.array()).square().sum() * inv_n_);
  }

  // D_0..D_k ← (R(k, ρ) U)ᵀ D_0..D_k: the differences of the same interpolant on spacing ρ h.
  void Rescale(int order, double factor) {
    switch (order) {
      case 1: RescaleOrder<1>(factor); break;
      case 2: RescaleOrder<2>(factor); break;
      case 3: RescaleOrder<3>(factor); break;
      case 4: RescaleOrder<4>(factor); break;
      default: RescaleOrder<kMaxNdfOrder>(factor); break;
    }
    inverse_c_ = std::numeric_limits<double>::quiet_NaN();
  }
  // The same for order K known at compile time: the rescaling follows every change of step, and
  // with its loops unrolled it costs about 30% less (docs/performance.md). The sums are taken in
  // the same order as with a run-time order, so the result is the same to the bit.
  template <int K>
  void RescaleOrder(double factor) {
    double R[kMaxNdfOrder + 1][kMaxNdfOrder + 1];
    ComputeR<K>(factor, R);
    std::array<Vec, K + 1> old;
    for (int j = 0; j <= K; ++j) old[static_cast<std::size_t>(j)] = D_[j];
    for (int i = 0; i <= K; ++i) {
      D_[i].setZero();
      for (int j = 0; j <= K; ++j) {
        // (R U)[j][i]. U[m][i] = 0 for m > i (one of its factors m − 1 − i vanishes), so those
        // terms add exact zeros and are left out.
        double ru = 0.0;
        for (int m = 0; m <= i; ++m) ru += R[j][m] * kU[m][i];
        D_[i] += ru * old[static_cast<std::size_t>(j)];
      }
    }
  }

  // Hairer, Nørsett & Wanner's starting step (as SciPy's select_initial_step, order 1).
  double InitialStep(double t0, double t_end) {
    Scale(y_);
    const double d0 = Norm(y_), d1 = Norm(f_);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = std::min(h0, t_end - t0);
    work_ = y_ + h0 * f_;
    if (!Eval(t0 + h0, work_, dy_)) return std::max(h0 * 1e-3, IntegratorOptions::MinStep(t0));
    const double d2 = Norm(dy_ - f_) / h0;
    const double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? std::max(1e-6, h0 * 1e-3)
                                                   : std::sqrt(0.01 / std::max(d1, d2));
    return std::min(100.0 * h0, h1);
  }

  const OdeSystem& system_;
  const int n_;
  const IntegratorOptions& o_;
  double t_ = 0.0, h_abs_ = 0.0, newton_tol_ = 1e-3;
  int order_ = 1, n_equal_steps_ = 0;
  std::array<Vec, kMaxNdfOrder + 3> D_;
  Vec y_, y_pred_, y_new_, d_, dy_, f_, psi_, inv_scale_, work_;
  const double inv_n_ = 1.0 / n_;
  Mat J_;
  Mat inverse_;  // (I − c J)⁻¹ for c = inverse_c_
  double inverse_c_ = std::numeric_limits<double>::quiet_NaN();  // the c that inverse_ inverts I − c J for
  double rate_ = 1.0;       // Newton's contraction rate with the current factorization
  bool have_rate_ = false;
  bool jacobian_current_ = false;  // J_ was computed for this step (no older J to retry with)
  std::vector<double> jac_buffer_;  // row-major, for OdeSystem::Jacobian
  // The dense output of the last accepted step: D_[0..dense_order_] (until the next Step()).
  int dense_order_ = 0;
  bool rescale_pending_ = false;
  double rescale_factor_ = 1.0;
  double dense_inv_h_ = 0.0, dense_t_ = std::numeric_limits<double>::quiet_NaN();
  bool nonfinite_ = false, over_budget_ = false;
  long rhs_evals_ = 0, steps_ = 0, jacobian_evals_ = 0, error_test_failures_ = 0,
       nonlinear_failures_ = 0;
};

std::string Where(double t) { return " at t = " + std::to_string(t); }

template <int N>
IntegrationResult Run(const OdeSystem& system, const Eigen::VectorXd& z0, double t0,
                      double t_end, const IntegratorOptions& options, StepObserver& observer) {
  IntegrationResult result;
  result.status.t_reached = t0;
  Ndf<N> ndf(system, options);
  const auto budget_message = [&](double t) {
    return "work budget max_rhs_evals = " + std::to_string(options.max_rhs_evals) + " used up" +
           Where(t);
  };
  if (!ndf.Start(t0, z0, t_end)) {
    if (ndf.over_budget()) {
      result.status.code = SimStatusCode::kMaxStepsExceeded;
      result.status.message = budget_message(t0);
    } else {
      result.status.code = SimStatusCode::kNonFiniteState;
      result.status.message = "right-hand side or its Jacobian not finite at the initial state";
    }
    ndf.Stats(&result.stats);
    return result;
  }
  observer.OnStart(t0, ndf.y().data());
  double t_left = t0;
  for (long steps = 0;; ++steps) {
    if (steps >= options.max_steps) {
      result.status.code = SimStatusCode::kMaxStepsExceeded;
      result.status.message =
          "step budget max_steps = " + std::to_string(options.max_steps) + " used up" + Where(t_left);
      break;
    }
    const StepOutcome outcome = ndf.Step(t_end);
    if (outcome == StepOutcome::kAccepted) {
      observer.OnStep(t_left, ndf.t(), ndf.y().data(), ndf);
      t_left = ndf.t();
      result.status.t_reached = t_left;
      if (t_left >= t_end) break;
      continue;
    }
    switch (outcome) {
      case StepOutcome::kOverBudget:
        result.status.code = SimStatusCode::kMaxStepsExceeded;
        result.status.message = budget_message(t_left);
        break;
      case StepOutcome::kNonFinite:
        result.status.code = SimStatusCode::kNonFiniteState;
        result.status.message = "state or right-hand side not finite near t = " + std::to_string(t_left) +
                                " with the step at its minimum";
        break;
      case StepOutcome::kErrorFailures:
        result.status.code = SimStatusCode::kStepSizeUnderflow;
        result.status.message = "error test failed " +
                                std::to_string(options.max_error_test_failures) +
                                " times in one step" + Where(t_left);
        break;
      default:
        result.status.code = SimStatusCode::kStepSizeUnderflow;
        result.status.message = "step size underflow" + Where(t_left) +
                                ": the step failed at its minimum";
        break;
    }
    break;
  }
  ndf.Stats(&result.stats);
  return result;
}

}  // namespace

IntegrationResult IntegrateNdf(const OdeSystem& system, const Eigen::VectorXd& z0, double t0,
                               double t_end, const IntegratorOptions& options,
                               StepObserver& observer) {
  // Fixed sizes for every state the closed loops have (kMaxOrder + 2 = 10); a dynamic size
  // beyond, with the same algorithm. The sanitizer builds set TRACKBOUND_NDF_FIXED_MAX = 4: the
  // same template then runs fixed at 1..4 and dynamic above, and they compile in half the time.
#ifndef TRACKBOUND_NDF_FIXED_MAX
#define TRACKBOUND_NDF_FIXED_MAX 10
#endif
  static_assert(TRACKBOUND_NDF_FIXED_MAX == 4 || TRACKBOUND_NDF_FIXED_MAX == 10, "4 or 10");
  switch (system.size()) {
    case 1: return Run<1>(system, z0, t0, t_end, options, observer);
    case 2: return Run<2>(system, z0, t0, t_end, options, observer);
    case 3: return Run<3>(system, z0, t0, t_end, options, observer);
    case 4: return Run<4>(system, z0, t0, t_end, options, observer);
#if TRACKBOUND_NDF_FIXED_MAX >= 10
    case 5: return Run<5>(system, z0, t0, t_end, options, observer);
    case 6: return Run<6>(system, z0, t0, t_end, options, observer);
    case 7: return Run<7>(system, z0, t0, t_end, options, observer);
    case 8: return Run<8>(system, z0, t0, t_end, options, observer);
    case 9: return Run<9>(system, z0, t0, t_end, options, observer);
    case 10: return Run<10>(system, z0, t0, t_end, options, observer);
#endif
    default: return Run<Eigen::Dynamic>(system, z0, t0, t_end, options, observer);
  }
}

}  // namespace trackbound
