// The one-writer lock of an output (src/io/output_lock.hpp): refused at once, waited for, and
// given up after the wait with a message that says so. flock(2) locks belong to an open file
// description, so two OutputLocks of one path conflict within one process as between two.

#include <catch2/catch.hpp>

#include <filesystem>
#include <optional>
#include <string>

#include "core/validate.hpp"
#include "io/output_lock.hpp"

using namespace trackbound;

namespace {
std::string FreshPath(const char* name) {
  const auto dir = std::filesystem::temp_directory_path() / "trackbound_test_output_lock";
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::filesystem::remove(path.string() + ".lock");
  return path.string();
}
}  // namespace

TEST_CASE("An output's lock is refused to a second writer that does not wait", "[io][lock]") {
  const std::string path = FreshPath("refused.h5");
  {
    io::OutputLock first(path);
    CHECK(std::filesystem::exists(first.lock_path()));
    try {
      io::OutputLock second(path);
      FAIL("a second lock of a held path was taken");
    } catch (const InvalidInput& e) {
      const std::string what = e.what();
      CHECK(what.find("another trackbound run is writing '" + path + "'") != std::string::npos);
      CHECK(what.find(path + ".lock") != std::string::npos);
    }
  }
  CHECK_FALSE(std::filesystem::exists(path + ".lock"));  // removed by its holder
  io::OutputLock again(path);                             // and free again
}

TEST_CASE("A writer that waits gives up after its wait and says how long it waited", "[io][lock]") {
  const std::string path = FreshPath("timeout.h5");
  io::OutputLock first(path);
  int said = 0;
  try {
    io::OutputLock second(path, false, 1.0, [&] { ++said; });
    FAIL("a held lock was taken after the wait");
  } catch (const InvalidInput& e) {
    const std::string what = e.what();
    CHECK(what.find("another trackbound process is still writing '" + path + "'") != std::string::npos);
    CHECK(what.find("after 1 s") != std::string::npos);
  }
  CHECK(said == 1);  // "waiting" is said once, not at every retry
  CHECK(std::filesystem::exists(path + ".lock"));  // the holder's lock file is left alone
}

TEST_CASE("A writer that waits takes the lock once its holder is done", "[io][lock]") {
  const std::string path = FreshPath("handover.h5");
  std::optional<io::OutputLock> first(std::in_place, path);
  int said = 0;
  {
    // The holder finishes as soon as the second writer starts waiting: no timing is assumed.
    io::OutputLock second(path, false, 30.0, [&] {
      ++said;
      first.reset();  // unlinks its lock file, then releases it
    });
    CHECK(said == 1);
    CHECK_FALSE(first.has_value());
    CHECK(std::filesystem::exists(second.lock_path()));  // its own, made after the holder's was removed
  }
  CHECK_FALSE(std::filesystem::exists(path + ".lock"));
}
