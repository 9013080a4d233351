// libFuzzer target for the expression parser and its evaluators: any text must either parse or be
// refused with ExpressionError; a parsed program must evaluate on double, Dual, DualN, Taylor and
// Interval without crashing (NaN and inf are values), and a function of t must give a certified
// sup (possibly +inf) within the work bound.
//
//   build-fuzz/fuzz_expression -max_total_time=30 tests/fuzz/expressions

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/expression.hpp"
#include "core/taylor.hpp"
#include "core/time_function.hpp"

using namespace trackbound;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  ExpressionSymbols symbols;
  symbols.states = 3;
  symbols.constants = {"w"};
  try {
    const Expression e = Expression::Parse(text, symbols);
    const double c[1] = {0.7};
    const double x[3] = {0.3, -1.2, 2.5};
    (void)e.Evaluate<double>(x, 1.5, c);
    const Dual xd[3] = {Dual(0.3, 1.0), Dual(-1.2, 0.0), Dual(2.5, 0.5)};
    (void)e.Evaluate<Dual>(xd, Dual(1.5, 1.0), c);
    DualN<3, DualN<2>> xn[3] = {DualN<3, DualN<2>>(0.3), DualN<3, DualN<2>>(-1.2), DualN<3, DualN<2>>(2.5)};
    (void)e.Evaluate<DualN<3, DualN<2>>>(xn, DualN<3, DualN<2>>(1.5), c);
    if (!e.DependsOnState() && !e.DependsOnConstants()) {
      Taylor<4> tt(1.5);
      tt.c[1] = 1.0;
      (void)e.Evaluate<Taylor<4>>(nullptr, tt, nullptr);
      (void)e.Evaluate<Interval>(nullptr, Interval(0.0, 2.0), nullptr);
      try {
        const TimeFunction smooth(e, true);
        (void)smooth.CertifiedSup(2, 3.0);
      } catch (const InvalidInput&) {
        // abs, sign, min, max: refused in a reference.
      }
      (void)TimeFunction(e, false).CertifiedSup(0, 3.0);
    }
  } catch (const ExpressionError&) {
    // A clear refusal.
  }
  return 0;
}
