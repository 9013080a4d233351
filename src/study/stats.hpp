#pragma once
// Honest statistics for study summaries.

#include <cstdint>
#include <vector>

namespace trackbound {

// Exact one-sided Clopper–Pearson upper confidence bound on a rate after `failures` in `trials`:
// the p with P(X ≤ failures | p) = 1 − confidence. For 0 failures it is 1 − (1 − confidence)^{1/n}.
double ClopperPearsonUpper(std::uint64_t failures, std::uint64_t trials, double confidence = 0.95);

// Quantile p ∈ [0, 1] of the finite values (linear interpolation between order statistics,
// Hyndman–Fan type 7, as numpy's default). NaN if there are no finite values.
double Quantile(std::vector<double> values, double p);
// Several quantiles with one sort, in place: values is consumed.
std::vector<double> Quantiles(std::vector<double> values, const std::vector<double>& ps);

}  // namespace trackbound
