#pragma once
// Tuning results (format "trackbound/tune"): every evaluation, the best design, NLopt's result
// codes and the out-of-sample comparison with the paper's design.

#include <nlohmann/json.hpp>
#include <string>

#include "tune/tuner.hpp"

namespace trackbound::io {

nlohmann::json TuneJson(const StudySpec& study, const TuneSpec& spec, const TuneOutcome& outcome);
void WriteTuneFile(const std::string& path, const StudySpec& study, const TuneSpec& spec,
                   const TuneOutcome& outcome);

}  // namespace trackbound::io
