// The NDF integrator (Method::kNdf) against the contract of sim/integrator.hpp: closed-form
// problems, the stiff standards (Robertson, Van der Pol, Prothero–Robinson), the observed order
// of convergence, every failure status, the dense output, determinism and validation. Most cases
// also run CVODE (Method::kCvode, same contract) as a cross-check: a failure for kNdf alone
// points at the NDF, a failure for both at the test.

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <numbers>
#include <vector>

#include "core/validate.hpp"
#include "sim/integrator.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {

using Vec = Eigen::VectorXd;  // (kNaN: sim/simulate.hpp)

// A system that counts its own evaluations (to check SimStats against) and optionally provides
// its exact Jacobian through OdeSystem::Jacobian.
class CountedSystem : public OdeSystem {
 public:
  explicit CountedSystem(bool exact_jacobian = false) : exact_jacobian_(exact_jacobian) {}
  void Rhs(double t, const double* z, double* dz) const final {
    ++rhs_calls;
    if (log_calls) {
      calls.push_back(t);
      calls.insert(calls.end(), z, z + size());
    }
    F(t, z, dz);
  }
  bool Jacobian(double t, const double* z, double* J) const final {
    if (!exact_jacobian_) return false;
    ++jacobian_calls;
    DF(t, z, J);
    return true;
  }
  virtual void F(double t, const double* z, double* dz) const = 0;
  virtual void DF(double t, const double* z, double* J) const = 0;
  mutable long rhs_calls = 0;
  mutable long jacobian_calls = 0;  // calls that returned a Jacobian
  bool log_calls = false;
  mutable std::vector<double> calls;  // with log_calls: t, z of every Rhs call, one after another

 private:
  bool exact_jacobian_;
};

class Decay : public CountedSystem {  // z' = −λ z, z = z0 e^{−λ t}
 public:
  explicit Decay(double lambda, bool jac = false) : CountedSystem(jac), lambda_(lambda) {}
  int size() const override { return 1; }
  void F(double, const double* z, double* dz) const override { dz[0] = -lambda_ * z[0]; }
  void DF(double, const double*, double* J) const override { J[0] = -lambda_; }

 private:
  double lambda_;
};

class Oscillator : public CountedSystem {  // z = (cos t, −sin t) for z0 = (1, 0)
 public:
  int size() const override { return 2; }
  void F(double, const double* z, double* dz) const override {
    dz[0] = z[1];
    dz[1] = -z[0];
  }
  void DF(double, const double*, double* J) const override {
    J[0] = 0.0, J[1] = 1.0, J[2] = -1.0, J[3] = 0.0;
  }
};

// z' = A z, A = V diag(−1, −1e4) V⁻¹ with V = [1 1; 1 −1] (V⁻¹ = V/2):
// A = ½ [−1−1e4, −1+1e4; −1+1e4, −1−1e4]. For z0 = (2, 0), V⁻¹ z0 = (1, 1) and
// z(t) = (e^{−t} + e^{−1e4 t}, e^{−t} − e^{−1e4 t}).
class StiffLinear : public CountedSystem {
 public:
  explicit StiffLinear(bool jac = false) : CountedSystem(jac) {}
  static constexpr double kFast = 1e4;
  int size() const override { return 2; }
  void F(double, const double* z, double* dz) const override {
    const double a = 0.5 * (-1.0 - kFast), b = 0.5 * (-1.0 + kFast);
    dz[0] = a * z[0] + b * z[1];
    dz[1] = b * z[0] + a * z[1];
  }
  void DF(double, const double*, double* J) const override {
    J[0] = J[3] = 0.5 * (-1.0 - kFast);
    J[1] = J[2] = 0.5 * (-1.0 + kFast);
  }
  static Vec Exact(double t) {
    Vec z(2);
    z << std::exp(-t) + std::exp(-kFast * t), std::exp(-t) - std::exp(-kFast * t);
    return z;
  }
};

// z' = diag(−1, −2^20) z: stiff, and with power-of-two coefficients and no sums its forward
// difference quotients are exact — a_j (y_j + δ) − a_j y_j = a_j ((y_j + δ) − y_j) exactly
// (scaling by 2^k is exact, the subtraction of two numbers within a factor 2 is exact), so the
// difference-quotient Jacobian equals the exact one bit for bit, and a run with either must
// take the same steps.
class StiffDiagonal : public CountedSystem {
 public:
  explicit StiffDiagonal(bool jac = false) : CountedSystem(jac) {}
  static constexpr double kFast = 1048576.0;  // 2^20
  int size() const override { return 2; }
  void F(double, const double* z, double* dz) const override {
    dz[0] = -z[0];
    dz[1] = -kFast * z[1];
  }
  void DF(double, const double*, double* J) const override {
    J[0] = -1.0, J[1] = 0.0, J[2] = 0.0, J[3] = -kFast;
  }
};

// Prothero–Robinson: y' = λ (y − g(t)) + g'(t) has y = g for y(0) = g(0), whatever λ.
// With g = sin: λ = −1e6 is the stiff standard; a negative λ of order one is a smooth,
// dissipative problem whose start-up errors die out as e^{λ t} (the order test).
// The brief's nonautonomous y' = −λ (y − cos t) − sin t is the same family with g = cos.
class ProtheroRobinson : public CountedSystem {
 public:
  enum class G { kSin, kCos };
  ProtheroRobinson(double lambda, G g, bool jac = false)
      : CountedSystem(jac), lambda_(lambda), g_(g) {}
  int size() const override { return 1; }
  void F(double t, const double* z, double* dz) const override {
    dz[0] = lambda_ * (z[0] - g(t)) + dg(t);
  }
  void DF(double, const double*, double* J) const override { J[0] = lambda_; }
  double g(double t) const { return g_ == G::kSin ? std::sin(t) : std::cos(t); }
  double dg(double t) const { return g_ == G::kSin ? std::cos(t) : -std::sin(t); }

 private:
  double lambda_;
  G g_;
};

// y' = −(y − e^t) + e^t, y = e^t for y(0) = 1 (the order test: see there).
class ProtheroRobinsonExp : public CountedSystem {
 public:
  int size() const override { return 1; }
  void F(double t, const double* z, double* dz) const override {
    dz[0] = -(z[0] - std::exp(t)) + std::exp(t);
  }
  void DF(double, const double*, double* J) const override { J[0] = -1.0; }
};

// Robertson's chemical kinetics (Hairer & Wanner II, §IV.1): stiff, y1 + y2 + y3 conserved.
class Robertson : public CountedSystem {
 public:
  explicit Robertson(bool jac = false) : CountedSystem(jac) {}
  int size() const override { return 3; }
  void F(double, const double* y, double* dy) const override {
    dy[0] = -0.04 * y[0] + 1e4 * y[1] * y[2];
    dy[2] = 3e7 * y[1] * y[1];
    dy[1] = -dy[0] - dy[2];
  }
  void DF(double, const double* y, double* J) const override {
    J[0] = -0.04, J[1] = 1e4 * y[2], J[2] = 1e4 * y[1];
    J[6] = 0.0, J[7] = 6e7 * y[1], J[8] = 0.0;
    for (int j = 0; j < 3; ++j) J[3 + j] = -J[j] - J[6 + j];
  }
  static Vec Start() { return (Vec(3) << 1.0, 0.0, 0.0).finished(); }
};

// Van der Pol, y1' = y2, y2' = μ (1 − y1²) y2 − y1, μ = 1000 (Hairer & Wanner II, §IV.1,
// unscaled): relaxation oscillations of period ≈ (3 − 2 ln 2) μ ≈ 1614.
class VanDerPol : public CountedSystem {
 public:
  explicit VanDerPol(bool jac = false) : CountedSystem(jac) {}
  static constexpr double kMu = 1000.0;
  int size() const override { return 2; }
  void F(double, const double* y, double* dy) const override {
    dy[0] = y[1];
    dy[1] = kMu * (1.0 - y[0] * y[0]) * y[1] - y[0];
  }
  void DF(double, const double* y, double* J) const override {
    J[0] = 0.0, J[1] = 1.0;
    J[2] = -2.0 * kMu * y[0] * y[1] - 1.0, J[3] = kMu * (1.0 - y[0] * y[0]);
  }
  static Vec Start() { return (Vec(2) << 2.0, 0.0).finished(); }
};

class Blowup : public CountedSystem {  // y' = y², y(0) = 1: y = 1/(1 − t), infinite at t = 1
 public:
  int size() const override { return 1; }
  void F(double, const double* z, double* dz) const override { dz[0] = z[0] * z[0]; }
  void DF(double, const double* z, double* J) const override { J[0] = 2.0 * z[0]; }
};

class NanAfter : public CountedSystem {  // the right-hand side is NaN for t > t_bad
 public:
  explicit NanAfter(double t_bad) : t_bad_(t_bad) {}
  int size() const override { return 1; }
  void F(double t, const double* z, double* dz) const override {
    dz[0] = t > t_bad_ ? kNaN : -z[0];
  }
  void DF(double, const double*, double* J) const override { J[0] = -1.0; }

 private:
  double t_bad_;
};

// y' = 1 for t < 0.5, −1 after: y = t, then 1 − t. The solution is a polynomial of degree one
// on either side, so every error estimate before the kink is zero (round-off aside) and the step
// grows until one step straddles t = 0.5, where the estimate is of the order of the step itself.
class Kink : public CountedSystem {
 public:
  int size() const override { return 1; }
  void F(double t, const double*, double* dz) const override { dz[0] = t < 0.5 ? 1.0 : -1.0; }
  void DF(double, const double*, double* J) const override { J[0] = 0.0; }
};

// Every step the solver accepts, and optional checks run inside OnStep (where the dense output
// is valid).
class Recorder : public StepObserver {
 public:
  using Check = std::function<void(double, double, const double*, const DenseOutput&)>;
  explicit Recorder(Check check = {}) : check_(std::move(check)) {}
  void OnStart(double t0, const double* z0) override {
    ++starts;
    t_start = t0;
    z_start.assign(z0, z0 + n_);
  }
  void OnStep(double t_left, double t_right, const double* z, const DenseOutput& dense) override {
    t_lefts.push_back(t_left);
    t_rights.push_back(t_right);
    z_last.assign(z, z + n_);
    z_all.insert(z_all.end(), z, z + n_);
    if (check_) check_(t_left, t_right, z, dense);
  }
  void SetSize(int n) { n_ = n; }
  int starts = 0;
  double t_start = kNaN;
  std::vector<double> z_start, z_last, z_all;  // z_all: every accepted z, row after row
  std::vector<double> t_lefts, t_rights;

 private:
  Check check_;
  int n_ = 0;
};

struct Run {
  IntegrationResult result;
  Recorder rec;
  Vec z() const { return Eigen::Map<const Vec>(rec.z_last.data(), Eigen::Index(rec.z_last.size())); }
  const SimStatus& status() const { return result.status; }
  const SimStats& stats() const { return result.stats; }
};

Run Solve(const OdeSystem& sys, const Vec& z0, double t0, double t_end, const IntegratorOptions& o,
          Recorder::Check check = {}) {
  Run r{{}, Recorder(std::move(check))};
  r.rec.SetSize(sys.size());
  r.result = IntegrateSteps(sys, z0, t0, t_end, o, r.rec);
  return r;
}

// SimStats against what the system counted: every right-hand side is counted, and the NDF uses
// OdeSystem::Jacobian whenever the system gives one (one call per Jacobian evaluation); CVODE
// always takes difference quotients (sim/integrator.hpp).
void CheckEvaluationCounts(const CountedSystem& sys, const Run& r, Method method, bool jac) {
  CHECK(r.stats().rhs_evals == sys.rhs_calls);
  if (method == Method::kCvode || !jac) {
    CHECK(sys.jacobian_calls == 0);
  } else {
    CHECK(sys.jacobian_calls == r.stats().jacobian_evals);
  }
}

IntegratorOptions Options(Method m, double rtol, double atol) {
  IntegratorOptions o;
  o.method = m;
  o.rtol = rtol;
  o.atol = atol;
  o.Validate();
  return o;
}

double MaxRelError(const Vec& z, const Vec& ref) {
  return ((z - ref).array().abs() / ref.array().abs()).maxCoeff();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// 1. Closed-form problems
// ---------------------------------------------------------------------------------------------

TEST_CASE("NDF: closed-form problems to a stated multiple of rtol", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  constexpr double kRtol = 1e-8;
  // Error-per-step control keeps every accepted local error below ~rtol |y| + atol (the error
  // test), aiming at a fraction of it (the step-size safety factors). What the global error does
  // with them depends on the flow:
  //  - relative error of a decaying exponential (y' = −λ y, and the slow mode of the 2x2
  //    system): neither damped nor amplified, so it is the sum of the local relative errors,
  //    ≤ steps × rtol in the worst case; with 100–400 steps and local errors ~0.1–0.5 rtol,
  //    measured ≤ 88 rtol (NDF) and 64 rtol (CVODE). Bound: 300 rtol.
  //  - error of y = g(t) under y' = −λ (y − g) + g': damped at rate λ ≥ 1, so only the local
  //    errors of the last ~1/λ time units count; measured ≤ 21 rtol. Bound: 100 rtol.
  // Both still fail for an error estimate that is too small, a corrector or interpolant that
  // is wrong (errors O(h), not O(rtol)), or a broken step-size change.
  constexpr double kRelative = 300.0 * kRtol;
  constexpr double kGlobal = 100.0 * kRtol;

  SECTION("linear decay") {
    const Decay sys(2.0);
    const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, 5.0, Options(method, kRtol, 1e-14));
    REQUIRE(r.status().ok());
    CHECK(r.status().t_reached == 5.0);
    CHECK(r.rec.t_rights.back() == 5.0);  // the last step ends exactly at t_end
    const double exact = std::exp(-10.0);
    INFO("relative error " << std::abs(r.z()[0] - exact) / exact << ", steps "
                           << r.stats().steps);
    CHECK(std::abs(r.z()[0] - exact) <= kRelative * exact);
    CHECK(r.stats().steps < 1000);
  }

  SECTION("a start time other than 0") {
    // The minimum step is relative to max(1, |t|), the step sizes to the interval: a start far
    // from 0 (t0 = 1000) and a negative one (t0 = −3, t_end = 2) give the same accuracy.
    const double t0 = GENERATE(1000.0, -3.0);
    const double t_end = t0 + 5.0;
    const ProtheroRobinson sys(-10.0, ProtheroRobinson::G::kCos);
    double max_err = 0.0;
    const Run r = Solve(sys, Vec::Constant(1, std::cos(t0)), t0, t_end,
                        Options(method, kRtol, kRtol),
                        [&](double, double t, const double* z, const DenseOutput&) {
                          max_err = std::max(max_err, std::abs(z[0] - std::cos(t)));
                        });
    REQUIRE(r.status().ok());
    INFO("t0 " << t0 << ": max error " << max_err << ", steps " << r.stats().steps);
    CHECK(r.rec.t_start == t0);
    CHECK(r.rec.t_lefts.front() == t0);
    CHECK(r.status().t_reached == t_end);
    CHECK(max_err <= kGlobal);
  }

  SECTION("stiff linear 2x2, eigenvalues -1 and -1e4") {
    const bool jac = GENERATE(false, true);
    INFO("exact Jacobian " << jac);
    const StiffLinear sys(jac);
    const Vec z0 = (Vec(2) << 2.0, 0.0).finished();
    // Away from the initial layer (t ≥ 1e-3, e^{−10} of the fast mode left) both components are
    // ≈ e^{−t}: check the relative error at every accepted step there, not only at the end.
    double max_rel = 0.0;
    const Run r = Solve(sys, z0, 0.0, 10.0, Options(method, kRtol, 1e-14),
                        [&](double, double t, const double* z, const DenseOutput&) {
                          if (t < 1e-3) return;
                          const Vec e = StiffLinear::Exact(t);
                          for (int i = 0; i < 2; ++i) {
                            max_rel = std::max(max_rel, std::abs(z[i] - e[i]) / std::abs(e[i]));
                          }
                        });
    REQUIRE(r.status().ok());
    INFO("max relative error after the layer " << max_rel << ", steps " << r.stats().steps);
    CHECK(max_rel <= kRelative);
    CHECK(MaxRelError(r.z(), StiffLinear::Exact(10.0)) <= kRelative);
    // Stiffness handled: an explicit method is stable only for h ≲ 3/1e4 and would need more
    // than 3e4 steps on [0, 10]; a stiff method needs the steps that e^{−t} itself asks for at
    // rtol 1e-8 plus the initial layer, a few hundred.
    CHECK(r.stats().steps <= 1000);
  }

  SECTION("nonautonomous y' = -lambda (y - cos t) - sin t, solution cos t") {
    const double lambda = GENERATE(1.0, 1e3, 1e6);
    INFO("lambda " << lambda);
    const ProtheroRobinson sys(-lambda, ProtheroRobinson::G::kCos);
    // Absolute error against cos t (which crosses zero): atol = rtol, so every local error is
    // at most ~rtol (1 + |y|) ≤ 2 rtol.
    double max_err = 0.0;
    const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, 10.0, Options(method, kRtol, kRtol),
                        [&](double, double t, const double* z, const DenseOutput&) {
                          max_err = std::max(max_err, std::abs(z[0] - std::cos(t)));
                        });
    REQUIRE(r.status().ok());
    INFO("max error " << max_err << ", steps " << r.stats().steps);
    CHECK(max_err <= kGlobal);
    CHECK(r.stats().steps <= 2000);
  }
}

// ---------------------------------------------------------------------------------------------
// 2. Stiff standards
// ---------------------------------------------------------------------------------------------

namespace {
// The reference solutions, from CVODE at tight tolerances (computed once per test run).
Vec CvodeReference(const OdeSystem& sys, const Vec& z0, double t0, double t_end, double rtol,
                   double atol) {
  IntegratorOptions o = Options(Method::kCvode, rtol, atol);
  o.max_steps = 10'000'000;
  o.max_rhs_evals = 100'000'000;
  const Run r = Solve(sys, z0, t0, t_end, o);
  INFO("reference run: " << ToString(r.status().code) << " at t = " << r.status().t_reached
                         << ": " << r.status().message);
  REQUIRE(r.status().ok());
  return r.z();
}
}  // namespace

TEST_CASE("NDF: Robertson to t = 40 against the published values", "[ndf]") {
  // The values of CVODE's cvRoberts_dns example (and of Hairer & Wanner's tables) at t = 40,
  // checked here against CVODE at rtol 1e-12: they agree to ~1e-9 relative (10 digits are
  // published; CVODE at 1e-12 is good to a few 1e-10), so 1e-8 is a safe check of both.
  const Vec published = (Vec(3) << 0.7158270687, 9.185534764e-6, 0.2841637457).finished();
  static const Vec ref = CvodeReference(Robertson(), Robertson::Start(), 0.0, 40.0, 1e-12, 1e-20);
  CHECK(MaxRelError(ref, published) <= 1e-8);

  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  const bool jac = GENERATE(false, true);
  INFO("method " << ToString(method) << ", exact Jacobian " << jac);
  const Robertson sys(jac);
  // y2 ~ 1e-5: atol 1e-12 lets rtol govern every component.
  constexpr double kRtol = 1e-7;
  const Run r = Solve(sys, Robertson::Start(), 0.0, 40.0, Options(method, kRtol, 1e-12));
  REQUIRE(r.status().ok());
  const double err = MaxRelError(r.z(), published);
  INFO("relative error " << err << ", steps " << r.stats().steps << ", rhs "
                         << r.stats().rhs_evals << ", jac " << r.stats().jacobian_evals);
  // Global error a modest multiple of rtol (see the closed-form case): the fast transient is
  // damped and the slow phase is short. Measured 2.6 rtol (NDF), 3.0 rtol (CVODE); 100 rtol.
  CHECK(err <= 100.0 * kRtol);
  // Stiff: explicit methods need ~1e6 steps to t = 40 (h ≲ 1e-3 in the stiff phase — see Hairer &
  // Wanner II, Table IV.1.1); BDF/NDF at rtol 1e-7 need a few hundred.
  CHECK(r.stats().steps <= 1000);
  CheckEvaluationCounts(sys, r, method, jac);
}

TEST_CASE("NDF: Robertson to t = 1e5 conserves y1 + y2 + y3", "[ndf]") {
  // The reference in two runs, from when the minimum step was 1e-12 max(1, |t_end|), 1e-7 for
  // t_end = 1e5, longer than the first steps at rtol 1e-11 must be (CVODE failed at t = 0 with
  // it); it is 1e-12 max(1, |t|) now. From 1 on the steps are far longer.
  static const Vec ref = CvodeReference(
      Robertson(), CvodeReference(Robertson(), Robertson::Start(), 0.0, 1.0, 1e-11, 1e-20), 1.0,
      1e5, 1e-11, 1e-20);
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  const Robertson sys;
  constexpr double kRtol = 1e-6;
  double max_drift = 0.0;
  const Run r = Solve(sys, Robertson::Start(), 0.0, 1e5, Options(method, kRtol, 1e-13),
                      [&](double, double, const double* y, const DenseOutput&) {
                        max_drift = std::max(max_drift, std::abs(y[0] + y[1] + y[2] - 1.0));
                      });
  REQUIRE(r.status().ok());
  INFO("drift " << max_drift << ", rel error " << MaxRelError(r.z(), ref) << ", steps "
                << r.stats().steps << ", rhs " << r.stats().rhs_evals);
  // A linear multistep method with a Newton iteration whose corrections satisfy eᵀΔ = eᵀ r
  // (eᵀ J = 0 for e = (1, 1, 1)) keeps the linear invariant to round-off: ~1e-16 per step over
  // some hundreds of steps. 1e-12 is far above that and far below what a step that mixed
  // components wrongly would cause (its error ~ rtol).
  CHECK(max_drift <= 1e-12);
  // 1e5 is far into the slow phase (y2 ~ 1e-10): measured 4.1 rtol (NDF) and 5.0 rtol (CVODE)
  // relative; 100 rtol as for t = 40.
  CHECK(MaxRelError(r.z(), ref) <= 100.0 * kRtol);
  // A few hundred steps (measured ~400 for both); an explicit method would need ~1e9.
  CHECK(r.stats().steps <= 2000);
}

TEST_CASE("NDF: Van der Pol mu = 1000 to t = 3000", "[ndf]") {
  static const Vec ref = CvodeReference(VanDerPol(), VanDerPol::Start(), 0.0, 3000.0, 1e-11, 1e-11);
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  const bool jac = GENERATE(false, true);
  INFO("method " << ToString(method) << ", exact Jacobian " << jac);
  const VanDerPol sys(jac);
  constexpr double kRtol = 1e-6;
  const Run r = Solve(sys, VanDerPol::Start(), 0.0, 3000.0, Options(method, kRtol, 1e-8));
  REQUIRE(r.status().ok());
  INFO("z " << r.z().transpose() << ", ref " << ref.transpose() << ", steps " << r.stats().steps
            << ", rhs " << r.stats().rhs_evals << ", jac " << r.stats().jacobian_evals);
  // t = 3000 lies in the slow phase of the second cycle (y1 ≈ −1.51, y2 ≈ 1.2e-3 = O(1/μ)):
  // the error there is the phase error accumulated over the fast jumps times the slow speed.
  // Measured: 8e-5 (NDF) and 1.1e-4 (CVODE) relative in y1, 2–3e-4 in y2, i.e. ~100 rtol.
  // Bounds 1e-3 and 1e-2 (10x and 30x) still catch a method that lost or gained a jump or
  // drifted in phase by more than ~0.1% of a period.
  CHECK(std::abs(r.z()[0] - ref[0]) <= 1e-3 * std::abs(ref[0]));
  CHECK(std::abs(r.z()[1] - ref[1]) <= 1e-2 * std::abs(ref[1]));
  // Stiff: the Jacobian's eigenvalue in the slow phase is ≈ μ (1 − y1²) ~ −3000, so an explicit
  // method needs h ≲ 1e-3: some 3e6 steps. Stiff methods at rtol 1e-6 need a few thousand (mostly
  // in the four fast jumps).
  CHECK(r.stats().steps <= 5000);
  CheckEvaluationCounts(sys, r, method, jac);
}

TEST_CASE("NDF: Prothero-Robinson, lambda = -1e6", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  const bool jac = GENERATE(false, true);
  INFO("method " << ToString(method) << ", exact Jacobian " << jac);
  const ProtheroRobinson sys(-1e6, ProtheroRobinson::G::kSin, jac);
  constexpr double kRtol = 1e-6;
  double max_err = 0.0;
  const Run r = Solve(sys, Vec::Constant(1, 0.0), 0.0, 10.0, Options(method, kRtol, kRtol),
                      [&](double, double t, const double* z, const DenseOutput&) {
                        max_err = std::max(max_err, std::abs(z[0] - std::sin(t)));
                      });
  REQUIRE(r.status().ok());
  INFO("max error " << max_err << ", steps " << r.stats().steps << ", rhs "
                    << r.stats().rhs_evals << ", jac " << r.stats().jacobian_evals);
  // For hλ ≫ 1 the error of y = g is damped within a step (|e_{n+1}| ≈ |τ|/(h|λ|)), so the
  // global error is at most the local error: a few rtol (atol = rtol, |sin| ≤ 1).
  CHECK(max_err <= 10.0 * kRtol);
  // Stiffness handled: steps are set by sin t alone (order 5 at rtol 1e-6: h ~ 0.1, plus the
  // start-up), a couple of hundred on [0, 10]. An explicit method needs h < 2/|λ| = 2e-6: 5e6.
  CHECK(r.stats().steps <= 300);
  CheckEvaluationCounts(sys, r, method, jac);
}

TEST_CASE("NDF: an exact Jacobian gives the difference-quotient solution within tolerance",
          "[ndf]") {
  struct Case {
    const char* name;
    std::function<std::unique_ptr<CountedSystem>(bool)> make;
    Vec z0;
    double t_end;
    double rtol, atol;
  };
  const std::vector<Case> cases = {
      {"Prothero-Robinson",
       [](bool j) { return std::make_unique<ProtheroRobinson>(-1e6, ProtheroRobinson::G::kSin, j); },
       Vec::Constant(1, 0.0), 10.0, 1e-6, 1e-6},
      {"stiff linear", [](bool j) { return std::make_unique<StiffLinear>(j); },
       (Vec(2) << 2.0, 0.0).finished(), 10.0, 1e-8, 1e-14},
      {"Robertson", [](bool j) { return std::make_unique<Robertson>(j); }, Robertson::Start(),
       40.0, 1e-7, 1e-12},
      {"Van der Pol", [](bool j) { return std::make_unique<VanDerPol>(j); }, VanDerPol::Start(),
       3000.0, 1e-6, 1e-8},
  };
  for (const Case& c : cases) {
    INFO(c.name);
    const auto dq_sys = c.make(false);
    const auto exact_sys = c.make(true);
    const IntegratorOptions o = Options(Method::kNdf, c.rtol, c.atol);
    const Run dq = Solve(*dq_sys, c.z0, 0.0, c.t_end, o);
    const Run exact = Solve(*exact_sys, c.z0, 0.0, c.t_end, o);
    REQUIRE(dq.status().ok());
    REQUIRE(exact.status().ok());
    const int n = dq_sys->size();
    INFO("DQ: steps " << dq.stats().steps << " rhs " << dq.stats().rhs_evals << " jac "
                      << dq.stats().jacobian_evals << "; exact: steps " << exact.stats().steps
                      << " rhs " << exact.stats().rhs_evals << " jac "
                      << exact.stats().jacobian_evals);
    // Same solution within the tolerance: both runs make local errors ≤ ~rtol and differ only in
    // the Newton iteration matrix (the DQ Jacobian is good to ~√ε ‖J‖), which changes iteration
    // counts and so the step sequence, but not what each step is accurate to. The two answers
    // then differ by at most the sum of their global errors, ≤ 1e3 (atol + rtol |z|) on these
    // problems (the Van der Pol case's bound; the others are 10x tighter).
    for (int i = 0; i < n; ++i) {
      const double scale = c.atol + c.rtol * std::abs(exact.z()[i]);
      INFO("component " << i << ": " << dq.z()[i] << " vs " << exact.z()[i]);
      CHECK(std::abs(dq.z()[i] - exact.z()[i]) <= 1e3 * scale);
    }
    // The statistics count what the system saw.
    CHECK(dq.stats().rhs_evals == dq_sys->rhs_calls);
    CHECK(exact.stats().rhs_evals == exact_sys->rhs_calls);
    CHECK(dq_sys->jacobian_calls == 0);
    CHECK(exact.stats().jacobian_evals == exact_sys->jacobian_calls);
    CHECK(exact.stats().jacobian_evals >= 1);
    CHECK(dq.stats().jacobian_evals >= 1);
    // A difference-quotient Jacobian costs at least n evaluations (one per column), each step at
    // least one (the first Newton iteration).
    CHECK(dq.stats().rhs_evals >= dq.stats().steps + n * dq.stats().jacobian_evals);
  }
}

TEST_CASE("NDF: an exact Jacobian costs no RHS evaluations", "[ndf]") {
  // On StiffDiagonal the difference quotients are exact, so both runs are the same computation
  // (checked: same steps, same states bit for bit) except for the evaluations the difference
  // quotients make. Anything else — an exact Jacobian that still costs evaluations, or DQ
  // evaluations not counted — shows up in the difference of the counts.
  StiffDiagonal dq_sys(false);
  const StiffDiagonal exact_sys(true);
  dq_sys.log_calls = true;
  const Vec z0 = (Vec(2) << 1.0, 1.0).finished();
  const IntegratorOptions o = Options(Method::kNdf, 1e-7, 1e-12);
  const Run dq = Solve(dq_sys, z0, 0.0, 10.0, o);
  const Run exact = Solve(exact_sys, z0, 0.0, 10.0, o);
  REQUIRE(dq.status().ok());
  REQUIRE(exact.status().ok());
  INFO("DQ: steps " << dq.stats().steps << " rhs " << dq.stats().rhs_evals << " jac "
                    << dq.stats().jacobian_evals << "; exact: steps " << exact.stats().steps
                    << " rhs " << exact.stats().rhs_evals << " jac "
                    << exact.stats().jacobian_evals);
  CHECK(dq.rec.t_rights == exact.rec.t_rights);
  CHECK(dq.rec.z_all == exact.rec.z_all);
  CHECK(dq.stats().jacobian_evals == exact.stats().jacobian_evals);
  CHECK(exact.stats().jacobian_evals == exact_sys.jacobian_calls);
  CHECK(dq.stats().rhs_evals == dq_sys.rhs_calls);
  CHECK(exact.stats().rhs_evals == exact_sys.rhs_calls);
  const long extra = dq.stats().rhs_evals - exact.stats().rhs_evals;
  const long n = 2, jac = dq.stats().jacobian_evals;
  REQUIRE(jac >= 1);
  // How many evaluations one DQ Jacobian costs: n (forward differences reusing a value F(t, y)
  // the solver has), n + 1 (evaluating F(t, y) for it), 2n (central differences). The DQ run's
  // log tells the second apart: a base call (t, y) followed by (t, y + δ0 e0) and (t, y + δ1 e1)
  // — consecutive calls at one t that differ from the first in exactly component 0, then exactly
  // component 1 (Newton iterates at one t differ from each other in component 0 at least).
  const auto& c = dq_sys.calls;  // t, z0, z1 per call
  long base_evaluated = 0;
  for (std::size_t i = 0; i + 8 < c.size(); i += 3) {
    const double* a = &c[i];
    const double* b = &c[i + 3];
    const double* d = &c[i + 6];
    if (a[0] == b[0] && a[0] == d[0] && b[1] != a[1] && b[2] == a[2] && d[1] == a[1] &&
        d[2] != a[2]) {
      ++base_evaluated;
    }
  }
  INFO("DQ Jacobians evaluating their base point: " << base_evaluated << " of " << jac);
  if (base_evaluated == jac) {
    CHECK(extra == (n + 1) * jac);  // then the exact Jacobian cost nothing
  } else {
    CHECK(base_evaluated == 0);
    CHECK(extra % jac == 0);
    CHECK(extra / jac >= n);
    CHECK(extra / jac <= 2 * n);
  }
  // The solution: e^{−t} (the fast mode is ~0), to 300 rtol as in the closed-form case.
  CHECK(std::abs(exact.z()[0] / std::exp(-10.0) - 1.0) <= 300 * o.rtol);
  CHECK(std::abs(exact.z()[1]) <= 1e-12);
}

// ---------------------------------------------------------------------------------------------
// 3. Observed order of convergence
// ---------------------------------------------------------------------------------------------

namespace {
// The fixed-step runs of the order tests.
//
// The problem: y' = −(y − e^t) + e^t, y(0) = 1, y = e^t, on [0, 20], every step capped at h
// (max_step = initial_step = h), max_order = k.
//
// Why this problem. (a) The start-up: every method starts at order 1 (and here also rejects
// steps until the order has risen), making local errors far larger than the O(h^{k+1}) of the
// order-k steps measured. An error made at s is damped by e^{−(t − s)} while y grows like e^t,
// so its contribution to the *relative* error at t is e^{−2(t − s)}: the start-up's (all within
// t < 2) is below e^{−32} ≈ 1e-14 of itself at t ≥ 18, far below the errors measured.
// (b) The order selection: all derivatives of e^t are e^t, so the error estimates relative to
// rtol |y| are constant in time and the method settles on one order for good (with sin t, whose
// derivatives cross zero, the order-(k−1) estimate drops near those zeros and the selection steps
// down now and then: the measured slopes were erratic with it).
//
// The tolerance: rtol = 5 h^{k+1}. The predictor's error for equal steps is h^{k+1} y^{(k+1)},
// so the order-k estimate is C_k h^{k+1} |y| / (rtol |y|) = C_k / 5 (C_k the error constant,
// 0.1–0.5 for NDF and BDF, k ≤ 5): every step of size h passes the error test at order k with
// room to grow (CVODE only lengthens a step by ≥ 1.5x, so it needs that room to come back to the
// cap after a start-up rejection), while a lower order's estimate ~ C_{k−1}/(5h) is larger and the
// selection settles on order k. So the cap h is what binds — checked here directly; the order is
// checked through the slope. (Measured: the NDF's slopes are the same with factors 1 to 5 in
// place of 5; with 2 or 3 CVODE stays below the cap.) The steady relative error is then
// ≈ C_k h^{k+1}/h divided by the relative damping rate 2: it falls like h^k.
//
// Returns the largest relative error over the steps of [18, 20].
double FixedStepError(Method method, int k, double h) {
  constexpr double kT = 20.0;
  const ProtheroRobinsonExp sys;
  IntegratorOptions o = Options(method, 5.0 * std::pow(h, k + 1), 1e-14);
  o.max_order = k;
  o.max_step = h;
  o.initial_step = h;
  double err = 0.0;
  double max_dev = 0.0;  // the largest |(t_right − t_left) − h| over the measured window
  double max_h = 0.0;    // the largest step anywhere
  const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, kT, o,
                      [&](double tl, double tr, const double* z, const DenseOutput&) {
                        max_h = std::max(max_h, tr - tl);
                        if (tl < kT - 2.0 || tr == kT) return;  // the last step may be cut
                        max_dev = std::max(max_dev, std::abs(tr - tl - h));
                        err = std::max(err, std::abs(z[0] / std::exp(tr) - 1.0));
                      });
  INFO(ToString(method) << ", max_order " << k << ", h " << h << ", rtol " << o.rtol
                        << ": max relative error on [18, 20] " << err << ", steps "
                        << r.stats().steps << ", error-test failures "
                        << r.stats().error_test_failures << ", max |dt - h| " << max_dev);
  REQUIRE(r.status().ok());
  // The cap binds: in the window every step is h, up to the round-off of t + h (t ≤ 20), and no
  // step anywhere is longer.
  CHECK(max_dev <= 1e-12);
  CHECK(max_h <= h + 1e-12);
  REQUIRE(err > 0.0);
  return err;
}
}  // namespace

TEST_CASE("NDF: observed order of convergence with max_order = k", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  const int k = GENERATE(1, 2, 3, 4, 5);
  INFO("method " << ToString(method) << ", max_order " << k);
  // The coarsest h: the error ≫ round-off (≥ 1e-9 relative) at the finest, |λ| h ≤ 0.2, and
  // rtol = 5 h² ≤ 1e-2 for k = 1.
  const double h0 = k == 1 ? 0.04 : k <= 3 ? 0.1 : 0.2;
  std::vector<double> log_h, log_err;
  for (int halvings = 0; halvings < 4; ++halvings) {
    const double h = h0 / std::pow(2.0, halvings);
    log_h.push_back(std::log2(h));
    log_err.push_back(std::log2(FixedStepError(method, k, h)));
  }
  // Least-squares slope of log2 err against log2 h, and the three successive ratios.
  const double n = double(log_h.size());
  double mh = 0, me = 0;
  for (std::size_t i = 0; i < log_h.size(); ++i) mh += log_h[i] / n, me += log_err[i] / n;
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < log_h.size(); ++i) {
    sxy += (log_h[i] - mh) * (log_err[i] - me);
    sxx += (log_h[i] - mh) * (log_h[i] - mh);
  }
  const double slope = sxy / sxx;
  std::vector<double> successive;
  for (std::size_t i = 1; i < log_err.size(); ++i) successive.push_back(log_err[i - 1] - log_err[i]);
  INFO("fitted order " << slope << ", successive " << successive[0] << " " << successive[1] << " "
                       << successive[2]);
  // ±0.3 on the fitted slope and ±0.5 on each halving: the corrections to e ≈ C h^k are of
  // relative size O(|λ| h) ≤ 0.2 and change by at most ~0.15 in log2 between halvings. A method
  // one order lower or higher than k misses by 1. (Measured, NDF: 1.004, 1.998, 2.996, 3.91,
  // 4.83; CVODE: 0.998, 1.97, 2.95, 3.86, 4.83.)
  CHECK(std::abs(slope - k) <= 0.3);
  for (double s : successive) CHECK(std::abs(s - k) <= 0.5);
}

TEST_CASE("NDF: error constants are the NDF's (against CVODE's BDF)", "[ndf]") {
  // Any κ gives an order-k method, so the order test cannot see a wrong κ; its error constant
  // can. The local truncation error of the order-k NDF is (κ_k γ_k + 1/(k+1)) h^{k+1} y^{(k+1)},
  // of the BDF 1/(k+1) h^{k+1} y^{(k+1)} (Shampine & Reichelt 1997, §2); on the same fixed-step
  // linear problem the global errors are in the same ratio, 1 + (k+1) κ_k γ_k:
  //   k = 1: 0.630, 2: 0.500, 3: 0.397, 4: 0.568, 5: 1 (κ_5 = 0: the NDF of order 5 is the BDF).
  // CVODE (the BDF, an independent implementation) supplies the denominator. Measured at the h
  // below: 0.631, 0.505, 0.402, 0.577, 1.000 — the O(h) corrections shrink with h (at twice the h
  // they are 0.632, 0.509, 0.408, 0.585). Within 5% of the prediction; a sign error in κ_k (ratio
  // 1.37, 1.5, 1.6, 1.43 for k ≤ 4) or the BDF in place of the NDF (ratio 1) is far outside.
  const int k = GENERATE(1, 2, 3, 4, 5);
  const double kappa[] = {0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0};
  double gamma = 0.0;
  for (int j = 1; j <= k; ++j) gamma += 1.0 / j;
  const double predicted = 1.0 + (k + 1) * kappa[k] * gamma;
  const double h = k == 1 ? 0.005 : k <= 3 ? 0.0125 : 0.025;
  const double ratio = FixedStepError(Method::kNdf, k, h) / FixedStepError(Method::kCvode, k, h);
  INFO("max_order " << k << ", h " << h << ": error ratio NDF/BDF " << ratio << ", predicted "
                    << predicted);
  CHECK(std::abs(ratio / predicted - 1.0) <= 0.05);
}

// ---------------------------------------------------------------------------------------------
// 4. Failure statuses
// ---------------------------------------------------------------------------------------------

TEST_CASE("NDF: every failure ends with its status, never an exception", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  IntegratorOptions o = Options(method, 1e-6, 1e-9);
  // A guard against a bug that would loop forever: no case here needs a tenth of this.
  o.max_rhs_evals = 1'000'000;
  o.max_steps = 200'000;

  SECTION("max_steps: a budget over the whole run") {
    o.max_steps = 25;
    const Oscillator sys;
    const Run r = Solve(sys, (Vec(2) << 1.0, 0.0).finished(), 0.0, 200.0, o);
    CHECK(r.status().code == SimStatusCode::kMaxStepsExceeded);
    CHECK(r.stats().steps <= 25);
    CHECK(r.rec.t_rights.size() <= 25);
    CHECK(r.status().t_reached < 200.0);
    REQUIRE_FALSE(r.rec.t_rights.empty());
    CHECK(r.status().t_reached == r.rec.t_rights.back());
    CHECK_THAT(r.status().message, Contains("max_steps"));
  }

  SECTION("max_rhs_evals: a budget over the whole run, Jacobians included") {
    o.max_rhs_evals = 60;
    const Oscillator sys;
    const Run r = Solve(sys, (Vec(2) << 1.0, 0.0).finished(), 0.0, 200.0, o);
    CHECK(r.status().code == SimStatusCode::kMaxStepsExceeded);
    CHECK_THAT(r.status().message, Contains("max_rhs_evals"));
    // The system itself was evaluated at most max_rhs_evals times; the refused call may be
    // counted in the statistics.
    CHECK(sys.rhs_calls <= 60);
    CHECK(r.stats().rhs_evals <= 61);
    CHECK(r.status().t_reached < 200.0);
    if (!r.rec.t_rights.empty()) CHECK(r.status().t_reached == r.rec.t_rights.back());
  }

  SECTION("max_rhs_evals = 1 ends the run at t0") {
    o.max_rhs_evals = 1;
    const Oscillator sys;
    const Run r = Solve(sys, (Vec(2) << 1.0, 0.0).finished(), 0.0, 1.0, o);
    CHECK(r.status().code == SimStatusCode::kMaxStepsExceeded);
    CHECK(sys.rhs_calls <= 1);
    CHECK(r.status().t_reached == 0.0);
    CHECK(r.rec.t_rights.empty());
  }

  SECTION("a NaN right-hand side: non_finite_state") {
    const NanAfter sys(0.5);
    const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, 2.0, o);
    CHECK(r.status().code == SimStatusCode::kNonFiniteState);
    CHECK_THAT(r.status().message, Contains("not finite near t = "));  // not "near at t ="
    // No step accepted past the point where F stops being finite …
    CHECK(r.status().t_reached <= 0.5);
    REQUIRE_FALSE(r.rec.t_rights.empty());
    CHECK(r.rec.t_rights.back() == r.status().t_reached);
    // … and the run got close to it: CVODE gives up after 10 failures (step × 0.25 each) within
    // one step of 0.5; the NDF halves the step down to its minimum 1e-12 × 2 and so creeps to
    // within ~1e-11 of 0.5 (1e-9 allows for the creep's last successful step).
    if (method == Method::kNdf) {
      CHECK(r.status().t_reached >= 0.5 - 1e-9);
    } else {
      CHECK(r.status().t_reached >= 0.4);
    }
    // The solution up to there is still e^{−t}.
    CHECK(r.z()[0] == Approx(std::exp(-r.status().t_reached)).epsilon(1e-4));
  }

  SECTION("NaN from the first evaluation") {
    const NanAfter sys(-1.0);
    const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, 2.0, o);
    CHECK(r.status().code == SimStatusCode::kNonFiniteState);
    CHECK(r.status().t_reached == 0.0);
    CHECK(r.rec.t_rights.empty());
  }

  SECTION("finite-time blow-up y' = y^2 stops just before t = 1") {
    const Blowup sys;
    const Run r = Solve(sys, Vec::Constant(1, 1.0), 0.0, 2.0, o);
    const double t = r.status().t_reached;
    REQUIRE(r.rec.t_rights.size() >= 2);
    const double y = r.z()[0];
    const double last_h = r.rec.t_rights.back() - r.rec.t_lefts.back();
    INFO("status " << ToString(r.status().code) << " at t = " << t << " (" << r.status().message
                   << "), y = " << y << ", last step " << last_h << ", steps "
                   << r.stats().steps << ", rhs " << r.stats().rhs_evals);
    CHECK((r.status().code == SimStatusCode::kStepSizeUnderflow ||
           r.status().code == SimStatusCode::kNonFiniteState));
    CHECK(t < 1.0);
    // The numerical solution has its own pole t* = t + 1/y (y ≈ 1/(t* − t) near it), displaced
    // from 1 by the accumulated global error: measured 1 − t* ≈ 1.2e-5 (NDF) and 2.1e-5 (CVODE)
    // at rtol 1e-6, i.e. 10–20 rtol relative to the unit distance. Check |t* − 1| ≤ 1e-4.
    CHECK(std::abs(t + 1.0 / y - 1.0) <= 1e-4);
    CHECK(t > 1.0 - 1e-4);
    // The min-step rule: the step needed near a pole is h ≈ c (t* − t), c = O(rtol^{1/(q+1)}),
    // so the run stops only when that reaches the minimum 1e-12 max(1, |t|) = 1e-12, with y
    // ~ 1e9 or more: y ≥ 1e8 and a last accepted step ≤ 1e-9 show it got there and did not give
    // up early. (And it stopped: not by the guard budgets.)
    CHECK(y >= 1e8);
    CHECK(last_h <= 1e-9);
    CHECK(r.stats().rhs_evals < 100'000);
    // Before the pole the solution is 1/(1 − t). The problem amplifies a relative error made at s
    // by (1 − s)/(1 − t) (δy/y obeys (δy/y)' = y δy/y), up to 10 at t = 0.9: at the steps up to
    // there (y ≤ 10) the relative error is ≲ 10 × the usual multiple of rtol; measured 1.0e-4
    // (NDF) and 1.8e-4 (CVODE). 1e-3 (1000 rtol).
    double worst = 0.0;
    for (std::size_t i = 0; i < r.rec.t_rights.size() && r.rec.t_rights[i] <= 0.9; ++i) {
      worst = std::max(worst, std::abs(r.rec.z_all[i] * (1.0 - r.rec.t_rights[i]) - 1.0));
    }
    CHECK(worst <= 1e-3);
  }

  SECTION("error-test failures: max_error_test_failures = 1 at a kink of the RHS") {
    const Kink sys;
    const Run loose = Solve(sys, Vec::Constant(1, 0.0), 0.0, 1.0, o);
    INFO("default: " << ToString(loose.status().code) << " etf "
                     << loose.stats().error_test_failures);
    // With the default 20 failures allowed the kink is stepped over …
    REQUIRE(loose.status().ok());
    CHECK(loose.z()[0] == Approx(0.0).margin(1e-5));
    CHECK(loose.stats().error_test_failures >= 1);
    // … with one, the first failure ends the run before the kink.
    o.max_error_test_failures = 1;
    const Run r = Solve(sys, Vec::Constant(1, 0.0), 0.0, 1.0, o);
    INFO("status " << ToString(r.status().code) << " at t = " << r.status().t_reached << ": "
                   << r.status().message);
    CHECK(r.status().code == SimStatusCode::kStepSizeUnderflow);
    CHECK(r.status().t_reached < 0.5);
    CHECK(r.stats().error_test_failures == 1);
  }
}

// ---------------------------------------------------------------------------------------------
// 5. Dense output and the observer
// ---------------------------------------------------------------------------------------------

TEST_CASE("The minimum step is set by the current time, not by the horizon", "[ndf]") {
  // The floor was 1e-12 max(1, |t_end|): a run over a long horizon could not take the short
  // steps a kink early on needs, and a loop failed at t = 66.8 s over 20 000 s where it passed
  // t = 200 s over 200 s. Now it is 1e-12 max(1, |t|) at the step's time. The kink of y' = ±1 at
  // t = 0.5, at rtol 1e-10 and atol 1e-12, needs steps near 1e-10 there (y ≈ 0.5): below the old
  // floor for a horizon of 10⁴ (1e-8), above the new one at t = 0.5 (1e-12).
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  const Kink sys;
  for (const double t_end : {1.0, 1e4}) {
    INFO("t_end " << t_end);
    double z_at_1 = std::numeric_limits<double>::quiet_NaN();
    const Run r = Solve(sys, Vec::Constant(1, 0.0), 0.0, t_end, Options(method, 1e-10, 1e-12),
                        [&](double t_left, double t_right, const double*, const DenseOutput& dense) {
                          if (t_left < 1.0 && 1.0 <= t_right) dense.At(1.0, 0, &z_at_1);
                        });
    INFO("status " << ToString(r.status().code) << " at t = " << r.status().t_reached << ": "
                   << r.status().message);
    REQUIRE(r.status().ok());
    CHECK(r.status().t_reached == t_end);
    // y(1) = 0 exactly (0.5 up, 0.5 down): both horizons resolve the kink to the tolerances.
    CHECK(std::abs(z_at_1) <= 1e-8);
  }
}

TEST_CASE("NDF: dense output against the closed form", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  constexpr double kTol = 1e-8;  // rtol = atol
  const Oscillator sys;          // z = (cos t, −sin t), z' = (−sin t, −cos t)
  const auto exact = [](double t, int k, int i) {
    return k == 0 ? (i == 0 ? std::cos(t) : -std::sin(t)) : (i == 0 ? -std::sin(t) : -std::cos(t));
  };
  // Inside a step the dense output's error is the error of the solution it interpolates (at
  // most the larger of the errors at the step's two ends, the oscillator neither damps nor
  // amplifies) plus the interpolation error of the step's polynomial. That is of the order of
  // the local error estimate (≤ the step's tolerance τ = atol + rtol |z|) for the value, and
  // one power of h less, ~τ/h, for the derivative: e.g. at order 1 the estimate is
  // 0.3 h² |z''| ≤ τ while the derivative of the line through two points is off by h |z''|/2
  // ≈ 1.6 τ/h at its ends — in the first steps (h ~ 1e-4) that is 1e-4, far above the global
  // error. The checks: value ≤ max(end errors) + 2 τ, derivative ≤ max(end errors) + 10 τ/h.
  double worst_value = 0.0, worst_derivative = 0.0;  // the excess over the end errors, in τ, τ/h
  double max_end_err = 0.0, max_ld = 0.0;
  long value_bad = 0, derivative_bad = 0, exact_end = 0, ld_true = 0, ld_false_left = 0;
  long steps_seen = 0, with_rate_same = 0, with_rate_points = 0;
  double prev_right = kNaN, err_left = 0.0;  // error at the step's left end (z0 is exact)
  bool increasing = true, contiguous = true;
  const Run r = Solve(
      sys, (Vec(2) << 1.0, 0.0).finished(), 0.0, 10.0, Options(method, kTol, kTol),
      [&](double tl, double tr, const double* z, const DenseOutput& dense) {
        ++steps_seen;
        increasing = increasing && tr > tl;
        if (steps_seen > 1) contiguous = contiguous && tl == prev_right;
        prev_right = tr;
        const double h = tr - tl;
        const double err_right =
            std::max(std::abs(z[0] - exact(tr, 0, 0)), std::abs(z[1] - exact(tr, 0, 1)));
        const double end_err = std::max(err_left, err_right);
        max_end_err = std::max(max_end_err, err_right);
        const double tau = kTol + kTol * std::max(std::abs(z[0]), std::abs(z[1]));
        double out[2], f[2];
        // At t_right with k = 0: the accepted solution itself, bit for bit.
        dense.At(tr, 0, out);
        exact_end += (out[0] == z[0] && out[1] == z[1]) ? 1 : 0;
        for (double theta : {0.0, 0.25, 0.5, 0.75, 1.0}) {
          const double t = tl + theta * h;
          // AtWithRate gives what At(t, 0) and At(t, 1) give, bit for bit.
          double both[2], rate[2], zero[2], one[2];
          dense.AtWithRate(t, both, rate);
          dense.At(t, 0, zero);
          dense.At(t, 1, one);
          ++with_rate_points;
          with_rate_same += (both[0] == zero[0] && both[1] == zero[1] && rate[0] == one[0] &&
                             rate[1] == one[1]) ? 1 : 0;
          for (int k = 0; k <= 1; ++k) {
            dense.At(t, k, out);
            const double e = std::max(std::abs(out[0] - exact(t, k, 0)),
                                      std::abs(out[1] - exact(t, k, 1)));
            if (k == 0) {
              worst_value = std::max(worst_value, (e - end_err) / tau);
              value_bad += e > end_err + 2.0 * tau ? 1 : 0;
            } else {
              worst_derivative = std::max(worst_derivative, (e - end_err) * h / tau);
              derivative_bad += e > end_err + 10.0 * tau / h ? 1 : 0;
            }
          }
        }
        // LastDerivative at t_right: F(t_right, ·) at the last Newton iterate.
        if (dense.LastDerivative(tr, out)) {
          ++ld_true;
          sys.F(tr, z, f);
          max_ld = std::max({max_ld, std::abs(out[0] - f[0]), std::abs(out[1] - f[1])});
        }
        // At t_left the last evaluation was not there (it was at t_right).
        if (!dense.LastDerivative(tl, out)) ++ld_false_left;
        err_left = err_right;
      });
  REQUIRE(r.status().ok());
  INFO("steps " << steps_seen << ", max global error " << max_end_err
                << ", interpolation excess: value " << worst_value << " tau, derivative "
                << worst_derivative << " tau/h; LastDerivative off by " << max_ld << " ("
                << ld_true << " true)");
  // The observer's contract.
  CHECK(r.rec.starts == 1);
  CHECK(r.rec.t_start == 0.0);
  CHECK(r.rec.z_start == std::vector<double>{1.0, 0.0});
  CHECK(r.rec.t_lefts.front() == 0.0);
  CHECK(r.rec.t_rights.back() == 10.0);
  CHECK(increasing);
  CHECK(contiguous);
  CHECK(steps_seen == r.stats().steps);
  // The dense output.
  CHECK(exact_end == steps_seen);
  CHECK(with_rate_same == with_rate_points);
  CHECK(value_bad == 0);
  CHECK(derivative_bad == 0);
  // The global error itself: no damping, so it grows about linearly over the 1.6 periods;
  // measured ≈ 110 rtol (NDF) and 70 rtol (CVODE) at t = 10. 1000 rtol.
  CHECK(max_end_err <= 1000.0 * kTol);
  // LastDerivative: the last evaluation is at the iterate before the last Newton correction;
  // when the iteration stops after one correction (CVODE does, on a linear problem) that is the
  // predictor, whose distance to z is the whole correction ≈ estimate / C_k ≲ τ / C_k ≤ 10 τ.
  // ‖∂F/∂z‖ = 1, so F there is within 10 τ ≤ 2e-7 of F(t_right, z). Measured: 2.9e-8 (CVODE,
  // 1.5 τ), ~1e-17 (NDF, which evaluates once more after the converged correction).
  CHECK(max_ld <= 10.0 * 2.0 * kTol);
  if (method == Method::kNdf) {
    // The NDF never offers one: its interpolant does not collocate F at t_right, and the checks
    // take dz/dt there from the polynomial (DenseOutput::LastDerivative, docs/theory.md §12).
    CHECK(ld_true == 0);
  } else {
    // CVODE interpolates to the stop time at the last step (its own tn may differ by round-off).
    CHECK(ld_true >= steps_seen - 1);
  }
  CHECK(ld_false_left == steps_seen);
}

TEST_CASE("NDF: Integrate() output grid against the closed form", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  constexpr double kRtol = 1e-8;
  const StiffLinear sys;
  const std::vector<double> grid = OutputGrid(5.0, 0.01);
  std::vector<double> seen;
  double max_rel = 0.0;
  const IntegrationResult res = Integrate(sys, (Vec(2) << 2.0, 0.0).finished(), grid,
                                          Options(method, kRtol, 1e-14),
                                          [&](double t, const double* z) {
                                            seen.push_back(t);
                                            if (t < 1e-3) return;
                                            const Vec e = StiffLinear::Exact(t);
                                            for (int i = 0; i < 2; ++i) {
                                              max_rel = std::max(max_rel, std::abs(z[i] - e[i]) / e[i]);
                                            }
                                          });
  REQUIRE(res.status.ok());
  CHECK(seen == grid);  // every output time, t_out[0] included, in order, exactly
  INFO("max relative error on the grid " << max_rel);
  // Grid values come from the dense output: the global relative error (≤ 300 rtol, see the
  // closed-form case) plus the interpolation error (~rtol): 301 rtol.
  CHECK(max_rel <= 301 * kRtol);
}

// ---------------------------------------------------------------------------------------------
// 6. Determinism
// ---------------------------------------------------------------------------------------------

TEST_CASE("NDF: two identical runs are bit-identical", "[ndf]") {
  const Method method = GENERATE(Method::kNdf, Method::kCvode);
  INFO("method " << ToString(method));
  const IntegratorOptions o = Options(method, 1e-6, 1e-10);
  const Robertson sys1, sys2;
  const Run a = Solve(sys1, Robertson::Start(), 0.0, 1e3, o);
  const Run b = Solve(sys2, Robertson::Start(), 0.0, 1e3, o);
  REQUIRE(a.status().ok());
  CHECK(b.status().code == a.status().code);
  CHECK(b.status().t_reached == a.status().t_reached);
  CHECK(b.stats().steps == a.stats().steps);
  CHECK(b.stats().rhs_evals == a.stats().rhs_evals);
  CHECK(b.stats().jacobian_evals == a.stats().jacobian_evals);
  CHECK(b.stats().error_test_failures == a.stats().error_test_failures);
  CHECK(b.stats().nonlinear_failures == a.stats().nonlinear_failures);
  CHECK(b.rec.t_rights == a.rec.t_rights);  // every step time, bit for bit
  REQUIRE(b.rec.z_all.size() == a.rec.z_all.size());
  CHECK(std::memcmp(b.rec.z_all.data(), a.rec.z_all.data(),
                    a.rec.z_all.size() * sizeof(double)) == 0);
}

// ---------------------------------------------------------------------------------------------
// 7. Validation
// ---------------------------------------------------------------------------------------------

TEST_CASE("NDF: max_order is validated", "[ndf]") {
  IntegratorOptions o;
  CHECK(o.method == Method::kNdf);  // the default method
  CHECK(o.max_order == 5);
  for (int bad : {0, 6, -1}) {
    o.max_order = bad;
    INFO("max_order " << bad);
    CHECK_THROWS_AS(o.Validate(), InvalidInput);
    CHECK_THROWS_WITH(o.Validate(), Contains("integrator.max_order = " + std::to_string(bad) + "."));
  }
  for (int good : {1, 5}) {
    o.max_order = good;
    CHECK_NOTHROW(o.Validate());
  }
  CHECK(ToString(Method::kNdf) == "ndf");
  CHECK(ParseMethod("ndf") == Method::kNdf);
  CHECK(ParseMethod("cvode") == Method::kCvode);
}
