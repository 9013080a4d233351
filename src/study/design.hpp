#pragma once
// Sampling designs: plain Monte Carlo, Latin hypercube and Sobol points, and the per-sample
// counter-based random stream (Philox4x64, Random123). Every number is a function of the
// (seed, sample index, ...) it is asked for, never of the order in which threads ask.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace trackbound {

// Sampling designs (mc, lhs, sobol) and structured ones: a full-factorial grid over some axes with
// sampled points inside each cell, one-at-a-time steps around the nominal point (Dakota's
// centered_parameter_study), and the plans of global sensitivity analysis (study/sensitivity.hpp).
enum class DesignKind { kMonteCarlo, kLatinHypercube, kSobol, kGrid, kCentered, kSaltelli, kMorris };
std::string ToString(DesignKind k);  // "mc", "lhs", "sobol", "grid", "centered", "saltelli", "morris"
// Whether the design's runs follow from its layout (grid, centered, saltelli, morris) rather than
// from a sample count (mc, lhs, sobol).
bool IsStructured(DesignKind k);

class SaltelliPlan;
class MorrisPlan;

// What the structured designs need besides (kind, dims, seed). `base` is the design's own count:
// the samples per grid point (grid), the base rows N (saltelli), the trajectories r (morris).
struct DesignLayout {
  std::uint64_t base = 1;
  // grid: per dimension, the level count of a grid axis (>= 2), or 0 for a dimension sampled
  // inside every cell by a scrambled Sobol design of `base` points (the same points in every
  // cell: common random numbers, so cells differ only by their axes).
  std::vector<int> grid_levels;
  int centered_steps = 2;  // centered: steps on each side of the nominal per dimension, >= 1
  int morris_levels = 4;   // morris: grid levels p, even >= 2
};

// The number of runs of a design: samples (mc, lhs, sobol), cells x base (grid), 1 + 2 steps d
// (centered), N (d + 2) (saltelli), r (d + 1) (morris). Throws InvalidInput if it exceeds 2^62.
std::uint64_t DesignRuns(DesignKind kind, int dims, const DesignLayout& layout);

// The quantile range a centered design steps over: [kCenteredTail, 1 - kCenteredTail].
inline constexpr double kCenteredTail = 1e-3;

// A uniform double in (0, 1) from the stream (seed, sample, stream), draw number k.
double StreamUniform(std::uint64_t seed, std::uint64_t sample, std::uint32_t stream, std::uint64_t k);

// Immutable after construction; Point() is const and thread-safe.
class Design {
 public:
  // For kSobol, scramble applies a random digital shift (XOR with a seed-derived word per
  // dimension), which keeps the net property; unscrambled points are the published sequence
  // (Joe–Kuo direction numbers, Boost.Random), starting after the origin.
  Design(DesignKind kind, int dims, std::uint64_t samples, std::uint64_t seed, bool scramble = true);
  // A structured design (grid, centered, saltelli, morris), or a sampling one with samples =
  // layout.base; samples() is then DesignRuns(kind, dims, layout).
  Design(DesignKind kind, int dims, std::uint64_t seed, bool scramble, const DesignLayout& layout);

  int dims() const { return dims_; }
  std::uint64_t samples() const { return samples_; }
  DesignKind kind() const { return kind_; }
  // The design's point for sample i in (0, 1)^dims.
  void Point(std::uint64_t i, double* u) const;

 private:
  DesignKind kind_;
  int dims_;
  std::uint64_t samples_;
  std::uint64_t seed_;
  bool scramble_;
  // LHS: the stratum of sample i in dimension j is a pseudo-random permutation of [0, N) evaluated
  // on demand (a keyed Feistel network with cycle walking), so no O(N) table is stored.
  std::uint64_t Stratum(int dim, std::uint64_t i) const;
  int half_bits_ = 1;  // the Feistel network permutes [0, 4^half_bits_) ⊇ [0, N)
  std::vector<std::uint64_t> shifts_;                      // Sobol digital shift per dimension
  DesignLayout layout_;
  std::shared_ptr<const Design> inner_;          // grid: the points inside a cell
  std::vector<int> sampled_dims_;                // grid: the dimensions inner_ gives
  std::shared_ptr<const SaltelliPlan> saltelli_;
  std::shared_ptr<const MorrisPlan> morris_;
};

// Stream numbers used by the runner (so that new uses never collide with old ones).
inline constexpr std::uint32_t kStreamDesign = 0;
inline constexpr std::uint32_t kStreamDisturbance = 1;
inline constexpr std::uint32_t kStreamLhsPermutation = 2;
inline constexpr std::uint32_t kStreamSobolShift = 3;
inline constexpr std::uint32_t kStreamMeasurementNoise = 4;

}  // namespace trackbound
