#include "study/distribute.hpp"

#include <stdexcept>

namespace trackbound {

std::vector<std::size_t> LocalItems(const Distributor* d, std::size_t n) {
  std::vector<std::size_t> items;
  for (std::size_t j = 0; j < n; ++j) {
    if (d == nullptr || d->Mine(j)) items.push_back(j);
  }
  return items;
}

void ShareItems(Distributor* d, std::size_t n, bool to_all,
                const std::function<std::string(std::size_t)>& pack,
                const std::function<void(std::size_t, const std::string&)>& unpack) {
  if (d == nullptr || d->size() <= 1) return;
  std::vector<std::string> packed(n);
  for (std::size_t j : LocalItems(d, n)) packed[j] = pack(j);
  d->Exchange(packed, to_all);
  if (!to_all && !d->root()) return;
  for (std::size_t j = 0; j < n; ++j) {
    if (!d->Mine(j)) unpack(j, packed[j]);
  }
}

void Unpacker::Need(std::size_t n) const {
  if (pos_ + n > bytes_.size()) throw std::runtime_error("Unpacker: truncated message");
}

}  // namespace trackbound
