#pragma once
// Expressions of the state x1..xn, the time t and named constants, as a study file writes a
// regressor, a reference or a disturbance (docs/study-files.md, "Expressions"). Parsed once,
// checked (unknown symbols, arity, division by a constant zero), folded where constant, and
// compiled to a postfix program that is evaluated on any scalar of the core — double, Dual,
// DualN<N, S>, Taylor<K> — with no string work and no allocation per evaluation. Derivatives are
// therefore exact: the same program run on dual numbers or Taylor series.
//
// Numeric core: no I/O.

#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/dual.hpp"
#include "core/validate.hpp"

namespace trackbound {

// A syntax or meaning error at a column (1-based, in characters of the expression's text).
class ExpressionError : public InvalidInput {
 public:
  ExpressionError(int column, const std::string& reason);
  int column() const { return column_; }
  const std::string& reason() const { return reason_; }

 private:
  int column_;
  std::string reason_;
};

// What an expression may name.
struct ExpressionSymbols {
  int states = 0;                      // x1 .. x<states>
  bool time = true;                    // t
  std::vector<std::string> constants;  // named constants, in the order their values are passed
};

// Limits on every expression a study file can hold.
inline constexpr std::size_t kMaxExpressionLength = 4096;  // characters
inline constexpr int kMaxExpressionStack = 32;             // operands pending at once (nesting)
inline constexpr int kMaxExpressionNodes = 2048;

// True if text is "( ... )" with the first '(' closing at the last character.
bool EnclosedInParentheses(std::string_view text);

// True for the names of the functions an expression may call (sin, cos, ..., max).
bool IsExpressionFunction(std::string_view name);

class Expression {
 public:
  // The constant 0.
  Expression();
  // Throws ExpressionError naming the column and what is wrong.
  static Expression Parse(std::string_view text, const ExpressionSymbols& symbols);

  const std::string& text() const { return text_; }  // as written
  // As understood: every operation explicit and parenthesized, numbers in shortest round-trip
  // form, constants folded (e.g. "2.5*sin(t) + -x1" reads "((2.5 * sin(t)) + (-x1))").
  std::string Canonical() const;
  bool DependsOnState() const { return uses_state_; }
  bool DependsOnTime() const { return uses_time_; }
  bool DependsOnConstants() const { return uses_constants_; }
  bool IsConstant() const { return !uses_state_ && !uses_time_ && !uses_constants_; }

  // The value at state x (x[0] is x1), time t, with the named constants' values in the order of
  // ExpressionSymbols::constants. T: double or any of the core's derivative-carrying scalars.
  template <class T>
  T Evaluate(const T* x, const T& t, const double* constants) const;

  // The program, for tests and the fuzz target.
  enum class Op : std::uint8_t {
    kConst, kState, kTime, kConstant,                 // leaves
    kNeg, kAdd, kSub, kMul, kDiv, kPow, kPowInt,      // arithmetic (kPowInt: integer exponent)
    kSin, kCos, kTan, kExp, kLog, kSqrt, kAbs, kTanh, kSigmoid, kSign,  // one argument
    kMin, kMax,                                       // two arguments
  };
  struct Instruction {
    Op op = Op::kConst;
    int index = 0;       // kState: 0-based state; kConstant: its position; kPowInt: exponent
    double value = 0.0;  // kConst
  };
  const std::vector<Instruction>& program() const { return program_; }

 private:
  std::vector<Instruction> program_;
  std::vector<std::string> constant_names_;
  std::string text_;
  bool uses_state_ = false, uses_time_ = false, uses_constants_ = false;
};

// The scalar functions the programs need, for double and the dual numbers alike. sign and the
// branches of abs, min and max have derivative 0 and the chosen branch's derivative. A scalar
// with its own overloads in namespace trackbound (Interval, core/taylor.hpp) is found by ADL.
namespace expression_ops {
using std::abs, std::exp, std::log, std::sqrt, std::tan;
// sin, cos and tanh as the built-in regressors evaluate them (Sin, Cos: core/trig.hpp; Tanh:
// core/dual.hpp), so that a regressor written as an expression gives the built-in one's bits.
template <class T>
T sin_of(const T& a) {
  return Sin(a);
}
template <class T>
T cos_of(const T& a) {
  return Cos(a);
}
inline double tan_of(double a) { return std::tan(a); }
template <class T>
T tan_of(const T& a) {
  return Sin(a) / Cos(a);
}
template <class T>
T pow_of(const T& a, const T& b) {
  if constexpr (std::is_same_v<T, double>) {
    return std::pow(a, b);
  } else {
    using std::exp, std::log;
    return exp(b * log(a));
  }
}
template <class T>
T pow_int(const T& a, int p) {
  // Repeated squaring: exact for the small integer powers plants use (x^2, x^3), and defined at
  // a = 0 and a < 0, where exp(p log a) is not.
  if (p == 0) return T(1.0);
  const bool negative = p < 0;
  unsigned n = static_cast<unsigned>(negative ? -static_cast<long>(p) : p);
  T result(1.0), base = a;
  bool first = true;
  while (n > 0) {
    if (n & 1u) {
      result = first ? base : result * base;
      first = false;
    }
    n >>= 1u;
    if (n > 0) base = base * base;
  }
  return negative ? T(1.0) / result : result;
}
template <class T>
T sign_of(const T& a) {
  const double v = Value(a);
  return T(v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0));
}
template <class T>
T min_of(const T& a, const T& b) {
  return Value(b) < Value(a) ? b : a;
}
template <class T>
T max_of(const T& a, const T& b) {
  return Value(b) > Value(a) ? b : a;
}
template <class T>
T tanh_of(const T& a) {
  return Tanh(a);
}
template <class T>
T sigmoid_of(const T& a) {
  return Tanh(a * 0.5);  // (1 − e^{−a}) / (1 + e^{−a}), overflow-free, as in (37)
}
}  // namespace expression_ops

template <class T>
T Expression::Evaluate(const T* x, const T& t, const double* constants) const {
  using namespace expression_ops;
  T stack[kMaxExpressionStack];
  int top = 0;  // number of operands on the stack; Parse guarantees it stays within bounds
  for (const Instruction& in : program_) {
    switch (in.op) {
      case Op::kConst: stack[top++] = T(in.value); break;
      case Op::kState: stack[top++] = x[in.index]; break;
      case Op::kTime: stack[top++] = t; break;
      case Op::kConstant: stack[top++] = T(constants[in.index]); break;
      case Op::kNeg: stack[top - 1] = -stack[top - 1]; break;
      case Op::kAdd: --top; stack[top - 1] = stack[top - 1] + stack[top]; break;
      case Op::kSub: --top; stack[top - 1] = stack[top - 1] - stack[top]; break;
      case Op::kMul: --top; stack[top - 1] = stack[top - 1] * stack[top]; break;
      case Op::kDiv: --top; stack[top - 1] = stack[top - 1] / stack[top]; break;
      case Op::kPow: --top; stack[top - 1] = pow_of(stack[top - 1], stack[top]); break;
      case Op::kPowInt: stack[top - 1] = pow_int(stack[top - 1], in.index); break;
      case Op::kSin: stack[top - 1] = sin_of(stack[top - 1]); break;
      case Op::kCos: stack[top - 1] = cos_of(stack[top - 1]); break;
      case Op::kTan: stack[top - 1] = tan_of(stack[top - 1]); break;
      case Op::kExp: stack[top - 1] = exp(stack[top - 1]); break;
      case Op::kLog: stack[top - 1] = log(stack[top - 1]); break;
      case Op::kSqrt: stack[top - 1] = sqrt(stack[top - 1]); break;
      case Op::kAbs: stack[top - 1] = abs(stack[top - 1]); break;
      case Op::kTanh: stack[top - 1] = tanh_of(stack[top - 1]); break;
      case Op::kSigmoid: stack[top - 1] = sigmoid_of(stack[top - 1]); break;
      case Op::kSign: stack[top - 1] = sign_of(stack[top - 1]); break;
      case Op::kMin: --top; stack[top - 1] = min_of(stack[top - 1], stack[top]); break;
      case Op::kMax: --top; stack[top - 1] = max_of(stack[top - 1], stack[top]); break;
    }
  }
  return stack[0];
}

}  // namespace trackbound
