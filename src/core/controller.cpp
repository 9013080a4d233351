#include "core/controller.hpp"

#include <sstream>

#include "core/validate.hpp"

namespace trackbound {

void ControllerParams::Validate(int order, int num_regressors, bool enforce_assumptions) const {
  if (!(sigma1 > 0.0)) ThrowViolation("controller.sigma1", sigma1, "sigma1 > 0");
  if (!(sigma2 > sigma1)) {
    ThrowViolation("controller.sigma2", sigma2,
                   "sigma2 > sigma1 = " + FormatValue(sigma1) + " (Theorem 1)");
  }
  if (!std::isfinite(sigma2)) ThrowViolation("controller.sigma2", sigma2, "finite");
  if (!(gamma > 0.0) || !std::isfinite(gamma)) ThrowViolation("controller.gamma", gamma, "gamma > 0");
  if (!(l > 0.0) || !std::isfinite(l)) ThrowViolation("controller.l", l, "l > 0");
  if (!(h > 0.0) || !std::isfinite(h)) ThrowViolation("controller.h", h, "h > 0");
  if (!std::isfinite(theta_hat0) || (enforce_assumptions && !(theta_hat0 >= 0.0))) {
    ThrowViolation("controller.theta_hat0", theta_hat0, "theta_hat0 >= 0 (Theorem 1)");
  }
  if (k.size() != order) {
    ThrowViolation("controller.k (length)", k.size(), "one gain per state, n = " + std::to_string(order));
  }
  if (Q.rows() != order || Q.cols() != order) {
    ThrowViolation("controller.Q (rows)", Q.rows(), "Q is n x n, n = " + std::to_string(order));
  }
  if (!Q.isApprox(Q.transpose(), 1e-12)) ThrowViolation("controller.Q", "(matrix)", "Q = Q^T");
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eq(Q);
  if (!(eq.eigenvalues().minCoeff() > 0.0)) {
    ThrowViolation("controller.Q (smallest eigenvalue)", eq.eigenvalues().minCoeff(), "Q > 0");
  }
  if (static_cast<int>(h_i.size()) != num_regressors) {
    ThrowViolation("controller.h_i (length)", h_i.size(),
                   "one h_i per regressor, r = " + std::to_string(num_regressors));
  }
  for (std::size_t i = 0; i < h_i.size(); ++i) {
    if (!(h_i[i] > 0.0)) ThrowViolation("controller.h_i[" + std::to_string(i) + "]", h_i[i], "h_i > 0");
  }
}

Eigen::MatrixXd CompanionA(int n) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i + 1 < n; ++i) A(i, i + 1) = 1.0;
  return A;
}

Eigen::VectorXd CompanionB(int n) {
  Eigen::VectorXd B = Eigen::VectorXd::Zero(n);
  B(n - 1) = 1.0;
  return B;
}

Eigen::MatrixXd SolveLyapunov(const Eigen::MatrixXd& M, const Eigen::MatrixXd& Q) {
  const int n = static_cast<int>(M.rows());
  Eigen::EigenSolver<Eigen::MatrixXd> es(M, /*computeEigenvectors=*/false);
  const double max_real = es.eigenvalues().real().maxCoeff();
  if (!(max_real < 0.0)) {
    std::ostringstream os;
    os << "A + sigma1*I + B*k has an eigenvalue with real part " << max_real
       << " >= 0. Violated constraint: A + sigma1*I + B*k Hurwitz (15); choose k so that every "
          "eigenvalue has real part < 0";
    throw InvalidInput(os.str());
  }
  // vec(Mᵀ P + P M) = (I ⊗ Mᵀ + Mᵀ ⊗ I) vec(P) for column-major vec.
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n * n, n * n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      K.block(i * n, j * n, n, n) += I(i, j) * M.transpose();
      K.block(i * n, j * n, n, n) += M.transpose()(i, j) * I;
    }
  }
  const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(Q.data(), n * n);
  const Eigen::VectorXd p = K.fullPivLu().solve(-q);
  Eigen::MatrixXd P = Eigen::Map<const Eigen::MatrixXd>(p.data(), n, n);
  P = 0.5 * (P + P.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ep(P);
  if (!(ep.eigenvalues().minCoeff() > 0.0)) {
    ThrowViolation("P (smallest eigenvalue)", ep.eigenvalues().minCoeff(),
                   "P = P^T > 0 solving (15)");
  }
  return P;
}

Controller::Controller(const ControllerParams& params, int order)
    : params_(params), log_l_(std::log(params.l)) {
  const Eigen::MatrixXd M = CompanionA(order) +
                            params.sigma1 * Eigen::MatrixXd::Identity(order, order) +
                            CompanionB(order) * params.k;
  P_ = SolveLyapunov(M, params.Q);  // (15)
  PB_ = P_ * CompanionB(order);
  lambda_min_P_ = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(P_).eigenvalues().minCoeff();
}

}  // namespace trackbound
