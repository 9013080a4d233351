#pragma once
// Falsification results (format "trackbound/falsify"), the counterexample study file, and warm
// starts read from a Monte Carlo results file.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "falsify/falsifier.hpp"

namespace trackbound::io {

nlohmann::json FalsifyJson(const StudySpec& study, const FalsifySpec& spec, const FalsifyOutcome& outcome);
void WriteFalsifyFile(const std::string& path, const StudySpec& study, const FalsifySpec& spec,
                      const FalsifyOutcome& outcome, const nlohmann::json& summary);

// The study file of one point of the box: the study's own text with every uncertain quantity
// replaced by its value at x (SearchBox order), one sample named <study>_<kind> ("worst",
// "counterexample", "suspected", "falsified"), and no [tune] or [falsify] section.
// `simulate FILE` (its nominal point) and `run FILE` (its sample 0) reproduce the point.
std::string PointToml(const StudySpec& study, const SearchBox& box, const FalsifyEvaluation& point,
                      const std::string& note, const std::string& kind);
// Writes text to path through CommitThroughPartial (InvalidInput if that fails).
void WriteTextAtomically(const std::string& path, const std::string& text);

// The parameter points of the k samples of a finished (or interrupted) study results file with the
// largest `column` (e.g. ratio_certified), largest first. The file's uncertain parameters must be
// the study's (same names, same order). Throws InvalidInput naming what does not match.
std::vector<std::vector<double>> ReadWarmStarts(const std::string& path, const StudySpec& study,
                                                const std::string& column, int k);

}  // namespace trackbound::io
