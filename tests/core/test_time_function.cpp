// Functions of t written as expressions: exact derivatives by Taylor series, and certified sups
// that are never below the true sup and at most the stated tolerance above it.

#include <catch2/catch.hpp>
#include <cmath>

#include "core/taylor.hpp"
#include "core/time_function.hpp"
#include "core/validate.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {
TimeFunction Fn(const std::string& text, bool smooth = true) {
  return TimeFunction(Expression::Parse(text, ExpressionSymbols{}), smooth);
}
// The largest |f^{(k)}| on a grid of 2·10⁶ points: a lower bound of the true sup, within
// (h²/8) sup|f^{(k+2)}| of it for these smooth functions (h = 1e-5: below 1e-9).
double GridSup(const TimeFunction& f, int k, double horizon) {
  double best = 0.0;
  double d[kMaxTimeDerivative + 1];
  const int m = 2'000'000;
  for (int i = 0; i <= m; ++i) {
    f.Derivatives(horizon * i / m, k, d);
    best = std::max(best, std::abs(d[k]));
  }
  return best;
}
}  // namespace

TEST_CASE("Time functions: derivatives are the closed form's", "[time_function]") {
  const TimeFunction f = Fn("2.5*sin(t) + 0.5*sin(3.1*t)");
  for (double t : {0.0, 0.3, 1.7, 12.25}) {
    double d[6];
    f.Derivatives(t, 5, d);
    for (int k = 0; k <= 5; ++k) {
      // d^k/dt^k A sin(ωt) = A ω^k sin(ωt + kπ/2).
      const double exact = 2.5 * std::sin(t + k * M_PI / 2) + 0.5 * std::pow(3.1, k) * std::sin(3.1 * t + k * M_PI / 2);
      CHECK(d[k] == Approx(exact).epsilon(1e-13).margin(1e-13));
    }
  }
  // exp(−t) cos 2t: f' = −e^{−t}(cos 2t + 2 sin 2t), f'' = e^{−t}(−3 cos 2t + 4 sin 2t).
  const TimeFunction g = Fn("exp(-t)*cos(2*t)");
  for (double t : {0.0, 0.4, 2.0}) {
    double d[3];
    g.Derivatives(t, 2, d);
    const double e = std::exp(-t), c = std::cos(2 * t), s = std::sin(2 * t);
    CHECK(d[0] == Approx(e * c).epsilon(1e-15));
    CHECK(d[1] == Approx(-e * (c + 2 * s)).epsilon(1e-14).margin(1e-15));
    CHECK(d[2] == Approx(e * (-3 * c + 4 * s)).epsilon(1e-14).margin(1e-15));
  }
  // Quotients, roots, logarithms and tanh through the recurrences against Dual for k = 1.
  const TimeFunction h = Fn("sqrt(1 + t^2) / (2 + tanh(t)) + log(1 + t^2) + tan(0.3*t)");
  for (double t : {0.1, 0.9, 3.3}) {
    double d[2];
    h.Derivatives(t, 1, d);
    CHECK(d[0] == Approx(h(t)).epsilon(1e-15));
    CHECK(d[1] == Approx(h.Rate(t)).epsilon(1e-13));
  }
}

TEST_CASE("Time functions: a certified sup is an upper bound within its tolerance", "[time_function]") {
  struct Case {
    const char* text;
    int k;
  };
  for (const Case c : {Case{"2.5*sin(t) + 0.5*sin(3.1*t)", 2}, Case{"2.5*sin(t) + 0.5*sin(3.1*t)", 0},
                       Case{"exp(-0.2*t)*cos(2*t) + 0.1*t", 1}, Case{"sigmoid(t - 5)*3", 2},
                       Case{"12.5*sin(2.3*t)", 1}}) {
    INFO(c.text << ", k = " << c.k);
    const TimeFunction f = Fn(c.text);
    const double certified = f.CertifiedSup(c.k, 20.0);
    const double grid = GridSup(f, c.k, 20.0);
    CHECK(certified >= grid);
    CHECK(certified <= grid * (1.0 + kSupRelativeTolerance) + 1e-9);
  }
  // A single sinusoid: A ω^k exactly (within the tolerance above it).
  const double s = Fn("12.5*sin(2.3*t)").CertifiedSup(1, 20.0);
  CHECK(s >= 12.5 * 2.3);
  CHECK(s <= 12.5 * 2.3 * (1.0 + kSupRelativeTolerance));
}

TEST_CASE("Time functions: a disturbance may jump, a reference may not", "[time_function]") {
  // sign() is allowed in d(t); its sup is exact.
  const TimeFunction d = Fn("0.2*sign(sin(0.5*t))", /*smooth=*/false);
  CHECK(d(1.0) == 0.2);
  CHECK(d(8.0) == -0.2);
  CHECK(d.CertifiedSup(0, 20.0) == Approx(0.2).epsilon(1e-12));
  CHECK(Fn("min(t, 2) + abs(sin(t))", false).CertifiedSup(0, 10.0) >= 2.0 + std::abs(std::sin(M_PI / 2)) - 1e-3);
  // A reference must be n + 1 times differentiable (Assumption 1).
  CHECK_THROWS_WITH(Fn("abs(sin(t))"), Contains("abs, sign, min and max are not allowed"));
  CHECK_THROWS_WITH(Fn("max(t, 1)"), Contains("smooth"));
  // Not finite on the horizon: +inf, never a small number.
  CHECK(std::isinf(Fn("log(t - 1)").CertifiedSup(0, 5.0)));
  CHECK(std::isinf(Fn("1/(t - 2)", false).CertifiedSup(0, 5.0)));
}

TEST_CASE("Intervals enclose", "[time_function]") {
  const Interval a(-1.0, 2.0), b(0.5, 3.0);
  const Interval p = a * b;
  CHECK(p.lo <= -3.0);
  CHECK(p.hi >= 6.0);
  const Interval s = sin(Interval(1.0, 2.0));  // contains π/2
  CHECK(s.hi == 1.0);
  CHECK(s.lo <= std::sin(1.0));
  const Interval c = cos(Interval(3.0, 3.5));  // contains π: the minimum −1
  CHECK(c.lo == -1.0);
  CHECK(std::isinf((Interval(1.0) / Interval(-1.0, 1.0)).hi));
  CHECK(abs(Interval(-2.0, 1.0)).lo == 0.0);
}
