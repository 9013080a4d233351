#pragma once
// sin and cos as the loop evaluates them: the regressors' sin(ẋ) of (39), the sinusoids of x_d(t)
// and sin(ω t) of the time terms are taken at every evaluation of the right-hand side, and
// libm's sin, cos and sincos cost 100–150 instructions there. Here the argument is reduced by
// π/2 in three 33-bit parts (Cody and Waite's scheme as fdlibm's __ieee754_rem_pio2 applies it
// below 2^20 π/2, each later part taken only where the earlier ones cancelled), and the reduced
// r + r_tail, |r| ≤ π/4, is fed to fdlibm's kernel polynomials (Sun Microsystems, 1993;
// coefficients as published there). Both results come from one reduction. Within 1 ulp of the
// exact value (measured against long double, tests/core/test_controller.cpp); NaN, ±∞ and
// |x| ≥ 2^20 π/2 go to libm.
//
// The kernels' formulas and coefficients and the reduction's constants are fdlibm's, whose notice
// is preserved here as it asks:
//   Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
//   Developed at SunSoft, a Sun Microsystems, Inc. business.
//   Permission to use, copy, modify, and distribute this software is freely granted, provided
//   that this notice is preserved.
//
// Numeric core: no I/O.

#include <bit>
#include <cmath>
#include <cstdint>

namespace trackbound {

// Above this libm's sin and cos (fdlibm's limit for the three-part reduction).
inline constexpr double kTrigReductionLimit = 1647099.3291652855;  // 2^20 π/2, rounded down

namespace trig_detail {

// fdlibm's kernels on |x| ≤ π/4 with tail y (x + y the reduced argument).
inline double KernelSin(double x, double y) {
  constexpr double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                   S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                   S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  const double z = x * x, w = z * z;
  const double r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
  const double v = z * x;
  return x - ((z * (0.5 * y - v * r) - y) - v * S1);
}
inline double KernelCos(double x, double y) {
  constexpr double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                   C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                   C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  const double z = x * x, w = z * z;
  const double r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
  const double hz = 0.5 * z;
  const double one_minus = 1.0 - hz;
  // 1 − z/2 split into one_minus and its rounding error, so that the small terms are added to
  // the exact value.
  return one_minus + (((1.0 - one_minus) - hz) + (z * r - x * y));
}

inline int Exponent(double x) { return static_cast<int>((std::bit_cast<std::uint64_t>(x) >> 52) & 0x7ff); }

// x = n π/2 + y0 + y1 for |x| < 2^20 π/2; returns n.
inline int ReducePiOver2(double x, double* y0, double* y1) {
  constexpr double kInvPio2 = 6.36619772367581382433e-01;  // 53 bits of 2/π
  constexpr double kPio2_1 = 1.57079632673412561417e+00;   // first 33 bits of π/2
  constexpr double kPio2_1t = 6.07710050650619224932e-11;  // π/2 − kPio2_1
  constexpr double kPio2_2 = 6.07710050630396597660e-11;   // second 33 bits
  constexpr double kPio2_2t = 2.02226624879595063154e-21;  // π/2 − kPio2_1 − kPio2_2
  constexpr double kPio2_3 = 2.02226624871116645580e-21;   // third 33 bits
  constexpr double kPio2_3t = 8.47842766036889956997e-32;  // π/2 − kPio2_1 − kPio2_2 − kPio2_3
  constexpr double kToInt = 6755399441055744.0;           // 1.5 · 2^52: adding it rounds to an integer
  const double fn = (x * kInvPio2 + kToInt) - kToInt;
  const int n = static_cast<int>(fn);
  double r = x - fn * kPio2_1;  // exact: fn has at most 20 bits and kPio2_1 33
  double w = fn * kPio2_1t;
  double y = r - w;
  const int ex = Exponent(x);
  if (ex - Exponent(y) > 16) {  // r and w cancelled: 33 more bits of π/2
    double t = r;
    w = fn * kPio2_2;
    r = t - w;
    w = fn * kPio2_2t - ((t - r) - w);
    y = r - w;
    if (ex - Exponent(y) > 49) {  // and again
      t = r;
      w = fn * kPio2_3;
      r = t - w;
      w = fn * kPio2_3t - ((t - r) - w);
      y = r - w;
    }
  }
  *y0 = y;
  *y1 = (r - y) - w;
  return n;
}

// x = n π/2 + y0 + y1 with |y0 + y1| ≤ π/4 roughly, for |x| < kTrigReductionLimit; no reduction
// (n = 0, y1 = 0) where |x| ≤ π/4 already, so ±0 keeps its sign.
inline int Quadrant(double x, double* y0, double* y1) {
  if (std::abs(x) <= 0.7853981633974483) {
    *y0 = x;
    *y1 = 0.0;
    return 0;
  }
  return ReducePiOver2(x, y0, y1);
}
// sin(x + q π/2) from the reduced argument of x in quadrant n: cos x is quadrant n + 1 of sin.
inline double SinInQuadrant(int n, double y0, double y1) {
  switch (n & 3) {
    case 0: return KernelSin(y0, y1);
    case 1: return KernelCos(y0, y1);
    case 2: return -KernelSin(y0, y1);
    default: return -KernelCos(y0, y1);
  }
}
}  // namespace trig_detail

// sin x and cos x from one reduction.
inline void SinCos(double x, double* s, double* c) {
  using namespace trig_detail;
  if (!(std::abs(x) < kTrigReductionLimit)) {  // NaN, ±∞, huge
    *s = std::sin(x);
    *c = std::cos(x);
    return;
  }
  double y0, y1;
  const int n = Quadrant(x, &y0, &y1);
  *s = SinInQuadrant(n, y0, y1);
  *c = SinInQuadrant(n + 1, y0, y1);
}
inline double Sin(double x) {
  using namespace trig_detail;
  if (!(std::abs(x) < kTrigReductionLimit)) return std::sin(x);
  double y0, y1;
  const int n = Quadrant(x, &y0, &y1);
  return SinInQuadrant(n, y0, y1);
}
inline double Cos(double x) {
  using namespace trig_detail;
  if (!(std::abs(x) < kTrigReductionLimit)) return std::cos(x);
  double y0, y1;
  const int n = Quadrant(x, &y0, &y1);
  return SinInQuadrant(n + 1, y0, y1);
}

}  // namespace trackbound
