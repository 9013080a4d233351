#pragma once
// Results of `trackbound simulate` and `trackbound hysteresis`: HDF5 files and JSON summaries.

#include <nlohmann/json.hpp>
#include <functional>
#include <string>

#include "core/bounds.hpp"
#include "io/h5.hpp"
#include "sim/simulate.hpp"
#include "study/runner.hpp"

namespace trackbound::io {

// Tool version and git revision baked in at build time.
std::string ToolVersion();
std::string GitRevision();

// The JSON object of one simulated point, printed by `simulate --json` and stored as a simulate
// file's /summary: every metric of study/metrics.hpp under its name (the same keys as a study's
// per-sample datasets; classes and statuses by name), the theorem's constants and the solver's
// statistics. Documented in docs/hdf5-schema.md.
nlohmann::json RunJson(const SampleResult& result, const TheoremBound& bound);

// The groups a simulate file consists of, reused for the traces kept in a study file.
void WriteParametersGroup(const h5::Group& g, const ClosedLoop& loop);
void WriteTheoremGroup(const h5::Group& g, const ClosedLoop& loop, const TheoremBound& bound);
void WriteSummaryAttributes(const h5::Group& g, const nlohmann::json& summary);
void WriteTracesGroup(const h5::Group& g, const Trace& trace);
void WriteProvenance(const h5::Group& file, const std::string& format);
// The newest layout this build writes and reads (root attribute format_version; 1: before the
// integer columns of /samples). A file of a newer one is refused by every reader: a newer
// trackbound may lay it out otherwise, and misreading it would be worse than saying so.
inline constexpr long kFormatVersion = 2;
// InvalidInput naming path if its format_version is not one this build reads.
void CheckFormatVersion(const h5::File& file, const std::string& path);
// The one way results reach their final name: write(tmp) writes tmp = path + ".partial"
// completely (and closes it); then it is renamed to path. If write throws, tmp is removed and the
// exception rethrown; if the rename fails, tmp is removed and false returned. All of it under
// path's OutputLock (path + ".lock"), waited for up to kCommitWaitSeconds while another process
// holds it (h5::Error after that).
inline constexpr double kCommitWaitSeconds = 60.0;
bool CommitThroughPartial(const std::string& path, const std::function<void(const std::string& tmp)>& write);
// CommitThroughPartial for an HDF5 file that fill writes (h5::Error if it cannot be renamed).
void WriteAtomically(const std::string& path, const std::function<void(h5::File&)>& fill);

// Writes the full traces, the theorem's constants and the summary. Written to path + ".partial"
// and renamed on success, so no half-written file carries the final name.
void WriteSimulationFile(const std::string& path, const ClosedLoop& loop,
                         const TheoremBound& bound, const SimulationOptions& options,
                         const SampleResult& result, const Trace& trace);

// The Fig. 1 demonstration: hysteresis (2) driven by v(t), with Lemma 1's closed form beside it.
struct HysteresisTrace {
  BacklashHysteresis params;
  double amplitude = 0.0, omega = 0.0;
  std::vector<double> t, v, u;
  // How the integration ended: a run that stopped early is written with the points it reached,
  // and says so.
  std::string status = "reached_end", status_message;
  double t_reached = 0.0;
};
void WriteHysteresisFile(const std::string& path, const HysteresisTrace& trace);

}  // namespace trackbound::io
