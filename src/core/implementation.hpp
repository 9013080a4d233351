#pragma once
// How the controller (21)-(22) is implemented: on a computer that samples X, holds its output,
// delays it, and drives an actuator that saturates, rate-limits and lags (docs/theory.md §15).
// Theorem 1 covers none of this: a loop with an implementation is simulated by SimulateSampled
// (src/sim/sampled.hpp) and its runs are classed outside_theorem, never holds or violates.
//
// Numeric core: no I/O.

#include <limits>
#include <string>
#include <vector>

#include "core/reference.hpp"

namespace trackbound {

inline constexpr int kMaxNoiseComponents = 64;

struct Implementation {
  // Zero-order hold of v: the controller runs at t_k = k T from X(t_k) (plus noise) and t_k.
  // T = 0: no implementation (the theorem's continuous loop); every other effect needs T > 0.
  double sample_period = 0.0;
  // v(t − τ): the value computed at t_k is applied from t_k + τ on (any τ ≥ 0, not only multiples
  // of T); before the first one arrives the actuator receives v = 0.
  double input_delay = 0.0;
  // |v| ≤ v_max, applied to each computed value (before the rate limit).
  double saturation = std::numeric_limits<double>::infinity();
  // |v_k − v_{k−1}| ≤ rate_limit · T between consecutive held values (a discrete rate limiter).
  double rate_limit = std::numeric_limits<double>::infinity();
  // τ_a ẇ = v − w: the actuator (2)/(3) is driven by w, not v. 0: no lag.
  double actuator_lag = 0.0;
  // Measurement noise on each X_i: band-limited, n_i(t) = Σ_m A sin(ω_m t + φ_im) with
  // ω_m = bandwidth (m − ½)/M and A = rms √(2/M); phases from the sample's own stream.
  double noise_rms = 0.0;
  double noise_bandwidth = 100.0;  // rad/s
  int noise_components = 16;       // M
  std::vector<std::vector<Sinusoid>> noise;  // per state component (filled by the study)

  bool Active() const { return sample_period > 0.0; }
  // "sample_period 0.001 s, input_delay 0.005 s, ..." of the effects present.
  std::string Describe() const;
  // Throws InvalidInput naming the field (implementation.*).
  void Validate() const;
  // n_i(t); 0 without noise.
  double Noise(int i, double t) const;
};

}  // namespace trackbound
