#include "sim/hysteresis_demo.hpp"

#include <cmath>

#include "sim/simulate.hpp"

namespace trackbound {

namespace {
class HysteresisSystem : public OdeSystem {
 public:
  HysteresisSystem(const BacklashHysteresis& p, double amplitude, double omega)
      : p_(p), amplitude_(amplitude), omega_(omega) {}
  int size() const override { return 1; }
  void Rhs(double t, const double* z, double* dz) const override {
    const double v = amplitude_ * std::sin(omega_ * t);
    const double v_rate = amplitude_ * omega_ * std::cos(omega_ * t);
    dz[0] = p_.Rate(v, v_rate, z[0]);  // (2)
  }

 private:
  BacklashHysteresis p_;
  double amplitude_, omega_;
};
}  // namespace

HysteresisRun SimulateHysteresis(const BacklashHysteresis& params, double amplitude, double omega,
                                 double horizon, double output_dt,
                                 const IntegratorOptions& options) {
  const HysteresisSystem system(params, amplitude, omega);
  HysteresisRun run;
  const std::vector<double> grid = OutputGrid(horizon, output_dt);
  const IntegrationResult r = Integrate(system, Eigen::VectorXd::Constant(1, params.u0), grid,
                                        options, [&](double t, const double* z) {
                                          run.t.push_back(t);
                                          run.v.push_back(amplitude * std::sin(omega * t));
                                          run.u.push_back(z[0]);
                                        });
  run.status = r.status;
  run.stats = r.stats;
  return run;
}

}  // namespace trackbound
