// HDF5 round trip of the simulate file, read back with our reader.

#include <catch2/catch.hpp>
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/bounds.hpp"
#include "core/examples.hpp"
#include "io/h5.hpp"
#include "io/simulate_io.hpp"
#include "study/runner.hpp"

using namespace trackbound;

TEST_CASE("Simulation file round trip", "[io]") {
  const ClosedLoop loop(Example2());
  const TheoremBound bound = MakeTheoremBound(loop, CertifiedD0(loop));
  SimulationOptions options;
  options.horizon = 2.0;
  options.output_dt = 0.1;
  StudySpec spec;
  spec.base = loop.config();
  spec.simulation = options;
  Trace trace;
  const SampleResult result = RunLoop(spec, loop.config(), 0, {}, &trace);
  const std::string path =
      (std::filesystem::temp_directory_path() / "trackbound_test_roundtrip.h5").string();
  io::WriteSimulationFile(path, loop, bound, options, result, trace);
  REQUIRE(std::filesystem::exists(path));
  CHECK_FALSE(std::filesystem::exists(path + ".partial"));

  const h5::File f = h5::File::OpenReadOnly(path);
  CHECK(f.GetStringAttribute("format") == "trackbound/simulate");
  CHECK(f.GetDoubleAttribute("horizon") == 2.0);
  const h5::Group tr = f.OpenGroup("traces");
  std::size_t cols = 0;
  const std::vector<double> X = tr.ReadDataset("X", &cols);
  CHECK(cols == 2);
  CHECK(X == trace.X);  // bit for bit
  CHECK(tr.ReadDataset("theta_hat") == trace.theta_hat);
  CHECK(tr.ReadDataset("B") == trace.bound);
  CHECK(tr.ReadDataset("t").size() == 21);
  // 3.1 rounded outward by 32 units of round-off (CertifiedD0).
  CHECK(f.OpenGroup("theorem").GetDoubleAttribute("d0_certified") == Approx(3.1).epsilon(1e-14));
  CHECK(f.OpenGroup("summary").GetStringAttribute("status") == "reached_end");
  // The summary speaks the study's vocabulary: the same keys as the per-sample datasets.
  CHECK(f.OpenGroup("summary").GetStringAttribute("class") == "holds");
  CHECK(f.OpenGroup("summary").GetDoubleAttribute("ratio_certified") == result.checks.certified.ratio);
  CHECK(f.OpenGroup("summary").HasAttribute("ratio_certified_after_transient"));
  CHECK_FALSE(f.OpenGroup("summary").HasAttribute("bound_ratio_max"));
  CHECK(tr.ReadDataset("deviation") == trace.deviation);
  CHECK(f.OpenGroup("parameters").GetStringAttribute("actuator") == "deadzone");
  std::filesystem::remove(path);
}

TEST_CASE("Opening a file that is not HDF5 fails with a clear error", "[io]") {
  const std::string path =
      (std::filesystem::temp_directory_path() / "trackbound_test_not_h5.txt").string();
  std::FILE* fp = std::fopen(path.c_str(), "w");
  std::fputs("not hdf5\n", fp);
  std::fclose(fp);
  REQUIRE_THROWS_WITH(h5::File::OpenReadOnly(path),
                      Catch::Matchers::Contains("not a readable HDF5 file") && Catch::Matchers::Contains("damaged or incomplete results file"));
  REQUIRE_THROWS_AS(h5::File::OpenReadOnly("/nonexistent/x.h5"), h5::Error);
  std::filesystem::remove(path);
}

TEST_CASE("Opening an object whose header does not read back says the file is damaged", "[io]") {
  const std::string path =
      (std::filesystem::temp_directory_path() / "trackbound_test_damaged_header.h5").string();
  {
    const h5::File f = h5::File::Create(path);
    h5::Group::WriteRows(f.CreateDataset("x", 3, 0, "1", "a column"), 0, {1.0, 2.0, 3.0});
    f.CreateGroup("g");
  }
  haddr_t x = 0, g = 0;
  {
    const h5::File f = h5::File::OpenReadOnly(path);
    H5O_info_t info;
    REQUIRE(H5Oget_info_by_name(f.id(), "x", &info, H5P_DEFAULT) >= 0);
    x = info.addr;
    REQUIRE(H5Oget_info_by_name(f.id(), "g", &info, H5P_DEFAULT) >= 0);
    g = info.addr;
  }
  {
    std::FILE* fp = std::fopen(path.c_str(), "r+b");
    for (const haddr_t at : {x, g}) {  // a byte inside each checksummed object header
      std::fseek(fp, static_cast<long>(at) + 20, SEEK_SET);
      std::fputc(0xde, fp);
    }
    std::fclose(fp);
  }
  const h5::File f = h5::File::OpenReadOnly(path);
  using Catch::Matchers::Contains;
  const std::string damaged = "damaged or incomplete results file '" + path + "': ";
  CHECK_THROWS_WITH(f.ReadDataset("x"), Contains(damaged + "cannot open dataset x (its object header does not read back)"));
  CHECK_THROWS_WITH(f.OpenDataset("x"), Contains(damaged + "cannot open dataset x"));
  CHECK_THROWS_WITH(f.Rows("x"), Contains(damaged + "cannot open dataset x"));
  CHECK_THROWS_WITH(f.OpenGroup("g"), Contains(damaged + "cannot open group g (its object header does not read back)"));
  CHECK_THROWS_AS(f.ReadDataset("x"), h5::Damaged);
  // Not there at all: missing, not damaged.
  CHECK_THROWS_WITH(f.ReadDataset("y"), Contains("open dataset y") && !Contains("damaged"));
  std::filesystem::remove(path);
}

TEST_CASE("Integer datasets store codes as int64 with -1 for none, read back as NaN", "[io]") {
  const std::string path =
      (std::filesystem::temp_directory_path() / "trackbound_test_integer.h5").string();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  {
    const h5::File f = h5::File::Create(path);
    const h5::Object codes = f.CreateDataset("codes", 6, 0, "code", "a code column", 4, 0, 32 << 10, true);
    h5::Group::WriteRows(codes, 0, {0.0, 6.0, nan, 9.0e14});  // rows 4 and 5 never written
    codes.SetAttribute("codes", std::vector<std::string>{"zero", "one"});
    CHECK_THROWS_WITH(h5::Group::WriteRows(codes, 4, {2.5}), Catch::Matchers::Contains("not a whole number"));
    CHECK_THROWS_WITH(h5::Group::WriteRows(codes, 4, {-3.0}), Catch::Matchers::Contains("not a whole number"));
    const h5::Object real = f.CreateDataset("real", 2, 0, "1", "a float column");
    h5::Group::WriteRows(real, 0, {-1.0});  // -1 is an ordinary value in a float column
  }
  const h5::File f = h5::File::OpenReadOnly(path);
  const std::vector<double> back = f.ReadDataset("codes");
  REQUIRE(back.size() == 6);
  CHECK(back[0] == 0.0);
  CHECK(back[1] == 6.0);
  CHECK(std::isnan(back[2]));
  CHECK(back[3] == 9.0e14);
  CHECK(std::isnan(back[4]));
  CHECK(std::isnan(back[5]));
  const std::vector<double> rows = f.ReadRows("codes", 1, 2);
  CHECK(rows[0] == 6.0);
  CHECK(std::isnan(rows[1]));
  const std::vector<double> real = f.ReadDataset("real");
  CHECK(real[0] == -1.0);
  CHECK(std::isnan(real[1]));
  // The file type is a 64-bit integer (what h5py and pandas see as int64).
  const hid_t ds = H5Dopen2(f.id(), "codes", H5P_DEFAULT);
  const hid_t type = H5Dget_type(ds);
  CHECK(H5Tget_class(type) == H5T_INTEGER);
  CHECK(H5Tget_size(type) == 8);
  H5Tclose(type);
  H5Dclose(ds);
  std::filesystem::remove(path);
}

TEST_CASE("CopyOf copies a closed file byte for byte, replaces the target and opens it for writing", "[io]") {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string from = (dir / "trackbound_test_copy_from.h5").string();
  const std::string to = (dir / "trackbound_test_copy_to.h5").string();
  {
    const h5::File f = h5::File::Create(from);
    const h5::Object column = f.CreateDataset("x", 3, 0, "1", "a column");
    h5::Group::WriteRows(column, 0, {1.0, 2.0, 3.0});
  }
  {
    std::FILE* fp = std::fopen(to.c_str(), "w");  // an older target is replaced
    std::fputs("leftover of a killed copy\n", fp);
    std::fclose(fp);
  }
  {
    const h5::File copy = h5::File::CopyOf(from, to);
    CHECK(copy.ReadDataset("x") == std::vector<double>{1.0, 2.0, 3.0});
    copy.SetAttribute("complete", 1L);  // writable
  }
  CHECK(std::filesystem::file_size(to) >= std::filesystem::file_size(from));
  CHECK(!h5::File::OpenReadOnly(from).HasAttribute("complete"));  // the source is untouched
  CHECK(h5::File::OpenReadOnly(to).HasAttribute("complete"));
  REQUIRE_THROWS_WITH(h5::File::CopyOf((dir / "trackbound_no_such_file.h5").string(), to),
                      Catch::Matchers::Contains("cannot copy") && Catch::Matchers::Contains("trackbound_no_such_file.h5"));
  std::filesystem::remove(from);
  std::filesystem::remove(to);
}

TEST_CASE("Close refuses while an object of the file is open, then closes it at once", "[io]") {
  // HDF5 keeps a file open until its last object closes; a results file renamed into place in
  // that state says "open for write" to h5py if the process dies before the object closes.
  const std::string path = (std::filesystem::temp_directory_path() / "trackbound_test_close.h5").string();
  h5::File f = h5::File::Create(path);
  {
    const h5::Group g = f.CreateGroup("g");
    REQUIRE_THROWS_AS(f.Close(), std::logic_error);
    REQUIRE_THROWS_WITH(f.Close(), Catch::Matchers::Contains("1 objects") &&
                                       Catch::Matchers::Contains("trackbound_test_close.h5") &&
                                       Catch::Matchers::Contains("still open"));
    CHECK(f.id() >= 0);  // still open, and still usable
    g.SetAttribute("a", 1.0);
  }
  f.Close();
  CHECK(f.id() < 0);
  f.Close();  // closing a closed file does nothing
  // Nothing of this process holds it now: a plain read-only open (no SWMR) succeeds.
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  CHECK(id >= 0);
  if (id >= 0) H5Fclose(id);
  std::filesystem::remove(path);
}
