#include "io/study_io.hpp"
#include "io/sensitivity_io.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <cerrno>
#include <cstring>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>
#include <string_view>

#include "core/closed_loop.hpp"
#include "core/validate.hpp"
#include "io/simulate_io.hpp"
#include "io/study_file.hpp"

#include <hdf5.h>
#include "study/stats.hpp"

namespace trackbound::io {

namespace {
// Chunks: a 1-D column chunk is 1024 rows (8 kB), an envelope chunk one batch of 512 rows. The
// chunk caches while writing hold a few chunks and no more, so memory does not grow with N.
constexpr std::size_t kColumnChunkRows = 1024;
constexpr std::size_t kEnvelopeChunkRows = 512;
constexpr std::size_t kColumnCache = 32u << 10;
constexpr std::size_t kEnvelopeCache = 1u << 20;

// A confidence bound in a sentence: 3 significant digits, rounded outward (up for an upper
// bound, down for a lower one), so that the rounded statement is still true. The JSON keeps the
// exact value.
std::string BoundText(double x, bool upper) {
  if (!std::isfinite(x) || x == 0.0) return FormatValue(x);
  const double scale = std::pow(10.0, std::floor(std::log10(std::abs(x))) - 2.0);
  const double rounded = (upper ? std::ceil(x / scale) : std::floor(x / scale)) * scale;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", rounded);
  // %.3g rounds to nearest; the product above can sit an ulp inside the bound, so step outward.
  double back = std::strtod(buf, nullptr);
  if (upper ? back < x : back > x) {
    std::snprintf(buf, sizeof buf, "%.3g", upper ? rounded + scale : rounded - scale);
  }
  return buf;
}
}  // namespace

namespace {
// The nominal point is not a sample; its noise phases are those of sample 0.
constexpr std::uint64_t kNominalIndex = ~std::uint64_t{0};

// The rows of a results file that are finished, as a count from row 0. Batches are written in
// index order, and a batch's `index` column only after all its other columns are flushed
// (StudyWriter::Write): a row is finished when its index is its own number. Its class is checked
// too, in case a file was damaged in some other way.
std::uint64_t FinishedRows(const std::vector<double>& index, const std::vector<double>& cls) {
  std::uint64_t k = 0;
  while (k < index.size() && k < cls.size() && index[k] == static_cast<double>(k) && std::isfinite(cls[k])) ++k;
  return k;
}
}  // namespace

std::vector<std::pair<std::string, double>> SampleRow(const StudySpec& spec, const SampleResult& r) {
  std::vector<std::pair<std::string, double>> row;
  const std::vector<std::string> names = ParameterNames(spec);
  for (std::size_t i = 0; i < names.size(); ++i) {
    row.emplace_back(names[i], i < r.values.size() ? r.values[i] : kNaN);
  }
  for (const Metric& c : SampleMetrics()) row.emplace_back(c.name, c.get(r));
  return row;
}

struct StudyWriter::Impl {
  // path: the final name; tmp: FILE.h5.partial, the rows so far (SWMR or closed cleanly);
  // fresh: FILE.h5.partial.new, a partial being made; finishing: FILE.h5.finishing, the final
  // file being written. docs/reliability.md has the protocol.
  std::string path, tmp, fresh, finishing;
  const StudySpec* spec = nullptr;
  int threads = 0;
  h5::File file{-1};
  h5::Group samples{-1};
  std::vector<std::string> parameter_names;
  std::vector<h5::Object> parameter_sets, column_sets;
  h5::Object envelope_set, wall_set;
  std::vector<std::size_t> envelope_index;
  // Streaming quantiles of ‖e(t)‖ per envelope time: log-spaced bins from 1e-16 to 1e8, so memory
  // does not depend on the number of samples (the exact min and max are kept beside them).
  static constexpr int kBins = 1200;
  static constexpr double kLogLo = -16.0, kLogHi = 8.0;
  std::vector<std::uint64_t> histogram;  // G × kBins
  std::vector<std::uint64_t> finite_count;
  std::vector<double> env_min, env_max;
  std::uint64_t first_missing = 0;
  std::uint64_t rows_unreadable = 0;  // finished rows of the resumed file that did not read back
  bool finished = false;
  bool in_finish = false;  // the file written to is the final one (Finish)
  double write_s = 0.0;  // time spent in Write (datasets, envelope histograms, flush)

  void CloseHandles() {
    parameter_sets.clear();
    column_sets.clear();
    envelope_set = h5::Object();
    wall_set = h5::Object();
    samples = h5::Group(-1);
  }
  void AccumulateRows(const std::vector<double>& rows) {
    const std::size_t g = envelope_index.size();
    for (std::size_t r = 0; r * g < rows.size(); ++r)
      for (std::size_t c = 0; c < g; ++c) Accumulate(c, rows[r * g + c]);
  }
  void CopyFrom(const std::string& old_path, const StudySpec& study);
  // Creates file_path with the study's metadata and all per-sample datasets (NaN-filled) and
  // makes it the file written to.
  void CreateLayout(const std::string& file_path);
  void Accumulate(std::size_t column, double e) {
    if (!std::isfinite(e)) return;
    const double x = std::log10(std::max(e, 1e-300));
    int bin = static_cast<int>(std::floor((x - kLogLo) / (kLogHi - kLogLo) * kBins));
    bin = std::clamp(bin, 0, kBins - 1);
    ++histogram[column * kBins + static_cast<std::size_t>(bin)];
    ++finite_count[column];
    env_min[column] = std::min(env_min[column], e);
    env_max[column] = std::max(env_max[column], e);
  }
  // Quantile p (type 7 rank) read from the histogram: the geometric centre of the bin holding
  // that rank, clamped to the exact [min, max]. Relative error below half a bin, 10^(24/2400) - 1.
  double HistogramQuantile(std::size_t column, double p) const {
    const std::uint64_t n = finite_count[column];
    if (n == 0) return kNaN;
    const double rank = p * static_cast<double>(n - 1);
    std::uint64_t seen = 0;
    for (int b = 0; b < kBins; ++b) {
      seen += histogram[column * kBins + static_cast<std::size_t>(b)];
      if (static_cast<double>(seen) > rank) {
        const double centre = std::pow(10.0, kLogLo + (b + 0.5) * (kLogHi - kLogLo) / kBins);
        return std::clamp(centre, env_min[column], env_max[column]);
      }
    }
    return env_max[column];
  }
};

namespace {
// The flags that changed the study of an interrupted run (its stored text marks each line they
// set: "samples = 3000  # set by --samples"), as a hint for a resume whose study differs: the
// same study file without the same flags is another study. Empty where there were none.
std::string FlagsOfInterruptedRun(const h5::File& old) {
  if (!old.HasAttribute("study_text")) return "";
  std::istringstream lines(old.GetStringAttribute("study_text"));
  std::string flags;
  for (std::string line; std::getline(lines, line);) {
    const std::size_t mark = line.find("  # set by --"), eq = line.find(" = ");
    if (mark == std::string::npos || eq == std::string::npos || eq > mark) continue;
    flags += " " + line.substr(mark + 11) + " " + line.substr(eq + 3, mark - eq - 3);
  }
  return flags.empty() ? "" : " The interrupted run was started with" + flags + ": give --resume the same.";
}
}  // namespace

namespace {
// "PATH: a tune results file (format trackbound/tune), not a study's; WHAT": says what the file
// is, so that the user knows which command reads it.
std::string NotAStudyFile(const std::string& path, const h5::File& f, const std::string& what) {
  const std::string format = f.HasAttribute("format") ? f.GetStringAttribute("format") : "";
  std::string kind;
  for (const char* k : {"tune", "falsify", "simulate", "hysteresis"}) {
    if (format == std::string("trackbound/") + k) kind = std::string("a ") + k + " results file";
  }
  const std::string is = kind.empty() ? "not a trackbound study results file (format '" + format + "')"
                                      : kind + " (format " + format + "), not a study's";
  return path + ": " + is + "; " + what + " (plot draws every kind of results file, report pages study, tune and falsify results)";
}

// The checks every reader of a study results file makes on its root: the format (NotAStudyFile,
// with what), then its version (CheckFormatVersion). A missing format attribute is the
// caller's to judge (damaged, or simply not ours).
void RequireStudyFormat(const h5::File& f, const std::string& path, const std::string& what) {
  if (!f.HasAttribute("format") || f.GetStringAttribute("format") != "trackbound/study") {
    throw InvalidInput(NotAStudyFile(path, f, what));
  }
  CheckFormatVersion(f, path);
}
}  // namespace

void StudyWriter::Impl::CopyFrom(const std::string& old_path, const StudySpec& study) {
  const h5::File old = h5::File::OpenReadOnly(old_path);
  if (!old.HasAttribute("format")) {
    throw h5::Damaged(old_path, "no format attribute can be read (damaged, or not a trackbound results file)");
  }
  RequireStudyFormat(old, old_path, "--resume continues the results of run and sensitivity");
  if (!old.HasAttribute("study_hash") || !old.Has("samples") || !old.Has("envelope") || !old.Has("timing")) {
    throw h5::Damaged(old_path, "its study metadata or groups are missing");
  }
  const std::string hash = StudyHash(study.source_text);
  if (old.GetStringAttribute("study_hash") != hash) {
    throw InvalidInput(old_path + ": made from a different study file (hash " +
                       old.GetStringAttribute("study_hash") + ", this study " + hash + "); refusing to resume." +
                       FlagsOfInterruptedRun(old) + " Violated constraint: the same study file");
  }
  const h5::Group os = old.OpenGroup("samples");
  if (os.Rows("index") != study.samples || os.Rows("class") != study.samples) {
    throw h5::Damaged(old_path, "its per-sample datasets do not have the study's " +
                                    std::to_string(study.samples) + " rows");
  }
  // Each batch rewrites, in place, the chunks its rows share with rows written before (the
  // envelope's chunks, always: their size never changes). A process killed inside that write
  // can leave such a chunk torn, and its checksum then fails: the finished rows in it cannot be
  // read back. So the rows are copied in blocks of whole chunks, and only up to the first block
  // that reads back in every dataset; the finished rows after it are run again. The runs are
  // deterministic, so the resumed file is the same.
  constexpr std::uint64_t kBlock = kColumnChunkRows;
  static_assert(kBlock % kEnvelopeChunkRows == 0, "a block is whole chunks of every dataset");
  const auto prefix = [&](const std::string& name) {
    std::vector<double> out;
    for (std::uint64_t r = 0; r < study.samples; r += kBlock) {
      const std::size_t count = static_cast<std::size_t>(std::min<std::uint64_t>(kBlock, study.samples - r));
      try {
        const std::vector<double> rows = os.ReadRows(name, static_cast<std::size_t>(r), count);
        out.insert(out.end(), rows.begin(), rows.end());
      } catch (const h5::Damaged&) {
        break;
      }
    }
    return out;
  };
  const std::uint64_t done = FinishedRows(prefix("index"), prefix("class"));
  const h5::Group timing = old.OpenGroup("timing");
  const h5::Group env = old.OpenGroup("envelope");
  std::uint64_t k = 0;
  std::vector<std::vector<double>> columns;
  while (k < done) {
    const std::size_t first = static_cast<std::size_t>(k);
    const std::size_t count = static_cast<std::size_t>(std::min<std::uint64_t>(kBlock, done - k));
    columns.clear();
    std::vector<double> envelope;
    try {
      for (const std::string& name : parameter_names) columns.push_back(os.ReadRows(name, first, count));
      for (const Metric& c : SampleMetrics()) columns.push_back(os.ReadRows(c.name, first, count));
      columns.push_back(timing.ReadRows("wall_s", first, count));
      envelope = env.ReadRows("e_norm_samples", first, count);
    } catch (const h5::Damaged&) {
      break;  // a torn chunk: this block and the rows after it are run again
    }
    std::size_t i = 0;
    for (const h5::Object& set : parameter_sets) h5::Group::WriteRows(set, first, columns[i++]);
    for (const h5::Object& set : column_sets) h5::Group::WriteRows(set, first, columns[i++]);
    h5::Group::WriteRows(wall_set, first, columns[i++]);
    h5::Group::WriteRows(envelope_set, first, envelope);
    AccumulateRows(envelope);
    k += count;
  }
  first_missing = k;
  rows_unreadable = done - k;
}


void StudyWriter::Impl::CreateLayout(const std::string& file_path) {
  const StudySpec& st = *spec;
  CloseHandles();
  file = h5::File(-1);
  file = h5::File::Create(file_path);
  WriteProvenance(file, "trackbound/study");
  file.SetAttribute("study_name", st.name);
  file.SetAttribute("study_text", st.source_text);
  // The nominal loop as trackbound reads it (`trackbound check`): the plant with signs and
  // numbers, expressions as understood, f of (17).
  file.SetAttribute("model", DescribeModel(NominalConfig(st, nullptr)));
  file.SetAttribute("study_hash", StudyHash(st.source_text));
  file.SetAttribute("seed", static_cast<long>(st.seed));
  file.SetAttribute("samples", static_cast<long>(st.samples));
  file.SetAttribute("design", ToString(st.design));
  file.SetAttribute("design_samples", static_cast<long>(st.design_samples));
  if (st.design == DesignKind::kGrid) {
    // The grid's axes (in the order of the runs: the last axis varies fastest) and their levels.
    std::string axes, levels;
    const std::vector<std::string> names = ParameterNames(st);
    for (std::size_t j = 0; j < names.size() && j < st.layout.grid_levels.size(); ++j) {
      if (st.layout.grid_levels[j] == 0) continue;
      axes += (axes.empty() ? "" : ",") + names[j];
      levels += (levels.empty() ? "" : ",") + std::to_string(st.layout.grid_levels[j]);
    }
    file.SetAttribute("grid_axes", axes);
    file.SetAttribute("grid_levels", levels);
  }
  file.SetAttribute("complete", 0L);
  file.SetAttribute("library_versions", LibraryVersions() + "; HDF5 " + h5::LibraryVersion());
  const auto n = static_cast<std::size_t>(st.samples);
  samples = file.CreateGroup("samples");
  parameter_names = ParameterNames(st);
  for (std::size_t i = 0; i < parameter_names.size(); ++i) {
    const std::string desc = i < st.parameters.size()
                                 ? "sampled " + Describe(st.parameters[i].distribution)
                                 : "sampled noise rms " + Describe(st.noise.rms);
    parameter_sets.push_back(
        samples.CreateDataset(parameter_names[i], n, 0, "", desc, kColumnChunkRows, 0, kColumnCache));
    parameter_sets.back().SetAttribute("role", "parameter");
  }
  for (const Metric& c : SampleMetrics()) {
    const bool integer = IsIntegerColumn(c);
    std::string description = c.description;
    const std::size_t nan_none = description.find("NaN: none");
    if (integer && nan_none != std::string::npos) description.replace(nan_none, 3, "-1");  // its "none"
    column_sets.push_back(samples.CreateDataset(c.name, n, 0, c.units, description, kColumnChunkRows, 0,
                                                kColumnCache, integer));
    column_sets.back().SetAttribute("role", SampleColumnRole(parameter_names, c.name));
    const std::vector<std::string> codes = CodeNames(c.name);
    if (!codes.empty()) column_sets.back().SetAttribute("codes", codes);
  }
  const h5::Group env = file.CreateGroup("envelope");
  const std::vector<double> grid = OutputGrid(st.simulation.horizon, st.simulation.output_dt);
  envelope_index = EnvelopeIndices(grid.size(), st.envelope_points);
  std::vector<double> env_t;
  for (std::size_t i : envelope_index) env_t.push_back(grid[i]);
  env.WriteDataset("t", env_t, "s", "common time grid of the envelope");
  // One chunk per batch of kEnvelopeChunkRows rows, uncompressed: deflate left these values at 0.81 of their size
  // and was more than half of the time a study spent writing (docs/performance.md).
  envelope_set = env.CreateDataset("e_norm_samples", n, envelope_index.size(), "x",
                                   "||e(t)|| of every sample on the envelope grid (NaN past t_reached)",
                                   kEnvelopeChunkRows, 0, kEnvelopeCache, false,
                                   h5::Group::Storage::kUncompressed);
  histogram.assign(envelope_index.size() * Impl::kBins, 0);
  finite_count.assign(envelope_index.size(), 0);
  env_min.assign(envelope_index.size(), std::numeric_limits<double>::infinity());
  env_max.assign(envelope_index.size(), -std::numeric_limits<double>::infinity());
  wall_set = file.CreateGroup("timing").CreateDataset(
      "wall_s", n, 0, "s", "wall time per sample (both runs); not reproducible, kept apart", kColumnChunkRows, 0,
      kColumnCache);
}

std::uint64_t StudyWriter::first_missing() const { return impl_->first_missing; }
std::uint64_t StudyWriter::rows_unreadable() const { return impl_->rows_unreadable; }
const std::string& StudyWriter::partial_path() const { return impl_->tmp; }

StudyWriter::StudyWriter(const std::string& path, const StudySpec& spec, int threads,
                         const std::string& resume_from)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.path = path;
  m.tmp = path + ".partial";
  m.fresh = m.tmp + ".new";
  m.finishing = path + ".finishing";
  m.spec = &spec;
  m.threads = threads;
  std::error_code ec;
  // The caller holds the file's lock (OutputLock): these are leftovers of a killed run.
  std::filesystem::remove(m.fresh, ec);
  std::filesystem::remove(m.finishing, ec);
  try {
    // The new partial is made under another name and takes the partial's name only once it is in
    // SWMR mode, where every flush leaves it readable: FILE.h5.partial is never a half-made file,
    // and a resume never touches its source until the copy has replaced it in one rename.
    m.CreateLayout(m.fresh);
    if (!resume_from.empty()) m.CopyFrom(resume_from, spec);
    m.file.Flush();
    // H5Fstart_swmr_write resets the chunk cache of every open dataset to the 1 MB default
    // (HDFGroup/hdf5#1730), and 45 such caches filling up made memory grow with the number of
    // samples. So the datasets are closed before and reopened with their small caches after it.
    m.CloseHandles();
    m.file.StartSwmrWrite();
    m.samples = m.file.OpenGroup("samples");
    for (const std::string& name : m.parameter_names) m.parameter_sets.push_back(m.samples.OpenDataset(name, kColumnCache));
    for (const Metric& c : SampleMetrics()) m.column_sets.push_back(m.samples.OpenDataset(c.name, kColumnCache));
    m.envelope_set = m.file.OpenGroup("envelope").OpenDataset("e_norm_samples", kEnvelopeCache);
    m.wall_set = m.file.OpenGroup("timing").OpenDataset("wall_s", kColumnCache);
    h5::FaultPoint("rename the new partial into place");
    std::filesystem::rename(m.fresh, m.tmp);
  } catch (...) {
    m.CloseHandles();
    m.file = h5::File(-1);
    std::filesystem::remove(m.fresh, ec);
    m.finished = true;  // nothing of ours to keep
    throw;
  }
}

StudyWriter::~StudyWriter() {
  if (!impl_->finished) {
    // Leave the partial file, closed properly: the rows written so far stay readable. A final
    // file left half-written (Finish failed) is dropped: the partial still has every row.
    impl_->CloseHandles();
    impl_->file = h5::File(-1);
    if (impl_->in_finish) {
      std::error_code ec;
      std::filesystem::remove(impl_->finishing, ec);
    }
  }
}

void StudyWriter::Write(std::span<const SampleResult> batch) {
  Impl& m = *impl_;
  if (batch.empty()) return;
  const auto start = std::chrono::steady_clock::now();
  const std::size_t first = static_cast<std::size_t>(batch.front().index);
  std::vector<double> col(batch.size());
  for (std::size_t p = 0; p < m.parameter_sets.size(); ++p) {
    for (std::size_t k = 0; k < batch.size(); ++k) {
      col[k] = p < batch[k].values.size() ? batch[k].values[p] : kNaN;
    }
    h5::Group::WriteRows(m.parameter_sets[p], first, col);
  }
  const std::vector<Metric>& cols = SampleMetrics();
  std::size_t index_column = cols.size();
  for (std::size_t c = 0; c < cols.size(); ++c) {
    if (std::string_view(cols[c].name) == "index") {
      index_column = c;
      continue;
    }
    for (std::size_t k = 0; k < batch.size(); ++k) col[k] = cols[c].get(batch[k]);
    h5::Group::WriteRows(m.column_sets[c], first, col);
  }
  for (std::size_t k = 0; k < batch.size(); ++k) col[k] = batch[k].wall_s;
  h5::Group::WriteRows(m.wall_set, first, col);
  const std::size_t g = m.envelope_index.size();
  std::vector<double> env(batch.size() * g, kNaN);
  for (std::size_t k = 0; k < batch.size(); ++k) {
    const std::vector<double>& e = batch[k].summary.envelope;
    std::copy_n(e.begin(), std::min(e.size(), g), env.begin() + static_cast<std::ptrdiff_t>(k * g));
  }
  h5::Group::WriteRows(m.envelope_set, first, env);
  // The batch's commit marker: `index` is written only once everything else of the batch has
  // reached the file, so a row whose index is set is complete whenever the process dies.
  m.file.Flush();
  for (std::size_t k = 0; k < batch.size(); ++k) col[k] = static_cast<double>(batch[k].index);
  h5::Group::WriteRows(m.column_sets[index_column], first, col);
  m.file.Flush();  // rows finished so far survive a crash
  m.AccumulateRows(env);
  m.write_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

namespace {
nlohmann::json QuantileJson(std::vector<double> v) {
  const std::vector<double> q = Quantiles(std::move(v), {0.0, 0.05, 0.5, 0.95, 1.0});
  return {{"min", q[0]}, {"q05", q[1]}, {"q50", q[2]}, {"q95", q[3]}, {"max", q[4]}};
}

nlohmann::json NumberOrNull(double x) { return std::isfinite(x) ? nlohmann::json(x) : nullptr; }

// Replaces non-finite numbers by null so the JSON stays valid.
void Sanitize(nlohmann::json& j) {
  if (j.is_object() || j.is_array()) {
    for (auto& x : j) Sanitize(x);
  } else if (j.is_number_float() && !std::isfinite(j.get<double>())) {
    j = nullptr;
  }
}
}  // namespace

nlohmann::json StudyWriter::Finish(const StudyOutcome& outcome) {
  Impl& m = *impl_;
  const StudySpec& spec = *m.spec;
  const auto n = static_cast<std::size_t>(spec.samples);
  // Close the partial: from here on it is only read, so whatever happens to this process it
  // stays a complete, cleanly closed copy of every row, and `--resume` finishes from it. The
  // final file starts as a byte copy of it, beside it, and takes the final name in one rename.
  // A copy keeps every chunk as written: rebuilding the file row by row decompressed and
  // compressed every chunk again, about 0.7 s of a 10 000-sample study (docs/performance.md).
  // The envelope's histograms already hold every row: those written here, and on a resume those
  // the constructor copied.
  m.CloseHandles();
  m.file.Close();
  m.in_finish = true;
  m.file = h5::File::CopyOf(m.tmp, m.finishing);
  m.samples = m.file.OpenGroup("samples");
  // Per-sample columns read back once.
  const std::vector<double> cls = m.samples.ReadDataset("class");
  m.first_missing = FinishedRows(m.samples.ReadDataset("index"), cls);
  if (m.first_missing != spec.samples) {
    throw h5::Damaged(m.tmp, "it holds " + std::to_string(m.first_missing) + " finished rows of " +
                                 std::to_string(spec.samples) + " at the end of the study");
  }

  // Nominal run and the K worst, with full traces.
  const auto write_run = [&](const h5::Group& g, const ClosedLoopConfig& config, std::uint64_t index,
                             std::vector<double> values) {
    Trace trace;
    const SampleResult r = RunLoop(spec, config, index, values, &trace);
    if (index == kNominalIndex) g.SetAttribute("sample", "nominal");
    else g.SetAttribute("sample", static_cast<long>(index));
    g.SetAttribute("class", ToString(r.cls));
    g.SetAttribute("ratio_certified", r.checks.certified.ratio);
    g.SetAttribute("ratio_certified_after_transient", r.checks.certified.ratio_after_transient);
    g.SetAttribute("status", ToString(r.summary.status.code));
    const std::vector<std::string> names = ParameterNames(spec);
    for (std::size_t i = 0; i < names.size() && i < r.values.size(); ++i) g.SetAttribute(names[i], r.values[i]);
    std::optional<ClosedLoop> loop;
    try {
      loop.emplace(config, false);
    } catch (const InvalidInput&) {
      // An ill-posed sample has no loop to describe; its status says why.
    }
    if (loop) WriteParametersGroup(g.CreateGroup("parameters"), *loop);
    WriteTracesGroup(g.CreateGroup("traces"), trace);
    return r;
  };
  std::vector<double> nominal_values;
  const ClosedLoopConfig nominal = NominalConfig(spec, &nominal_values);
  const SampleResult nominal_result =
      write_run(m.file.CreateGroup("nominal"), nominal, kNominalIndex, nominal_values);
  const std::vector<double> ratio = m.samples.ReadDataset("ratio_certified");
  const auto group_of = [&](std::size_t i) {
    return std::isfinite(cls[i]) ? static_cast<int>(GroupOf(static_cast<RunClass>(static_cast<int>(cls[i])))) : -1;
  };
  // The K worst by ratio_certified among the samples the theorem covers (ties by index); the
  // others are ranked apart in the summary, without traces.
  const auto worst_of = [&](int group, std::size_t k) {
    WorstRuns ranked(k);
    for (std::size_t i = 0; i < ratio.size(); ++i) {
      if (group_of(i) == group) ranked.Add(ratio[i], i);
    }
    return ranked.Indices();
  };
  const std::size_t keep = static_cast<std::size_t>(std::max(spec.keep_worst, 0));
  // The worst runs with traces come from the runs the theorem covers; in a study whose runs all
  // have an implementation, from those outside it.
  int traced_group = static_cast<int>(ClassGroup::kTheoremApplies);
  {
    bool any = false, outside = false;
    for (std::size_t i = 0; i < cls.size(); ++i) {
      any = any || group_of(i) == traced_group;
      outside = outside || group_of(i) == static_cast<int>(ClassGroup::kOutsideTheorem);
    }
    if (!any && outside) traced_group = static_cast<int>(ClassGroup::kOutsideTheorem);
  }
  const std::vector<std::uint64_t> worst_index = worst_of(traced_group, keep);
  const Design design = MakeDesign(spec);
  const std::vector<std::string> names = ParameterNames(spec);
  const auto sample_json = [&](std::uint64_t i) {
    nlohmann::json w = {{"sample", i}};
    for (const char* metric : {"class", "ratio_certified", "ratio_certified_after_transient", "ratio_empirical"}) {
      const double v = m.samples.ReadRows(metric, static_cast<std::size_t>(i), 1)[0];
      if (std::string(metric) == "class") w["class"] = ToString(static_cast<RunClass>(static_cast<int>(v)));
      else w[metric] = v;
    }
    for (const std::string& name : names) w["parameters"][name] = m.samples.ReadRows(name, static_cast<std::size_t>(i), 1)[0];
    return w;
  };
  nlohmann::json worst_json = nlohmann::json::array();
  {
    // Every group opened here is closed before the file is (File::Close).
    const h5::Group worst = m.file.CreateGroup("worst");
    for (std::size_t k = 0; k < worst_index.size(); ++k) {
      std::vector<double> values;
      const ClosedLoopConfig c = SampleConfig(spec, design, worst_index[k], &values);
      write_run(worst.CreateGroup("rank_" + std::to_string(k + 1)), c, worst_index[k], values);
      worst_json.push_back(sample_json(worst_index[k]));
    }
  }

  // Envelope quantiles from the streaming histograms (exact min and max).
  const double sigma1_nominal = NominalConfig(spec, nullptr).controller.sigma1;
  {
    const h5::Group env = m.file.OpenGroup("envelope");
    const std::size_t g = m.envelope_index.size();
    std::vector<double> q05(g), q50(g), q95(g), qmax(g), qmin(g);
    for (std::size_t c = 0; c < g; ++c) {
      const bool any = m.finite_count[c] > 0;
      qmin[c] = any ? m.env_min[c] : kNaN;
      qmax[c] = any ? m.env_max[c] : kNaN;
      q05[c] = m.HistogramQuantile(c, 0.05);
      q50[c] = m.HistogramQuantile(c, 0.5);
      q95[c] = m.HistogramQuantile(c, 0.95);
    }
    env.WriteDataset("e_norm_min", qmin, "x", "min over samples of ||e(t)||");
    env.WriteDataset("e_norm_q05", q05, "x", "5% quantile over samples of ||e(t)|| (log histogram, within 2.3%)");
    env.WriteDataset("e_norm_q50", q50, "x", "median over samples of ||e(t)|| (log histogram, within 2.3%)");
    env.WriteDataset("e_norm_q95", q95, "x", "95% quantile over samples of ||e(t)|| (log histogram, within 2.3%)");
    env.WriteDataset("e_norm_max", qmax, "x", "max over samples of ||e(t)||");
    const std::vector<double> env_t = env.ReadDataset("t");
    // (34) per sample: bound0 e^{-sigma1 t}. Where sigma1 is a study dimension each sample has its
    // own rate, so the smallest bound is the pointwise minimum over the samples.
    const std::vector<double> bound0 = m.samples.ReadDataset("bound0_certified");
    const bool sigma1_uncertain = std::find(names.begin(), names.end(), "sigma1") != names.end();
    const std::vector<double> sigma1s = sigma1_uncertain ? m.samples.ReadDataset("sigma1") : std::vector<double>{};
    const double b0_min = Quantile(bound0, 0.0);
    std::vector<double> b_min(g, kNaN), b_nominal(g);
    for (std::size_t i = 0; i < g; ++i) {
      if (sigma1_uncertain) {
        for (std::size_t j = 0; j < bound0.size(); ++j) {
          const double b = bound0[j] * std::exp(-sigma1s[j] * env_t[i]);
          if (std::isfinite(b) && !(b >= b_min[i])) b_min[i] = b;
        }
      } else {
        b_min[i] = b0_min * std::exp(-spec.base.controller.sigma1 * env_t[i]);
      }
      b_nominal[i] = nominal_result.checks.certified.bound0 * std::exp(-sigma1_nominal * env_t[i]);
    }
    env.WriteDataset("B_min", b_min, "x", "smallest certified bound (34) over the samples");
    env.WriteDataset("B_nominal", b_nominal, "x", "certified bound (34) of the nominal run");
  }

  // Summary: the decision table's counts, Clopper-Pearson bounds, statistics per class group.
  nlohmann::json s;
  s["study"] = spec.name;
  s["samples"] = spec.samples;
  s["seed"] = spec.seed;
  s["design"] = ToString(spec.design);
  std::vector<std::uint64_t> count(kNumRunClasses, 0), first_count(kNumRunClasses, 0);
  std::vector<std::uint64_t> row_count(kNumDecisionRows, 0), third_row_count(kNumDecisionRows, 0);
  std::uint64_t missing = 0, reruns = 0, third_runs = 0, breaks = 0, d0_above = 0;
  {
    const std::vector<double> first = m.samples.ReadDataset("first_class");
    const std::vector<double> row = m.samples.ReadDataset("decision");
    const std::vector<double> row3 = m.samples.ReadDataset("decision_third");
    const std::vector<double> rerun = m.samples.ReadDataset("rerun");
    const std::vector<double> third = m.samples.ReadDataset("third_class");
    const std::vector<double> broken = m.samples.ReadDataset("invariant_break");
    const std::vector<double> d0e = m.samples.ReadDataset("d0_empirical");
    const std::vector<double> d0c = m.samples.ReadDataset("d0_certified");
    const std::vector<double> met = m.samples.ReadDataset("assumptions_met");
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::isfinite(cls[i])) {
        ++missing;
        continue;
      }
      ++count[static_cast<std::size_t>(cls[i])];
      ++first_count[static_cast<std::size_t>(first[i])];
      if (std::isfinite(row[i])) ++row_count[static_cast<std::size_t>(row[i])];
      if (std::isfinite(row3[i])) ++third_row_count[static_cast<std::size_t>(row3[i])];
      if (rerun[i] == 1.0) ++reruns;
      if (std::isfinite(third[i])) ++third_runs;
      if (broken[i] != 0.0 && met[i] == 1.0) ++breaks;
      if (met[i] == 1.0 && d0e[i] > d0c[i]) ++d0_above;
    }
  }
  for (int c = 0; c < kNumRunClasses; ++c) {
    s["classes"][ToString(static_cast<RunClass>(c))] = count[static_cast<std::size_t>(c)];
    s["first_run_classes"][ToString(static_cast<RunClass>(c))] = first_count[static_cast<std::size_t>(c)];
  }
  nlohmann::json table = nlohmann::json::array();
  for (const DecisionRowInfo& info : DecisionTable()) {
    const auto k = static_cast<std::size_t>(info.row);
    nlohmann::json row = {{"row", k}, {"first", info.first}, {"rerun", info.rerun},
                          {"final", info.final_class}, {"counted", info.counted}, {"count", row_count[k]}};
    if (info.row == DecisionRow::kThirdRun) {
      row["by_row_of_rerun_and_third_run"] = nlohmann::json::object();
      for (int r = 0; r < kNumDecisionRows; ++r) {
        if (third_row_count[static_cast<std::size_t>(r)] > 0) {
          row["by_row_of_rerun_and_third_run"][std::to_string(r)] = third_row_count[static_cast<std::size_t>(r)];
        }
      }
    }
    table.push_back(row);
  }
  s["decision_table"] = table;
  s["reruns"] = reruns;
  s["third_runs"] = third_runs;
  // Never the first run's implementation (ConfirmationMethod), so a confirmed violation is seen by two.
  s["first_method"] = ToString(spec.simulation.integrator.method);
  s["confirmation_method"] = ToString(ConfirmationMethod(spec.simulation.integrator.method));
  s["missing_rows"] = missing;
  // Sanity counters of the first runs the theorem covers: a correct simulation has neither.
  s["first_runs_with_invariant_break"] = breaks;
  {
    // How close the first runs the theorem covers came to the invariants' limits (docs/theory.md,
    // section 10): the largest relative excess of the actuator's deviation over its band and the
    // largest decrease of theta_hat.
    const std::vector<double> dev = m.samples.ReadDataset("deviation_max");
    const std::vector<double> band = m.samples.ReadDataset("deviation_band");
    const std::vector<double> drop = m.samples.ReadDataset("theta_hat_drop_max");
    const std::vector<double> met = m.samples.ReadDataset("assumptions_met");
    double excess = -std::numeric_limits<double>::infinity(), drop_max = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (met[i] != 1.0) continue;
      if (std::isfinite(band[i]) && band[i] > 0.0) excess = std::max(excess, (dev[i] - band[i]) / band[i]);
      if (std::isfinite(drop[i])) drop_max = std::max(drop_max, drop[i]);
    }
    s["invariants"] = {{"deviation_excess_over_band_max", NumberOrNull(excess)},
                       {"theta_hat_drop_max", drop_max}};
  }
  s["first_runs_with_d0_empirical_above_certified"] = d0_above;
  // Rates are over the conclusive runs: those the theorem covers and that were decided.
  const auto at = [&](RunClass c) { return count[static_cast<std::size_t>(c)]; };
  const std::uint64_t trials =
      at(RunClass::kHolds) + at(RunClass::kViolatesCertified) + at(RunClass::kViolatesEmpiricalOnly);
  s["conclusive_runs"] = trials;
  nlohmann::json excluded = nlohmann::json::object();
  std::string excluded_text;
  for (RunClass c : {RunClass::kAssumptionNotMet, RunClass::kNumericalFailure, RunClass::kInaccurate,
                     RunClass::kInconclusive, RunClass::kOutsideTheorem}) {
    excluded[ToString(c)] = at(c);
    excluded_text += (excluded_text.empty() ? "" : ", ") + std::to_string(at(c)) + " " + ToString(c);
  }
  s["excluded"] = excluded;
  const auto rate = [&](const std::string& what, std::uint64_t k) {
    if (trials == 0) {
      // Runs that could not decide carry no evidence either way: no rate, no confidence.
      return nlohmann::json{
          {"count", k},
          {"rate", nullptr},
          {"clopper_pearson_upper_95", nullptr},
          {"statement", "no conclusive run (excluded: " + excluded_text + "): nothing can be said about the rate of " +
                            what}};
    }
    const double upper = ClopperPearsonUpper(k, trials, 0.95);
    return nlohmann::json{
        {"count", k},
        {"rate", trials ? static_cast<double>(k) / static_cast<double>(trials) : 0.0},
        {"clopper_pearson_upper_95", upper},
        {"statement", (k == 0 ? "no " + what + " in " : std::to_string(k) + " " + what + " in ") +
                          std::to_string(trials) + " conclusive runs (excluded: " + excluded_text +
                          "); rate below " + BoundText(upper, /*upper=*/true) +
                          " with 95% confidence (exact one-sided Clopper-Pearson)"}};
  };
  s["violations"]["certified"] =
      rate("confirmed violation of the certified bound (34)", at(RunClass::kViolatesCertified));
  // A certified violation breaks the empirical reading too (its bound is smaller).
  s["violations"]["empirical"] =
      rate("confirmed violation of the empirical reading (suspected only)",
           at(RunClass::kViolatesCertified) + at(RunClass::kViolatesEmpiricalOnly));
  // Runs outside the theorem (an implementation): how many diverged, how many stayed within the
  // bound (34) the continuous loop would have (ratio_certified <= 1), with exact one-sided
  // Clopper-Pearson bounds; never a verdict about Theorem 1.
  {
    const std::uint64_t outside = at(RunClass::kOutsideTheorem);
    const std::vector<double> div = m.samples.ReadDataset("diverged");
    // Over rows [first, last): the runs outside the theorem, how many diverged, how many stayed
    // within (34), and the first such row (n if none).
    struct Counts {
      std::uint64_t runs = 0, diverged = 0, within = 0;
      std::size_t first_row = 0;
    };
    const auto count_rows = [&](std::size_t first, std::size_t last) {
      Counts c;
      c.first_row = n;
      for (std::size_t i = first; i < last; ++i) {
        if (!std::isfinite(cls[i]) || static_cast<int>(cls[i]) != static_cast<int>(RunClass::kOutsideTheorem)) continue;
        if (c.runs++ == 0) c.first_row = i;
        if (div[i] == 1.0) ++c.diverged;
        if (div[i] == 0.0 && ratio[i] <= 1.0) ++c.within;
      }
      return c;
    };
    const auto within_lower = [](const Counts& c) { return 1.0 - ClopperPearsonUpper(c.runs - c.within, c.runs, 0.95); };
    const Counts all = count_rows(0, n);
    nlohmann::json o = {{"runs", outside}, {"implementation", DescribeImplementation(spec)}};
    if (outside > 0) {
      o["diverged"] = {{"count", all.diverged},
                       {"rate", static_cast<double>(all.diverged) / static_cast<double>(outside)},
                       {"clopper_pearson_upper_95", ClopperPearsonUpper(all.diverged, outside, 0.95)}};
      o["within_bound"] = {{"count", all.within},
                           {"rate", static_cast<double>(all.within) / static_cast<double>(outside)},
                           {"clopper_pearson_lower_95", within_lower(all)}};
    }
    // A grid design: the same counts per grid point, the answer to "up to which sample period and
    // delay": cell c holds runs [c base, (c + 1) base), its axes' values are its rows' own.
    if (outside > 0 && spec.design == DesignKind::kGrid) {
      const std::vector<std::string> parameter_names = ParameterNames(spec);
      std::vector<std::pair<std::string, std::vector<double>>> axes;
      for (std::size_t d = 0; d < spec.layout.grid_levels.size() && d < parameter_names.size(); ++d) {
        if (spec.layout.grid_levels[d] > 0) axes.emplace_back(parameter_names[d], m.samples.ReadDataset(parameter_names[d]));
      }
      const std::size_t base = static_cast<std::size_t>(std::max<std::uint64_t>(spec.layout.base, 1));
      nlohmann::json cells = nlohmann::json::array();
      for (std::size_t first = 0; first < n; first += base) {
        const Counts c = count_rows(first, std::min(n, first + base));
        if (c.runs == 0) continue;
        nlohmann::json point = nlohmann::json::object();
        for (const auto& [name, values] : axes) point[name] = values[c.first_row];
        cells.push_back({{"at", point},
                         {"runs", c.runs},
                         {"diverged", c.diverged},
                         {"within_bound", c.within},
                         {"within_bound_clopper_pearson_lower_95", within_lower(c)}});
      }
      nlohmann::json axis_names = nlohmann::json::array();
      for (const auto& axis : axes) axis_names.push_back(axis.first);
      o["grid_axes"] = axis_names;  // the order of the grid, last fastest (the keys of "at" are sorted)
      o["grid_points"] = cells;
    }
    s["outside_theorem"] = o;
  }
  // Statistics per class group.
  for (int grp = 0; grp < kNumClassGroups; ++grp) {
    nlohmann::json gj;
    std::uint64_t members = 0;
    for (int c = 0; c < kNumRunClasses; ++c) {
      if (static_cast<int>(GroupOf(static_cast<RunClass>(c))) == grp) {
        gj["classes"].push_back(ToString(static_cast<RunClass>(c)));
        members += count[static_cast<std::size_t>(c)];
      }
    }
    gj["count"] = members;
    for (const Metric& metric : SampleMetrics()) {
      if (!metric.summarised) continue;
      const std::vector<double> all = m.samples.ReadDataset(metric.name);
      std::vector<double> mine;
      for (std::size_t i = 0; i < all.size(); ++i) {
        if (group_of(i) == grp) mine.push_back(all[i]);
      }
      gj["quantiles"][metric.name] = QuantileJson(std::move(mine));
    }
    nlohmann::json w = nlohmann::json::array();
    if (grp == traced_group) {
      w = worst_json;
    } else {
      for (std::uint64_t i : worst_of(grp, keep)) w.push_back(sample_json(i));
    }
    gj["worst"] = w;
    s["groups"][ToString(static_cast<ClassGroup>(grp))] = gj;
  }
  s["worst"] = worst_json;
  s["nominal"] = {{"ratio_certified", nominal_result.checks.certified.ratio},
                  {"ratio_certified_after_transient", nominal_result.checks.certified.ratio_after_transient},
                  {"class", ToString(nominal_result.cls)}};
  s["sensitivity"] = WriteSensitivity(m.file, m.samples, spec, m.threads);
  s["sigma1"] = sigma1_nominal;  // the nominal design's (a study dimension when uncertain)
  s["threads"] = m.threads;
  s["wall_s"] = outcome.wall_s;
  s["write_s"] = m.write_s;  // time spent writing the per-sample rows, while the next batch ran
  s["runs_per_s"] = outcome.wall_s > 0 ? static_cast<double>(outcome.done) / outcome.wall_s : 0.0;
  Sanitize(s);
  m.file.SetAttribute("summary_json", s.dump());
  m.file.SetAttribute("complete", 1L);
  m.file.Flush();
  m.CloseHandles();
  m.file.Close();  // closed, and saying so, before it takes the final name
  std::error_code ec;
  h5::FaultPoint("rename the finished file into place");
  std::filesystem::rename(m.finishing, m.path, ec);
  if (ec) throw h5::Error("cannot move results into '" + m.path + "': " + ec.message());
  h5::FaultPoint("remove the partial");
  std::filesystem::remove(m.tmp, ec);
  h5::KillPoint("results in place");
  m.finished = true;
  return s;
}

nlohmann::json ReadStudySummary(const std::string& path) {
  const h5::File f = h5::File::OpenReadOnly(path);
  if (!f.HasAttribute("format")) {
    throw h5::Damaged(path, "no format attribute can be read (damaged, or not a trackbound results file)");
  }
  RequireStudyFormat(f, path, "summary reads the results of run and sensitivity");
  if (!f.HasAttribute("summary_json")) {
    throw InvalidInput(path + ": the study in this file did not finish (no summary yet)");
  }
  nlohmann::json s;
  try {
    s = nlohmann::json::parse(f.GetStringAttribute("summary_json"));
  } catch (const nlohmann::json::exception&) {
    throw h5::Damaged(path, "its summary_json attribute is not valid JSON");
  }
  // What FormatStudySummary and the plots rely on.
  for (const char* key : {"study", "samples", "seed", "design", "classes", "decision_table", "violations", "groups",
                          "threads", "wall_s", "runs_per_s", "reruns", "third_runs"}) {
    if (!s.is_object() || !s.contains(key)) {
      throw h5::Damaged(path, std::string("its summary has no '") + key + "'");
    }
  }
  return s;
}

std::string FormatStudySummary(const nlohmann::json& s) {
  std::ostringstream os;
  os.precision(4);
  const auto num = [](const nlohmann::json& v) { return v.is_null() ? std::nan("") : v.get<double>(); };
  os << "study " << s["study"].get<std::string>() << ": " << s["samples"] << " samples ("
     << s["design"].get<std::string>() << ", seed " << s["seed"] << "), " << s["threads"]
     << " threads, " << s["wall_s"].get<double>() << " s, " << s["runs_per_s"].get<double>()
     << " runs/s\n";
  os << "  classes:";
  for (const auto& [k, v] : s["classes"].items()) os << "  " << k << " " << v;
  os << "\n";
  // Files before first_method / confirmation_method were written: the NDF, then CVODE.
  os << "  decision table (first run with " << s.value("first_method", "ndf") << ", rerun with "
     << s.value("confirmation_method", "cvode") << " at 100x tighter tolerances -> class): " << s["reruns"]
     << " reruns, " << s["third_runs"] << " third runs\n";
  for (const auto& row : s["decision_table"]) {
    char line[320];
    std::snprintf(line, sizeof line, "    %2d  %-44s %-36s -> %-24s %8llu  (%s)\n", row["row"].get<int>(),
                  row["first"].get<std::string>().c_str(), row["rerun"].get<std::string>().c_str(),
                  row["final"].get<std::string>().c_str(),
                  static_cast<unsigned long long>(row["count"].get<std::uint64_t>()),
                  row["counted"].get<std::string>().c_str());
    os << line;
    if (row.contains("by_row_of_rerun_and_third_run")) {
      for (const auto& [r, c] : row["by_row_of_rerun_and_third_run"].items()) {
        os << "          of which by row " << r << " on (rerun, third run): " << c << "\n";
      }
    }
  }
  for (const char* reading : {"certified", "empirical"}) {
    os << "  " << reading << ": " << s["violations"][reading]["statement"].get<std::string>() << "\n";
  }
  if (s.contains("outside_theorem") && s["outside_theorem"].value("runs", 0) > 0) {
    const nlohmann::json& o = s["outside_theorem"];
    os << "  outside the theorem (" << o["implementation"].get<std::string>() << "): " << o["runs"]
       << " runs; diverged " << o["diverged"]["count"] << " (rate below "
       << BoundText(num(o["diverged"]["clopper_pearson_upper_95"]), /*upper=*/true)
       << " with 95% confidence); within the bound (34) of the continuous loop " << o["within_bound"]["count"]
       << " (rate above " << BoundText(num(o["within_bound"]["clopper_pearson_lower_95"]), /*upper=*/false)
       << " with 95% confidence, exact one-sided Clopper-Pearson)\n";
    if (o.contains("grid_points")) {
      os << "    per grid point: runs, diverged, within (34), its Clopper-Pearson lower bound (95%)\n";
      for (const nlohmann::json& c : o["grid_points"]) {
        std::string at;
        for (const nlohmann::json& name : o["grid_axes"]) {
          at += (at.empty() ? "" : ", ") + name.get<std::string>() + " " + FormatValue(num(c["at"][name.get<std::string>()]));
        }
        os << "      " << at << ": " << c["runs"] << ", " << c["diverged"] << ", " << c["within_bound"] << ", "
           << num(c["within_bound_clopper_pearson_lower_95"]) << "\n";
      }
    }
  }
  os << "  first runs (theorem applies) breaking an invariant: " << s["first_runs_with_invariant_break"]
     << "; with d0_empirical > d0_certified: " << s["first_runs_with_d0_empirical_above_certified"];
  if (s.contains("invariants")) {
    os << "; largest deviation over its band " << num(s["invariants"]["deviation_excess_over_band_max"])
       << " (relative), largest theta_hat drop " << num(s["invariants"]["theta_hat_drop_max"]);
  }
  os << "\n";
  for (const auto& [name, g] : s["groups"].items()) {
    os << "  " << name << " (" << g["count"] << " samples:";
    for (const auto& c : g["classes"]) os << " " << c.get<std::string>();
    os << ")\n";
    if (g["count"].get<std::uint64_t>() == 0) continue;
    os << "    quantiles                          min         5%        50%        95%        max\n";
    for (const auto& item : g["quantiles"].items()) {
      const nlohmann::json& q = item.value();
      char line[240];
      std::snprintf(line, sizeof line, "    %-32s %10.4g %10.4g %10.4g %10.4g %10.4g\n", item.key().c_str(),
                    num(q["min"]), num(q["q05"]), num(q["q50"]), num(q["q95"]), num(q["max"]));
      os << line;
    }
    os << "    worst runs (largest ratio_certified):\n";
    for (const auto& w : g["worst"]) {
      os << "      sample " << w["sample"] << ": ratio_certified " << num(w["ratio_certified"])
         << ", after the transient " << num(w["ratio_certified_after_transient"]) << " ("
         << w["class"].get<std::string>() << ")";
      if (w.contains("parameters")) {
        for (const auto& [k, v] : w["parameters"].items()) os << " " << k << "=" << num(v);
      }
      os << "\n";
    }
  }
  if (s.contains("sensitivity")) os << FormatSensitivity(s["sensitivity"]);
  return os.str();
}

bool IsIntegerColumn(const Metric& column) {
  const std::string_view units = column.units, name = column.name;
  return units == "code" || units == "row" || units == "0/1" || name == "index" || name == "steps" ||
         name == "rhs_evals" || name == "rerun_rhs_evals" || name == "refinements";
}

std::vector<std::string> CodeNames(std::string_view column) {
  std::vector<std::string> names;
  if (column == "class" || column == "first_class" || column == "rerun_class" || column == "third_class") {
    for (int k = 0; k < kNumRunClasses; ++k) names.push_back(ToString(static_cast<RunClass>(k)));
  } else if (column == "status" || column == "rerun_status") {
    for (int k = 0; k <= static_cast<int>(SimStatusCode::kSolverFailure); ++k) {
      names.push_back(ToString(static_cast<SimStatusCode>(k)));
    }
  } else if (column == "invariant_break") {
    for (int k = 0; k <= static_cast<int>(InvariantBreak::kThetaHatDecrease); ++k) {
      names.push_back(ToString(static_cast<InvariantBreak>(k)));
    }
  }
  return names;
}

std::string SampleColumnRole(const std::vector<std::string>& parameters, const std::string& column) {
  if (std::find(parameters.begin(), parameters.end(), column) != parameters.end()) return "parameter";
  static const std::vector<std::string> bookkeeping = {"index", "first_class", "rerun_class", "third_class",
                                                       "decision", "decision_third", "rhs_evals", "steps",
                                                       "refinements", "rerun"};
  const bool kept = std::find(bookkeeping.begin(), bookkeeping.end(), column) != bookkeeping.end() ||
                    column.rfind("rerun_", 0) == 0 || column.rfind("third_", 0) == 0;
  return kept ? "bookkeeping" : "outcome";
}

SampleTable ReadSampleTable(const std::string& path) {
  const h5::File f = h5::File::OpenReadOnly(path);
  RequireStudyFormat(f, path, "export reads the results of run and sensitivity");
  const StudySpec spec = ParseStudy(f.GetStringAttribute("study_text"), path + " (stored study)");
  const h5::Group samples = f.OpenGroup("samples");
  SampleTable t;
  const std::vector<std::string> parameters = ParameterNames(spec);
  t.names = parameters;
  for (const Metric& m : SampleMetrics()) t.names.emplace_back(m.name);
  const std::vector<double> index = samples.ReadDataset("index");
  std::vector<std::size_t> finished;
  for (std::size_t i = 0; i < index.size(); ++i) {
    if (index[i] == static_cast<double>(i)) finished.push_back(i);  // a row is finished once its index is
  }
  t.rows = finished.size();
  t.unfinished = index.size() - finished.size();
  for (const std::string& name : t.names) {
    const std::vector<double> all = samples.ReadDataset(name);
    if (all.size() != index.size()) throw h5::Damaged(path, "/samples/" + name + " has another length than /samples/index");
    std::vector<double> column;
    column.reserve(finished.size());
    for (std::size_t i : finished) column.push_back(all[i]);
    t.columns.push_back(std::move(column));
    const h5::Object d = samples.OpenDataset(name);
    t.roles.push_back(d.HasAttribute("role") ? d.GetStringAttribute("role") : SampleColumnRole(parameters, name));
  }
  return t;
}

void WriteSampleTableCsv(const SampleTable& t, std::ostream& out) {
  for (std::size_t j = 0; j < t.names.size(); ++j) out << (j ? "," : "") << t.roles[j];
  out << "\n";
  for (std::size_t j = 0; j < t.names.size(); ++j) out << (j ? "," : "") << t.names[j];
  out << "\n";
  char field[40];
  for (std::uint64_t r = 0; r < t.rows && out; ++r) {
    for (std::size_t j = 0; j < t.names.size(); ++j) {
      const double v = t.columns[j][r];
      if (j) out << ',';
      if (std::isnan(v)) continue;  // empty: pandas reads NaN
      // Shortest form that reads back to the same double.
      std::snprintf(field, sizeof field, "%.17g", v);
      for (int precision = 1; precision < 17; ++precision) {
        char shorter[40];
        std::snprintf(shorter, sizeof shorter, "%.*g", precision, v);
        if (std::strtod(shorter, nullptr) == v) {
          std::snprintf(field, sizeof field, "%s", shorter);
          break;
        }
      }
      out << field;
    }
    out << '\n';
  }
  out.flush();
  if (!out) throw h5::Error("the table could not be written completely (disk full, or the reader went away?)");
}

void WriteSampleTableCsv(const SampleTable& t, const std::string& path) {
  const bool moved = CommitThroughPartial(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw h5::Error("cannot write '" + path + "': " + std::strerror(errno));
    try {
      WriteSampleTableCsv(t, out);
    } catch (const h5::Error&) {
      throw h5::Error("cannot write '" + tmp + "' (disk full?)");
    }
  });
  if (!moved) throw h5::Error("cannot move the table into '" + path + "'");
}

StoredSample ReadStoredSample(const std::string& path, std::uint64_t i) {
  const h5::File f = h5::File::OpenReadOnly(path);
  if (!f.HasAttribute("format")) {
    throw h5::Damaged(path, "no format attribute can be read (damaged, or not a trackbound results file)");
  }
  RequireStudyFormat(f, path, "replay re-runs a sample of run or sensitivity");
  StoredSample out;
  for (const char* attr : {"study_text", "study_name", "samples"}) {
    if (!f.HasAttribute(attr)) throw h5::Damaged(path, std::string("it has no '") + attr + "' attribute");
  }
  out.study_text = f.GetStringAttribute("study_text");
  out.study_name = f.GetStringAttribute("study_name");
  if (f.HasAttribute("git_revision")) out.git_revision = f.GetStringAttribute("git_revision");
  StudySpec spec;
  try {
    spec = ParseStudy(out.study_text, out.study_name + " (stored in " + path + ")");
  } catch (const InvalidInput& e) {
    throw h5::Damaged(path, std::string("its stored study file does not parse: ") + e.what());
  }
  const double stored_n = f.GetDoubleAttribute("samples");
  if (!(stored_n == static_cast<double>(spec.samples))) {
    throw h5::Damaged(path, "its 'samples' attribute (" + FormatValue(stored_n) + ") is not its study's (" +
                                std::to_string(spec.samples) + ")");
  }
  const std::uint64_t n = spec.samples;
  if (i >= n) ThrowViolation("--sample", i, "0 <= sample < " + std::to_string(n) + " (the study's samples)");
  if (!f.Has("samples")) throw h5::Damaged(path, "it has no samples group");
  const h5::Group g = f.OpenGroup("samples");
  const auto read_one = [&](const std::string& name) {
    if (!g.Has(name)) throw h5::Damaged(path, "it has no dataset samples/" + name);
    const std::vector<double> column = g.ReadDataset(name);
    if (column.size() != n) {
      throw h5::Damaged(path, "samples/" + name + " has " + std::to_string(column.size()) + " rows, not " +
                                  std::to_string(n));
    }
    return column[static_cast<std::size_t>(i)];
  };
  for (const std::string& name : ParameterNames(spec)) out.values.emplace_back(name, read_one(name));
  for (const Metric& c : SampleMetrics()) out.values.emplace_back(c.name, read_one(c.name));
  // A row is finished once its index is written (StudyWriter::Write): before that it is not a
  // result that can differ from anything.
  out.computed = false;
  for (const auto& [name, value] : out.values) {
    if (name == "index") out.computed = value == static_cast<double>(i);
  }
  return out;
}

}  // namespace trackbound::io
