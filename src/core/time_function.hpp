#pragma once
// A function of t written as an expression: a reference x_d(t) or a disturbance d(t) of (1)
// (docs/study-files.md, "Expressions"; docs/theory.md, "Functions of t written as expressions").
//   - Its derivatives are exact: the expression's program run on Taylor series in t
//     (core/taylor.hpp), so x_d', ..., x_d^{(n+1)} enter the error dynamics (13) and the checks
//     without differences.
//   - Its certified sup over [0, horizon], which enters the certified d0 of (18), is an upper
//     bound computed by branch and bound on interval enclosures: never below the true sup, and at
//     most kSupRelativeTolerance above the largest value found.
//
// Numeric core: no I/O.

#include <string>

#include "core/expression.hpp"

namespace trackbound {

// Where branch and bound stops: a piece is settled once its enclosure is within this fraction of
// the largest value seen (or of the absolute floor kSupAbsoluteTolerance).
inline constexpr double kSupRelativeTolerance = 1e-3;
inline constexpr double kSupAbsoluteTolerance = 1e-12;
// Work bound of one CertifiedSup: at most kSupMaxEnclosures enclosures, and at most
// kSupWorkBudget instructions × coefficients² over all of them (at least kSupMinEnclosures), so
// that a long expression cannot take minutes. Where the budget ends the bound stays certified,
// only looser.
inline constexpr int kSupMaxEnclosures = 200000;
inline constexpr int kSupMinEnclosures = 200;
inline constexpr double kSupWorkBudget = 2e7;
inline constexpr int kMaxTimeDerivative = 9;  // x_d^{(n+1)}, n ≤ 8

class TimeFunction {
 public:
  // The expression may use t (and no state). smooth: a reference, which Assumption 1 wants
  // n + 1 times differentiable, so abs, sign, min and max are refused (InvalidInput naming them).
  TimeFunction(Expression expression, bool smooth);

  const Expression& expression() const { return expression_; }
  bool smooth() const { return smooth_; }

  // constants: the values of the named constants the expression uses (Plant::constants), or
  // null when it uses none.
  double operator()(double t, const double* constants = nullptr) const;  // f(t)
  // f'(t) (0 at the jumps of sign, on its branches elsewhere)
  double Rate(double t, const double* constants = nullptr) const;
  // out[k] = f^{(k)}(t) for k = 0..order, order ≤ kMaxTimeDerivative.
  void Derivatives(double t, int order, double* out, const double* constants = nullptr) const;

  // A certified upper bound on sup_{0 ≤ t ≤ horizon} |f^{(k)}(t)| (k = 0 for a function that is
  // not smooth). +inf if the function is not finite somewhere there.
  double CertifiedSup(int k, double horizon, const double* constants = nullptr) const;

 private:
  Expression expression_;
  bool smooth_;
};

}  // namespace trackbound
