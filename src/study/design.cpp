#include "study/design.hpp"

#include <Random123/philox.h>

#include <boost/random/sobol.hpp>

#include "core/validate.hpp"

namespace trackbound {

std::string ToString(DesignKind k) {
  switch (k) {
    case DesignKind::kMonteCarlo: return "mc";
    case DesignKind::kLatinHypercube: return "lhs";
    case DesignKind::kSobol: return "sobol";
  }
  return "?";
}

namespace {
std::uint64_t StreamWord(std::uint64_t seed, std::uint64_t sample, std::uint32_t stream,
                         std::uint64_t k) {
  r123::Philox4x64 philox;
  const r123::Philox4x64::ctr_type ctr = {{sample, stream, k / 4, 0}};
  const r123::Philox4x64::key_type key = {{seed, 0x7472616b626f756eULL}};  // "trakboun"
  return philox(ctr, key)[k % 4];
}

// 53 random bits, centred in their interval: never 0, never 1.
double ToOpenUnit(std::uint64_t w) {
  return (static_cast<double>(w >> 11) + 0.5) * 0x1.0p-53;
}
}  // namespace

double StreamUniform(std::uint64_t seed, std::uint64_t sample, std::uint32_t stream, std::uint64_t k) {
  return ToOpenUnit(StreamWord(seed, sample, stream, k));
}

Design::Design(DesignKind kind, int dims, std::uint64_t samples, std::uint64_t seed, bool scramble)
    : kind_(kind), dims_(dims), samples_(samples), seed_(seed), scramble_(scramble) {
  if (dims < 0) ThrowViolation("design dimensions", dims, ">= 0");
  if (samples < 1) ThrowViolation("study.samples", samples, "samples >= 1");
  if (kind == DesignKind::kLatinHypercube) {
    while ((std::uint64_t{1} << (2 * half_bits_)) < samples) ++half_bits_;
  }
  if (kind == DesignKind::kSobol) {
    if (dims > 3667) ThrowViolation("design dimensions", dims, "<= 3667 for sobol");
    shifts_.assign(static_cast<std::size_t>(dims), 0);
    if (scramble) {
      for (int j = 0; j < dims; ++j) {
        shifts_[static_cast<std::size_t>(j)] =
            StreamWord(seed, static_cast<std::uint64_t>(j), kStreamSobolShift, 0);
      }
    }
  }
}

std::uint64_t Design::Stratum(int dim, std::uint64_t i) const {
  // A 4-round balanced Feistel network on 2·half_bits_ bits is a bijection of [0, 4^h); walking
  // the cycle until the value falls below N restricts it to a bijection of [0, N).
  const std::uint64_t mask = (std::uint64_t{1} << half_bits_) - 1;
  std::uint64_t x = i;
  do {
    std::uint64_t left = x >> half_bits_, right = x & mask;
    for (std::uint64_t round = 0; round < 4; ++round) {
      const std::uint64_t f =
          StreamWord(seed_, static_cast<std::uint64_t>(dim), kStreamLhsPermutation, (round << 32) | right) & mask;
      const std::uint64_t next = left ^ f;
      left = right;
      right = next;
    }
    x = (left << half_bits_) | right;
  } while (x >= samples_);
  return x;
}

void Design::Point(std::uint64_t i, double* u) const {
  switch (kind_) {
    case DesignKind::kMonteCarlo:
      for (int j = 0; j < dims_; ++j) u[j] = StreamUniform(seed_, i, kStreamDesign, static_cast<std::uint64_t>(j));
      return;
    case DesignKind::kLatinHypercube:
      for (int j = 0; j < dims_; ++j) {
        const double jitter = StreamUniform(seed_, i, kStreamDesign, static_cast<std::uint64_t>(j));
        u[j] = (static_cast<double>(Stratum(j, i)) + jitter) / static_cast<double>(samples_);
      }
      return;
    case DesignKind::kSobol: {
      if (dims_ == 0) return;
      boost::random::sobol engine(static_cast<std::size_t>(dims_));
      engine.seed(i);
      for (int j = 0; j < dims_; ++j) {
        const std::uint64_t w = static_cast<std::uint64_t>(engine()) ^ shifts_[static_cast<std::size_t>(j)];
        // Unscrambled points are dyadic rationals k/2^m; keep them exact, away from 0.
        u[j] = scramble_ ? ToOpenUnit(w) : static_cast<double>(w) * 0x1.0p-64;
        if (u[j] <= 0.0) u[j] = 0x1.0p-65;
      }
      return;
    }
  }
}

}  // namespace trackbound
