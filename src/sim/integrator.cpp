#include "sim/integrator.hpp"

#include <arkode/arkode_erkstep.h>
#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_config.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <chrono>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "core/validate.hpp"
#include "sim/ndf.hpp"

namespace trackbound {

std::string ToString(Method m) {
  switch (m) {
    case Method::kNdf: return "ndf";
    case Method::kCvode: return "cvode";
    case Method::kDopri5: return "dopri5";
  }
  return "?";
}

std::string SundialsVersion() { return SUNDIALS_VERSION; }

std::optional<Method> ParseMethod(std::string_view name) {
  if (name == "ndf") return Method::kNdf;
  if (name == "cvode" || name == "bdf") return Method::kCvode;
  if (name == "dopri5") return Method::kDopri5;
  return std::nullopt;
}

std::string ToString(SimStatusCode c) {
  switch (c) {
    case SimStatusCode::kReachedEnd: return "reached_end";
    case SimStatusCode::kStepSizeUnderflow: return "step_size_underflow";
    case SimStatusCode::kNonFiniteState: return "non_finite_state";
    case SimStatusCode::kMaxStepsExceeded: return "max_steps_exceeded";
    case SimStatusCode::kSolverFailure: return "solver_failure";
  }
  return "?";
}

void IntegratorOptions::Validate() const {
  if (!(rtol > 0.0) || !std::isfinite(rtol)) ThrowViolation("integrator.rtol", rtol, "rtol > 0");
  if (rtol < 1e-14) ThrowViolation("integrator.rtol", rtol, "rtol >= 1e-14 (double precision)");
  // Looser than 1e-2, and the 100x tighter confirmation run is itself too loose to confirm.
  if (rtol > 1e-2) ThrowViolation("integrator.rtol", rtol, "rtol <= 1e-2");
  if (!(atol > 0.0) || !std::isfinite(atol)) ThrowViolation("integrator.atol", atol, "atol > 0");
  if (atol > 1e-2) ThrowViolation("integrator.atol", atol, "atol <= 1e-2 (it bounds the error of e)");
  if (max_steps < 1 || max_steps > 100'000'000) {
    ThrowViolation("integrator.max_steps", max_steps, "1 <= max_steps <= 1e8");
  }
  if (max_rhs_evals < 1 || max_rhs_evals > 1'000'000'000) {
    ThrowViolation("integrator.max_rhs_evals", max_rhs_evals, "1 <= max_rhs_evals <= 1e9");
  }
  if (max_error_test_failures < 1) {
    ThrowViolation("integrator.max_error_test_failures", max_error_test_failures, ">= 1");
  }
  if (max_order < 1 || max_order > 5) {
    ThrowViolation("integrator.max_order", max_order, "1 <= max_order <= 5");
  }
  if (!(newton_coefficient > 0.0 && newton_coefficient <= 1.0)) {
    ThrowViolation("integrator.newton_coefficient", newton_coefficient, "0 < newton_coefficient <= 1");
  }
  if (!(max_step >= 0.0) || !std::isfinite(max_step)) {
    ThrowViolation("integrator.max_step", max_step, "max_step >= 0 (0: no limit)");
  }
  if (!(initial_step >= 0.0) || !std::isfinite(initial_step)) {
    ThrowViolation("integrator.initial_step", initial_step, "initial_step >= 0 (0: automatic)");
  }
}

namespace {

// Shared state between the C callbacks and the driver.
struct CallbackData {
  const OdeSystem* system = nullptr;
  std::string last_error;  // last message from the solver's error handler
  // The last right-hand-side evaluation the solver asked for (DenseOutput::LastDerivative).
  double last_t = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> last_dz;
  long rhs_evals = 0, max_rhs_evals = 0;  // the work budget (IntegratorOptions::max_rhs_evals)
  bool over_budget = false;
};

// Non-finite derivatives are reported as a recoverable failure: the solver retries with a
// smaller step and reports a repeated RHS failure if they persist.
int RhsCallback(sunrealtype t, N_Vector y, N_Vector ydot, void* user_data) {
  auto* data = static_cast<CallbackData*>(user_data);
  if (++data->rhs_evals > data->max_rhs_evals) {
    data->over_budget = true;
    return -1;  // unrecoverable: the solver stops at once
  }
  const double* z = N_VGetArrayPointer(y);
  double* dz = N_VGetArrayPointer(ydot);
  const int n = data->system->size();
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(z[i])) return 1;
  }
  data->system->Rhs(t, z, dz);
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(dz[i])) return 1;
  }
  data->last_t = t;
  std::copy(dz, dz + n, data->last_dz.begin());
  return 0;
}

void ErrorHandler(int /*error_code*/, const char* module, const char* function, char* msg,
                  void* user_data) {
  auto* data = static_cast<CallbackData*>(user_data);
  data->last_error = std::string(module) + "::" + function + ": " + msg;
}

struct ContextDeleter {
  void operator()(SUNContext ctx) const { SUNContext_Free(&ctx); }
};
struct VectorDeleter {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct MatrixDeleter {
  void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct LinSolDeleter {
  void operator()(SUNLinearSolver ls) const { SUNLinSolFree(ls); }
};

enum class FlagClass { kOk, kMaxSteps, kUnderflow, kNonFinite, kOther };

// CVODE and ARKODE share their negative flag values for these conditions (CV_* == ARK_*).
FlagClass Classify(int flag) {
  if (flag >= 0) return FlagClass::kOk;
  switch (flag) {
    case CV_TOO_MUCH_WORK: return FlagClass::kMaxSteps;
    case CV_TOO_CLOSE:
    case CV_ERR_FAILURE:
    case CV_CONV_FAILURE: return FlagClass::kUnderflow;
    case CV_RHSFUNC_FAIL:
    case CV_FIRST_RHSFUNC_ERR:
    case CV_REPTD_RHSFUNC_ERR:
    case CV_UNREC_RHSFUNC_ERR: return FlagClass::kNonFinite;
    default: return FlagClass::kOther;
  }
}

// One solver behind a uniform interface, advanced one step at a time.
class Stepper : public DenseOutput {
 public:
  explicit Stepper(const CallbackData* data) : data_(data) {}
  ~Stepper() override = default;
  bool LastDerivative(double t, double* out) const override {
    if (!(data_->last_t == t)) return false;
    std::copy(data_->last_dz.begin(), data_->last_dz.end(), out);
    return true;
  }
  // One internal step toward t_end (never past it: the stop time is t_end).
  virtual int Step(double t_end, double* t_ret) = 0;
  virtual void SetStopTime(double t) = 0;
  virtual void SetMinStep(double h) = 0;
  virtual void Stats(SimStats* s) const = 0;

 private:
  const CallbackData* data_;
};

class CvodeStepper : public Stepper {
 public:
  CvodeStepper(SUNContext ctx, N_Vector y, double t0, CallbackData* data,
               const IntegratorOptions& o)
      : Stepper(data), y_(y), n_(static_cast<int>(N_VGetLength(y))) {
    const auto n = static_cast<sunindextype>(N_VGetLength(y));
    mem_ = CVodeCreate(CV_BDF, ctx);
    CVodeInit(mem_, RhsCallback, t0, y);
    CVodeSetUserData(mem_, data);
    CVodeSetErrHandlerFn(mem_, ErrorHandler, data);
    CVodeSStolerances(mem_, o.rtol, o.atol);
    A_.reset(SUNDenseMatrix(n, n, ctx));
    ls_.reset(SUNLinSol_Dense(y, A_.get(), ctx));
    CVodeSetLinearSolver(mem_, ls_.get(), A_.get());
    if (o.max_step > 0.0) CVodeSetMaxStep(mem_, o.max_step);
    if (o.initial_step > 0.0) CVodeSetInitStep(mem_, o.initial_step);
    CVodeSetMaxHnilWarns(mem_, -1);
    CVodeSetMaxErrTestFails(mem_, o.max_error_test_failures);
    CVodeSetNonlinConvCoef(mem_, o.newton_coefficient);
    CVodeSetMaxOrd(mem_, o.max_order);
    out_.reset(N_VNew_Serial(n, ctx));
  }
  ~CvodeStepper() override { CVodeFree(&mem_); }
  int Step(double t_end, double* t_ret) override {
    return CVode(mem_, t_end, y_, t_ret, CV_ONE_STEP);
  }
  void At(double t, int k, double* out) const override {
    CVodeGetDky(mem_, t, k, out_.get());
    const double* p = N_VGetArrayPointer(out_.get());
    for (int i = 0; i < n_; ++i) out[i] = p[i];
  }
  void Stats(SimStats* s) const override {
    long nfe = 0, nfels = 0, nst = 0, nje = 0, netf = 0, nncf = 0;
    CVodeGetNumRhsEvals(mem_, &nfe);
    CVodeGetNumLinRhsEvals(mem_, &nfels);
    CVodeGetNumSteps(mem_, &nst);
    CVodeGetNumJacEvals(mem_, &nje);
    CVodeGetNumErrTestFails(mem_, &netf);
    CVodeGetNumNonlinSolvConvFails(mem_, &nncf);
    s->rhs_evals = nfe + nfels;
    s->steps = nst;
    s->jacobian_evals = nje;
    s->error_test_failures = netf;
    s->nonlinear_failures = nncf;
  }
  void SetStopTime(double t) override { CVodeSetStopTime(mem_, t); }
  void SetMinStep(double h) override { CVodeSetMinStep(mem_, h); }

 private:
  void* mem_ = nullptr;
  N_Vector y_;
  int n_;
  std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter> A_;
  std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinSolDeleter> ls_;
  std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter> out_;
};

class ErkStepper : public Stepper {
 public:
  ErkStepper(SUNContext ctx, N_Vector y, double t0, CallbackData* data,
             const IntegratorOptions& o)
      : Stepper(data), y_(y), n_(static_cast<int>(N_VGetLength(y))) {
    mem_ = ERKStepCreate(RhsCallback, t0, y, ctx);
    ERKStepSetUserData(mem_, data);
    ERKStepSetErrHandlerFn(mem_, ErrorHandler, data);
    ERKStepSStolerances(mem_, o.rtol, o.atol);
    ERKStepSetTableNum(mem_, ARKODE_DORMAND_PRINCE_7_4_5);
    if (o.max_step > 0.0) ERKStepSetMaxStep(mem_, o.max_step);
    if (o.initial_step > 0.0) ERKStepSetInitStep(mem_, o.initial_step);
    ERKStepSetMaxHnilWarns(mem_, -1);
    ERKStepSetMaxErrTestFails(mem_, o.max_error_test_failures);
    out_.reset(N_VNew_Serial(static_cast<sunindextype>(n_), ctx));
  }
  ~ErkStepper() override { ERKStepFree(&mem_); }
  int Step(double t_end, double* t_ret) override {
    return ERKStepEvolve(mem_, t_end, y_, t_ret, ARK_ONE_STEP);
  }
  void At(double t, int k, double* out) const override {
    ERKStepGetDky(mem_, t, k, out_.get());
    const double* p = N_VGetArrayPointer(out_.get());
    for (int i = 0; i < n_; ++i) out[i] = p[i];
  }
  void SetStopTime(double t) override { ERKStepSetStopTime(mem_, t); }
  void SetMinStep(double h) override { ERKStepSetMinStep(mem_, h); }
  void Stats(SimStats* s) const override {
    long nfe = 0, nst = 0, netf = 0;
    ERKStepGetNumRhsEvals(mem_, &nfe);
    ERKStepGetNumSteps(mem_, &nst);
    ERKStepGetNumErrTestFails(mem_, &netf);
    s->rhs_evals = nfe;
    s->steps = nst;
    s->error_test_failures = netf;
  }

 private:
  void* mem_ = nullptr;
  N_Vector y_;
  int n_;
  std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter> out_;
};

// The observer behind the output-grid form of Integrate: every t_out[i] in (t_left, t_right]
// from the dense output.
class GridObserver : public StepObserver {
 public:
  GridObserver(std::span<const double> t_out, int n,
               const std::function<void(double, const double*)>& observer)
      : t_out_(t_out), buffer_(static_cast<std::size_t>(n)), observer_(observer) {}
  void OnStart(double t0, const double* z0) override {
    observer_(t0, z0);
  }
  void OnStep(double, double t_right, const double* z, const DenseOutput& dense) override {
    while (next_ < t_out_.size() && t_out_[next_] <= t_right) {
      const double t = t_out_[next_++];
      if (t == t_right) {
        observer_(t, z);
      } else {
        dense.At(t, 0, buffer_.data());
        observer_(t, buffer_.data());
      }
    }
  }

 private:
  std::span<const double> t_out_;
  std::size_t next_ = 1;
  std::vector<double> buffer_;
  const std::function<void(double, const double*)>& observer_;
};

}  // namespace

IntegrationResult IntegrateSteps(const OdeSystem& system, const Eigen::VectorXd& z0, double t0,
                                 double t_end, const IntegratorOptions& options,
                                 StepObserver& observer) {
  const auto start = std::chrono::steady_clock::now();
  IntegrationResult result;
  result.status.t_reached = t0;
  const int n = system.size();
  if (!(t_end > t0) || z0.size() != n) {
    result.status.code = SimStatusCode::kSolverFailure;
    result.status.message = "Integrate: empty time span or wrong state size";
    return result;
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(z0[i])) {
      result.status.code = SimStatusCode::kNonFiniteState;
      result.status.message = "initial state is not finite";
      return result;
    }
  }
  if (options.method == Method::kNdf) {
    result = IntegrateNdf(system, z0, t0, t_end, options, observer);
    result.stats.wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  }
  SUNContext raw_ctx = nullptr;
  SUNContext_Create(nullptr, &raw_ctx);
  std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter> ctx(raw_ctx);
  std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter> y(N_VNew_Serial(n, ctx.get()));
  double* yp = N_VGetArrayPointer(y.get());
  for (int i = 0; i < n; ++i) yp[i] = z0[i];
  // Fused vector kernels: fewer passes over the state in the Nordsieck updates.
  N_VEnableFusedOps_Serial(y.get(), SUNTRUE);

  CallbackData data{&system, {}};
  data.max_rhs_evals = options.max_rhs_evals;
  data.last_dz.assign(static_cast<std::size_t>(n), 0.0);
  std::unique_ptr<Stepper> stepper;
  switch (options.method) {
    case Method::kNdf:  // handled above
    case Method::kCvode:
      stepper = std::make_unique<CvodeStepper>(ctx.get(), y.get(), t0, &data, options);
      break;
    case Method::kDopri5:
      stepper = std::make_unique<ErkStepper>(ctx.get(), y.get(), t0, &data, options);
      break;
  }

  stepper->SetStopTime(t_end);
  observer.OnStart(t0, yp);
  double t_left = t0;
  for (long steps = 0;; ++steps) {
    if (steps >= options.max_steps) {
      result.status.code = SimStatusCode::kMaxStepsExceeded;
      result.status.message = "step budget max_steps = " + std::to_string(options.max_steps) +
                              " used up at t = " + std::to_string(t_left);
      break;
    }
    double t_ret = t_left;
    stepper->SetMinStep(IntegratorOptions::MinStep(t_left));  // the floor at the current time, as the NDF's
    const int flag = stepper->Step(t_end, &t_ret);
    const FlagClass fc = Classify(flag);
    bool finite = true;
    for (int k = 0; k < n; ++k) finite = finite && std::isfinite(yp[k]);
    if (fc == FlagClass::kOk && finite) {
      observer.OnStep(t_left, t_ret, yp, *stepper);
      t_left = t_ret;
      result.status.t_reached = t_ret;
      if (t_ret >= t_end) break;
      continue;
    }
    if (data.over_budget) {
      result.status.code = SimStatusCode::kMaxStepsExceeded;
      result.status.message = "work budget max_rhs_evals = " + std::to_string(options.max_rhs_evals) +
                              " used up at t = " + std::to_string(t_left);
      break;
    }
    switch (fc) {
      case FlagClass::kOk:
      case FlagClass::kNonFinite:
        result.status.code = SimStatusCode::kNonFiniteState;
        result.status.message = "state or right-hand side not finite near t = " +
                                std::to_string(t_left);
        break;
      case FlagClass::kMaxSteps:
        result.status.code = SimStatusCode::kMaxStepsExceeded;
        result.status.message = "step budget max_steps = " + std::to_string(options.max_steps) +
                                " used up at t = " + std::to_string(t_left);
        break;
      case FlagClass::kUnderflow:
        result.status.code = SimStatusCode::kStepSizeUnderflow;
        result.status.message = "step size underflow at t = " + std::to_string(t_left);
        break;
      case FlagClass::kOther:
        result.status.code = SimStatusCode::kSolverFailure;
        result.status.message = "solver failure (flag " + std::to_string(flag) + ")";
        break;
    }
    if (!data.last_error.empty()) result.status.message += " [" + data.last_error + "]";
    break;
  }
  stepper->Stats(&result.stats);
  result.stats.wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

IntegrationResult Integrate(const OdeSystem& system, const Eigen::VectorXd& z0,
                            std::span<const double> t_out, const IntegratorOptions& options,
                            const std::function<void(double, const double*)>& observer) {
  if (t_out.empty()) {
    IntegrationResult result;
    result.status.code = SimStatusCode::kSolverFailure;
    result.status.message = "Integrate: empty output grid or wrong state size";
    return result;
  }
  GridObserver grid(t_out, system.size(), observer);
  if (t_out.size() == 1) {
    grid.OnStart(t_out.front(), z0.data());
    IntegrationResult result;
    result.status.t_reached = t_out.front();
    return result;
  }
  return IntegrateSteps(system, z0, t_out.front(), t_out.back(), options, grid);
}

}  // namespace trackbound
