#include "mpi/mpi_distributor.hpp"

#include <mpi.h>

#include <cstdint>
#include <cstdlib>
#include <stdexcept>

namespace trackbound::mpi {

bool LaunchedByMpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"}) {
    if (std::getenv(v) != nullptr) return true;
  }
  return false;
}

Session::Session(int* argc, char*** argv) {
  int provided = 0;
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

Session::~Session() { MPI_Finalize(); }

namespace {
void Check(int rc, const char* what) {
  if (rc != MPI_SUCCESS) throw std::runtime_error(std::string("MPI: ") + what + " failed");
}
}  // namespace

// Each rank sends one buffer of records [item: u64][length: u64][bytes] for the items it ran;
// the counts are gathered first, then the buffers (MPI_Gatherv or MPI_Allgatherv).
void MpiDistributor::Exchange(std::vector<std::string>& items, bool to_all) {
  Packer p;
  for (std::size_t j = 0; j < items.size(); ++j) {
    if (!Mine(j)) continue;
    p.Put<std::uint64_t>(j);
    p.PutString(items[j]);
  }
  const std::string& send = p.bytes();
  if (send.size() > static_cast<std::size_t>(INT32_MAX)) throw std::runtime_error("MPI: batch too large to exchange");
  int count = static_cast<int>(send.size());
  std::vector<int> counts(static_cast<std::size_t>(size_)), displs(static_cast<std::size_t>(size_));
  if (to_all) {
    Check(MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD), "MPI_Allgather");
  } else {
    Check(MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "MPI_Gather");
  }
  const bool receive = to_all || rank_ == 0;
  std::string all;
  if (receive) {
    long long total = 0;
    for (int r = 0; r < size_; ++r) {
      displs[static_cast<std::size_t>(r)] = static_cast<int>(total);
      total += counts[static_cast<std::size_t>(r)];
    }
    if (total > INT32_MAX) throw std::runtime_error("MPI: batch too large to exchange (use a smaller --batch)");
    all.resize(static_cast<std::size_t>(total));
  }
  if (to_all) {
    Check(MPI_Allgatherv(send.data(), count, MPI_CHAR, all.data(), counts.data(), displs.data(), MPI_CHAR,
                         MPI_COMM_WORLD), "MPI_Allgatherv");
  } else {
    Check(MPI_Gatherv(send.data(), count, MPI_CHAR, all.data(), counts.data(), displs.data(), MPI_CHAR, 0,
                      MPI_COMM_WORLD), "MPI_Gatherv");
  }
  if (!receive) return;
  Unpacker u(all);
  while (!u.done()) {
    const auto j = static_cast<std::size_t>(u.Get<std::uint64_t>());
    if (j >= items.size()) throw std::runtime_error("MPI: item index out of range");
    items[j] = u.GetString();
  }
}

std::uint64_t MpiDistributor::Broadcast(std::uint64_t value) {
  unsigned long long v = value;
  Check(MPI_Bcast(&v, 1, MPI_UNSIGNED_LONG_LONG, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return v;
}

void MpiDistributor::Abort(int code) {
  MPI_Abort(MPI_COMM_WORLD, code);
  std::abort();
}

std::string LibraryVersion() {
  char version[MPI_MAX_LIBRARY_VERSION_STRING];
  int n = 0;
  MPI_Get_library_version(version, &n);
  std::string s(version, static_cast<std::size_t>(n));
  const std::size_t end = s.find_first_of(",\n");
  return end == std::string::npos ? s : s.substr(0, end);
}

}  // namespace trackbound::mpi
