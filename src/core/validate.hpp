#pragma once
// Ceres-style messages for invalid parameters: "<field> = <value>. Violated constraint: <rule>".

#include <sstream>
#include <stdexcept>
#include <string>

namespace trackbound {

// Bad user input, detected before any simulation. Callers at the edge map it to exit code 2.
class InvalidInput : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

template <class V>
[[noreturn]] void ThrowViolation(const std::string& field, const V& value,
                                 const std::string& constraint) {
  std::ostringstream os;
  os.precision(17);
  os << field << " = " << value << ". Violated constraint: " << constraint;
  throw InvalidInput(os.str());
}

}  // namespace trackbound
