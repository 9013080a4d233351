#pragma once
// Study files (TOML): the format users copy and edit. Reference: docs/study-files.md.

#include <string>

#include "study/study.hpp"

namespace trackbound::io {

// Parses and validates a study. Throws InvalidInput with "FILE:LINE: key: value. Violated
// constraint: ..." for every malformed, unknown, mistyped or out-of-range entry.
StudySpec ParseStudy(const std::string& text, const std::string& source_name);
StudySpec LoadStudyFile(const std::string& path);

// A stable 64-bit FNV-1a hash of the study text, as 16 hex digits (stored in results files).
std::string StudyHash(const std::string& text);

}  // namespace trackbound::io
