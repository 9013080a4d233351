#include "core/implementation.hpp"

#include <cmath>
#include <sstream>

#include "core/validate.hpp"

namespace trackbound {

std::string Implementation::Describe() const {
  std::ostringstream os;
  os.precision(6);
  const auto add = [&](const std::string& text) { os << (os.tellp() > 0 ? ", " : "") << text; };
  if (sample_period > 0.0) add("sample_period " + FormatValue(sample_period) + " s");
  if (input_delay > 0.0) add("input_delay " + FormatValue(input_delay) + " s");
  if (std::isfinite(saturation)) add("saturation |v| <= " + FormatValue(saturation));
  if (std::isfinite(rate_limit)) add("rate_limit " + FormatValue(rate_limit) + " per s");
  if (actuator_lag > 0.0) add("actuator_lag " + FormatValue(actuator_lag) + " s");
  if (noise_rms > 0.0) {
    add("measurement_noise rms " + FormatValue(noise_rms) + ", bandwidth " + FormatValue(noise_bandwidth) + " rad/s");
  }
  return os.str();
}

void Implementation::Validate() const {
  const auto nonnegative = [](const char* field, double x) {
    if (!(x >= 0.0 && std::isfinite(x))) ThrowViolation(field, x, "finite and >= 0");
  };
  nonnegative("implementation.sample_period", sample_period);
  nonnegative("implementation.input_delay", input_delay);
  nonnegative("implementation.actuator_lag", actuator_lag);
  nonnegative("implementation.measurement_noise.rms", noise_rms);
  if (!(saturation > 0.0)) ThrowViolation("implementation.saturation", saturation, "v_max > 0");
  if (!(rate_limit > 0.0)) ThrowViolation("implementation.rate_limit", rate_limit, "> 0 (per second)");
  if (!(noise_bandwidth > 0.0 && std::isfinite(noise_bandwidth))) {
    ThrowViolation("implementation.measurement_noise.bandwidth", noise_bandwidth, "finite and > 0 (rad/s)");
  }
  if (noise_components < 1 || noise_components > kMaxNoiseComponents) {
    ThrowViolation("implementation.measurement_noise.components", noise_components, "1 to 64");
  }
  const bool others = input_delay > 0.0 || std::isfinite(saturation) || std::isfinite(rate_limit) ||
                      actuator_lag > 0.0 || noise_rms > 0.0;
  if (sample_period == 0.0 && others) {
    ThrowViolation("implementation.sample_period", sample_period,
                   "> 0: delay, saturation, rate limit, lag and noise are simulated on the digital "
                   "controller, which needs its sample period");
  }
}

double Implementation::Noise(int i, double t) const {
  if (noise_rms == 0.0 || i >= static_cast<int>(noise.size())) return 0.0;
  double sum = 0.0;
  for (const Sinusoid& s : noise[static_cast<std::size_t>(i)]) sum += s.amplitude * std::sin(s.omega * t + s.phase);
  return sum;
}

}  // namespace trackbound
