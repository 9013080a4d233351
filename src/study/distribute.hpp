#pragma once
// Work shared between cooperating processes (MPI ranks), without MPI here: a study, a tuning
// evaluation or a falsification splits its items round-robin (item j runs on process j % size),
// and Exchange brings the packed results together. src/mpi implements it with MPI; a null
// Distributor* everywhere means one process.

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

namespace trackbound {

class Distributor {
 public:
  virtual ~Distributor() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  bool root() const { return rank() == 0; }
  bool Mine(std::size_t item) const { return static_cast<int>(item % static_cast<std::size_t>(size())) == rank(); }
  // items[j] holds this process's packed result for each item it ran (Mine(j)); on return the
  // packed results of every process are in items on rank 0 (to_all = false) or on every rank.
  virtual void Exchange(std::vector<std::string>& items, bool to_all) = 0;
  // Rank 0's value, on every rank.
  virtual std::uint64_t Broadcast(std::uint64_t value) = 0;
  // Ends every process: for a failure on one rank that the others, waiting in a collective
  // call, cannot see.
  [[noreturn]] virtual void Abort(int code) = 0;
};

// The items of 0..n-1 this process runs: all of them without a Distributor.
std::vector<std::size_t> LocalItems(const Distributor* d, std::size_t n);

// Brings every item's result onto rank 0 (to_all = false) or onto every rank: pack(j) is called
// for the items this process ran, unpack(j, bytes) on each receiving rank for the others' items.
// Nothing happens without a Distributor or with one process.
void ShareItems(Distributor* d, std::size_t n, bool to_all,
                const std::function<std::string(std::size_t)>& pack,
                const std::function<void(std::size_t, const std::string&)>& unpack);

// Byte packing of plain values, strings and vectors for Exchange (exact: doubles are copied bit
// for bit, so a result is the same on every rank).
class Packer {
 public:
  template <typename T>
  void Put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const char*>(&v);
    bytes_.append(p, sizeof(T));
  }
  void PutString(const std::string& s) {
    Put<std::uint64_t>(s.size());
    bytes_.append(s);
  }
  void PutDoubles(const std::vector<double>& v) {
    Put<std::uint64_t>(v.size());
    if (!v.empty()) bytes_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(double));
  }
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

class Unpacker {
 public:
  explicit Unpacker(const std::string& bytes) : bytes_(bytes) {}
  template <typename T>
  T Get() {
    static_assert(std::is_trivially_copyable_v<T>);
    T v;
    Need(sizeof(T));
    std::memcpy(&v, bytes_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  std::string GetString() {
    const auto n = static_cast<std::size_t>(Get<std::uint64_t>());
    Need(n);
    std::string s = bytes_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  std::vector<double> GetDoubles() {
    const auto n = static_cast<std::size_t>(Get<std::uint64_t>());
    Need(n * sizeof(double));
    std::vector<double> v(n);
    if (n > 0) std::memcpy(v.data(), bytes_.data() + pos_, n * sizeof(double));
    pos_ += n * sizeof(double);
    return v;
  }
  bool done() const { return pos_ == bytes_.size(); }

 private:
  void Need(std::size_t n) const;
  const std::string& bytes_;
  std::size_t pos_ = 0;
};

}  // namespace trackbound
