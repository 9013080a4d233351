#include "study/distribute.hpp"

#include <stdexcept>

namespace trackbound {

void Unpacker::Need(std::size_t n) const {
  if (pos_ + n > bytes_.size()) throw std::runtime_error("Unpacker: truncated message");
}

}  // namespace trackbound
