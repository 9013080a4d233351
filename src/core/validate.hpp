#pragma once
// Ceres-style messages for invalid parameters: "<field> = <value>. Violated constraint: <rule>".

#include <charconv>
#include <sstream>
#include <stdexcept>
#include <string>

namespace trackbound {

// Bad user input, detected before any simulation. Callers at the edge map it to exit code 2.
class InvalidInput : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// The shortest text that reads back as the same double (1e-06, 0.1, 3.1635).
inline std::string FormatValue(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}
template <class V>
std::string FormatValue(const V& v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

template <class V>
[[noreturn]] void ThrowViolation(const std::string& field, const V& value,
                                 const std::string& constraint) {
  throw InvalidInput(field + " = " + FormatValue(value) + ". Violated constraint: " + constraint);
}

}  // namespace trackbound
