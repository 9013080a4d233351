#pragma once
// The Distributor of src/study over MPI (OpenMPI): rank 0 writes, every rank simulates.
// MPI is optional at build time (TRACKBOUND_MPI); without it this header is not used.

#include <string>
#include <vector>

#include "study/distribute.hpp"

namespace trackbound::mpi {

// True when this process was started by mpirun/mpiexec or srun (the launcher's environment
// variables are set); a plain `trackbound ...` never initialises MPI.
bool LaunchedByMpi();

// MPI_Init_thread (funneled: only the main thread calls MPI, between oneTBB sections) and
// MPI_Finalize, in this object's lifetime.
class Session {
 public:
  Session(int* argc, char*** argv);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }

 private:
  int rank_ = 0, size_ = 1;
};

class MpiDistributor : public Distributor {
 public:
  explicit MpiDistributor(const Session& session) : rank_(session.rank()), size_(session.size()) {}
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void Exchange(std::vector<std::string>& items, bool to_all) override;
  std::uint64_t Broadcast(std::uint64_t value) override;
  [[noreturn]] void Abort(int code) override;

 private:
  int rank_, size_;
};

// "Open MPI v4.1.4" (MPI_Get_library_version, first line).
std::string LibraryVersion();

}  // namespace trackbound::mpi
