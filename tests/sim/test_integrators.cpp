// Every integrator runs the same suite of reference systems with closed-form solutions, and the
// failure statuses are reported, never thrown.

#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "core/validate.hpp"
#include "sim/integrator.hpp"
#include "sim/simulate.hpp"

using namespace trackbound;
using Catch::Matchers::Contains;

namespace {

class Decay : public OdeSystem {  // ż = −λ z, z = e^{−λ t}
 public:
  explicit Decay(double lambda) : lambda_(lambda) {}
  int size() const override { return 1; }
  void Rhs(double, const double* z, double* dz) const override { dz[0] = -lambda_ * z[0]; }

 private:
  double lambda_;
};

class Oscillator : public OdeSystem {  // z = (cos t, −sin t)
 public:
  int size() const override { return 2; }
  void Rhs(double, const double* z, double* dz) const override {
    dz[0] = z[1];
    dz[1] = -z[0];
  }
};

// Stiff: ż = −1000 (z − cos t) − sin t has the exact solution z = cos t for z(0) = 1.
class StiffTracking : public OdeSystem {
 public:
  int size() const override { return 1; }
  void Rhs(double t, const double* z, double* dz) const override {
    dz[0] = -1000.0 * (z[0] - std::cos(t)) - std::sin(t);
  }
};

class NanAfter : public OdeSystem {  // the right-hand side becomes NaN for t > t_bad
 public:
  explicit NanAfter(double t_bad) : t_bad_(t_bad) {}
  int size() const override { return 1; }
  void Rhs(double t, const double* z, double* dz) const override {
    dz[0] = t > t_bad_ ? std::numeric_limits<double>::quiet_NaN() : -z[0];
  }

 private:
  double t_bad_;
};

class Chatter : public OdeSystem {  // ż = −sgn(z) 1e6: a relay no adaptive method steps over
 public:
  int size() const override { return 1; }
  void Rhs(double, const double* z, double* dz) const override { dz[0] = z[0] > 0 ? -1e6 : 1e6; }
};

struct Final {
  IntegrationResult result;
  std::vector<double> z;
  std::vector<double> t;
};

Final Run(const OdeSystem& sys, const Eigen::VectorXd& z0, double t_end, IntegratorOptions o) {
  Final f;
  const std::vector<double> grid = OutputGrid(t_end, t_end / 10.0);
  f.result = Integrate(sys, z0, grid, o, [&](double t, const double* z) {
    f.t.push_back(t);
    f.z.assign(z, z + sys.size());
  });
  return f;
}

}  // namespace

TEST_CASE("Every integrator solves the reference systems", "[integrators]") {
  const Method method = GENERATE(Method::kCvode, Method::kDopri5);
  INFO("method " << ToString(method));
  IntegratorOptions o;
  o.method = method;
  o.rtol = 1e-9;
  o.atol = 1e-12;
  // Global error of an adaptive method is a modest multiple of rtol over these horizons;
  // 1e-6 leaves room for that growth and still catches a wrong method or wiring.
  constexpr double kTol = 1e-6;

  SECTION("exponential decay") {
    const Final f = Run(Decay(2.0), Eigen::VectorXd::Constant(1, 1.0), 3.0, o);
    REQUIRE(f.result.status.ok());
    CHECK(f.z[0] == Approx(std::exp(-6.0)).epsilon(kTol));
    CHECK(f.t.size() == 11);  // observer called at every output time, t = 0 included
    CHECK(f.result.stats.rhs_evals > 0);
    CHECK(f.result.stats.steps > 0);
  }
  SECTION("harmonic oscillator over several periods") {
    Eigen::VectorXd z0(2);
    z0 << 1.0, 0.0;
    const Final f = Run(Oscillator(), z0, 20.0, o);
    REQUIRE(f.result.status.ok());
    CHECK(f.z[0] == Approx(std::cos(20.0)).margin(kTol));
    CHECK(f.z[1] == Approx(-std::sin(20.0)).margin(kTol));
  }
  SECTION("stiff tracking system") {
    const Final f = Run(StiffTracking(), Eigen::VectorXd::Constant(1, 1.0), 2.0, o);
    REQUIRE(f.result.status.ok());
    CHECK(f.z[0] == Approx(std::cos(2.0)).margin(kTol));
  }
  SECTION("a NaN right-hand side gives non_finite_state, not an exception") {
    IntegratorOptions loose = o;
    const Final f = Run(NanAfter(0.5), Eigen::VectorXd::Constant(1, 1.0), 2.0, loose);
    CHECK(f.result.status.code == SimStatusCode::kNonFiniteState);
    // Stopped between the last good output time (0.4) and the next one (0.6).
    CHECK(f.result.status.t_reached < 0.6);
    CHECK(f.result.status.t_reached >= 0.4);
    CHECK(f.t.back() == Approx(0.4));  // the observer saw no output past the failure
    CHECK_THAT(f.result.status.message, Contains("not finite"));
  }
  SECTION("the step budget is a budget over the whole run") {
    IntegratorOptions small = o;
    small.max_steps = 25;
    const Final f = Run(Oscillator(), (Eigen::VectorXd(2) << 1.0, 0.0).finished(), 200.0, small);
    CHECK(f.result.status.code == SimStatusCode::kMaxStepsExceeded);
    CHECK(f.result.stats.steps <= 25);
    CHECK(f.result.status.t_reached < 200.0);
  }
  SECTION("a relay right-hand side ends with a status") {
    IntegratorOptions budget = o;
    budget.max_steps = 5000;
    const Final f = Run(Chatter(), Eigen::VectorXd::Constant(1, 0.5), 1.0, budget);
    CHECK_FALSE(f.result.status.ok());
    CHECK(f.result.status.t_reached < 1.0);
  }
  SECTION("max_step limits the step size") {
    IntegratorOptions capped = o;
    capped.max_step = 0.01;
    const Final f = Run(Decay(1.0), Eigen::VectorXd::Constant(1, 1.0), 1.0, capped);
    REQUIRE(f.result.status.ok());
    CHECK(f.result.stats.steps >= 100);
  }
}

TEST_CASE("A non-finite initial state is reported", "[integrators]") {
  const Final f = Run(Decay(1.0), Eigen::VectorXd::Constant(1, std::nan("")), 1.0, {});
  CHECK(f.result.status.code == SimStatusCode::kNonFiniteState);
}

TEST_CASE("Integrator options are validated", "[integrators]") {
  IntegratorOptions o;
  o.rtol = -1e-6;
  REQUIRE_THROWS_WITH(o.Validate(), Contains("integrator.rtol = -1e-06.") && Contains("rtol > 0"));
  o = {};
  o.atol = 0.0;
  REQUIRE_THROWS_WITH(o.Validate(), Contains("integrator.atol"));
  o = {};
  o.max_steps = 0;
  REQUIRE_THROWS_WITH(o.Validate(), Contains("integrator.max_steps"));
  o = {};
  o.max_step = -1.0;
  REQUIRE_THROWS_WITH(o.Validate(), Contains("integrator.max_step"));
  CHECK(ParseMethod("ndf") == Method::kNdf);
  CHECK(ParseMethod("cvode") == Method::kCvode);
  CHECK(ParseMethod("bdf") == Method::kCvode);  // CVODE's name before the NDF
  CHECK(ToString(Method::kNdf) == "ndf");
  CHECK(ToString(Method::kCvode) == "cvode");
  CHECK(IntegratorOptions{}.method == Method::kNdf);
  // A confirmation rerun never uses the first run's implementation: CVODE after the NDF or
  // Dormand-Prince, the NDF after CVODE (which was confirmed by CVODE itself).
  SimulationOptions first;
  first.integrator.method = Method::kNdf;
  const SimulationOptions tight = ConfirmationOptions(first);
  CHECK(tight.integrator.method == Method::kCvode);
  CHECK(tight.integrator.rtol == first.integrator.rtol / 100.0);
  CHECK(tight.integrator.atol == first.integrator.atol / 100.0);
  first.integrator.method = Method::kDopri5;
  CHECK(ConfirmationOptions(first).integrator.method == Method::kCvode);
  first.integrator.method = Method::kCvode;
  const SimulationOptions after_cvode = ConfirmationOptions(first);
  CHECK(after_cvode.integrator.method == Method::kNdf);
  // The third run of the decision table: 100x tighter than the rerun, with the rerun's method.
  const SimulationOptions third = ConfirmationOptions(after_cvode, Method::kCvode);
  CHECK(third.integrator.method == Method::kNdf);
  CHECK(third.integrator.rtol == after_cvode.integrator.rtol / 100.0);
  CHECK(ConfirmationOptions(tight, Method::kNdf).integrator.method == Method::kCvode);
  CHECK(ParseMethod("dopri5") == Method::kDopri5);
  CHECK_FALSE(ParseMethod("sdirk").has_value());
  CHECK_FALSE(ParseMethod("rk4").has_value());
}

TEST_CASE("Output grid ends exactly at the horizon", "[simulate]") {
  const std::vector<double> g = OutputGrid(20.0, 0.01);
  CHECK(g.size() == 2001);
  CHECK(g.front() == 0.0);
  CHECK(g.back() == 20.0);
  const std::vector<double> g2 = OutputGrid(1.0, 0.3);
  CHECK(g2 == std::vector<double>{0.0, 0.3, 0.6, 0.8999999999999999, 1.0});
}
