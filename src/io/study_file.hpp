#pragma once
// Study files (TOML): the format users copy and edit. Reference: docs/study-files.md.

#include <cstddef>
#include <cstdint>
#include <string>

#include <optional>

#include "study/study.hpp"
#include "falsify/falsifier.hpp"
#include "tune/tuner.hpp"

namespace trackbound::io {

// The largest study: 1e8 rows of about 60 columns is a results file of tens of GB and days of
// core time for Example 1 (docs/study-files.md).
inline constexpr std::int64_t kMaxSamples = 100'000'000;
// A study's name is at most this long (it names results/NAME.h5).
inline constexpr std::size_t kMaxNameLength = 100;
// A study file is at most this many bytes. The shipped ones are 1–3 kB, and every results file
// stores its study's text: a 300 MB file of comments was read, parsed and would have been copied
// into every results file.
inline constexpr std::size_t kMaxStudyBytes = 1u << 20;

// Parses and validates a study. Throws InvalidInput with "FILE:LINE: key: value. Violated
// constraint: ..." for every malformed, unknown, mistyped or out-of-range entry.
StudySpec ParseStudy(const std::string& text, const std::string& source_name);
StudySpec LoadStudyFile(const std::string& path);
// The study text with `key = value  # note` in [table]: the key's line replaced, or added right
// after the table's header, or the table added at the end; comments and everything else kept.
// The caller parses the result and checks that the value took (a key written in another form,
// e.g. as a dotted key or over several lines, would not be found).
std::string WithStudyValue(const std::string& text, const std::string& table, const std::string& key,
                           const std::string& value, const std::string& note);
// WithStudyValue for [study] design = "design". Throws InvalidInput if there is no [study] table.
std::string WithStudyDesign(const std::string& text, const std::string& design);

// The [tune] section of a study (design variables, objective, algorithm, budget); nullopt if the
// file has none. Throws InvalidInput like ParseStudy.
std::optional<TuneSpec> ParseTune(const StudySpec& study, const std::string& source_name);

// The [falsify] section (measure, threshold, budget, repeats, algorithms); the defaults when the
// file has none. Throws InvalidInput like ParseStudy.
FalsifySpec ParseFalsify(const StudySpec& study, const std::string& source_name);

// A stable 64-bit FNV-1a hash of the study text, as 16 hex digits (stored in results files).
std::string StudyHash(const std::string& text);

}  // namespace trackbound::io
