#pragma once
// Plant (1) in companion form:  x^{(n)} + Σ_i a_i Y_i(X, t) = b u + d(t),  X = [x, ẋ, …, x^{(n-1)}].
//
// Sign convention (docs/theory.md §1): the a_i enter (1) with a plus sign on the left, so a plant written
// ẋ = a σ(x) + b u has a_1 = −a with Y_1 = σ(x).

#include <memory>
#include <string>
#include <vector>

#include "core/dual.hpp"
#include "core/expression.hpp"
#include "core/reference.hpp"

namespace trackbound {

// The documented set of regressors Y_i(X, t). Indices i, j are 0-based positions in X.
enum class RegressorKind {
  kSigmoid,        // (1 − e^{−x_i}) / (1 + e^{−x_i}) = tanh(x_i / 2)          (37), (39)
  kQuadraticSine,  // (x_j² + 2 x_i) sin(x_j)                                   (39)
  kStateSinTime,   // gain · x_i · sin(ω t)                                     (39): 0.5 x sin 3t
  kState,          // x_i
  kPower,          // x_i^p, integer p ≥ 1
  kAbsTimes,       // |x_i| x_j   (quadratic damping)
  kSine,           // sin(x_i)
  kExpression,     // any expression of x1..xn and t (core/expression.hpp), as the study wrote it
};

struct Regressor {
  RegressorKind kind = RegressorKind::kState;
  int i = 0;           // state index
  int j = 0;           // second state index (kQuadraticSine, kAbsTimes)
  int power = 1;       // p (kPower)
  double gain = 1.0;   // kStateSinTime
  double omega = 0.0;  // kStateSinTime, rad/s
  // kExpression: parsed once, shared by every copy of the plant (immutable).
  std::shared_ptr<const Expression> expression;

  // Y(X, t). T is double or Dual (for dv/dt along the flow).
  // constants: the plant's named constants (Plant::constants), for kExpression.
  template <class T>
  T Evaluate(const T* X, const T& t, const double* constants = nullptr) const {
    using std::abs, std::pow;
    switch (kind) {
      case RegressorKind::kSigmoid:
        // Overflow-free form of (1 − e^{−x})/(1 + e^{−x}); Tanh, Sin: core/dual.hpp, core/trig.hpp.
        return Tanh(X[i] * 0.5);
      case RegressorKind::kQuadraticSine:
        return (X[j] * X[j] + 2.0 * X[i]) * Sin(X[j]);
      case RegressorKind::kStateSinTime:
        return gain * X[i] * Sin(omega * t);
      case RegressorKind::kState:
        return X[i];
      case RegressorKind::kPower:
        return pow(X[i], power);
      case RegressorKind::kAbsTimes:
        return abs(X[i]) * X[j];
      case RegressorKind::kSine:
        return Sin(X[i]);
      case RegressorKind::kExpression:
        return expression->Evaluate(X, t, constants);
    }
    return T(0.0);
  }

  std::string Describe() const;  // e.g. "sigmoid(x1)"
};

struct Plant {
  std::string name;                 // for reports
  int order = 1;                    // n ≥ 1
  std::vector<double> a;            // a_i, unknown plant parameters, sign convention above
  std::vector<Regressor> regressors;  // Y_i, same length as a
  double b = 1.0;                   // control gain, unknown; sign fixed by Assumption 2
  Disturbance disturbance;          // d(t)
  // Named constants of the regressor expressions ([constants] of a study), values in the order of
  // the names; each may be an uncertain parameter.
  std::vector<std::string> constant_names;
  std::vector<double> constants;

  // Throws std::invalid_argument naming the field, value and violated constraint.
  void Validate() const;

  // (1) solved for x^{(n)}: −Σ a_i Y_i + b u + d(t), with Y the regressor values at (X, t).
  double HighestDerivative(double t, double u, const double* Y) const {
    double acc = b * u + disturbance(t, constants.data());
    for (std::size_t k = 0; k < a.size(); ++k) acc -= a[k] * Y[k];
    return acc;
  }
};

}  // namespace trackbound
