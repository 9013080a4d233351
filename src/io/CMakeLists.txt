# File formats: HDF5 results, JSON summaries. The only layer that knows them.
add_library(trackbound_io
  h5.cpp
  output_lock.cpp
  simulate_io.cpp
  study_file.cpp
  study_sections.cpp
  study_io.cpp
  sensitivity_io.cpp
  tune_io.cpp
  falsify_io.cpp)
target_link_libraries(trackbound_io
  PUBLIC trackbound_tune trackbound_falsify nlohmann_json::nlohmann_json
  PRIVATE HDF5::HDF5 tomlplusplus::tomlplusplus trackbound_warnings)
set_source_files_properties(simulate_io.cpp PROPERTIES COMPILE_DEFINITIONS
  "TRACKBOUND_VERSION=\"${PROJECT_VERSION}\";TRACKBOUND_GIT_REVISION=\"${TRACKBOUND_GIT_REVISION}\"")
