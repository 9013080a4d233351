#pragma once
// A small RAII layer over the HDF5 C API: files, groups, 1-D/2-D double datasets and attributes.
// Datasets are chunked and deflate-compressed so h5py, pandas and HDFView read them directly.

#include <cstdint>
#include <stdexcept>
#include <filesystem>
#include <string>
#include <vector>

namespace trackbound::h5 {

// Thrown for HDF5 failures (file not writable, not an HDF5 file, missing object).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A results file that cannot be read as what it claims to be: truncated, bytes damaged, or
// left inconsistent. Commands report it as bad input (exit 2), never as an internal error.
class Damaged : public Error {
 public:
  explicit Damaged(const std::string& path, const std::string& detail)
      : Error("damaged or incomplete results file '" + path + "'" + (detail.empty() ? "" : ": " + detail)) {}
};

// Fault injection for the crash-safety tests (tests/cli/test_faults.py); inert unless the
// environment asks for it. Every operation that writes or opens a file first passes a numbered
// fault point. TRACKBOUND_FAULT_AT=N makes the N-th point (1-based) SIGKILL the process;
// TRACKBOUND_FAULT_AT=N:enospc makes the first write at or after it fail like a full disk
// instead, N:sigint and N:sigterm send that signal; TRACKBOUND_FAULT_TRACE=1 prints every point
// ("fault point N: WHAT", with " [no write]" after a point where nothing is written) to stderr.
void FaultPoint(const char* what);

// What a file is, for a message: "a directory", "a FIFO", "a character device", ... ("a regular
// file", "missing"). Of std::filesystem::status (links followed) or symlink_status.
std::string KindOf(const std::filesystem::file_status& st);
// A fault point where nothing is written: TRACKBOUND_FAULT_AT=N kills or signals there, and a
// full disk injected at it fails the next write after it, if any.
void KillPoint(const char* what);

class Object {
 public:
  Object() = default;
  explicit Object(std::int64_t id) : id_(id) {}
  Object(const Object&) = delete;
  Object& operator=(const Object&) = delete;
  Object(Object&& o) noexcept : id_(o.id_) { o.id_ = -1; }
  Object& operator=(Object&& o) noexcept;
  ~Object();
  std::int64_t id() const { return id_; }

  // Attributes on this file, group or dataset.
  void SetAttribute(const std::string& name, const std::string& value) const;
  void SetAttribute(const std::string& name, const char* value) const {
    SetAttribute(name, std::string(value));
  }
  void SetAttribute(const std::string& name, double value) const;
  void SetAttribute(const std::string& name, long value) const;
  void SetAttribute(const std::string& name, const std::vector<double>& value) const;
  // A 1-D array of variable-length UTF-8 strings (h5py: an array of str).
  void SetAttribute(const std::string& name, const std::vector<std::string>& value) const;
  std::string GetStringAttribute(const std::string& name) const;
  double GetDoubleAttribute(const std::string& name) const;
  bool HasAttribute(const std::string& name) const;

 protected:
  // Gives up the id without closing it (the caller closes it).
  std::int64_t Release() {
    const std::int64_t id = id_;
    id_ = -1;
    return id;
  }

 private:
  void Close();
  std::int64_t id_ = -1;
};

class Group : public Object {
 public:
  using Object::Object;
  Group CreateGroup(const std::string& name) const;
  Group OpenGroup(const std::string& name) const;
  // Writes a 1-D dataset (cols = 0) or a 2-D one (rows × cols, row-major, also for cols = 1) with
  // its unit and meaning as attributes "units" and "description".
  Object WriteDataset(const std::string& name, const std::vector<double>& data,
                      const std::string& units, const std::string& description,
                      std::size_t cols = 0) const;
  // A dataset of fixed shape rows × cols (cols = 0: 1-D) filled with NaN, to be written in row
  // blocks by WriteRows. chunk_rows × chunk_cols chunks (chunk_cols ignored for 1-D). The chunk
  // cache (cache_bytes) should hold the chunks one block of rows touches, and no more: memory
  // must not grow with the number of rows.
  //
  // An integer dataset (integer = true) is 64-bit signed, filled with kIntegerNone = -1. It is
  // written and read through the same double vectors: NaN is stored as -1 and -1 read back as
  // NaN, so -1 means "none" (no rerun, ...) or "not written yet", as NaN does in a float
  // dataset. Its values must be whole numbers >= 0 (else Error).
  //
  // Every chunk has a Fletcher-32 checksum, so that a damaged chunk fails to read instead of
  // reading wrong numbers. Compressed (shuffle + deflate) unless `storage` says otherwise.
  enum class Storage { kCompressed, kUncompressed };
  Object CreateDataset(const std::string& name, std::size_t rows, std::size_t cols,
                       const std::string& units, const std::string& description,
                       std::size_t chunk_rows = 1024, std::size_t chunk_cols = 0,
                       std::size_t cache_bytes = 32 << 10, bool integer = false,
                       Storage storage = Storage::kCompressed) const;
  static constexpr long long kIntegerNone = -1;
  // Writes rows [first, first + data.size()/width) of a dataset made by CreateDataset.
  static void WriteRows(const Object& dataset, std::size_t first, const std::vector<double>& data);
  Object OpenDataset(const std::string& name, std::size_t cache_bytes = 1 << 20) const;
  // Reads rows [first, first + count) of a 1-D or 2-D dataset, row-major.
  std::vector<double> ReadRows(const std::string& name, std::size_t first, std::size_t count) const;
  // The number of rows of a 1-D or 2-D dataset (its first dimension), read from its metadata.
  std::size_t Rows(const std::string& name) const;
  // Reads a 1-D or 2-D dataset; *cols is 0 for 1-D.
  std::vector<double> ReadDataset(const std::string& name, std::size_t* cols = nullptr) const;
  bool Has(const std::string& name) const;
};

class File : public Group {
 public:
  // Creates (truncating) a file.
  static File Create(const std::string& path);
  // Read-only; falls back to SWMR read for a file whose writer was killed (its superblock still
  // says "open for write", which a plain open refuses).
  // Fails within seconds with Damaged on a truncated or damaged file.
  static File OpenReadOnly(const std::string& path);
  static File OpenReadWrite(const std::string& path);
  // Copies the closed file `from` byte for byte to `to` (replacing it) and opens the copy for
  // writing: every chunk stays as written, so nothing is decompressed and compressed again.
  static File CopyOf(const std::string& from, const std::string& to);
  // From here on the file is written in single-writer/multiple-reader mode: what was flushed
  // stays readable (with SWMR read) even if the process is killed. No new objects or attributes.
  void StartSwmrWrite() const;
  // Writes every buffer to the operating system: what is flushed survives a killed process.
  void Flush() const;
  // Closes the file now, so that its superblock says "closed" before it is renamed into place.
  // Every group and dataset opened from it must already be closed: HDF5 keeps a file open until
  // its last object closes, and a file renamed while still open says "open for write" to every
  // plain reader (h5py, HDFView) if the process dies before that. std::logic_error if one is
  // still open; h5::Error if HDF5 cannot write the last of the file (a full disk).
  void Close();
  explicit File(std::int64_t id) : Group(id) {}
};

// Library versions for provenance attributes.
std::string LibraryVersion();

}  // namespace trackbound::h5
