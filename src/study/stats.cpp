#include "study/stats.hpp"

#include <algorithm>
#include <boost/math/special_functions/beta.hpp>
#include <cmath>
#include <limits>

namespace trackbound {

void WorstRuns::Add(double ratio, std::uint64_t index) {
  if (!std::isfinite(ratio) || k_ == 0) return;
  const auto before = [](const std::pair<double, std::uint64_t>& a,
                         const std::pair<double, std::uint64_t>& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  };
  const std::pair<double, std::uint64_t> item{ratio, index};
  if (best_.size() == k_ && !before(item, best_.back())) return;
  best_.insert(std::upper_bound(best_.begin(), best_.end(), item, before), item);
  if (best_.size() > k_) best_.pop_back();
}

std::vector<std::uint64_t> WorstRuns::Indices() const {
  std::vector<std::uint64_t> out;
  for (const auto& b : best_) out.push_back(b.second);
  return out;
}

double ClopperPearsonUpper(std::uint64_t failures, std::uint64_t trials, double confidence) {
  if (trials == 0) return 1.0;
  if (failures >= trials) return 1.0;
  // Upper limit = Beta quantile(confidence; x + 1, n − x).
  return boost::math::ibeta_inv(static_cast<double>(failures + 1),
                                static_cast<double>(trials - failures), confidence);
}

std::vector<double> Quantiles(std::vector<double> values, const std::vector<double>& ps) {
  values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
               values.end());
  std::vector<double> out;
  if (values.empty()) {
    out.assign(ps.size(), std::numeric_limits<double>::quiet_NaN());
    return out;
  }
  std::sort(values.begin(), values.end());
  for (double p : ps) {
    const double h = p * static_cast<double>(values.size() - 1);
    const auto lo = static_cast<std::size_t>(std::floor(h));
    const std::size_t hi = std::min(lo + 1, values.size() - 1);
    out.push_back(values[lo] + (h - static_cast<double>(lo)) * (values[hi] - values[lo]));
  }
  return out;
}

double Quantile(std::vector<double> values, double p) {
  return Quantiles(std::move(values), {p})[0];
}

}  // namespace trackbound
