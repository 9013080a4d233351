#pragma once
// Results of `trackbound simulate` and `trackbound hysteresis`: HDF5 files and JSON summaries.

#include <nlohmann/json.hpp>
#include <string>

#include "core/bounds.hpp"
#include "sim/simulate.hpp"

namespace trackbound::io {

// Tool version and git revision baked in at build time.
std::string ToolVersion();
std::string GitRevision();

// The JSON object printed by `simulate --json` (keys documented in docs/hdf5-schema.md).
nlohmann::json SummaryJson(const RunSummary& summary, const TheoremBound& bound);

// Writes the full traces, the theorem's constants and the summary. Written to path + ".partial"
// and renamed on success, so no half-written file carries the final name.
void WriteSimulationFile(const std::string& path, const ClosedLoop& loop,
                         const TheoremBound& bound, const SimulationOptions& options,
                         const RunSummary& summary, const Trace& trace);

// The Fig. 1 demonstration: hysteresis (2) driven by v(t), with Lemma 1's closed form beside it.
struct HysteresisTrace {
  BacklashHysteresis params;
  double amplitude = 0.0, omega = 0.0;
  std::vector<double> t, v, u;
};
void WriteHysteresisFile(const std::string& path, const HysteresisTrace& trace);

}  // namespace trackbound::io
