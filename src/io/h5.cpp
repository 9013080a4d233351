#include "io/h5.hpp"

#include <hdf5.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <stdexcept>

namespace trackbound::h5 {

namespace {
// Before trackbound's first call into HDF5 on a thread (every operation passes Point, which calls
// this): the library's settings once, and its error printing off on that thread (HDF5 prints an
// error stack to stderr by default; we report our own messages instead).
void PrepareHdf5() {
  static const bool limited = [] {
    // No library shutdown at exit: a file whose close failed (a full disk) stays in HDF5's table,
    // and closing it again at exit crashed HDF5 1.10.8 (H5F__close_cb). Every file trackbound
    // opens is closed by its handle before then, and a study's partial survives a kill anyway.
    H5dont_atexit();
    // HDF5 keeps freed blocks on internal free lists without a limit by default, so its memory
    // would grow with the number of chunks touched; cap them (bytes: global, per list).
    H5set_free_list_limits(1 << 20, 1 << 18, 1 << 20, 1 << 18, 1 << 20, 1 << 18);
    return true;
  }();
  // In a thread-safe HDF5 (Debian's is) the automatic printing of errors belongs to the calling
  // thread, and a study writes its rows from a thread of its own (RunStudy): each thread turns it
  // off for itself.
  thread_local const bool silenced = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)limited;
  (void)silenced;
}

struct FaultPlan {
  long at = 0;          // 0: no fault
  bool enospc = false;  // fail like a full disk instead of SIGKILL
  int signal = SIGKILL;  // or SIGINT, SIGTERM: what a user or a batch system sends
  bool trace = false;
};

const FaultPlan& Plan() {
  static const FaultPlan plan = [] {
    FaultPlan p;
    if (const char* at = std::getenv("TRACKBOUND_FAULT_AT")) {
      p.at = std::strtol(at, nullptr, 10);
      p.enospc = std::strstr(at, ":enospc") != nullptr;
      if (std::strstr(at, ":sigint") != nullptr) p.signal = SIGINT;
      if (std::strstr(at, ":sigterm") != nullptr) p.signal = SIGTERM;
    }
    const char* trace = std::getenv("TRACKBOUND_FAULT_TRACE");
    p.trace = trace != nullptr && trace[0] == '1';
    return p;
  }();
  return plan;
}

std::atomic<long> g_fault_points{0};

void Point(const char* what, bool write) {
  PrepareHdf5();
  const FaultPlan& plan = Plan();
  if (plan.at == 0 && !plan.trace) return;
  const long k = ++g_fault_points;
  if (plan.trace) std::fprintf(stderr, "fault point %ld: %s%s\n", k, what, write ? "" : " [no write]");
  if (plan.at == 0 || k < plan.at) return;
  if (!plan.enospc) {
    if (k == plan.at) std::raise(plan.signal);
    return;
  }
  if (write) {
    static std::atomic<bool> fired{false};
    if (!fired.exchange(true)) {
      throw Error(std::string("HDF5: ") + what + ": No space left on device (injected at fault point " +
                  std::to_string(k) + ")");
    }
  }
}

// The operating system's reason for the failure HDF5 just reported, if its error stack holds one
// (the sec2 driver records "errno = 28, error message = 'No space left on device'" for a failed
// write or truncate), as ": REASON"; otherwise empty.
std::string SystemReason() {
  std::string reason;
  const auto walk = [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
    auto* out = static_cast<std::string*>(data);
    if (!out->empty() || e->desc == nullptr) return 0;
    const std::string desc = e->desc;
    const std::string key = "error message = '";
    const std::size_t from = desc.find(key);
    if (from == std::string::npos) return 0;
    const std::size_t to = desc.find('\'', from + key.size());
    if (to != std::string::npos) *out = desc.substr(from + key.size(), to - from - key.size());
    return 0;
  };
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, walk, &reason);
  return reason.empty() ? reason : ": " + reason;
}

hid_t Check(hid_t id, const std::string& what) {
  if (id < 0) throw Error("HDF5: " + what + SystemReason());
  return id;
}

void CheckStatus(herr_t status, const std::string& what) {
  if (status < 0) throw Error("HDF5: " + what + SystemReason());
}

std::string FileName(hid_t id) {
  char buf[4096] = {};
  if (H5Fget_name(id, buf, sizeof buf) < 0) return "?";
  return buf;
}

// The object `name` (a group or a dataset: `kind`) of `parent` opened as `id`. Where the open
// failed although `parent` links to the object, its header did not read back (a damaged byte
// fails HDF5's metadata checksum): Damaged, which the commands report as bad input. Without the
// link the object is missing: Error.
hid_t CheckOpen(hid_t id, hid_t parent, const std::string& name, const char* kind) {
  if (id >= 0) return id;
  const std::string reason = SystemReason();
  if (H5Lexists(parent, name.c_str(), H5P_DEFAULT) > 0) {
    throw Damaged(FileName(parent), std::string("cannot open ") + kind + " " + name +
                                        (reason.empty() ? " (its object header does not read back)" : reason));
  }
  throw Error(std::string("HDF5: open ") + kind + " " + name + reason);
}
}  // namespace

void FaultPoint(const char* what) { Point(what, true); }
void KillPoint(const char* what) { Point(what, false); }

Object& Object::operator=(Object&& o) noexcept {
  if (this != &o) {
    Close();
    id_ = o.id_;
    o.id_ = -1;
  }
  return *this;
}

Object::~Object() { Close(); }

void Object::Close() {
  if (id_ < 0) return;
  switch (H5Iget_type(id_)) {
    case H5I_FILE: H5Fclose(id_); break;
    case H5I_GROUP: H5Gclose(id_); break;
    case H5I_DATASET: H5Dclose(id_); break;
    default: break;
  }
  id_ = -1;
}

// Variable-length UTF-8, so h5py returns str (not bytes) and pandas shows text.
void Object::SetAttribute(const std::string& name, const std::string& value) const {
  Point("set attribute", true);
  const hid_t type = Check(H5Tcopy(H5T_C_S1), "copy string type");
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  const hid_t space = H5Screate(H5S_SCALAR);
  if (H5Aexists(id_, name.c_str()) > 0) H5Adelete(id_, name.c_str());
  const hid_t attr = H5Acreate2(id_, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Sclose(space);
  if (attr < 0) H5Tclose(type);
  Check(attr, "create attribute " + name);
  const char* data = value.c_str();
  const herr_t st = H5Awrite(attr, type, &data);
  H5Aclose(attr);
  H5Tclose(type);
  CheckStatus(st, "write attribute " + name);
}

void Object::SetAttribute(const std::string& name, const std::vector<std::string>& value) const {
  Point("set attribute", true);
  const hid_t type = Check(H5Tcopy(H5T_C_S1), "copy string type");
  H5Tset_size(type, H5T_VARIABLE);
  H5Tset_cset(type, H5T_CSET_UTF8);
  const hsize_t count = value.size();
  const hid_t space = H5Screate_simple(1, &count, nullptr);
  if (H5Aexists(id_, name.c_str()) > 0) H5Adelete(id_, name.c_str());
  const hid_t attr = H5Acreate2(id_, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Sclose(space);
  if (attr < 0) H5Tclose(type);
  Check(attr, "create attribute " + name);
  std::vector<const char*> data;
  for (const std::string& v : value) data.push_back(v.c_str());
  const herr_t st = H5Awrite(attr, type, data.data());
  H5Aclose(attr);
  H5Tclose(type);
  CheckStatus(st, "write attribute " + name);
}

namespace {
// True for a dataset stored as integers (CreateDataset with integer = true).
bool IsInteger(hid_t dataset) {
  const hid_t type = H5Dget_type(dataset);
  const bool integer = type >= 0 && H5Tget_class(type) == H5T_INTEGER;
  if (type >= 0) H5Tclose(type);
  return integer;
}

// Reads the selection of an integer dataset into doubles, -1 (none) as NaN.
herr_t ReadIntegers(hid_t ds, hid_t mem_space, hid_t file_space, double* out, std::size_t n) {
  std::vector<long long> raw(n);
  const herr_t st = H5Dread(ds, H5T_NATIVE_LLONG, mem_space, file_space, H5P_DEFAULT, raw.data());
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = raw[i] == Group::kIntegerNone ? std::numeric_limits<double>::quiet_NaN()
                                           : static_cast<double>(raw[i]);
  }
  return st;
}

void WriteNumericAttribute(hid_t loc, const std::string& name, hid_t mem_type, hid_t file_type,
                           const void* data, hsize_t count, bool scalar) {
  Point("set attribute", true);
  const hid_t space = scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &count, nullptr);
  Check(space, "attribute space");
  if (H5Aexists(loc, name.c_str()) > 0) H5Adelete(loc, name.c_str());
  const hid_t attr = H5Acreate2(loc, name.c_str(), file_type, space, H5P_DEFAULT, H5P_DEFAULT);
  H5Sclose(space);
  Check(attr, "create attribute " + name);
  const herr_t st = (scalar || count > 0) ? H5Awrite(attr, mem_type, data) : 0;
  H5Aclose(attr);
  CheckStatus(st, "write attribute " + name);
}
}  // namespace

void Object::SetAttribute(const std::string& name, double value) const {
  WriteNumericAttribute(id_, name, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, &value, 1, true);
}
void Object::SetAttribute(const std::string& name, long value) const {
  const auto v = static_cast<std::int64_t>(value);
  WriteNumericAttribute(id_, name, H5T_NATIVE_INT64, H5T_STD_I64LE, &v, 1, true);
}
void Object::SetAttribute(const std::string& name, const std::vector<double>& value) const {
  WriteNumericAttribute(id_, name, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, value.data(), value.size(),
                        false);
}

bool Object::HasAttribute(const std::string& name) const {
  return H5Aexists(id_, name.c_str()) > 0;
}

std::string Object::GetStringAttribute(const std::string& name) const {
  const hid_t attr = Check(H5Aopen(id_, name.c_str(), H5P_DEFAULT), "open attribute " + name);
  const hid_t type = H5Aget_type(attr);
  std::string out;
  if (H5Tget_class(type) == H5T_STRING && !H5Tis_variable_str(type)) {
    out.resize(H5Tget_size(type));
    const hid_t mem = H5Tcopy(type);
    H5Aread(attr, mem, out.data());
    H5Tclose(mem);
    out.erase(std::find(out.begin(), out.end(), '\0'), out.end());
  } else if (H5Tget_class(type) == H5T_STRING) {
    char* buf = nullptr;
    const hid_t mem = H5Tcopy(type);
    H5Aread(attr, mem, &buf);
    if (buf != nullptr) out = buf;
    H5free_memory(buf);
    H5Tclose(mem);
  }
  H5Tclose(type);
  H5Aclose(attr);
  return out;
}

double Object::GetDoubleAttribute(const std::string& name) const {
  const hid_t attr = Check(H5Aopen(id_, name.c_str(), H5P_DEFAULT), "open attribute " + name);
  double v = 0.0;
  const herr_t st = H5Aread(attr, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(attr);
  CheckStatus(st, "read attribute " + name);
  return v;
}

Group Group::CreateGroup(const std::string& name) const {
  Point("create group", true);
  return Group(Check(H5Gcreate2(id(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                     "create group " + name));
}

Group Group::OpenGroup(const std::string& name) const {
  return Group(CheckOpen(H5Gopen2(id(), name.c_str(), H5P_DEFAULT), id(), name, "group"));
}

bool Group::Has(const std::string& name) const {
  return H5Lexists(id(), name.c_str(), H5P_DEFAULT) > 0;
}

Object Group::WriteDataset(const std::string& name, const std::vector<double>& data,
                           const std::string& units, const std::string& description,
                           std::size_t cols) const {
  Point("write dataset", true);
  const int rank = cols == 0 ? 1 : 2;
  const hsize_t width = cols == 0 ? 1 : cols;
  const hsize_t rows = data.size() / width;
  const hsize_t dims[2] = {rows, width};
  const hid_t space = Check(H5Screate_simple(rank, dims, nullptr), "dataspace " + name);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  if (rows > 0) {
    const hsize_t chunk[2] = {std::min<hsize_t>(rows, 4096), width};
    H5Pset_chunk(dcpl, rank, chunk);
    H5Pset_shuffle(dcpl);
    H5Pset_deflate(dcpl, 4);
    H5Pset_fletcher32(dcpl);  // a damaged chunk fails to read instead of reading wrong numbers
  }
  const hid_t ds =
      H5Dcreate2(id(), name.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  H5Pclose(dcpl);
  if (ds < 0) {
    H5Sclose(space);
    throw Error("HDF5: create dataset " + name);
  }
  Object dataset(ds);
  herr_t st = 0;
  if (rows > 0) st = H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
  H5Sclose(space);
  CheckStatus(st, "write dataset " + name);
  dataset.SetAttribute("units", units);
  dataset.SetAttribute("description", description);
  return dataset;
}

Object Group::CreateDataset(const std::string& name, std::size_t rows, std::size_t cols,
                            const std::string& units, const std::string& description,
                            std::size_t chunk_rows, std::size_t chunk_cols,
                            std::size_t cache_bytes, bool integer, Storage storage) const {
  Point("create dataset", true);
  const int rank = cols == 0 ? 1 : 2;
  const hsize_t width = cols == 0 ? 1 : cols;
  const hsize_t dims[2] = {rows, width};
  const hid_t space = Check(H5Screate_simple(rank, dims, nullptr), "dataspace " + name);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const long long none = kIntegerNone;
  if (integer) {
    H5Pset_fill_value(dcpl, H5T_NATIVE_LLONG, &none);
  } else {
    H5Pset_fill_value(dcpl, H5T_NATIVE_DOUBLE, &nan);
  }
  H5Pset_fill_time(dcpl, H5D_FILL_TIME_ALLOC);
  if (rows > 0) {
    const hsize_t chunk[2] = {std::min<hsize_t>(rows, std::max<std::size_t>(chunk_rows, 1)),
                              chunk_cols == 0 ? width : std::min<hsize_t>(width, chunk_cols)};
    H5Pset_chunk(dcpl, rank, chunk);
    if (storage == Storage::kCompressed) {
      H5Pset_shuffle(dcpl);
      H5Pset_deflate(dcpl, 4);
    }
    H5Pset_fletcher32(dcpl);
  }
  const hid_t dapl = H5Pcreate(H5P_DATASET_ACCESS);
  H5Pset_chunk_cache(dapl, 521, cache_bytes, 1.0);
  const hid_t ds = H5Dcreate2(id(), name.c_str(), integer ? H5T_STD_I64LE : H5T_IEEE_F64LE, space,
                              H5P_DEFAULT, dcpl, dapl);
  H5Pclose(dcpl);
  H5Pclose(dapl);
  H5Sclose(space);
  Object dataset(Check(ds, "create dataset " + name));
  dataset.SetAttribute("units", units);
  dataset.SetAttribute("description", description);
  return dataset;
}

void Group::WriteRows(const Object& dataset, std::size_t first, const std::vector<double>& data) {
  Point("write rows", true);
  const hid_t file_space = H5Dget_space(dataset.id());
  hsize_t dims[2] = {0, 1};
  const int rank = H5Sget_simple_extent_ndims(file_space);
  H5Sget_simple_extent_dims(file_space, dims, nullptr);
  const hsize_t width = rank == 2 ? dims[1] : 1;
  const hsize_t count[2] = {data.size() / width, width};
  const hsize_t start[2] = {first, 0};
  if (count[0] == 0) {
    H5Sclose(file_space);
    return;
  }
  H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t mem_space = H5Screate_simple(rank, count, nullptr);
  herr_t st = 0;
  if (IsInteger(dataset.id())) {
    std::vector<long long> raw(data.size());
    for (std::size_t i = 0; i < data.size(); ++i) {
      const double v = data[i];
      if (std::isnan(v)) {
        raw[i] = kIntegerNone;
      } else if (v >= 0.0 && v < 9.0e15 && v == std::floor(v)) {
        raw[i] = static_cast<long long>(v);
      } else {
        H5Sclose(mem_space);
        H5Sclose(file_space);
        throw Error("HDF5: " + std::to_string(v) + " is not a whole number >= 0 for an integer dataset");
      }
    }
    st = H5Dwrite(dataset.id(), H5T_NATIVE_LLONG, mem_space, file_space, H5P_DEFAULT, raw.data());
  } else {
    st = H5Dwrite(dataset.id(), H5T_NATIVE_DOUBLE, mem_space, file_space, H5P_DEFAULT, data.data());
  }
  H5Sclose(mem_space);
  H5Sclose(file_space);
  CheckStatus(st, "write rows");
}

Object Group::OpenDataset(const std::string& name, std::size_t cache_bytes) const {
  const hid_t dapl = H5Pcreate(H5P_DATASET_ACCESS);
  H5Pset_chunk_cache(dapl, 521, cache_bytes, 1.0);
  const hid_t ds = H5Dopen2(id(), name.c_str(), dapl);
  H5Pclose(dapl);
  return Object(CheckOpen(ds, id(), name, "dataset"));
}

std::vector<double> Group::ReadRows(const std::string& name, std::size_t first,
                                    std::size_t count) const {
  Point("read rows", false);
  const Object ds = OpenDataset(name);
  const hid_t file_space = H5Dget_space(ds.id());
  hsize_t dims[2] = {0, 1};
  const int rank = H5Sget_simple_extent_ndims(file_space);
  H5Sget_simple_extent_dims(file_space, dims, nullptr);
  const hsize_t width = rank == 2 ? dims[1] : 1;
  std::vector<double> out(count * width);
  if (count == 0) {
    H5Sclose(file_space);
    return out;
  }
  const hsize_t start[2] = {first, 0};
  const hsize_t cnt[2] = {count, width};
  H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, cnt, nullptr);
  const hid_t mem_space = H5Screate_simple(rank, cnt, nullptr);
  const herr_t st = IsInteger(ds.id())
                        ? ReadIntegers(ds.id(), mem_space, file_space, out.data(), out.size())
                        : H5Dread(ds.id(), H5T_NATIVE_DOUBLE, mem_space, file_space, H5P_DEFAULT, out.data());
  H5Sclose(mem_space);
  H5Sclose(file_space);
  if (st < 0) throw Damaged(FileName(ds.id()), "cannot read the rows of " + name);
  return out;
}

namespace {
// The rank (1 or 2) of dataset `ds` and its dimensions into dims (dims[1] = 1 for 1-D); Error
// naming the dataset for any other rank.
int Shape(hid_t ds, const std::string& name, hsize_t dims[2]) {
  const hid_t space = H5Dget_space(ds);
  dims[0] = 0;
  dims[1] = 1;
  const int rank = H5Sget_simple_extent_ndims(space);
  if (rank >= 1 && rank <= 2) H5Sget_simple_extent_dims(space, dims, nullptr);
  H5Sclose(space);
  if (rank < 1 || rank > 2) throw Error("HDF5: dataset " + name + " is not 1-D or 2-D");
  return rank;
}
}  // namespace

std::size_t Group::Rows(const std::string& name) const {
  hsize_t dims[2];
  Shape(OpenDataset(name).id(), name, dims);
  return static_cast<std::size_t>(dims[0]);
}

std::vector<double> Group::ReadDataset(const std::string& name, std::size_t* cols) const {
  Point("read dataset", false);
  const Object ds = OpenDataset(name);
  hsize_t dims[2];
  const int rank = Shape(ds.id(), name, dims);
  std::vector<double> out(static_cast<std::size_t>(dims[0] * (rank == 2 ? dims[1] : 1)));
  if (!out.empty()) {
    const herr_t st = IsInteger(ds.id())
                          ? ReadIntegers(ds.id(), H5S_ALL, H5S_ALL, out.data(), out.size())
                          : H5Dread(ds.id(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data());
    if (st < 0) {
      throw Damaged(FileName(ds.id()), "cannot read dataset " + name);
    }
  }
  if (cols != nullptr) *cols = rank == 2 ? static_cast<std::size_t>(dims[1]) : 0;
  return out;
}

namespace {
// The access properties of a file trackbound writes. A small, fixed metadata cache: the default
// adapts up to 32 MB as the chunk index of a large study grows, which would make memory grow with
// the number of samples. The 1.10 file format indexes fixed-size chunked datasets with a compact
// fixed array instead of v1 B-trees (h5py, pandas and HDFView 3 read it).
hid_t WriteAccess() {
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5AC_cache_config_t mdc;
  mdc.version = H5AC__CURR_CACHE_CONFIG_VERSION;
  H5Pget_mdc_config(fapl, &mdc);
  mdc.set_initial_size = true;
  mdc.initial_size = 1 << 20;
  mdc.min_size = 1 << 19;
  mdc.max_size = 1 << 20;
  H5Pset_mdc_config(fapl, &mdc);
  H5Pset_libver_bounds(fapl, H5F_LIBVER_V110, H5F_LIBVER_LATEST);
  return fapl;
}
}  // namespace

File File::Create(const std::string& path) {
  Point("create file", true);
  const hid_t fapl = WriteAccess();
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl);
  H5Pclose(fapl);
  if (id < 0) throw Error("cannot create HDF5 file '" + path + "'");
  return File(id);
}

namespace {
// A results file must be a regular file: opening a FIFO blocks until some process writes to it
// (summary, export, report, plot and --resume hung on one), and a directory opens as an empty
// stream. Throws Error naming what path is instead; a missing path is left to the open.
void RequireRegularFile(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st) || fs::is_regular_file(st)) return;
  throw Error("'" + path + "' is " + KindOf(st) + ", not a results file");
}
}  // namespace

std::string KindOf(const std::filesystem::file_status& st) {
  namespace fs = std::filesystem;
  return fs::is_regular_file(st)     ? "a regular file"
         : fs::is_directory(st)      ? "a directory"
         : fs::is_symlink(st)        ? "a symbolic link"
         : fs::is_fifo(st)           ? "a FIFO"
         : fs::is_character_file(st) ? "a character device"
         : fs::is_block_file(st)     ? "a block device"
         : fs::is_socket(st)         ? "a socket"
         : fs::exists(st)            ? "not a regular file"
                                     : "missing";
}

File File::OpenReadOnly(const std::string& path) {
  Point("open file", false);
  RequireRegularFile(path);
  std::FILE* probe = std::fopen(path.c_str(), "rb");
  if (probe == nullptr) throw Error("cannot read '" + path + "': " + std::strerror(errno));
  std::fclose(probe);
  if (H5Fis_hdf5(path.c_str()) <= 0) throw Damaged(path, "not a readable HDF5 file");
  // SWMR read retries a metadata read whose checksum fails, sleeping longer each time (100
  // attempts by default): on a damaged file that is a hang. A few attempts are enough for a file
  // whose writer is alive, because the writer's flushes are ordered.
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_metadata_read_attempts(fapl, 4);
  hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl);
  if (id < 0) id = H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, fapl);
  H5Pclose(fapl);
  if (id < 0) throw Damaged(path, "HDF5 cannot open it (truncated or damaged)");
  return File(id);
}

File File::OpenReadWrite(const std::string& path) {
  Point("open file for writing", true);
  RequireRegularFile(path);
  const hid_t fapl = WriteAccess();
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDWR, fapl);
  H5Pclose(fapl);
  if (id < 0) throw Error("cannot open HDF5 file '" + path + "' for writing");
  return File(id);
}

File File::CopyOf(const std::string& from, const std::string& to) {
  Point("copy file", true);
  RequireRegularFile(from);
  std::error_code ec;
  std::filesystem::copy_file(from, to, std::filesystem::copy_options::overwrite_existing, ec);
  if (ec) {
    // A full disk may come back from the kernel's copy as an I/O error: say which it was. The
    // space the half-made copy holds counts as free (the caller removes it).
    std::string why = ec.message();
    std::error_code from_ec, to_ec, space_ec;
    const std::uintmax_t needed = std::filesystem::file_size(from, from_ec);
    std::uintmax_t held = std::filesystem::file_size(to, to_ec);
    if (to_ec) held = 0;
    const auto space = std::filesystem::space(std::filesystem::absolute(to, space_ec).parent_path(), space_ec);
    if (!from_ec && !space_ec && space.available + held < needed) {
      why = "No space left on device (the copy needs " + std::to_string(needed) + " bytes, " +
            std::to_string(space.available + held) + " are free)";
    }
    throw Error("cannot copy '" + from + "' to '" + to + "': " + why);
  }
  return OpenReadWrite(to);
}

void File::StartSwmrWrite() const {
  Point("start SWMR write", true);
  CheckStatus(H5Fstart_swmr_write(id()), "start SWMR write");
}

void File::Close() {
  if (id() < 0) return;
  Point("close file", true);
  const ssize_t open = H5Fget_obj_count(id(), H5F_OBJ_DATASET | H5F_OBJ_GROUP | H5F_OBJ_DATATYPE |
                                                    H5F_OBJ_ATTR | H5F_OBJ_LOCAL);
  if (open != 0) {
    throw std::logic_error("h5::File::Close: " + std::to_string(open) + " objects of '" + FileName(id()) +
                           "' are still open");
  }
  CheckStatus(H5Fclose(Release()), "close file");  // the id is given up even if the close fails
}

void File::Flush() const {
  Point("flush", true);
  CheckStatus(H5Fflush(id(), H5F_SCOPE_GLOBAL), "flush");
}

std::string LibraryVersion() {
  PrepareHdf5();  // H5get_libversion starts the library
  unsigned maj = 0, min = 0, rel = 0;
  H5get_libversion(&maj, &min, &rel);
  return std::to_string(maj) + "." + std::to_string(min) + "." + std::to_string(rel);
}

}  // namespace trackbound::h5
