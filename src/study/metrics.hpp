#pragma once
// The one vocabulary of per-run metrics: the same name means the same quantity in the HDF5
// columns, `simulate --json`, `run`/`summary --json`, `replay`, `falsify` and `tune`
// (docs/hdf5-schema.md lists them). No file format here: src/io writes what this table names.

#include <string>
#include <string_view>
#include <vector>

#include "study/runner.hpp"

namespace trackbound {

struct Metric {
  const char* name;
  const char* units;
  const char* description;
  double (*get)(const SampleResult&);
  bool summarised;  // the study summary gives its quantiles per class group
};

// Every metric of a sample, in the order of the HDF5 columns.
const std::vector<Metric>& SampleMetrics();
// nullptr if no metric has this name.
const Metric* FindMetric(std::string_view name);

}  // namespace trackbound
