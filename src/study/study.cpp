#include "study/study.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace trackbound {

namespace {
void AddNoise(const StudySpec& spec, std::uint64_t sample, double rms, ClosedLoopConfig& c) {
  const int M = spec.noise.components;
  if (M <= 0) return;
  const double A = rms * std::sqrt(2.0 / M);
  for (int k = 0; k < M; ++k) {
    const double phase = 2.0 * M_PI * StreamUniform(spec.seed, sample, kStreamDisturbance, static_cast<std::uint64_t>(k));
    c.plant.disturbance.terms.push_back(
        Sinusoid{.amplitude = A, .omega = spec.noise.bandwidth * (k + 0.5) / M, .phase = phase});
  }
}

// u: the design's uniform point (nullptr: medians); direct: the values themselves instead.
ClosedLoopConfig Build(const StudySpec& spec, std::uint64_t sample, const double* u,
                       std::vector<double>* values, const double* direct = nullptr) {
  ClosedLoopConfig c = spec.base;
  if (values != nullptr) values->clear();
  int d = 0;
  for (const UncertainParameter& p : spec.parameters) {
    const double v = direct != nullptr ? direct[d]
                     : u == nullptr    ? Median(p.distribution)
                                       : InverseCdf(p.distribution, u[d]);
    ++d;
    p.apply(c, v);
    if (values != nullptr) values->push_back(v);
  }
  // Measurement noise of the implementation: its phases from the sample's own stream.
  Implementation& im = c.implementation;
  im.noise.clear();
  if (im.noise_rms > 0.0) {
    const int M = im.noise_components;
    const double A = im.noise_rms * std::sqrt(2.0 / M);
    for (int i = 0; i < c.plant.order; ++i) {
      std::vector<Sinusoid> terms;
      for (int k = 0; k < M; ++k) {
        const double phase = 2.0 * M_PI * StreamUniform(spec.seed, sample, kStreamMeasurementNoise,
                                                        static_cast<std::uint64_t>(i * M + k));
        terms.push_back(Sinusoid{.amplitude = A, .omega = im.noise_bandwidth * (k + 0.5) / M, .phase = phase});
      }
      im.noise.push_back(std::move(terms));
    }
  }
  if (spec.noise.components > 0) {
    double rms = 0.0;
    if (IsFixed(spec.noise.rms)) {
      rms = std::get<double>(spec.noise.rms);
    } else {
      rms = direct != nullptr ? direct[d] : u == nullptr ? Median(spec.noise.rms) : InverseCdf(spec.noise.rms, u[d]);
      if (values != nullptr) values->push_back(rms);
    }
    AddNoise(spec, sample, rms, c);
  }
  return c;
}
}  // namespace

ClosedLoopConfig SampleConfig(const StudySpec& spec, const Design& design, std::uint64_t i,
                              std::vector<double>* values) {
  std::vector<double> u(static_cast<std::size_t>(design.dims()));
  design.Point(i, u.data());
  return Build(spec, i, u.data(), values);
}

ClosedLoopConfig NominalConfig(const StudySpec& spec, std::vector<double>* values) {
  return Build(spec, 0, nullptr, values);
}

ClosedLoopConfig ConfigAt(const StudySpec& spec, const std::vector<double>& values,
                          std::uint64_t noise_sample) {
  if (values.size() != static_cast<std::size_t>(spec.dims())) {
    throw std::invalid_argument("ConfigAt: " + std::to_string(values.size()) + " values for " +
                                std::to_string(spec.dims()) + " uncertain parameters");
  }
  return Build(spec, noise_sample, nullptr, nullptr, values.data());
}

std::vector<std::string> ParameterNames(const StudySpec& spec) {
  std::vector<std::string> names;
  for (const UncertainParameter& p : spec.parameters) names.push_back(p.name);
  if (spec.noise.components > 0 && !IsFixed(spec.noise.rms)) names.push_back("noise_rms");
  return names;
}

namespace {
// An uncertain quantity of the [implementation] table (its study-file key).
bool OfImplementation(const UncertainParameter& p) { return p.key.rfind("implementation.", 0) == 0; }
}  // namespace

bool HasImplementation(const StudySpec& spec) {
  return spec.base.implementation.Active() ||
         std::any_of(spec.parameters.begin(), spec.parameters.end(), OfImplementation);
}

std::string DescribeImplementation(const StudySpec& spec) {
  std::string effects = spec.base.implementation.Describe();
  for (const UncertainParameter& p : spec.parameters) {
    if (OfImplementation(p)) {
      effects += (effects.empty() ? "" : ", ") + p.name + " " + Describe(p.distribution);
    }
  }
  return effects;
}

}  // namespace trackbound
