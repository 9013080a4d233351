#include "study/design.hpp"

#include <Random123/philox.h>

#include <boost/random/sobol.hpp>
#include <numeric>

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
    if (samples > 0xffffffffULL) ThrowViolation("study.samples", samples, "< 2^32 for lhs");
    permutations_.resize(static_cast<std::size_t>(dims));
    for (int j = 0; j < dims; ++j) {
      std::vector<std::uint32_t>& p = permutations_[static_cast<std::size_t>(j)];
      p.resize(samples);
      std::iota(p.begin(), p.end(), 0u);
      // Fisher–Yates driven by the (seed, dimension) stream.
      for (std::uint64_t i = samples - 1; i > 0; --i) {
        const std::uint64_t r = StreamWord(seed, static_cast<std::uint64_t>(j),
                                           kStreamLhsPermutation, samples - 1 - i);
        const std::uint64_t k = r % (i + 1);  // bias < (i+1)/2^64: negligible
        std::swap(p[i], p[k]);
      }
    }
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

void Design::Point(std::uint64_t i, double* u) const {
  switch (kind_) {
    case DesignKind::kMonteCarlo:
      for (int j = 0; j < dims_; ++j) u[j] = StreamUniform(seed_, i, kStreamDesign, static_cast<std::uint64_t>(j));
      return;
    case DesignKind::kLatinHypercube:
      for (int j = 0; j < dims_; ++j) {
        const double jitter = StreamUniform(seed_, i, kStreamDesign, static_cast<std::uint64_t>(j));
        u[j] = (static_cast<double>(permutations_[static_cast<std::size_t>(j)][i]) + jitter) /
               static_cast<double>(samples_);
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
