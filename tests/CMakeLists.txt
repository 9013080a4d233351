# Unit tests per layer (each links only its layer), integration tests and CLI tests.
find_package(Catch2 2 REQUIRED)
include(Catch)

add_library(trackbound_catch_main STATIC catch_main.cpp)
target_link_libraries(trackbound_catch_main PUBLIC Catch2::Catch2)
# Catch's own main needs no optimisation: -O0 halves its compile time, the longest of the suite.
target_compile_options(trackbound_catch_main PRIVATE -O0)

function(trackbound_test name layer)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE ${layer} trackbound_catch_main trackbound_warnings)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  catch_discover_tests(${name} TEST_PREFIX "${name}: ")
endfunction()

trackbound_test(test_core trackbound_core
  core/test_controller.cpp core/test_plant_actuator.cpp core/test_bounds.cpp core/test_jacobian.cpp
  core/test_expression.cpp core/test_time_function.cpp)
trackbound_test(test_sim trackbound_sim
  sim/test_integrators.cpp sim/test_hysteresis.cpp sim/test_examples.cpp sim/test_trajectory.cpp
  sim/test_ndf.cpp sim/test_sampled.cpp)
trackbound_test(test_study trackbound_study
  study/test_distributions.cpp study/test_design.cpp study/test_verdict.cpp study/test_stats.cpp
  study/test_runner.cpp study/test_sensitivity.cpp)
trackbound_test(test_tune trackbound_tune tune/test_optimizer.cpp)
trackbound_test(test_io trackbound_io io/test_h5.cpp io/test_study_file.cpp io/test_tune_file.cpp
  io/test_falsify.cpp io/test_shipped_accuracy.cpp)
target_link_libraries(test_io PRIVATE HDF5::HDF5)
target_sources(test_io PRIVATE io/test_decision_summary.cpp io/test_output_lock.cpp)

# The Python suites run one ctest test per test class, so that `ctest -j` spreads them over the
# cores (each was one long sequential test, and the fault suite ran alone: a third of the test
# command's time). The classes are read from the files; editing one re-runs the configuration.
function(trackbound_python_suite prefix script work)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${script})
  file(STRINGS ${script} lines REGEX "^class [A-Za-z0-9_]+\\(")
  foreach(line IN LISTS lines)
    string(REGEX REPLACE "^class ([A-Za-z0-9_]+)\\(.*" "\\1" class "${line}")
    if(NOT class STREQUAL "Base")  # the fault suite's fixture, no tests of its own
      add_test(NAME "${prefix}: ${class}"
        COMMAND ${TRACKBOUND_PYTHON} ${script} $<TARGET_FILE:trackbound> ${work}/${class} ${class})
      # Started before the unit tests (a fresh tree has no timings yet): the long ones last would
      # leave a core idle at the end.
      set_tests_properties("${prefix}: ${class}" PROPERTIES COST 100)
    endif()
  endforeach()
endfunction()

# End-to-end tests of the executable (JSON keys, exit codes, HDF5 read by h5py, plots).
trackbound_python_suite(cli ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli.py ${CMAKE_CURRENT_BINARY_DIR}/cli_work)
add_test(NAME "cli: report in headless chromium"
  COMMAND ${TRACKBOUND_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_report.py
          $<TARGET_FILE:trackbound> ${CMAKE_CURRENT_BINARY_DIR}/report_work)
add_test(NAME "cli: designs and sensitivity"
  COMMAND ${TRACKBOUND_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_designs.py
          $<TARGET_FILE:trackbound> ${CMAKE_CURRENT_BINARY_DIR}/designs_work)
set_tests_properties("cli: report in headless chromium" "cli: designs and sensitivity" PROPERTIES COST 100)
target_compile_definitions(test_io PRIVATE TRACKBOUND_STUDIES_DIR="${PROJECT_SOURCE_DIR}/studies")

# MPI: 2 ranks on localhost against one process (only when built with MPI and mpirun is found).
if(TRACKBOUND_WITH_MPI AND TRACKBOUND_MPIEXEC)
  add_test(NAME "mpi: 2 ranks equal 1 process"
    COMMAND ${TRACKBOUND_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_mpi.py
            $<TARGET_FILE:trackbound> ${TRACKBOUND_MPIEXEC} ${CMAKE_CURRENT_BINARY_DIR}/mpi_work)
  set_tests_properties("mpi: 2 ranks equal 1 process" PROPERTIES RUN_SERIAL TRUE)
endif()

# Crash safety: SIGKILL at the writer's fault points, full disk, signals, damaged files
# (docs/reliability.md). TRACKBOUND_FAULT_STRIDE=1 in the environment tries every point. The kill
# sweep runs its attempts on every core itself.
trackbound_python_suite(faults ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_faults.py ${CMAKE_CURRENT_BINARY_DIR}/faults_work)
set_tests_properties("faults: KillAtEveryPoint" PROPERTIES PROCESSORS 2 COST 200)
# The longest under the sanitizers (96 s of the ASan suite's 430 s): first among the rest.
set_tests_properties("faults: Defects" PROPERTIES COST 150)
