// libFuzzer target for the study-file parser (with its [tune] and [falsify] sections): any input must either parse or be rejected with
// InvalidInput — never crash, hang, leak or throw anything else.
//
//   build-fuzz/fuzz_study_file -max_total_time=60 tests/fuzz/corpus studies

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/validate.hpp"
#include "io/study_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const trackbound::StudySpec spec = trackbound::io::ParseStudy(text, "fuzz.toml");
    // The sections only tune and falsify read, on a study that parsed.
    (void)trackbound::io::ParseTune(spec, "fuzz.toml");
    (void)trackbound::io::ParseFalsify(spec, "fuzz.toml");
  } catch (const trackbound::InvalidInput&) {
    // A clear rejection is the expected outcome for most inputs.
  }
  return 0;
}
