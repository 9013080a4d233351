#include "io/simulate_io.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>

#include <sys/utsname.h>

#include "io/h5.hpp"
#include "io/output_lock.hpp"
#include "study/metrics.hpp"

namespace trackbound::io {

std::string ToolVersion() { return TRACKBOUND_VERSION; }
std::string GitRevision() { return TRACKBOUND_GIT_REVISION; }

namespace {

nlohmann::json NumberOrNull(double x) { return std::isfinite(x) ? nlohmann::json(x) : nullptr; }

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

// "Linux 6.18.0 x86_64, AMD EPYC, 2 hardware threads": where a file's wall times were measured.
std::string Machine() {
  std::string out;
  struct utsname u {};
  if (uname(&u) == 0) out = std::string(u.sysname) + " " + u.release + " " + u.machine;
  std::ifstream cpuinfo("/proc/cpuinfo");
  for (std::string line; std::getline(cpuinfo, line);) {
    if (line.rfind("model name", 0) == 0 && line.find(':') != std::string::npos) {
      std::string model = line.substr(line.find(':') + 1);
      model.erase(0, model.find_first_not_of(" \t"));
      out += (out.empty() ? "" : ", ") + model;
      break;
    }
  }
  const unsigned threads = std::thread::hardware_concurrency();
  if (threads > 0) out += (out.empty() ? "" : ", ") + std::to_string(threads) + " hardware threads";
  return out.empty() ? "unknown" : out;
}

}  // namespace

void CheckFormatVersion(const h5::File& file, const std::string& path) {
  const double version = file.HasAttribute("format_version") ? file.GetDoubleAttribute("format_version") : 1.0;
  if (!(version >= 1.0 && version <= static_cast<double>(kFormatVersion))) {
    throw InvalidInput(path + ": written by a newer trackbound (format_version " + FormatValue(version) +
                       "); this one reads format versions 1 to " + std::to_string(kFormatVersion));
  }
}

void WriteProvenance(const h5::Group& file, const std::string& format) {
  file.SetAttribute("format", format);
  file.SetAttribute("format_version", kFormatVersion);  // 2: code, flag and count columns of /samples are int64
  file.SetAttribute("tool", "trackbound");
  file.SetAttribute("tool_version", ToolVersion());
  file.SetAttribute("git_revision", GitRevision());
  file.SetAttribute("hdf5_version", h5::LibraryVersion());
  file.SetAttribute("sundials_version", SundialsVersion());
  file.SetAttribute("created_utc", UtcNow());
  file.SetAttribute("machine", Machine());
}

namespace {
std::vector<double> Terms(const std::vector<Sinusoid>& terms, double Sinusoid::*field) {
  std::vector<double> out;
  for (const Sinusoid& s : terms) out.push_back(s.*field);
  return out;
}

}  // namespace

void WriteParametersGroup(const h5::Group& g, const ClosedLoop& loop) {
  const ClosedLoopConfig& c = loop.config();
  g.SetAttribute("name", c.name);
  g.SetAttribute("plant", c.plant.name);
  g.SetAttribute("order", static_cast<long>(c.plant.order));
  g.SetAttribute("a", c.plant.a);
  std::string regs;
  for (const Regressor& r : c.plant.regressors) regs += (regs.empty() ? "" : "; ") + r.Describe();
  g.SetAttribute("regressors", regs);
  g.SetAttribute("model", DescribeModel(c));  // as trackbound reads it: signs, numbers, f of (17)
  g.SetAttribute("b", c.plant.b);
  g.SetAttribute("disturbance_amplitude", Terms(c.plant.disturbance.terms, &Sinusoid::amplitude));
  g.SetAttribute("disturbance_omega", Terms(c.plant.disturbance.terms, &Sinusoid::omega));
  g.SetAttribute("actuator", ToString(c.actuator.kind));
  if (c.actuator.kind == ActuatorKind::kBacklashHysteresis) {
    g.SetAttribute("alpha", c.actuator.hysteresis.alpha);
    g.SetAttribute("c", c.actuator.hysteresis.c);
    g.SetAttribute("B1", c.actuator.hysteresis.B1);
    g.SetAttribute("u0", c.actuator.hysteresis.u0);
  } else if (c.actuator.kind == ActuatorKind::kDeadZone) {
    g.SetAttribute("m", c.actuator.dead_zone.m);
    g.SetAttribute("b_r", c.actuator.dead_zone.b_r);
    g.SetAttribute("b_l", c.actuator.dead_zone.b_l);
  }
  const ControllerParams& p = c.controller;
  g.SetAttribute("sigma1", p.sigma1);
  g.SetAttribute("sigma2", p.sigma2);
  g.SetAttribute("gamma", p.gamma);
  g.SetAttribute("l", p.l);
  g.SetAttribute("k", std::vector<double>(p.k.data(), p.k.data() + p.k.size()));
  g.SetAttribute("Q", std::vector<double>(p.Q.data(), p.Q.data() + p.Q.size()));
  g.SetAttribute("h_i", p.h_i);
  g.SetAttribute("h", p.h);
  g.SetAttribute("theta_hat0", p.theta_hat0);
  g.SetAttribute("control_sign", p.sign == ControlSign::kMinus ? "minus" : "printed");
  g.SetAttribute("reference_offset", c.reference.offset);
  g.SetAttribute("reference_amplitude", Terms(c.reference.terms, &Sinusoid::amplitude));
  g.SetAttribute("reference_omega", Terms(c.reference.terms, &Sinusoid::omega));
  g.SetAttribute("reference_phase", Terms(c.reference.terms, &Sinusoid::phase));
  g.SetAttribute("x0", std::vector<double>(c.x0.data(), c.x0.data() + c.x0.size()));
}

bool CommitThroughPartial(const std::string& path, const std::function<void(const std::string& tmp)>& write) {
  // One writer at a time: a second process writing the same output (two `simulate -o X --force`
  // at once) truncated the first's temporary file, or removed it on its own failure, and both
  // failed. It now waits for the first's write, then writes its own: the last one wins whole.
  std::optional<OutputLock> lock;
  try {
    lock.emplace(path, false, kCommitWaitSeconds, [&] {
      std::fprintf(stderr, "trackbound: another trackbound process is writing '%s'; waiting for it (at most %.0f s)\n",
                   path.c_str(), kCommitWaitSeconds);
    });
  } catch (const InvalidInput& e) {
    throw h5::Error(e.what());
  }
  const std::string tmp = path + ".partial";
  std::error_code ec;
  try {
    write(tmp);
  } catch (...) {
    std::filesystem::remove(tmp, ec);
    throw;
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    return false;
  }
  return true;
}

void WriteAtomically(const std::string& path, const std::function<void(h5::File&)>& fill) {
  const bool moved = CommitThroughPartial(path, [&](const std::string& tmp) {
    h5::File file = h5::File::Create(tmp);
    fill(file);
    file.Close();  // closed, and saying so, before it takes the final name
  });
  if (!moved) throw h5::Error("cannot move results into '" + path + "'");
}

namespace {

}  // namespace

nlohmann::json RunJson(const SampleResult& r, const TheoremBound& bound) {
  nlohmann::json j;
  const auto class_name = [](double code) {
    return std::isfinite(code) ? nlohmann::json(ToString(static_cast<RunClass>(static_cast<int>(code))))
                               : nlohmann::json(nullptr);
  };
  const auto status_name = [](double code) {
    return std::isfinite(code) ? nlohmann::json(ToString(static_cast<SimStatusCode>(static_cast<int>(code))))
                               : nlohmann::json(nullptr);
  };
  for (const Metric& m : SampleMetrics()) {
    const std::string name = m.name;
    if (name == "index") continue;  // a point, not a sample
    const double v = m.get(r);
    if (name == "class" || name == "first_class" || name == "rerun_class" || name == "third_class") {
      j[name] = class_name(v);
    } else if (name == "status" || name == "rerun_status") {
      j[name] = status_name(v);
    } else if (name == "invariant_break") {
      j[name] = ToString(r.summary.trajectory.broken);
    } else {
      j[name] = NumberOrNull(v);
    }
  }
  j["status_message"] = r.summary.status.message;
  j["invariant_message"] = r.summary.trajectory.broken_message;
  j["decision_text"] = Describe(r.decision);
  j["theta"] = bound.theta;
  j["theta_star"] = bound.theta_star;
  j["rho"] = bound.rho;
  j["jacobian_evals"] = r.summary.stats.jacobian_evals;
  j["error_test_failures"] = r.summary.stats.error_test_failures;
  j["nonlinear_failures"] = r.summary.stats.nonlinear_failures;
  j["wall_s"] = r.summary.stats.wall_s;
  return j;
}

void WriteSimulationFile(const std::string& path, const ClosedLoop& loop,
                         const TheoremBound& bound, const SimulationOptions& options,
                         const SampleResult& result, const Trace& trace) {
  WriteAtomically(path, [&](h5::File& file) {
    WriteProvenance(file, "trackbound/simulate");
    file.SetAttribute("horizon", options.horizon);
    file.SetAttribute("output_dt", options.output_dt);
    file.SetAttribute("method", ToString(options.integrator.method));
    file.SetAttribute("rtol", options.integrator.rtol);
    file.SetAttribute("atol", options.integrator.atol);
    file.SetAttribute("max_steps", options.integrator.max_steps);
    file.SetAttribute("max_step", options.integrator.max_step);

    WriteParametersGroup(file.CreateGroup("parameters"), loop);
    WriteTheoremGroup(file.CreateGroup("theorem"), loop, bound);
    WriteSummaryAttributes(file.CreateGroup("summary"), RunJson(result, bound));
    WriteTracesGroup(file.CreateGroup("traces"), trace);
  });
}

void WriteTheoremGroup(const h5::Group& th, const ClosedLoop& loop, const TheoremBound& bound) {
  th.SetAttribute("rho", bound.rho);
  th.SetAttribute("d0_certified", bound.d0);
  th.SetAttribute("theta", bound.theta);
  th.SetAttribute("theta_star", bound.theta_star);
  th.SetAttribute("theta_tilde0", bound.theta_tilde0);
  th.SetAttribute("V0", bound.V0);
  th.SetAttribute("lambda_min_P", bound.lambda_min_P);
  th.SetAttribute("C", bound.C);
  th.SetAttribute("theta_tilde_bound", bound.theta_tilde_bound);
  const Eigen::MatrixXd& P = loop.controller().P();
  std::vector<double> p_rows;
  for (int i = 0; i < P.rows(); ++i)
    for (int k = 0; k < P.cols(); ++k) p_rows.push_back(P(i, k));
  th.WriteDataset("P", p_rows, "1", "solution of the Lyapunov equation (15)",
                  static_cast<std::size_t>(P.cols()));
}

void WriteSummaryAttributes(const h5::Group& sg, const nlohmann::json& summary) {
  for (const auto& [key, value] : summary.items()) {
    if (value.is_string()) sg.SetAttribute(key, value.get<std::string>());
    else if (value.is_boolean()) sg.SetAttribute(key, static_cast<long>(value.get<bool>()));
    else if (value.is_number_integer()) sg.SetAttribute(key, value.get<long>());
    else if (value.is_number()) sg.SetAttribute(key, value.get<double>());
    else if (value.is_null()) sg.SetAttribute(key, std::nan(""));  // not defined for this run
  }
}

void WriteTracesGroup(const h5::Group& tg, const Trace& trace) {
  const auto n = static_cast<std::size_t>(trace.n);
  tg.WriteDataset("t", trace.t, "s", "time");
  tg.WriteDataset("X", trace.X, "x, x', ...", "plant state X = [x, x', ..., x^(n-1)], one row per time", n);
  tg.WriteDataset("X_d", trace.X_d, "x, x', ...", "reference X_d = [x_d, ..., x_d^(n-1)]", n);
  tg.WriteDataset("e", trace.e, "x, x', ...", "tracking error e = X - X_d (11)", n);
  tg.WriteDataset("e_norm", trace.e_norm, "x", "Euclidean norm of e");
  tg.WriteDataset("s", trace.s, "x", "sliding variable s = e^T P B");
  tg.WriteDataset("f", trace.f, "1", "f(X, t) of (17)");
  tg.WriteDataset("theta_hat", trace.theta_hat, "1", "adaptive estimate of theta* (22)");
  tg.WriteDataset("v", trace.v, "v", "designed control v of (21), with the minus sign");
  tg.WriteDataset("v_rate", trace.v_rate, "v/s", "dv/dt along the flow (forward mode)");
  tg.WriteDataset("u", trace.u, "u", "actuator output u = N(v), (2) or (3)");
  tg.WriteDataset("deviation", trace.deviation, "u",
                  "u - c v (hysteresis, Lemma 1) or N(v) - m v (dead zone, Lemma 2); 0 without an actuator");
  tg.WriteDataset("D", trace.D, "x^(n)", "lumped disturbance D(t) of (9)-(10): b u - rho v + d(t)");
  tg.WriteDataset("B", trace.bound, "x",
                  "bound (34) on ||e(t)|| with theta from the certified d0 (docs/theory.md)");
  tg.WriteDataset("epsilon", trace.epsilon, "x", "boundary layer l exp(-2 sigma2 t) of (21)");
}

void WriteHysteresisFile(const std::string& path, const HysteresisTrace& tr) {
  WriteAtomically(path, [&](h5::File& file) {
    WriteProvenance(file, "trackbound/hysteresis");
    file.SetAttribute("alpha", tr.params.alpha);
    file.SetAttribute("c", tr.params.c);
    file.SetAttribute("B1", tr.params.B1);
    file.SetAttribute("u0", tr.params.u0);
    file.SetAttribute("amplitude", tr.amplitude);
    file.SetAttribute("omega", tr.omega);
    file.SetAttribute("status", tr.status);
    file.SetAttribute("status_message", tr.status_message);
    file.SetAttribute("t_reached", tr.t_reached);
    const h5::Group g = file.CreateGroup("traces");
    g.WriteDataset("t", tr.t, "s", "time");
    g.WriteDataset("v", tr.v, "v", "hysteresis input v = amplitude sin(omega t)");
    g.WriteDataset("u", tr.u, "u", "hysteresis output u of (2)");
  });
}

}  // namespace trackbound::io
