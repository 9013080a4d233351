#pragma once
// Honest statistics for study summaries.

#include <cstdint>
#include <utility>
#include <vector>

namespace trackbound {

// Exact one-sided Clopper–Pearson upper confidence bound on a rate after `failures` in `trials`:
// the p with P(X ≤ failures | p) = 1 − confidence. For 0 failures it is 1 − (1 − confidence)^{1/n}.
double ClopperPearsonUpper(std::uint64_t failures, std::uint64_t trials, double confidence = 0.95);

// Quantile p ∈ [0, 1] of the finite values (linear interpolation between order statistics,
// Hyndman–Fan type 7, as numpy's default). NaN if there are no finite values.
double Quantile(std::vector<double> values, double p);
// Keeps the k largest finite ratios of (ratio, sample index) pairs, largest first, equal ratios by
// index, so the choice is deterministic. Used for a study's worst runs.
class WorstRuns {
 public:
  explicit WorstRuns(std::size_t k) : k_(k) {}
  void Add(double ratio, std::uint64_t index);
  std::vector<std::uint64_t> Indices() const;

 private:
  std::size_t k_;
  std::vector<std::pair<double, std::uint64_t>> best_;
};

// Several quantiles with one sort, in place: values is consumed.
std::vector<double> Quantiles(std::vector<double> values, const std::vector<double>& ps);

}  // namespace trackbound
