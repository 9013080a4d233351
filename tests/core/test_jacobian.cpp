// Exact Jacobian of the closed loop (ClosedLoop::Jacobian) against difference quotients.
#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include "core/closed_loop.hpp"
#include "core/examples.hpp"

using namespace trackbound;

namespace {

constexpr int kMaxState = kMaxOrder + 2;

// A plant of order n with every regressor kind, behind the given actuator; k places the
// eigenvalues of A + B k at −1, −1.5, …, so A + σ1 I + B k is Hurwitz.
ClosedLoopConfig General(int n, ActuatorKind kind) {
  ClosedLoopConfig c;
  c.name = "general";
  c.plant.name = "all regressor kinds";
  c.plant.order = n;
  c.plant.a = {0.7, -0.4, 0.3, 0.2, -0.5, 0.25, 0.6};
  c.plant.regressors = {
      Regressor{.kind = RegressorKind::kSigmoid, .i = 0},
      Regressor{.kind = RegressorKind::kQuadraticSine, .i = 0, .j = 1 % n},
      Regressor{.kind = RegressorKind::kStateSinTime, .i = n - 1, .gain = 0.5, .omega = 3.0},
      Regressor{.kind = RegressorKind::kState, .i = 1 % n},
      Regressor{.kind = RegressorKind::kPower, .i = n - 1, .power = 3},
      Regressor{.kind = RegressorKind::kAbsTimes, .i = 1 % n, .j = 2 % n},
      Regressor{.kind = RegressorKind::kSine, .i = n / 2},
  };
  c.plant.b = 1.3;
  c.plant.disturbance.terms = {Sinusoid{.amplitude = 0.3, .omega = 2.0}};
  c.actuator.kind = kind;
  c.actuator.dead_zone = DeadZone{.m = 1.2, .b_r = 0.4, .b_l = -0.7};
  c.actuator.hysteresis = BacklashHysteresis{.alpha = 1.0, .c = 3.1635, .B1 = 0.345, .u0 = 0.2};
  c.reference.offset = 0.3;
  c.reference.terms = {Sinusoid{.amplitude = 1.5, .omega = 0.8},
                       Sinusoid{.amplitude = 0.4, .omega = 2.1, .phase = 0.5}};
  ControllerParams& p = c.controller;
  p.sigma1 = 0.01;
  p.sigma2 = 0.05;
  p.gamma = 2.0;
  p.l = 1.0;
  // Π (λ + r_i) = λⁿ − Σ k_i λ^i, the characteristic polynomial of A + B k (companion form).
  Eigen::VectorXd poly = Eigen::VectorXd::Zero(n + 1);
  poly[0] = 1.0;
  for (int m = 0; m < n; ++m) {
    const double root = 1.0 + 0.5 * m;
    for (int i = m + 1; i > 0; --i) poly[i] = poly[i] * root + poly[i - 1];
    poly[0] *= root;
  }
  p.k.resize(n);
  for (int i = 0; i < n; ++i) p.k[i] = -poly[i];
  p.Q = 4.0 * Eigen::MatrixXd::Identity(n, n);
  p.h_i.assign(c.plant.regressors.size(), 0.5);
  p.h = 0.5;
  c.x0 = Eigen::VectorXd::LinSpaced(n, 0.3, 1.0);  // X(0) off the kinks of |x_i|
  return c;
}

// Difference quotients of Rhs with h_j = kStep w_j (w_j the scale of z_j), at h and h/2,
// Richardson-extrapolated: D = (4 D(h/2) − D(h)) / 3, truncation O(h⁴).
// Round-off: F_i is computed to δ_i, a few hundred ulp of its row scale
// R_i = max(|F_i|, max_j |J_ij| w_j) at worst (v̇ of (2) is a sum of terms larger than F_i,
// and (22) in its logarithmic form carries |exponent| ≤ 700 ulp), i.e. δ_i ≲ 1e-13 R_i;
// D then errs by (8 + 1)/3 · δ_i / h_j ≈ 3e-13 R_i / (kStep w_j) ≈ 4e-8 R_i / w_j.
// Truncation: points where |D(h) − D(h/2)| w_j > 1e-4 R_i (the h² term; the step does not resolve
// a boundary layer) are skipped, which leaves O(1e-8) after extrapolation.
// So |J_ij − D_ij| w_j ≤ 2e-7 R_i; the largest over the points below is 2e-8 R_i (8e-8 over
// 1.25e5 points of other seeds).
constexpr double kStep = 0x1p-17;  // ≈ 7.6e-6 ≈ ε^{1/3}
constexpr double kTolerance = 2e-7;
constexpr double kResolved = 1e-4;
// Beyond this |F_i| the difference quotient (F+ − F−, 4 D(h/2)) may overflow.
constexpr double kLargest = std::numeric_limits<double>::max() / 64.0;

bool InRange(const double* F, int m) {
  return std::all_of(F, F + m, [](double x) { return std::abs(x) <= kLargest; });
}

// Which side of every kink of Rhs z lies on: s of (21)/(22), the dead-zone edges of (3),
// v̇ of (2), |x_i| of a regressor and the clip of (22).
std::string Branches(const ClosedLoop& loop, double t, const double* z) {
  const LoopSignals sig = loop.Evaluate(t, z);
  std::string b;
  b += sig.s > 0.0 ? '+' : sig.s < 0.0 ? '-' : '0';
  const Actuator& act = loop.config().actuator;
  if (act.kind == ActuatorKind::kDeadZone) {
    b += sig.v >= act.dead_zone.b_r ? 'r' : sig.v <= act.dead_zone.b_l ? 'l' : 'i';
  }
  if (act.kind == ActuatorKind::kBacklashHysteresis) b += sig.v_rate >= 0.0 ? '+' : '-';
  for (int i = 0; i < loop.order(); ++i) b += sig.X[i] >= 0.0 ? '+' : '-';
  b += sig.theta_hat_rate == std::exp(Controller::kMaxExponent) ? 'c' : ' ';
  return b;
}

struct Tally {
  int compared = 0, skipped = 0;
  int overflowed = 0;              // |F| near or beyond the double range: nothing to compare
  int inside = 0, outside = 0;     // dead zone: v strictly inside (slope 0) or not
  int switching = 0, clipped = 0;  // log ε ≤ kLogEpsilonDirect; (22) clipped at e^700
  int zero_rows = 0;               // rows with no nonzero entry where one is expected
  double worst = 0.0;              // max |J − D| w_j / R_i
  std::string worst_at;
};

// Compares Jacobian with D at (t, z); false (skipped) where a kink lies within a step or the
// step does not resolve F.
bool CompareAt(const ClosedLoop& loop, double t, const double* z, const double* w, Tally* tally) {
  const int m = loop.state_size(), n = loop.order();
  TimeTerms cache;
  double J[kMaxState * kMaxState], F[kMaxState], D[2][kMaxState * kMaxState];
  loop.Jacobian(t, z, J, &cache);
  loop.Rhs(t, z, F, &cache);
  if (!InRange(F, m)) {
    ++tally->overflowed;  // e.g. v̇ of (2) with θ̂̇ clipped at e^700 on an order-8 plant
    return false;
  }
  // A step across θ̂ = 0 crosses the branch a = 0 of (21), and for θ̂ < 0 (never reached: θ̂̇ ≥ 0)
  // the pole of (21) at a = −ε/(s tanh(s/ε)). θ̂ = 0 itself (the initial state) is compared: the
  // branch is (21)'s expansion to second order in a.
  if (z[n] != 0.0 && std::abs(z[n]) <= 2.0 * kStep * w[n]) {
    ++tally->skipped;
    return false;
  }
  const std::string branches = Branches(loop, t, z);
  for (int pass = 0; pass < 2; ++pass) {
    for (int j = 0; j < m; ++j) {
      double zp[kMaxState], zm[kMaxState], Fp[kMaxState], Fm[kMaxState];
      std::copy(z, z + m, zp);
      std::copy(z, z + m, zm);
      const double h = kStep * w[j] / (pass == 0 ? 1.0 : 2.0);
      zp[j] += h;
      zm[j] -= h;
      if (pass == 0 && (Branches(loop, t, zp) != branches || Branches(loop, t, zm) != branches)) {
        ++tally->skipped;
        return false;
      }
      loop.Rhs(t, zp, Fp, &cache);
      loop.Rhs(t, zm, Fm, &cache);
      if (!InRange(Fp, m) || !InRange(Fm, m)) {
        ++tally->overflowed;
        return false;
      }
      for (int i = 0; i < m; ++i) D[pass][i * m + j] = (Fp[i] - Fm[i]) / (zp[j] - zm[j]);
    }
  }
  double R[kMaxState];
  for (int i = 0; i < m; ++i) {
    R[i] = std::abs(F[i]);
    for (int j = 0; j < m; ++j) R[i] = std::max(R[i], std::abs(J[i * m + j]) * w[j]);
    for (int j = 0; j < m; ++j) {
      if (std::abs(D[0][i * m + j] - D[1][i * m + j]) * w[j] > kResolved * R[i]) {
        ++tally->skipped;
        return false;
      }
    }
  }
  ++tally->compared;
  const bool clipped = branches.back() == 'c';
  for (int i = 0; i < m; ++i) {
    bool nonzero = false;
    for (int j = 0; j < m; ++j) {
      const double exact = J[i * m + j];
      const double diff = (4.0 * D[1][i * m + j] - D[0][i * m + j]) / 3.0;
      nonzero = nonzero || exact != 0.0;
      const double inf = std::numeric_limits<double>::infinity();
      double err = inf;
      if (std::isfinite(exact) && std::isfinite(diff)) {
        err = R[i] > 0.0 ? std::abs(exact - diff) * w[j] / R[i] : exact == diff ? 0.0 : inf;
      }
      if (err > tally->worst) {
        tally->worst = err;
        std::ostringstream os;
        os.precision(17);
        os << "t = " << t << ", z = [";
        for (int k = 0; k < m; ++k) os << (k ? ", " : "") << z[k];
        os << "], J[" << i << "][" << j << "] = " << exact << ", difference quotient " << diff
           << ", row scale " << R[i];
        tally->worst_at = os.str();
      }
    }
    // (22) clipped at e^700 is constant: its row vanishes; every other row depends on z.
    if (nonzero == (i == n && clipped)) ++tally->zero_rows;
  }
  const LoopSignals sig = loop.Evaluate(t, z);
  const DeadZone& dz = loop.config().actuator.dead_zone;
  (sig.v < dz.b_r && sig.v > dz.b_l ? tally->inside : tally->outside) += 1;
  if (cache.log_eps <= Controller::kLogEpsilonDirect) ++tally->switching;
  if (clipped) ++tally->clipped;
  return true;
}

// Pseudo-random states in five regimes of t:
//   0 early, t ∈ [0, 2] (ε near l; Example 2's l = 100), and the initial state (θ̂ = 0, a = 0;
//     behind the hysteresis it lies on the kink v̇ = 0 and is skipped, see the last test);
//   1 t ∈ [2, 100], ε down to l e^{−200 σ2};
//   2 log ε < kLogEpsilonDirect (switching form of (21)) with e^{2σ1 t} finite;
//   3 2σ1 t ≥ 600: (22) in its logarithmic form, clipped at e^700 from t ≈ 35000 s;
//   4 as 2 but |s| = y ε with y ∈ [e^{−4}, e^6], where R(y, a) of (21) is not saturated.
//     Only without the hysteresis: there ∂v̇/∂e ~ a/ε² exceeds the double range.
Tally CheckAgainstDifferences(const ClosedLoop& loop, std::uint64_t seed, int per_regime) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const int m = loop.state_size(), n = loop.order();
  const ControllerParams& p = loop.config().controller;
  const bool hysteresis = loop.config().actuator.HasState();
  const double log_l = loop.controller().LogBoundaryLayer(0.0);
  const double t_switching = (log_l - Controller::kLogEpsilonDirect) / (2.0 * p.sigma2);
  const double t_log_form = 600.0 / (2.0 * p.sigma1);
  const Eigen::VectorXd& PB = loop.controller().PB();
  Tally tally;
  for (int regime = 0; regime < 5; ++regime) {
    if (regime == 4 && hysteresis) continue;
    for (int k = 0; k < per_regime; ++k) {
      double t = 0.0, z[kMaxState], w[kMaxState];
      for (int i = 0; i < n; ++i) z[i] = 4.0 * (2.0 * U(rng) - 1.0);
      const double u = U(rng);
      z[n] = 0.01 + 20.0 * u * u * u;  // θ̂ > 0, often small: v inside the dead zone
      if (hysteresis) z[n + 1] = 3.0 * (2.0 * U(rng) - 1.0);  // about Lemma 1's band
      switch (regime) {
        case 0:
          t = 2.0 * U(rng);
          if (k % 50 == 0) {
            t = 0.0;
            const Eigen::VectorXd z0 = loop.InitialState();
            std::copy(z0.data(), z0.data() + m, z);
          }
          break;
        case 1: t = 2.0 + 98.0 * U(rng); break;
        case 2: t = t_switching + 1.0 + (t_log_form - t_switching - 2.0) * U(rng); break;
        case 3: t = t_log_form * (1.0 + U(rng)); break;
        case 4: {
          const double log_eps = -680.0 + 75.0 * U(rng);
          t = (log_l - log_eps) / (2.0 * p.sigma2);
          const double log_s = log_eps - 4.0 + 10.0 * U(rng);
          const double sign = k % 2 ? 1.0 : -1.0;
          double s = 0.0;  // terms of one sign: no cancellation in s = eᵀPB
          for (int i = 0; i < n; ++i) {
            z[i] = sign * std::abs(z[i]) * (PB[i] >= 0.0 ? 1.0 : -1.0);
            s += PB[i] * z[i];
          }
          for (int i = 0; i < n; ++i) z[i] *= std::exp(log_s) / std::abs(s);
          break;
        }
      }
      // Steps relative to |z_j|, at least 1 (but e itself in regime 4).
      for (int i = 0; i < m; ++i) {
        w[i] = regime == 4 && i < n ? std::abs(z[i]) : std::max(std::abs(z[i]), 1.0);
      }
      CompareAt(loop, t, z, w, &tally);
    }
  }
  INFO("worst at " << tally.worst_at);
  CHECK(tally.worst <= kTolerance);
  CHECK(tally.zero_rows == 0);
  const int sampled = tally.compared + tally.skipped + tally.overflowed;
  CHECK(sampled == (hysteresis ? 4 : 5) * per_regime);
  CHECK(tally.skipped <= sampled / 50);  // kinks and unresolved layers are rare
  // Only an order-8 plant behind the hysteresis overflows, in most of regime 3: there
  // v̇ = ∂v/∂θ̂ θ̂̇ with θ̂̇ clipped at e^700 and f ~ 10.
  CHECK(tally.overflowed <= sampled / 4);
  CHECK(tally.switching > 0);
  CHECK(tally.clipped > 0);
  return tally;
}

}  // namespace

TEST_CASE("Jacobian of Example 1 (hysteresis) matches difference quotients of Rhs", "[jacobian]") {
  const ClosedLoop loop(Example1());
  REQUIRE(loop.state_size() == 3);
  const Tally tally = CheckAgainstDifferences(loop, 1, 400);
  CHECK(tally.compared >= 1550);
}

TEST_CASE("Jacobian of Example 2 (dead zone) matches difference quotients of Rhs", "[jacobian]") {
  const ClosedLoop loop(Example2());
  const Tally tally = CheckAgainstDifferences(loop, 2, 400);
  CHECK(tally.compared >= 1950);
  CHECK(tally.inside > 0);  // both slopes of (3) are compared
  CHECK(tally.outside > 0);
}

TEST_CASE("Jacobian of general plants matches difference quotients of Rhs", "[jacobian]") {
  // State sizes 2 to 10: every K the Jacobian is instantiated with.
  struct Case {
    int n;
    ActuatorKind kind;
  };
  const Case c = GENERATE(Case{1, ActuatorKind::kNone}, Case{2, ActuatorKind::kBacklashHysteresis},
                          Case{3, ActuatorKind::kNone}, Case{4, ActuatorKind::kDeadZone},
                          Case{4, ActuatorKind::kBacklashHysteresis}, Case{6, ActuatorKind::kDeadZone},
                          Case{7, ActuatorKind::kNone}, Case{8, ActuatorKind::kNone},
                          Case{8, ActuatorKind::kBacklashHysteresis});
  INFO("n = " << c.n << ", actuator " << ToString(c.kind));
  const ClosedLoop loop(General(c.n, c.kind));
  const Tally tally = CheckAgainstDifferences(loop, 10 + static_cast<std::uint64_t>(c.n), 200);
  CHECK(tally.compared >= (c.kind == ActuatorKind::kBacklashHysteresis ? 600 : 950));
  if (c.kind == ActuatorKind::kDeadZone) {
    CHECK(tally.inside > 0);
    CHECK(tally.outside > 0);
  }
}

TEST_CASE("Jacobian on a dead-zone edge takes the slope m, as Rhs takes the outer branch", "[jacobian]") {
  // v does not depend on the break points, so moving b_r (b_l) onto v(z) puts z exactly on the
  // edge; Rhs then takes u = m (v − b_r), and the Jacobian must be that of a loop with v outside.
  const ClosedLoop ex2(Example2());
  const double t = 0.8;
  for (const double sign : {1.0, -1.0}) {
    const double z[3] = {-sign * 0.9, -sign * 0.4, 1.5};  // (21) has the sign of −s
    const double v = ex2.Evaluate(t, z).v;
    INFO("v = " << v);
    REQUIRE(sign * v > 0.05);
    const auto jacobian = [&](double edge, double* J) {
      ClosedLoopConfig c = Example2();
      (v > 0.0 ? c.actuator.dead_zone.b_r : c.actuator.dead_zone.b_l) = edge;
      const ClosedLoop loop(c);
      double F[3];
      loop.Rhs(t, z, F);
      TimeTerms cache;
      loop.Jacobian(t, z, J, &cache);
      return F[1];
    };
    double J_edge[9], J_outside[9], J_inside[9];
    const double rate_edge = jacobian(v, J_edge);
    jacobian(v - sign * 0.02, J_outside);
    const double rate_inside = jacobian(v + sign * 0.02, J_inside);
    CHECK(rate_edge == rate_inside);  // u = m (v − b_r) = 0 on the edge: F is continuous
    for (double x : J_edge) CHECK(std::isfinite(x));
    const double bm = ex2.config().plant.b * ex2.config().actuator.dead_zone.m;
    // ∂v/∂z by central differences of Evaluate (v is smooth here; 1e-6 relative suffices to
    // tell the two slopes apart, which differ by b m ∂v/∂z).
    for (int j = 0; j < 3; ++j) {
      double zp[3] = {z[0], z[1], z[2]}, zm[3] = {z[0], z[1], z[2]};
      const double h = 1e-6 * std::max(std::abs(z[j]), 1.0);
      zp[j] += h;
      zm[j] -= h;
      const double dv = (ex2.Evaluate(t, zp).v - ex2.Evaluate(t, zm).v) / (zp[j] - zm[j]);
      INFO("j = " << j);
      CHECK(J_edge[3 + j] == J_outside[3 + j]);  // the slope m of (3), bit for bit
      CHECK(J_edge[3 + j] - J_inside[3 + j] == Approx(bm * dv).epsilon(1e-6));
      CHECK(std::abs(dv) > 1e-3);  // the branches differ
      CHECK(J_edge[6 + j] == J_inside[6 + j]);  // (22) does not see the actuator
    }
  }
}

TEST_CASE("Jacobian at s = 0 is finite and takes the branch s >= 0 of (22)", "[jacobian]") {
  // e = 0 gives s = eᵀPB = 0 exactly: Rhs returns θ̂̇ = 0 and (21) its linear part −s a²/ε.
  // Row θ̂ must be ∂/∂e of γ e^{2σ1 t} s f, i.e. γ e^{2σ1 t} f PB (the s ∂f term vanishes),
  // with e^{2σ1 t} γ f clipped at e^700 where (22) is evaluated in logarithms.
  const int which = GENERATE(1, 2);
  const ClosedLoop loop(which == 1 ? Example1() : Example2());
  const int m = loop.state_size(), n = loop.order();
  const ControllerParams& p = loop.config().controller;
  for (const double t : {0.0, 0.7, 40.0, 31000.0, 40000.0}) {
    double z[3] = {0.0, 0.0, 0.0};
    z[n] = 2.5;
    if (m > n + 1) z[n + 1] = -0.4;
    const LoopSignals sig = loop.Evaluate(t, z);
    REQUIRE(sig.s == 0.0);
    double F[3], J[9];
    TimeTerms cache;
    loop.Rhs(t, z, F, &cache);
    REQUIRE(F[n] == 0.0);
    loop.Jacobian(t, z, J, &cache);
    INFO("Example " << which << ", t = " << t);
    for (int i = 0; i < m * m; ++i) CHECK(std::isfinite(J[i]));
    const double exponent =
        std::min(2.0 * p.sigma1 * t + std::log(p.gamma * sig.f), Controller::kMaxExponent);
    for (int j = 0; j < n; ++j) {
      CHECK(J[n * m + j] == Approx(std::exp(exponent) * loop.controller().PB()[j]).epsilon(1e-12));
      CHECK(J[n * m + j] != 0.0);
    }
    for (int j = n; j < m; ++j) CHECK(J[n * m + j] == 0.0);
    if (cache.log_eps <= Controller::kLogEpsilonDirect) {
      // Switching form: (21) is 0 · s at s = 0 (and ±a beside it), so v does not move with θ̂.
      CHECK(J[(n - 1) * m + n] == 0.0);
      continue;
    }
    // Elsewhere (21) is odd in s and smooth, (22) the branch s ≥ 0: the Jacobian is the limit
    // from s > 0, taken at e a small step along PB (s/ε ≤ 1e-7, so it moves ≤ 1e-6).
    double zs[3] = {z[0], z[1], z[2]}, Js[9];
    for (int j = 0; j < n; ++j) zs[j] = 1e-12 * loop.controller().PB()[j];
    REQUIRE(loop.Evaluate(t, zs).s > 0.0);
    loop.Jacobian(t, zs, Js, &cache);
    for (int i = 0; i < m; ++i) {
      double row = 0.0;
      for (int j = 0; j < m; ++j) {
        row = std::max({row, std::abs(J[i * m + j]), std::abs(Js[i * m + j])});
      }
      for (int j = 0; j < m; ++j) CHECK(std::abs(J[i * m + j] - Js[i * m + j]) <= 1e-6 * row);
    }
  }
}

TEST_CASE("Jacobian at v_dot = 0 takes the branch v_dot >= 0 of |v_dot| in (2)", "[jacobian]") {
  // θ̂(0) = 0 makes a = θ̂ f = 0, and every term of v̇ carries a factor a: the initial state of
  // Example 1 lies on the kink of |v̇|. Rhs's abs takes v̇ ≥ 0 there, so the row of w is
  // ∂/∂z of −α v̇ w + (B1 − c) v̇ = (−α w + B1 − c) ∂v̇/∂z (the ∂w term −α|v̇| vanishes).
  const ClosedLoop loop(Example1());
  const BacklashHysteresis& hy = loop.config().actuator.hysteresis;
  for (const double w0 : {0.0, -0.9, 1.7}) {
    Eigen::VectorXd z = loop.InitialState();
    z[2] = w0;
    const double t = 0.0;
    REQUIRE(loop.Evaluate(t, z.data()).v_rate == 0.0);
    double J[9];
    TimeTerms cache;
    loop.Jacobian(t, z.data(), J, &cache);
    INFO("w = " << w0);
    for (double x : J) CHECK(std::isfinite(x));
    // ∂v̇/∂z by central differences of Evaluate's v_rate (smooth in z here: v̇ crosses 0, it has
    // no kink), Richardson-extrapolated: (21)'s pole at θ̂ ≈ −ε/(s f) ≈ −0.006 leaves 4e-6 in one
    // quotient at h = 1e-5, below 1e-9 after extrapolation; 1e-6 stated.
    for (int j = 0; j < 3; ++j) {
      const auto central = [&](double h) {
        Eigen::VectorXd zp = z, zm = z;
        zp[j] += h;
        zm[j] -= h;
        const double up = loop.Evaluate(t, zp.data()).v_rate, down = loop.Evaluate(t, zm.data()).v_rate;
        return (up - down) / (zp[j] - zm[j]);
      };
      const double h = 1e-5 * std::max(std::abs(z[j]), 1.0);
      const double dv_dot = (4.0 * central(0.5 * h) - central(h)) / 3.0;
      INFO("j = " << j << ", dv_dot/dz_j = " << dv_dot);
      CHECK(J[6 + j] == Approx((-hy.alpha * w0 + hy.B1 - hy.c) * dv_dot).epsilon(1e-6).margin(1e-12));
    }
    CHECK(J[6 + 1] != 0.0);  // v̇ moves with θ̂ (through a), so the branch shows
  }
}
