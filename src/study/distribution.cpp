#include "study/distribution.hpp"

#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/validate.hpp"

namespace trackbound {

namespace {
template <class... Ts>
struct Overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

// Keep u strictly inside (0, 1): the design never produces the endpoints on purpose, and the
// unbounded quantiles would be infinite there.
double Clamp01(double u) {
  constexpr double kTiny = 1e-16;
  return std::min(std::max(u, kTiny), 1.0 - kTiny);
}
}  // namespace

double NormalQuantile(double p) {
  return boost::math::quantile(boost::math::normal_distribution<double>(0.0, 1.0), p);
}
double NormalCdf(double x) {
  return boost::math::cdf(boost::math::normal_distribution<double>(0.0, 1.0), x);
}

bool IsFixed(const Uncertain& q) { return std::holds_alternative<double>(q); }

double InverseCdf(const Uncertain& q, double u) {
  u = Clamp01(u);
  return std::visit(
      Overloaded{
          [](double v) { return v; },
          [u](const Uniform& d) { return d.lo + u * (d.hi - d.lo); },
          [u](const Normal& d) { return d.mean + d.sd * NormalQuantile(u); },
          [u](const TruncatedNormal& d) {
            const double a = NormalCdf((d.lo - d.mean) / d.sd);
            const double b = NormalCdf((d.hi - d.mean) / d.sd);
            const double x = d.mean + d.sd * NormalQuantile(a + u * (b - a));
            return std::min(std::max(x, d.lo), d.hi);
          },
          [u](const LogUniform& d) {
            return std::exp(std::log(d.lo) + u * (std::log(d.hi) - std::log(d.lo)));
          },
          [u](const Choice& d) {
            const auto k = static_cast<std::size_t>(u * static_cast<double>(d.values.size()));
            return d.values[std::min(k, d.values.size() - 1)];
          },
          [u](const Grid& d) {
            const int j = static_cast<int>(u * d.levels);
            return d.Level(std::min(j, d.levels - 1));
          },
      },
      q);
}

double Grid::Level(int j) const {
  if (j <= 0) return lo;
  if (j >= levels - 1) return hi;
  const double f = static_cast<double>(j) / (levels - 1);
  return log ? std::exp(std::log(lo) + f * (std::log(hi) - std::log(lo))) : lo + f * (hi - lo);
}

double Median(const Uncertain& q) {
  if (const auto* c = std::get_if<Choice>(&q)) {
    // The values are listed in any order, so the middle of the list is not the median; an even
    // count has no middle value and takes the mean of the two (as numpy.median does).
    std::vector<double> v = c->values;
    std::sort(v.begin(), v.end());
    const std::size_t m = v.size() / 2;
    return v.size() % 2 == 1 ? v[m] : 0.5 * (v[m - 1] + v[m]);
  }
  if (const auto* g = std::get_if<Grid>(&q)) {
    if (g->levels % 2 == 1) return g->Level(g->levels / 2);
    return g->log ? std::sqrt(g->lo) * std::sqrt(g->hi) : 0.5 * (g->lo + g->hi);
  }
  return InverseCdf(q, 0.5);
}

std::pair<double, double> SearchRange(const Uncertain& q, double tail) {
  return std::visit(
      Overloaded{
          [](double v) { return std::pair{v, v}; },
          [](const Uniform& d) { return std::pair{d.lo, d.hi}; },
          [&](const Normal& d) {
            return std::pair{InverseCdf(d, tail), InverseCdf(d, 1.0 - tail)};
          },
          [](const TruncatedNormal& d) { return std::pair{d.lo, d.hi}; },
          [](const LogUniform& d) { return std::pair{d.lo, d.hi}; },
          [](const Choice& d) {
            const auto [lo, hi] = std::minmax_element(d.values.begin(), d.values.end());
            return std::pair{*lo, *hi};
          },
          [](const Grid& d) { return std::pair{d.lo, d.hi}; },
      },
      q);
}

std::pair<double, double> Support(const Uncertain& q) {
  if (std::holds_alternative<Normal>(q)) {
    return {-std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  }
  return SearchRange(q);  // the support itself for every bounded kind
}

void Validate(const Uncertain& q, const std::string& key) {
  const auto finite = [&](double v, const char* what) {
    if (!std::isfinite(v)) ThrowViolation(key + "." + what, v, "finite");
  };
  std::visit(
      Overloaded{
          [&](double v) { finite(v, "value"); },
          [&](const Uniform& d) {
            finite(d.lo, "uniform[0]");
            finite(d.hi, "uniform[1]");
            if (!(d.lo < d.hi)) {
              ThrowViolation(key, Describe(q), "uniform = [lo, hi] needs lo < hi");
            }
            // Drawn as lo + u (hi − lo): a width that overflows draws infinities.
            if (!std::isfinite(d.hi - d.lo)) ThrowViolation(key, Describe(q), "uniform = [lo, hi] needs hi - lo finite");
          },
          [&](const Normal& d) {
            finite(d.mean, "normal[0]");
            if (!(d.sd > 0.0) || !std::isfinite(d.sd)) {
              ThrowViolation(key, Describe(q), "normal = [mean, sd] needs sd > 0");
            }
          },
          [&](const TruncatedNormal& d) {
            finite(d.mean, "truncated_normal[0]");
            if (!(d.sd > 0.0) || !std::isfinite(d.sd)) {
              ThrowViolation(key, Describe(q), "truncated_normal = [mean, sd, lo, hi] needs sd > 0");
            }
            if (!(d.lo < d.hi)) {
              ThrowViolation(key, Describe(q), "truncated_normal = [mean, sd, lo, hi] needs lo < hi");
            }
            if (!(NormalCdf((d.hi - d.mean) / d.sd) - NormalCdf((d.lo - d.mean) / d.sd) > 1e-12)) {
              ThrowViolation(key, Describe(q), "truncation interval with probability > 1e-12");
            }
          },
          [&](const LogUniform& d) {
            if (!(d.lo > 0.0) || !(d.lo < d.hi) || !std::isfinite(d.hi)) {
              ThrowViolation(key, Describe(q), "log_uniform = [lo, hi] needs 0 < lo < hi");
            }
          },
          [&](const Choice& d) {
            if (d.values.empty()) ThrowViolation(key, Describe(q), "choice = [v1, ...] not empty");
            for (double v : d.values) finite(v, "choice");
          },
          [&](const Grid& d) {
            finite(d.lo, "grid[0]");
            finite(d.hi, "grid[1]");
            if (!(d.lo < d.hi)) ThrowViolation(key, Describe(q), "grid = [lo, hi] needs lo < hi");
            if (!std::isfinite(d.hi - d.lo)) ThrowViolation(key, Describe(q), "grid = [lo, hi] needs hi - lo finite");
            if (d.log && !(d.lo > 0.0)) ThrowViolation(key, Describe(q), "a log grid needs 0 < lo");
            if (d.levels < 2 || d.levels > kMaxGridLevels) {
              ThrowViolation(key + ".levels", d.levels, "2 <= levels <= " + std::to_string(kMaxGridLevels));
            }
          },
      },
      q);
}

std::string Describe(const Uncertain& q) {
  std::ostringstream os;
  os.precision(10);
  std::visit(Overloaded{
                 [&](double v) { os << v; },
                 [&](const Uniform& d) { os << "uniform [" << d.lo << ", " << d.hi << "]"; },
                 [&](const Normal& d) { os << "normal [" << d.mean << ", " << d.sd << "]"; },
                 [&](const TruncatedNormal& d) {
                   os << "truncated_normal [" << d.mean << ", " << d.sd << ", " << d.lo << ", "
                      << d.hi << "]";
                 },
                 [&](const LogUniform& d) { os << "log_uniform [" << d.lo << ", " << d.hi << "]"; },
                 [&](const Choice& d) {
                   os << "choice [";
                   for (std::size_t i = 0; i < d.values.size(); ++i) os << (i ? ", " : "") << d.values[i];
                   os << "]";
                 },
                 [&](const Grid& d) {
                   os << "grid [" << d.lo << ", " << d.hi << "], " << d.levels << " levels" << (d.log ? ", log" : "");
                 },
             },
             q);
  return os.str();
}

}  // namespace trackbound
