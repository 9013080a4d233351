#include "core/plant.hpp"

#include <cmath>

#include "core/actuator.hpp"
#include "core/validate.hpp"

namespace trackbound {

// In the expression syntax of study files (docs/study-files.md), so that the text can be pasted
// back as an expression.
std::string Regressor::Describe() const {
  const auto x = [](int idx) { return "x" + std::to_string(idx + 1); };
  switch (kind) {
    case RegressorKind::kSigmoid: return "sigmoid(" + x(i) + ")";
    case RegressorKind::kQuadraticSine: return "(" + x(j) + "^2 + 2*" + x(i) + ")*sin(" + x(j) + ")";
    case RegressorKind::kStateSinTime:
      return FormatValue(gain) + "*" + x(i) + "*sin(" + FormatValue(omega) + "*t)";
    case RegressorKind::kState: return x(i);
    case RegressorKind::kPower: return x(i) + "^" + std::to_string(power);
    case RegressorKind::kAbsTimes: return "abs(" + x(i) + ")*" + x(j);
    case RegressorKind::kSine: return "sin(" + x(i) + ")";
    case RegressorKind::kExpression: return expression ? expression->text() : "?";
  }
  return "?";
}

void Plant::Validate() const {
  if (order < 1) ThrowViolation("plant.order", order, "n >= 1");
  if (a.size() != regressors.size()) {
    ThrowViolation("plant.a (length)", a.size(),
                   "one a_i per regressor, r = " + std::to_string(regressors.size()));
  }
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (!std::isfinite(a[k])) ThrowViolation("plant.a[" + std::to_string(k) + "]", a[k], "finite");
    const Regressor& y = regressors[k];
    const std::string key = "plant.regressors[" + std::to_string(k) + "]";
    if (y.kind == RegressorKind::kExpression) {
      if (!y.expression) ThrowViolation(key, "(none)", "an expression");
      for (const Expression::Instruction& in : y.expression->program()) {
        if (in.op == Expression::Op::kState && in.index >= order) {
          ThrowViolation(key, y.expression->text(), "uses x1..x" + std::to_string(order) + " only");
        }
        if (in.op == Expression::Op::kConstant && !(in.index >= 0 && static_cast<std::size_t>(in.index) < constants.size())) {
          ThrowViolation(key, y.expression->text(), "its named constants given in [constants]");
        }
      }
      continue;
    }
    if (y.i < 0 || y.i >= order) ThrowViolation(key + ".i", y.i + 1, "1 <= i <= n");
    if ((y.kind == RegressorKind::kQuadraticSine || y.kind == RegressorKind::kAbsTimes) &&
        (y.j < 0 || y.j >= order)) {
      ThrowViolation(key + ".j", y.j + 1, "1 <= j <= n");
    }
    if (y.kind == RegressorKind::kPower && y.power < 1) ThrowViolation(key + ".power", y.power, ">= 1");
  }
  if (!std::isfinite(b) || b == 0.0) ThrowViolation("plant.b", b, "finite and nonzero");
  for (std::size_t i = 0; i < constants.size(); ++i) {
    const std::string constant_name = i < constant_names.size() ? constant_names[i] : std::to_string(i);
    if (!std::isfinite(constants[i])) ThrowViolation("constants." + constant_name, constants[i], "finite");
  }
  for (const Sinusoid& s : disturbance.terms) {
    if (!std::isfinite(s.amplitude) || !std::isfinite(s.omega)) {
      ThrowViolation("disturbance.amplitude", s.amplitude, "finite amplitude and frequency");
    }
  }
}

std::string ToString(ActuatorKind kind) {
  switch (kind) {
    case ActuatorKind::kNone: return "none";
    case ActuatorKind::kBacklashHysteresis: return "hysteresis";
    case ActuatorKind::kDeadZone: return "deadzone";
  }
  return "?";
}

void Actuator::Validate(bool enforce_assumptions) const {
  if (kind == ActuatorKind::kBacklashHysteresis) {
    const BacklashHysteresis& h = hysteresis;
    if (!(h.alpha > 0.0) || !std::isfinite(h.alpha)) ThrowViolation("actuator.alpha", h.alpha, "alpha > 0");
    if (!std::isfinite(h.c) || !std::isfinite(h.B1)) ThrowViolation("actuator.c", h.c, "finite c and B1");
    if (enforce_assumptions && !(h.c > h.B1)) {
      ThrowViolation("actuator.c", h.c, "c > B1 = " + FormatValue(h.B1) + " (2)");
    }
    if (!std::isfinite(h.u0)) ThrowViolation("actuator.u0", h.u0, "finite");
  } else if (kind == ActuatorKind::kDeadZone) {
    const DeadZone& d = dead_zone;
    if (!std::isfinite(d.m) || d.m == 0.0) ThrowViolation("actuator.m", d.m, "finite and nonzero");
    if (!(d.b_r >= 0.0) || !std::isfinite(d.b_r)) ThrowViolation("actuator.b_r", d.b_r, "b_r >= 0");
    if (!(d.b_l <= 0.0) || !std::isfinite(d.b_l)) ThrowViolation("actuator.b_l", d.b_l, "b_l <= 0");
  }
}

}  // namespace trackbound
