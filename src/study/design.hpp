#pragma once
// Sampling designs: plain Monte Carlo, Latin hypercube and Sobol points, and the per-sample
// counter-based random stream (Philox4x64, Random123). Every number is a function of the
// (seed, sample index, ...) it is asked for, never of the order in which threads ask.

#include <cstdint>
#include <string>
#include <vector>

namespace trackbound {

enum class DesignKind { kMonteCarlo, kLatinHypercube, kSobol };
std::string ToString(DesignKind k);  // "mc", "lhs", "sobol"

// A uniform double in (0, 1) from the stream (seed, sample, stream), draw number k.
double StreamUniform(std::uint64_t seed, std::uint64_t sample, std::uint32_t stream, std::uint64_t k);

// Immutable after construction; Point() is const and thread-safe.
class Design {
 public:
  // For kSobol, scramble applies a random digital shift (XOR with a seed-derived word per
  // dimension), which keeps the net property; unscrambled points are the published sequence
  // (Joe–Kuo direction numbers, Boost.Random), starting after the origin.
  Design(DesignKind kind, int dims, std::uint64_t samples, std::uint64_t seed, bool scramble = true);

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
};

// Stream numbers used by the runner (so that new uses never collide with old ones).
inline constexpr std::uint32_t kStreamDesign = 0;
inline constexpr std::uint32_t kStreamDisturbance = 1;
inline constexpr std::uint32_t kStreamLhsPermutation = 2;
inline constexpr std::uint32_t kStreamSobolShift = 3;

}  // namespace trackbound
