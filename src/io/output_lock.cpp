#include "io/output_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <string>
#include <thread>
#include <cstring>

#include "core/validate.hpp"

namespace trackbound::io {

OutputLock::OutputLock(const std::string& path, bool keep_file, double wait_seconds,
                       const std::function<void()>& on_wait)
    : lock_path_(path + ".lock"), keep_file_(keep_file) {
  bool waited = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_seconds);
  // The holder unlinks the lock file before releasing it, so a lock taken on a file that was
  // unlinked meanwhile is not the lock of this path: try again with the file now there.
  for (int attempt = 0; attempt < 100; ++attempt) {
    const int fd = ::open(lock_path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
      if (keep_file && (errno == EROFS || errno == EACCES)) return;  // read-only: no writer can be there
      throw InvalidInput("cannot create the lock file '" + lock_path_ + "': " + std::strerror(errno));
    }
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      ::close(fd);
      if (err == EWOULDBLOCK && std::chrono::steady_clock::now() < deadline) {
        if (!waited && on_wait) on_wait();
        waited = true;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        --attempt;  // waiting is not a replaced lock file
        continue;
      }
      if (err == EWOULDBLOCK && wait_seconds > 0.0) {
        throw InvalidInput("another trackbound process is still writing '" + path + "' (it holds '" + lock_path_ +
                           "') after " + std::to_string(static_cast<int>(wait_seconds)) +
                           " s; wait for it to end, or write elsewhere with -o");
      }
      if (err == EWOULDBLOCK) {
        throw InvalidInput("another trackbound run is writing '" + path + "' (it holds '" + lock_path_ +
                           "'); wait for it to end, or write elsewhere with -o");
      }
      throw InvalidInput("cannot lock '" + lock_path_ + "': " + std::strerror(err));
    }
    struct stat held {}, now {};
    if (::fstat(fd, &held) == 0 && ::stat(lock_path_.c_str(), &now) == 0 && held.st_ino == now.st_ino &&
        held.st_dev == now.st_dev) {
      fd_ = fd;
      return;
    }
    ::close(fd);
  }
  throw InvalidInput("cannot lock '" + lock_path_ + "': it keeps being replaced");
}

OutputLock::~OutputLock() {
  if (fd_ < 0) return;
  if (!keep_file_) ::unlink(lock_path_.c_str());
  ::close(fd_);
}

}  // namespace trackbound::io
