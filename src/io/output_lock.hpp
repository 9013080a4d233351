#pragma once
// One writer per results file. A study's files (FILE.h5.partial, its ".new" and ".finishing"
// siblings) are only written by the process that holds FILE.h5.lock: an advisory flock(2) lock,
// which the kernel releases when the holder exits, however it exits (SIGKILL included), so a
// killed run never leaves a stale lock behind.

#include <functional>
#include <string>

namespace trackbound::io {

class OutputLock {
 public:
  // Takes the lock of `path` (the results file's final name) or throws InvalidInput naming the
  // file when another process holds it. Never waits.
  // keep_file: leave the lock file in place at the end (the lock of a file only read, in a
  // directory this run must not change). A read-only directory then means no lock is needed,
  // since no one can write there either.
  // wait_seconds > 0: wait up to that long for another holder to release it (the short final
  // write of a command's one file), then throw as above; on_wait is called once when the
  // waiting starts (to say so).
  explicit OutputLock(const std::string& path, bool keep_file = false, double wait_seconds = 0.0,
                      const std::function<void()>& on_wait = {});
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;
  // Removes the lock file, then releases the lock.
  ~OutputLock();
  const std::string& lock_path() const { return lock_path_; }

 private:
  std::string lock_path_;
  int fd_ = -1;
  bool keep_file_ = false;
};

}  // namespace trackbound::io
