// Expressions: values against the same formula in C++, exact derivatives on dual numbers,
// precedence, folding, and every refusal with its column.

#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "core/expression.hpp"
#include "core/plant.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
ExpressionSymbols Symbols(int states, std::vector<std::string> constants = {}) {
  ExpressionSymbols s;
  s.states = states;
  s.constants = std::move(constants);
  return s;
}
double Eval(const std::string& text, std::vector<double> x = {}, double t = 0.0,
            std::vector<double> c = {}, std::vector<std::string> names = {}) {
  const Expression e = Expression::Parse(text, Symbols(static_cast<int>(x.size()), names));
  return e.Evaluate<double>(x.data(), t, c.data());
}
// The column an expression is refused at, and the reason.
std::pair<int, std::string> Refusal(const std::string& text, int states = 2) {
  try {
    Expression::Parse(text, Symbols(states, {"w"}));
  } catch (const ExpressionError& e) {
    return {e.column(), e.reason()};
  }
  return {0, "accepted"};
}
}  // namespace

TEST_CASE("Expressions: values of the usual functions", "[expression]") {
  const double x1 = 0.7, x2 = -1.3, t = 2.1;
  const std::vector<double> x{x1, x2};
  CHECK(Eval("2.5*sin(t) + 0.5*sin(3.1*t)", x, t) == 2.5 * std::sin(t) + 0.5 * std::sin(3.1 * t));
  CHECK(Eval("x1*x2 - abs(x2)*x2", x, t) == x1 * x2 - std::abs(x2) * x2);
  CHECK(Eval("cos(x1) + tan(x1) + exp(x2) + log(x1) + sqrt(x1) + tanh(x2)", x, t) ==
        Approx(std::cos(x1) + std::tan(x1) + std::exp(x2) + std::log(x1) + std::sqrt(x1) + std::tanh(x2))
            .epsilon(1e-15));
  CHECK(Eval("sigmoid(x2)", x, t) == Approx((1 - std::exp(-x2)) / (1 + std::exp(-x2))).epsilon(1e-15));
  CHECK(Eval("pow(x1, 2.5) + min(x1, x2) + max(x1, x2) + sign(x2) + sign(0*x1)", x, t) ==
        Approx(std::pow(x1, 2.5) + x2 + x1 - 1.0 + 0.0).epsilon(1e-15));
  CHECK(Eval("pi") == Approx(3.141592653589793).epsilon(1e-16));
  CHECK(Eval("1.5e-3 + .5 + 2E2") == 1.5e-3 + 0.5 + 2e2);
}

TEST_CASE("Expressions: precedence and associativity", "[expression]") {
  CHECK(Eval("-2^2") == -4.0);      // −(2²)
  CHECK(Eval("2^3^2") == 512.0);    // 2^(3^2)
  CHECK(Eval("8/4/2") == 1.0);      // (8/4)/2
  CHECK(Eval("10-4-3") == 3.0);     // (10−4)−3
  CHECK(Eval("2*3+4*5") == 26.0);
  CHECK(Eval("2*(3+4)*5") == 70.0);
  CHECK(Eval("2^-1") == 0.5);
  CHECK(Eval("--3") == 3.0);
  CHECK(Eval("+x1", {4.0}) == 4.0);
  // An integer power of a negative base is defined (repeated products), as in mathematics.
  CHECK(Eval("x1^3", {-2.0}) == -8.0);
  CHECK(Eval("x1^-2", {-2.0}) == 0.25);
}

TEST_CASE("Expressions: named constants and folding", "[expression]") {
  CHECK(Eval("a*x1 + b", {2.0}, 0.0, {3.0, 1.0}, {"a", "b"}) == 7.0);
  const Expression e = Expression::Parse("2*3*x1 + sin(0)", Symbols(1));
  CHECK(e.Canonical() == "((6 * x1) + 0)");
  CHECK(e.DependsOnState());
  CHECK(!e.DependsOnTime());
  CHECK(Expression::Parse("w*t", Symbols(0, {"w"})).Canonical() == "(w * t)");
  CHECK(Expression::Parse("4*2", Symbols(0)).IsConstant());
  CHECK(Expression::Parse("-x1^2", Symbols(1)).Canonical() == "(-(x1 ^ 2))");
}

TEST_CASE("Expressions: derivatives are exact on dual numbers", "[expression]") {
  // d/dx1 of each expression at random points, against its derivative written by hand.
  struct Case {
    const char* text;
    double (*f)(double, double);
    double (*df_dx1)(double, double);
  };
  const Case cases[] = {
      {"x1*x2 + sin(x1)", [](double a, double b) { return a * b + std::sin(a); },
       [](double a, double b) { return b + std::cos(a); }},
      {"tanh(5*x1) * x2^2", [](double a, double b) { return std::tanh(5 * a) * b * b; },
       [](double a, double b) { return 5 * (1 - std::tanh(5 * a) * std::tanh(5 * a)) * b * b; }},
      {"exp(-x1^2) / (1 + x1^2)",
       [](double a, double) { return std::exp(-a * a) / (1 + a * a); },
       [](double a, double) {
         return (-2 * a * std::exp(-a * a) * (1 + a * a) - std::exp(-a * a) * 2 * a) / ((1 + a * a) * (1 + a * a));
       }},
      {"tan(x1) + cos(x2*x1)", [](double a, double b) { return std::tan(a) + std::cos(b * a); },
       [](double a, double b) { return 1 / (std::cos(a) * std::cos(a)) - b * std::sin(b * a); }},
      {"sqrt(1 + x1^2) + pow(1 + x1^2, 1.5)",
       [](double a, double) { return std::sqrt(1 + a * a) + std::pow(1 + a * a, 1.5); },
       [](double a, double) { return a / std::sqrt(1 + a * a) + 3 * a * std::sqrt(1 + a * a); }},
      {"abs(x1)*x1 + sign(x1)*x2", [](double a, double b) { return std::abs(a) * a + (a > 0 ? b : -b); },
       [](double a, double) { return 2 * std::abs(a); }},
  };
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (const Case& c : cases) {
    INFO(c.text);
    const Expression e = Expression::Parse(c.text, Symbols(2));
    for (int k = 0; k < 200; ++k) {
      const double a = u(rng), b = u(rng);
      const Dual x[2] = {Dual(a, 1.0), Dual(b, 0.0)};
      const Dual r = e.Evaluate<Dual>(x, Dual(0.0), nullptr);
      // Round-off of the two evaluations only: a few units in the last place of the terms.
      CHECK(r.v == Approx(c.f(a, b)).epsilon(1e-13).margin(1e-14));
      CHECK(r.d == Approx(c.df_dx1(a, b)).epsilon(1e-12).margin(1e-13));
      // DualN<2>: both partial derivatives in one pass, the first equal to Dual's.
      DualN<2> xn[2] = {DualN<2>(a), DualN<2>(b)};
      xn[0].d[0] = 1.0;
      xn[1].d[1] = 1.0;
      const DualN<2> rn = e.Evaluate<DualN<2>>(xn, DualN<2>(0.0), nullptr);
      CHECK(rn.v == r.v);
      CHECK(rn.d[0] == Approx(r.d).epsilon(1e-14).margin(1e-15));
    }
  }
}

TEST_CASE("Expressions: Example 2's regressors written out equal the built-in kinds", "[expression]") {
  const Regressor builtin[] = {
      Regressor{.kind = RegressorKind::kSigmoid, .i = 0},
      Regressor{.kind = RegressorKind::kQuadraticSine, .i = 0, .j = 1},
      Regressor{.kind = RegressorKind::kStateSinTime, .i = 0, .gain = 0.5, .omega = 3.0},
  };
  const char* written[] = {"sigmoid(x1)", "(x2^2 + 2*x1)*sin(x2)", "0.5*x1*sin(3*t)"};
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int i = 0; i < 3; ++i) {
    INFO(written[i]);
    const Expression e = Expression::Parse(written[i], Symbols(2));
    // A built-in regressor describes itself in the expression syntax: the text reads back as
    // the same function.
    const Expression described = Expression::Parse(builtin[i].Describe(), Symbols(2));
    for (int k = 0; k < 500; ++k) {
      const Dual X[2] = {Dual(u(rng), u(rng)), Dual(u(rng), u(rng))};
      const Dual t(u(rng) + 3.0, 1.0);
      const Dual a = builtin[i].Evaluate(X, t), b = e.Evaluate(X, t, nullptr);
      const Dual c = described.Evaluate(X, t, nullptr);
      CHECK(c.v == Approx(a.v).epsilon(1e-15).margin(1e-15));
      CHECK(b.v == Approx(a.v).epsilon(1e-15).margin(1e-15));
      CHECK(b.d == Approx(a.d).epsilon(1e-14).margin(1e-14));
    }
  }
}

TEST_CASE("Expressions: every refusal names its column", "[expression]") {
  using R = std::pair<int, std::string>;
  auto check = [](const std::string& text, int column, const std::string& part, int states = 2) {
    INFO(text);
    const R r = Refusal(text, states);
    CHECK(r.first == column);
    CHECK_THAT(r.second, Contains(part));
  };
  check("x1 + x3", 6, "unknown symbol 'x3': the plant's states are x1..x2");
  check("x0", 1, "unknown symbol 'x0'");
  check("sin(x1", 7, "missing ')'");
  check("sin(x1, x2)", 1, "sin takes 1 argument, got 2");
  check("pow(x1)", 1, "pow takes 2 arguments, got 1");
  check("x1/0", 4, "division by a constant zero");
  check("x1/(2-2)", 5, "division by a constant zero");
  check("", 1, "empty expression");
  check("x1 +", 5, "expression ends where a value was expected");
  check("x1 $ 2", 4, "unexpected '$'");
  check("x1)", 3, "unbalanced ')'");
  check("foo(x1)", 1, "unknown function 'foo'");
  check("speed * 2", 1, "unknown symbol 'speed'");
  check("sin + 1", 1, "sin is a function");
  check("1.2.3", 1, "malformed number");
  check("1e999", 1, "number out of range");
  check("log(0) + x1", 1, "not finite");
  check("x1 \xc3\xa9", 4, "only printable ASCII");
  check("t*x1", 0, "accepted");
  // Limits.
  check(std::string(kMaxExpressionLength + 1, '1'), static_cast<int>(kMaxExpressionLength) + 1, "longer than");
  std::string deep;
  for (int i = 0; i < 40; ++i) deep += "(";
  deep += "x1";
  for (int i = 0; i < 40; ++i) deep += ")";
  CHECK_THAT(Refusal(deep).second, Contains("nested too deeply: more than 32 levels of parentheses"));
  std::string deep_sin;
  for (int i = 0; i < 40; ++i) deep_sin += "sin(";
  deep_sin += "x1";
  for (int i = 0; i < 40; ++i) deep_sin += ")";
  CHECK_THAT(Refusal(deep_sin).second, Contains("nested too deeply"));
  // A long flat sum is fine (it needs two pending operands), up to the node limit.
  std::string sum = "x1";
  for (int i = 0; i < 500; ++i) sum += "+x2";
  CHECK(Refusal(sum).second == "accepted");
  CHECK(Eval(sum, {1.0, 2.0}) == 1001.0);
  // t where it is not allowed.
  ExpressionSymbols no_time;
  no_time.time = false;
  CHECK_THROWS_WITH(Expression::Parse("t", no_time), Contains("t is not allowed here"));
  // The message of the exception carries the column too.
  CHECK_THROWS_WITH(Expression::Parse("x9", Symbols(2)), Contains("column 1: unknown symbol 'x9'"));
}

TEST_CASE("Expressions: a NaN at run time is a value, not a crash", "[expression]") {
  // log of a negative state is not refused (the state is unknown when parsing); it evaluates to
  // NaN, which the integrator turns into a run status.
  CHECK(std::isnan(Eval("log(x1)", {-1.0})));
  CHECK(std::isinf(Eval("1/x1", {0.0})));
}
