#pragma once
// Study results files (format "trackbound/study"): per-sample datasets streamed in batches,
// traces of the nominal and worst runs, the ‖e(t)‖ envelope and the summary.
// Layout: docs/hdf5-schema.md.

#include <memory>
#include <string_view>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "io/h5.hpp"
#include "study/metrics.hpp"
#include "study/runner.hpp"

namespace trackbound::io {

// The per-sample datasets under /samples are the parameters and the metrics of
// study/metrics.hpp (SampleMetrics), under their names.

class StudyWriter : public StudySink {
 public:
  // Creates path + ".partial" with the study's metadata and all per-sample datasets (NaN-filled).
  // With resume_from (an interrupted or killed run's partial file of the same study, checked by
  // hash), the rows it finished are copied over first; first_missing() says where to go on.
  // Finished rows that do not read back (a chunk torn by a kill: its checksum fails) are not
  // copied, nor any after them; rows_unreadable() counts them, and they are run again.
  StudyWriter(const std::string& path, const StudySpec& spec, int threads,
              const std::string& resume_from = "");
  std::uint64_t first_missing() const;
  std::uint64_t rows_unreadable() const;
  const std::string& partial_path() const;
  ~StudyWriter() override;
  void Write(std::span<const SampleResult> batch) override;
  // Nominal and worst-run traces, envelope quantiles, summary; then renames to the final path.
  nlohmann::json Finish(const StudyOutcome& outcome);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The summary of a finished study file (the object `summary --json` prints).
nlohmann::json ReadStudySummary(const std::string& path);
// Human-readable summary.
std::string FormatStudySummary(const nlohmann::json& summary);

// Reads what replay needs: the study text, and the stored per-sample row of sample i
// (name → value, parameters and metrics).
struct StoredSample {
  std::string study_text;
  std::string study_name;
  std::vector<std::pair<std::string, double>> values;
  bool computed = false;  // the row was finished (an interrupted study's later rows are not)
  std::string git_revision;  // of the trackbound that wrote the file ("" if it did not say)
};
StoredSample ReadStoredSample(const std::string& path, std::uint64_t i);
// The role of a /samples column (its `role` attribute): "parameter" (an uncertain quantity of the
// study), "outcome" (what the run gave: class, status, ratios, errors, effort), or "bookkeeping"
// (the row's index, the decision table's rows, the reruns' own numbers, solver counts).
// parameters: ParameterNames of the study.
std::string SampleColumnRole(const std::vector<std::string>& parameters, const std::string& column);
// True for the /samples columns of whole numbers, stored as 64-bit integers with -1 for none:
// codes (class, status, invariant_break, ...), rows of the decision table, 0/1 flags, the index
// and the solver counts.
bool IsIntegerColumn(const Metric& column);
// The code table of a code column (its `codes` attribute): codes[k] names code k; empty for a
// column that is not a code.
std::vector<std::string> CodeNames(std::string_view column);

// The per-sample columns of a finished study file as a table: parameters first, then the
// outcomes and bookkeeping columns, each with its role; only the finished rows.
struct SampleTable {
  std::vector<std::string> names, roles;
  std::vector<std::vector<double>> columns;  // columns[j][row]
  std::uint64_t rows = 0, unfinished = 0;
};
SampleTable ReadSampleTable(const std::string& path);
// CSV with two header rows (role, then name), one row per finished sample; NaN as an empty
// field. Written to a temporary name and renamed.
void WriteSampleTableCsv(const SampleTable& table, const std::string& path);
// The same table to a stream (export -o -: stdout). Throws h5::Error if the stream fails.
void WriteSampleTableCsv(const SampleTable& table, std::ostream& out);

// The row of a fresh result in the same order and names as ReadStoredSample.
std::vector<std::pair<std::string, double>> SampleRow(const StudySpec& spec, const SampleResult& r);

}  // namespace trackbound::io
