#include "study/design.hpp"

#include <Random123/philox.h>

#include <boost/random/sobol.hpp>

#include "core/validate.hpp"
#include "study/sensitivity.hpp"

namespace trackbound {

std::string ToString(DesignKind k) {
  switch (k) {
    case DesignKind::kMonteCarlo: return "mc";
    case DesignKind::kLatinHypercube: return "lhs";
    case DesignKind::kSobol: return "sobol";
    case DesignKind::kGrid: return "grid";
    case DesignKind::kCentered: return "centered";
    case DesignKind::kSaltelli: return "saltelli";
    case DesignKind::kMorris: return "morris";
  }
  return "?";
}

bool IsStructured(DesignKind k) {
  return k == DesignKind::kGrid || k == DesignKind::kCentered || k == DesignKind::kSaltelli ||
         k == DesignKind::kMorris;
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

std::uint64_t DesignRuns(DesignKind kind, int dims, const DesignLayout& layout) {
  constexpr std::uint64_t kMax = std::uint64_t{1} << 62;
  const auto times = [&](std::uint64_t a, std::uint64_t b) {
    if (a != 0 && b > kMax / a) ThrowViolation("design runs", "more than 2^62", "a design of at most 2^62 runs");
    return a * b;
  };
  const auto d = static_cast<std::uint64_t>(dims);
  switch (kind) {
    case DesignKind::kGrid: {
      std::uint64_t cells = 1;
      for (int levels : layout.grid_levels) {
        if (levels > 0) cells = times(cells, static_cast<std::uint64_t>(levels));
      }
      return times(cells, layout.base);
    }
    case DesignKind::kCentered:
      return 1 + times(2 * static_cast<std::uint64_t>(layout.centered_steps), d);
    case DesignKind::kSaltelli: return times(layout.base, d + 2);
    case DesignKind::kMorris: return times(layout.base, d + 1);
    default: return layout.base;
  }
}

Design::Design(DesignKind kind, int dims, std::uint64_t seed, bool scramble, const DesignLayout& layout)
    : Design(kind == DesignKind::kMonteCarlo || kind == DesignKind::kLatinHypercube || kind == DesignKind::kSobol
                 ? kind
                 : DesignKind::kMonteCarlo,
             dims, DesignRuns(kind, dims, layout), seed, scramble) {
  kind_ = kind;
  layout_ = layout;
  switch (kind) {
    case DesignKind::kGrid: {
      if (static_cast<int>(layout.grid_levels.size()) != dims) {
        ThrowViolation("grid levels", layout.grid_levels.size(), "one entry per dimension, " + std::to_string(dims));
      }
      bool any = false;
      for (int j = 0; j < dims; ++j) {
        const int levels = layout.grid_levels[static_cast<std::size_t>(j)];
        if (levels == 0) sampled_dims_.push_back(j);
        else if (levels < 2) ThrowViolation("grid levels", levels, "levels >= 2");
        else any = true;
      }
      if (!any) ThrowViolation("study.design", "grid", "at least one grid axis { grid = [lo, hi], levels = N }");
      if (layout.base < 1) ThrowViolation("study.samples", layout.base, "samples per grid point >= 1");
      inner_ = std::make_shared<const Design>(DesignKind::kSobol, static_cast<int>(sampled_dims_.size()),
                                              layout.base, seed, scramble);
      break;
    }
    case DesignKind::kCentered:
      if (layout.centered_steps < 1) ThrowViolation("study.steps", layout.centered_steps, "steps >= 1");
      if (dims < 1) ThrowViolation("study.design", "centered", "at least one uncertain quantity to step");
      break;
    case DesignKind::kSaltelli:
      saltelli_ = std::make_shared<const SaltelliPlan>(dims, layout.base, seed, DesignKind::kSobol, scramble);
      break;
    case DesignKind::kMorris:
      morris_ = std::make_shared<const MorrisPlan>(dims, layout.base, layout.morris_levels, seed);
      break;
    default: break;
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
    case DesignKind::kGrid: {
      // Cell c = i / base, the last axis fastest (row-major); point i % base inside it.
      std::uint64_t c = i / layout_.base;
      for (int j = dims_ - 1; j >= 0; --j) {
        const int levels = layout_.grid_levels[static_cast<std::size_t>(j)];
        if (levels == 0) continue;
        const auto L = static_cast<std::uint64_t>(levels);
        u[j] = (static_cast<double>(c % L) + 0.5) / static_cast<double>(levels);  // Grid's level c % L
        c /= L;
      }
      std::vector<double> inner(sampled_dims_.size());
      if (!inner.empty()) inner_->Point(i % layout_.base, inner.data());
      for (std::size_t k = 0; k < sampled_dims_.size(); ++k) u[sampled_dims_[k]] = inner[k];
      return;
    }
    case DesignKind::kCentered: {
      for (int j = 0; j < dims_; ++j) u[j] = 0.5;
      if (i == 0) return;
      const auto S = static_cast<std::uint64_t>(layout_.centered_steps);
      const auto j = static_cast<int>((i - 1) / (2 * S));
      const auto m = static_cast<std::int64_t>((i - 1) % (2 * S));
      const std::int64_t k = m < static_cast<std::int64_t>(S) ? m - static_cast<std::int64_t>(S)
                                                             : m - static_cast<std::int64_t>(S) + 1;
      u[j] = 0.5 + static_cast<double>(k) / static_cast<double>(S) * (0.5 - kCenteredTail);
      return;
    }
    case DesignKind::kSaltelli: saltelli_->Point(i, u); return;
    case DesignKind::kMorris: morris_->Point(i, u); return;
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
