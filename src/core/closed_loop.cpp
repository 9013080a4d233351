#include "core/closed_loop.hpp"

#include <cmath>
#include <limits>
#include <new>
#include <type_traits>

#include "core/validate.hpp"

namespace trackbound {

void ClosedLoopConfig::Validate(bool enforce_assumptions) const {
  plant.Validate();
  actuator.Validate(enforce_assumptions);
  implementation.Validate();
  if (plant.order > kMaxOrder) ThrowViolation("plant.order", plant.order, "n <= 8");
  if (static_cast<int>(plant.regressors.size()) > kMaxRegressors) {
    ThrowViolation("plant.regressors (count)", plant.regressors.size(), "r <= 16");
  }
  controller.Validate(plant.order, static_cast<int>(plant.regressors.size()), enforce_assumptions);
  if (x0.size() != plant.order) {
    ThrowViolation("initial.x0 (length)", x0.size(), "X(0) has n = " + std::to_string(plant.order) + " entries");
  }
  for (int i = 0; i < x0.size(); ++i) {
    if (!std::isfinite(x0[i])) ThrowViolation("initial.x0[" + std::to_string(i) + "]", x0[i], "finite");
  }
  for (const Sinusoid& s : reference.terms) {
    if (!std::isfinite(s.amplitude) || !std::isfinite(s.omega) || !std::isfinite(s.phase)) {
      ThrowViolation("reference", s.amplitude, "finite amplitude, omega and phase");
    }
  }
}

namespace {
std::string Understood(const Regressor& y) {
  return y.kind == RegressorKind::kExpression && y.expression ? y.expression->Canonical() : y.Describe();
}
// y in parentheses unless one pair already encloses all of it.
std::string Parenthesized(const std::string& y) { return EnclosedInParentheses(y) ? y : "(" + y + ")"; }
std::string SinusoidSum(double offset, const std::vector<Sinusoid>& terms) {
  std::string out = offset != 0.0 ? FormatValue(offset) : "";
  for (const Sinusoid& s : terms) {
    if (!out.empty()) out += " + ";
    out += FormatValue(s.amplitude) + "*sin(" + FormatValue(s.omega) + "*t" +
           (s.phase != 0.0 ? " + " + FormatValue(s.phase) : "") + ")";
  }
  return out.empty() ? "0" : out;
}
}  // namespace

std::string DescribeModel(const ClosedLoopConfig& c) {
  const Plant& p = c.plant;
  const int n = p.order;
  std::string out = "plant (1):    x^(" + std::to_string(n) + ") =";
  for (std::size_t i = 0; i < p.a.size(); ++i) {
    // (1): x^(n) + Σ a_i Y_i = b u + d, so each term enters with −a_i.
    const double coef = -p.a[i];
    out += std::string(i == 0 ? " " : (coef < 0.0 ? " - " : " + ")) +
           (i == 0 && coef < 0.0 ? "-" : "") + FormatValue(std::abs(coef)) + "*" + Understood(p.regressors[i]);
  }
  out += std::string(p.a.empty() ? " " : (p.b < 0.0 ? " - " : " + ")) + FormatValue(std::abs(p.b)) + "*u + d(t)\n";
  if (!p.constants.empty()) {
    out += "              with";
    for (std::size_t i = 0; i < p.constants.size(); ++i) {
      out += (i == 0 ? " " : ", ") + (i < p.constant_names.size() ? p.constant_names[i] : "?") + " = " +
             FormatValue(p.constants[i]);
    }
    out += "\n";
  }
  out += "              X = [x1";
  for (int i = 2; i <= n; ++i) out += ", x" + std::to_string(i);
  out += "] = [x";
  for (int i = 1; i < n; ++i) out += ", x" + std::string(static_cast<std::size_t>(i), '\'');
  out += "]\n";
  const Actuator& act = c.actuator;
  switch (act.kind) {
    case ActuatorKind::kBacklashHysteresis:
      out += "actuator:     backlash-like hysteresis (2): alpha = " + FormatValue(act.hysteresis.alpha) +
             ", c = " + FormatValue(act.hysteresis.c) + ", B1 = " + FormatValue(act.hysteresis.B1) +
             ", u(0) = " + FormatValue(act.hysteresis.u0) + "\n";
      break;
    case ActuatorKind::kDeadZone:
      out += "actuator:     dead zone (3): m = " + FormatValue(act.dead_zone.m) + ", b_r = " +
             FormatValue(act.dead_zone.b_r) + ", b_l = " + FormatValue(act.dead_zone.b_l) + "\n";
      break;
    case ActuatorKind::kNone: out += "actuator:     none (u = v)\n"; break;
  }
  out += "reference:    x_d(t) = " +
         (c.reference.function ? c.reference.function->expression().Canonical()
                               : SinusoidSum(c.reference.offset, c.reference.terms)) + "\n";
  const Disturbance& d = p.disturbance;
  std::string dist = SinusoidSum(0.0, d.terms);
  if (d.step_amplitude != 0.0) {
    dist = (dist == "0" ? "" : dist + " + ") + FormatValue(d.step_amplitude) + "*[t >= " + FormatValue(d.step_time) + "]";
  }
  if (d.function) dist = (dist == "0" ? "" : dist + " + ") + d.function->expression().Canonical();
  out += "disturbance:  d(t) = " + dist + "\n";
  out += "f of (17):    f = 1";
  for (std::size_t i = 0; i < p.regressors.size(); ++i) {
    const double h = i < c.controller.h_i.size() ? c.controller.h_i[i] : 0.0;
    const std::string y = Understood(p.regressors[i]);
    out += " + sqrt(" + Parenthesized(y) + "^2 + " + FormatValue(h) + ")";
  }
  out += " + sqrt(|e|^2 + " + FormatValue(c.controller.h) + ")\n";
  if (c.implementation.Active()) {
    out += "implementation: " + c.implementation.Describe() +
           " (a digital controller: outside Theorem 1, docs/theory.md section 15)\n";
  }
  return out;
}

std::string CheckAssumptions(const ClosedLoopConfig& c) {
  std::string out;
  const auto add = [&](const std::string& s) { out += (out.empty() ? "" : "; ") + s; };
  const double rho = c.actuator.Rho(c.plant.b);
  if (!(rho > 0.0)) {
    add(c.actuator.kind == ActuatorKind::kDeadZone ? "b m > 0"
        : c.actuator.kind == ActuatorKind::kBacklashHysteresis ? "b c > 0" : "b > 0");
  }
  if (c.actuator.kind == ActuatorKind::kBacklashHysteresis) {
    if (!(c.actuator.hysteresis.c > c.actuator.hysteresis.B1)) add("c > B1");
    if (!(c.actuator.hysteresis.alpha > 0.0)) add("alpha > 0");
  }
  const ControllerParams& p = c.controller;
  if (!(p.sigma1 > 0.0)) add("sigma1 > 0");
  if (!(p.sigma2 > p.sigma1)) add("sigma2 > sigma1");
  if (!(p.theta_hat0 >= 0.0)) add("theta_hat0 >= 0");
  const int n = c.plant.order;
  if (p.k.size() == n) {
    const Eigen::MatrixXd M =
        CompanionA(n) + p.sigma1 * Eigen::MatrixXd::Identity(n, n) + CompanionB(n) * p.k;
    if (!(Eigen::EigenSolver<Eigen::MatrixXd>(M, false).eigenvalues().real().maxCoeff() < 0.0)) {
      add("A + sigma1 I + B k Hurwitz");
    }
  }
  return out;
}

namespace {
double SinOfTime(double, double, double sin_wt, double) { return sin_wt; }
Dual SinOfTime(const Dual& t, double omega, double sin_wt, double cos_wt) {
  return Dual(sin_wt, cos_wt * (omega * t.d));
}

ClosedLoopConfig Validated(ClosedLoopConfig c, bool enforce_assumptions) {
  c.Validate(enforce_assumptions);
  return c;
}
}  // namespace

ClosedLoop::ClosedLoop(ClosedLoopConfig config, bool enforce_assumptions)
    : config_(Validated(std::move(config), enforce_assumptions)),
      controller_(config_.controller, config_.plant.order) {}

Eigen::VectorXd ClosedLoop::InitialState() const {
  Eigen::VectorXd z(state_size());
  const int n = order();
  double xd[kMaxOrder + 1];
  config_.reference.Derivatives(0.0, n, xd, config_.plant.constants.data());
  for (int i = 0; i < n; ++i) z[i] = config_.x0[i] - xd[i];  // e(0) = X(0) − X_d(0), (11)
  z[n] = config_.controller.theta_hat0;
  if (config_.actuator.HasState()) {
    // w(0) = u(0) − c v(0); v(0) does not depend on w, so evaluate it with w = 0 first.
    z[n + 1] = 0.0;
    const double v0 = Evaluate(0.0, z.data()).v;
    z[n + 1] = config_.actuator.hysteresis.u0 - config_.actuator.hysteresis.c * v0;
  }
  return z;
}

double ClosedLoop::DeviationBand() const {
  const Actuator& act = config_.actuator;
  if (act.kind == ActuatorKind::kDeadZone) return act.dead_zone.Band();
  if (act.kind == ActuatorKind::kBacklashHysteresis && act.hysteresis.alpha > 0.0 &&
      act.hysteresis.c > act.hysteresis.B1) {
    return act.hysteresis.Band(InitialState()[order() + 1]);
  }
  return std::numeric_limits<double>::quiet_NaN();
}

template <class T>
T ClosedLoop::Control(const T* e, const T* X, const T& theta_hat, const T& t, const T& log_eps, const T& eps,
                      T* Y, T* s, T* f, const TimeTerms* terms) const {
  const int n = order();
  const int r = static_cast<int>(config_.plant.regressors.size());
  const Eigen::VectorXd& PB = controller_.PB();
  *s = T(0.0);
  for (int i = 0; i < n; ++i) *s += PB[i] * e[i];  // s = eᵀ P B
  const double* constants = config_.plant.constants.data();
  for (int i = 0; i < r; ++i) {
    const Regressor& y = config_.plant.regressors[i];
    if constexpr (std::is_same_v<T, double> || std::is_same_v<T, Dual>) {
      if (terms != nullptr && y.kind == RegressorKind::kStateSinTime) {
        // gain x_i sin(ω t) with sin(ω t) of the time terms: the same value and derivative, bit for
        // bit, as Evaluate's (for Dual: cos(ω t) · (ω dt)), without a sine per evaluation.
        Y[i] = y.gain * X[y.i] * SinOfTime(t, y.omega, terms->sin_wt[i], terms->cos_wt[i]);
        continue;
      }
    }
    Y[i] = y.Evaluate(X, t, constants);
  }
  *f = controller_.F(Y, r, e, n);                                    // (17)
  return controller_.ControlV(*s, theta_hat * *f, log_eps, eps);  // (21)
}

template <class T>
T ClosedLoop::Control(const T* e, const T* X, const T& theta_hat, const T& t, T* Y, T* s, T* f) const {
  using std::exp;
  const T log_eps = controller_.LogBoundaryLayer(0.0) - 2.0 * config_.controller.sigma2 * t;  // log l − 2σ2 t
  const T eps = Value(log_eps) > Controller::kLogEpsilonDirect ? exp(log_eps) : T(0.0);
  return Control(e, X, theta_hat, t, log_eps, eps, Y, s, f);
}

namespace {
// Room for up to N values of T of which one evaluation uses the first n or r: unlike T[N] it does
// not construct, that is zero, the others. The nested duals of the hysteresis' right-hand side and
// Jacobian are 4 and 12 doubles each on Example 1 (16 before the Jacobian's inner pass dropped its
// ∂/∂w slot), and zeroing their arrays (34 entries) was about 8% of an Example 1 run (callgrind;
// docs/performance.md). T is an implicit-lifetime type (its copy and destructor are trivial), so
// the array of bytes provides its objects (C++20 [intro.object]).
template <class T, int N>
class Scratch {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

 public:
  Scratch() {}  // NOLINT: deliberately leaves the storage uninitialized
  T* data() { return std::launder(reinterpret_cast<T*>(storage_)); }
  T& operator[](int i) { return data()[i]; }

 private:
  alignas(T) unsigned char storage_[N * sizeof(T)];
};

// The dual number D of an independent variable: value, and 1 in slot j.
template <class D>
D Seeded(double value, int j) {
  D x(value);
  x.d[j] = 1.0;
  return x;
}
}  // namespace

void ClosedLoop::FillTimeTerms(double t, TimeTerms* terms) const {
  terms->t = t;
  const double* constants = config_.plant.constants.data();
  config_.reference.Derivatives(t, order() + 1, terms->x_d, constants);
  terms->log_eps = controller_.LogBoundaryLayer(t);
  terms->eps = terms->log_eps > Controller::kLogEpsilonDirect ? std::exp(terms->log_eps) : 0.0;
  const double exponent = 2.0 * config_.controller.sigma1 * t;
  terms->growth = exponent < 600.0 ? std::exp(exponent) : 0.0;
  config_.plant.disturbance.ValueAndRate(t, constants, &terms->d, &terms->d_rate);
  const std::vector<Regressor>& regressors = config_.plant.regressors;
  for (std::size_t i = 0; i < regressors.size(); ++i) {
    if (regressors[i].kind != RegressorKind::kStateSinTime) continue;
    const double wt = regressors[i].omega * t;  // as Regressor::Evaluate forms it
    SinCos(wt, &terms->sin_wt[i], &terms->cos_wt[i]);
  }
}

void ClosedLoop::Rhs(double t, const double* z, double* dz) const {
  TimeTerms terms;
  Rhs(t, z, dz, &terms);
}

void ClosedLoop::Rhs(double t, const double* z, double* dz, TimeTerms* cache) const {
  if (!(cache->t == t)) FillTimeTerms(t, cache);
  const TimeTerms& tt = *cache;
  const int n = order();
  const Plant& plant = config_.plant;
  const double* xd = tt.x_d;
  double X[kMaxOrder] = {}, Y[kMaxRegressors], s, f;  // X zeroed: GCC cannot see the loop fills i < n
  for (int i = 0; i < n; ++i) X[i] = z[i] + xd[i];
  const double theta_hat = z[n];
  const Actuator& act = config_.actuator;
  // (1) solved for x^{(n)}, with the disturbance of these time terms.
  const auto highest = [&](double u) {
    double acc = plant.b * u + tt.d;
    for (std::size_t k = 0; k < plant.a.size(); ++k) acc -= plant.a[k] * Y[k];
    return acc;
  };
  const double minus_two_sigma2 = -2.0 * config_.controller.sigma2;

  if (act.kind == ActuatorKind::kBacklashHysteresis) {
    // (2) needs dv/dt along the flow. ė and θ̂̇ do not depend on ẇ, but ė_{n−1} depends on v
    // (through u = c v + w) and θ̂̇ on s and f. v̇ is linear in the seeds, so one pass with three
    // derivative slots gives v and all of v̇: slot 0 along the seeds known beforehand (ė_i and Ẋ_i
    // for i < n − 1, x_d^{(n)} in Ẋ_{n−1}, t ↦ 1), slot 1 along a unit ė_{n−1} (in e_{n−1} and
    // X_{n−1}), slot 2 along a unit θ̂̇.
    using D3 = DualN<3>;
    Scratch<D3, kMaxOrder> e3, X3;
    Scratch<D3, kMaxRegressors> Y3;
    D3 s3, f3;
    for (int i = 0; i < n; ++i) {
      e3[i] = D3(z[i]);
      X3[i] = D3(X[i]);
      if (i + 1 < n) {
        e3[i].d[0] = z[i + 1];
        X3[i].d[0] = z[i + 1] + xd[i + 1];
      } else {
        e3[i].d[1] = 1.0;
        X3[i].d[0] = xd[n];
        X3[i].d[1] = 1.0;
      }
    }
    D3 theta3(theta_hat);
    theta3.d[2] = 1.0;
    D3 t3(t), log_eps3(tt.log_eps), eps3(tt.eps);
    t3.d[0] = 1.0;
    log_eps3.d[0] = minus_two_sigma2;
    eps3.d[0] = minus_two_sigma2 * tt.eps;
    const D3 v3 = Control(e3.data(), X3.data(), theta3, t3, log_eps3, eps3, Y3.data(), &s3, &f3);
    const int r = static_cast<int>(plant.regressors.size());
    for (int i = 0; i < r; ++i) Y[i] = Y3[i].v;
    const double u = act.hysteresis.c * v3.v + z[n + 1];  // (4): u = c v + d1, with d1 = w the state
    // (13): ė_i = e_{i+1} (companion form of X and of X_d), ė_n = x^{(n)} − x_d^{(n)} from (1).
    for (int i = 0; i + 1 < n; ++i) dz[i] = z[i + 1];
    dz[n - 1] = highest(u) - xd[n];
    dz[n] = controller_.ThetaHatRate(s3.v, f3.v, t, tt.growth);  // (22)
    const double v_dot = v3.d[0] + v3.d[1] * dz[n - 1] + v3.d[2] * dz[n];
    dz[n + 1] = act.hysteresis.DeviationRate(v_dot, z[n + 1]);  // (2) for w = u − c v
    return;
  }

  const double v = Control(z, X, theta_hat, t, tt.log_eps, tt.eps, Y, &s, &f, &tt);
  const double u = act.kind == ActuatorKind::kDeadZone ? act.dead_zone.Apply(v) : v;  // (3)
  for (int i = 0; i + 1 < n; ++i) dz[i] = z[i + 1];
  dz[n - 1] = highest(u) - xd[n];
  dz[n] = controller_.ThetaHatRate(s, f, t, tt.growth);  // (22)
}

// Rhs in forward mode: slot j of DualN<K> is ∂/∂z_j, branch for branch as Rhs.
template <int K>
void ClosedLoop::SizedJacobian(double t, const double* z, double* J, TimeTerms* cache) const {
  if (!(cache->t == t)) FillTimeTerms(t, cache);
  const TimeTerms& tt = *cache;
  const int n = order();
  const Plant& plant = config_.plant;
  const Actuator& act = config_.actuator;
  const double* xd = tt.x_d;
  using DK = DualN<K>;
  const auto store = [&](int row, const DK& F) {
    for (int j = 0; j < K; ++j) J[row * K + j] = F.d[j];
  };
  // (1) solved for x^{(n)}, with the disturbance of these time terms.
  const auto highest = [&](const DK& u, const DK* Y) {
    DK acc = plant.b * u + tt.d;
    for (std::size_t k = 0; k < plant.a.size(); ++k) acc -= plant.a[k] * Y[k];
    return acc;
  };
  for (int i = 0; i < K * K; ++i) J[i] = 0.0;
  for (int i = 0; i + 1 < n; ++i) J[i * K + i + 1] = 1.0;  // (13): ė_i = e_{i+1}

  if (act.kind == ActuatorKind::kBacklashHysteresis) {
    // (2) needs ∂v̇/∂z, i.e. second derivatives of v: Rhs's pass with three slots of v̇
    // (DualN<3>) whose value and slots carry ∂/∂z, forward over forward. The slot-0 seeds
    // ė_i = e_{i+1} depend on z; slots 1 and 2 are multiplied by ė_{n−1} and θ̂̇, whose ∂/∂z come
    // from the same pass. (21) does not depend on w = z_{K−1}, so that pass carries only the K − 1
    // slots of e and θ̂ (a fourth fewer numbers on Example 1), and its results are lifted to all K
    // with ∂/∂w = 0: the other slots are the same operations on the same numbers as with K.
    using DC = DualN<K - 1>;
    using D3 = DualN<3, DC>;
    const auto lift = [](const DC& x) {
      DK y(x.v);
      for (int j = 0; j < K - 1; ++j) y.d[j] = x.d[j];
      return y;
    };
    Scratch<D3, kMaxOrder> e3, X3;
    Scratch<D3, kMaxRegressors> Y3;
    D3 s3, f3;
    for (int i = 0; i < n; ++i) {
      e3[i] = D3(Seeded<DC>(z[i], i));
      X3[i] = D3(Seeded<DC>(z[i] + xd[i], i));
      if (i + 1 < n) {
        e3[i].d[0] = Seeded<DC>(z[i + 1], i + 1);
        X3[i].d[0] = Seeded<DC>(z[i + 1] + xd[i + 1], i + 1);
      } else {
        e3[i].d[1] = DC(1.0);
        X3[i].d[0] = DC(xd[n]);
        X3[i].d[1] = DC(1.0);
      }
    }
    D3 theta3(Seeded<DC>(z[n], n));
    theta3.d[2] = DC(1.0);
    const double minus_two_sigma2 = -2.0 * config_.controller.sigma2;
    D3 t3(t), log_eps3(tt.log_eps), eps3(tt.eps);
    t3.d[0] = DC(1.0);
    log_eps3.d[0] = DC(minus_two_sigma2);
    eps3.d[0] = DC(minus_two_sigma2 * tt.eps);
    const D3 v3 = Control(e3.data(), X3.data(), theta3, t3, log_eps3, eps3, Y3.data(), &s3, &f3);  // (21)
    const int r = static_cast<int>(plant.regressors.size());
    Scratch<DK, kMaxRegressors> Y;
    for (int i = 0; i < r; ++i) Y[i] = lift(Y3[i].v);
    const DK w = Seeded<DK>(z[n + 1], n + 1);
    const DK u = act.hysteresis.c * lift(v3.v) + w;  // (4): u = c v + d1, with d1 = w the state
    const DK e_rate = highest(u, Y.data()) - xd[n];  // (13)
    const DK theta_rate = controller_.ThetaHatRate(lift(s3.v), lift(f3.v), t, tt.growth);  // (22)
    const DK v_dot = lift(v3.d[0]) + lift(v3.d[1]) * e_rate + lift(v3.d[2]) * theta_rate;
    store(n - 1, e_rate);
    store(n, theta_rate);
    store(n + 1, act.hysteresis.DeviationRate(v_dot, w));  // (2) for w = u − c v
    return;
  }

  Scratch<DK, kMaxOrder> e, X;
  Scratch<DK, kMaxRegressors> Y;
  DK s, f;
  for (int i = 0; i < n; ++i) {
    e[i] = Seeded<DK>(z[i], i);
    X[i] = Seeded<DK>(z[i] + xd[i], i);
  }
  const DK v = Control(e.data(), X.data(), Seeded<DK>(z[n], n), DK(t), DK(tt.log_eps), DK(tt.eps), Y.data(), &s,
                       &f);  // (21)
  const DK u = act.kind == ActuatorKind::kDeadZone ? act.dead_zone.Apply(v) : v;  // (3)
  store(n - 1, highest(u, Y.data()) - xd[n]);  // (13)
  store(n, controller_.ThetaHatRate(s, f, t, tt.growth));  // (22)
}

void ClosedLoop::Jacobian(double t, const double* z, double* J, TimeTerms* cache) const {
  static_assert(kMaxOrder + 2 == 10, "one case per state size below");
  switch (state_size()) {
    case 2: return SizedJacobian<2>(t, z, J, cache);
    case 3: return SizedJacobian<3>(t, z, J, cache);
    case 4: return SizedJacobian<4>(t, z, J, cache);
    case 5: return SizedJacobian<5>(t, z, J, cache);
    case 6: return SizedJacobian<6>(t, z, J, cache);
    case 7: return SizedJacobian<7>(t, z, J, cache);
    case 8: return SizedJacobian<8>(t, z, J, cache);
    case 9: return SizedJacobian<9>(t, z, J, cache);
    case 10: return SizedJacobian<10>(t, z, J, cache);
    default:  // unreachable: Validate bounds n by kMaxOrder
      for (int i = 0; i < state_size() * state_size(); ++i) {
        J[i] = std::numeric_limits<double>::quiet_NaN();
      }
  }
}

LoopSignals ClosedLoop::Evaluate(double t, const double* z) const {
  const int n = order();
  LoopSignals sig;
  sig.t = t;
  double xd[kMaxOrder + 1];
  config_.reference.Derivatives(t, n, xd, config_.plant.constants.data());
  double dz[kMaxOrder + 2];
  Rhs(t, z, dz);
  Dual ed[kMaxOrder], Xd[kMaxOrder], Yd[kMaxRegressors], sd, fd;
  for (int i = 0; i < n; ++i) {
    ed[i] = Dual(z[i], dz[i]);
    Xd[i] = Dual(z[i] + xd[i], dz[i] + xd[i + 1]);
  }
  const double theta_hat = z[n];
  const Dual vd = Control(ed, Xd, Dual(theta_hat, dz[n]), Dual(t, 1.0), Yd, &sd, &fd);

  sig.e = Eigen::Map<const StateVector>(z, n);
  sig.X_d = Eigen::Map<const StateVector>(xd, n);
  sig.X = sig.e + sig.X_d;
  sig.e_norm = sig.e.norm();
  sig.s = sd.v;
  sig.f = fd.v;
  sig.theta_hat = theta_hat;
  sig.theta_hat_rate = dz[n];
  sig.v = vd.v;
  sig.v_rate = vd.d;
  const Actuator& act = config_.actuator;
  switch (act.kind) {
    case ActuatorKind::kBacklashHysteresis:
      sig.deviation = z[n + 1];
      sig.u = act.hysteresis.c * sig.v + sig.deviation;
      break;
    case ActuatorKind::kDeadZone:
      sig.u = act.dead_zone.Apply(sig.v);
      sig.deviation = act.dead_zone.D2(sig.v);
      break;
    case ActuatorKind::kNone: sig.u = sig.v; break;
  }
  sig.D = config_.plant.b * sig.u - rho() * sig.v + config_.plant.disturbance(t, config_.plant.constants.data());
  sig.x_d_n = xd[n];
  sig.epsilon = controller_.BoundaryLayer(t);
  return sig;
}

CheckPoint ClosedLoop::Check(double t, const double* z, const double* z_dot) const {
  TimeTerms terms;
  return Check(t, z, z_dot, &terms);
}

CheckPoint ClosedLoop::Check(double t, const double* z, const double* z_dot, TimeTerms* cache) const {
  if (!(cache->t == t)) FillTimeTerms(t, cache);
  const TimeTerms& tt = *cache;
  const int n = order();
  CheckPoint p;
  p.t = t;
  const double* xd = tt.x_d;
  Scratch<Dual, kMaxOrder> e, X;
  Scratch<Dual, kMaxRegressors> Y;
  Dual s, f;
  for (int i = 0; i < n; ++i) {
    e[i] = Dual(z[i], z_dot[i]);
    X[i] = Dual(z[i] + xd[i], z_dot[i] + xd[i + 1]);
  }
  const Dual theta_hat(z[n], z_dot[n]);
  const double minus_two_sigma2 = -2.0 * config_.controller.sigma2;
  p.v = Control(e.data(), X.data(), theta_hat, Dual(t, 1.0), Dual(tt.log_eps, minus_two_sigma2),
                Dual(tt.eps, minus_two_sigma2 * tt.eps), Y.data(), &s, &f, &tt);
  p.a = theta_hat * f;
  Dual e2(0.0);
  for (int i = 0; i < n; ++i) e2 += e[i] * e[i];
  p.e_norm = sqrt(e2);
  p.e = Eigen::Map<const StateVector>(z, n);
  p.theta_hat = z[n];
  const Actuator& act = config_.actuator;
  switch (act.kind) {
    case ActuatorKind::kBacklashHysteresis:
      p.u = act.hysteresis.c * p.v + Dual(z[n + 1], z_dot[n + 1]);
      p.deviation = z[n + 1];
      break;
    case ActuatorKind::kDeadZone: {
      const DeadZone& dz = act.dead_zone;
      const bool outside = p.v.v >= dz.b_r || p.v.v <= dz.b_l;
      p.u = Dual(dz.Apply(p.v.v), outside ? dz.m * p.v.d : 0.0);  // (3), piecewise linear
      p.deviation = dz.D2(p.v.v);
      break;
    }
    case ActuatorKind::kNone: p.u = p.v; break;
  }
  p.D = config_.plant.b * p.u - rho() * p.v + Dual(tt.d, tt.d_rate);  // (9)/(10)
  p.x_d_n = Dual(xd[n], xd[n + 1]);
  return p;
}

}  // namespace trackbound
