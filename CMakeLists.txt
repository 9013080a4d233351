cmake_minimum_required(VERSION 3.25)
project(trackbound VERSION 0.1.0 LANGUAGES C CXX)

# Release by default: the closed loop is stiff and the benchmarks are meaningless in Debug.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(TRACKBOUND_WERROR "Treat compiler warnings as errors" OFF)
option(TRACKBOUND_BUILD_TESTS "Build the test suite" ON)
option(TRACKBOUND_BUILD_BENCH "Build the benchmarks" ON)
option(TRACKBOUND_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
# MPI (OpenMPI from Debian) for `mpirun -np N trackbound run|tune|falsify`: AUTO builds it when
# found; the default build and every command work without it.
set(TRACKBOUND_MPI "AUTO" CACHE STRING "Build the MPI distribution: AUTO, ON or OFF")
set(TRACKBOUND_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined or thread")

if(TRACKBOUND_SANITIZE)
  add_compile_options(-fsanitize=${TRACKBOUND_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${TRACKBOUND_SANITIZE})
endif()
if(TRACKBOUND_FUZZ)
  # Instrument every library for coverage; only the fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_library(trackbound_warnings INTERFACE)
target_compile_options(trackbound_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wconversion -Wno-sign-conversion -Wno-missing-field-initializers -Wnon-virtual-dtor -Wold-style-cast
  # GCC 12 reports a false -Wrestrict inside std::string concatenation (GCC bug 105329).
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>)
if(TRACKBOUND_WERROR)
  target_compile_options(trackbound_warnings INTERFACE -Werror)
endif()

# All dependencies are Debian 12 packages; scripts/install_deps.sh installs them.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(SUNDIALS 6 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(TBB REQUIRED)
find_package(Boost 1.74 REQUIRED)  # header-only parts: Random (Sobol), Math (quantiles, beta)
find_package(tomlplusplus 3 REQUIRED)
find_package(NLopt 2 REQUIRED)
find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
if(TRACKBOUND_MPI STREQUAL "ON")
  find_package(MPI REQUIRED COMPONENTS C)
elseif(TRACKBOUND_MPI STREQUAL "AUTO")
  find_package(MPI QUIET COMPONENTS C)
endif()
set(TRACKBOUND_WITH_MPI OFF)
if(MPI_C_FOUND AND NOT TRACKBOUND_MPI STREQUAL "OFF")
  set(TRACKBOUND_WITH_MPI ON)
  find_program(TRACKBOUND_MPIEXEC NAMES mpirun mpiexec)
endif()
message(STATUS "trackbound: MPI distribution ${TRACKBOUND_WITH_MPI}")
# Plots and the end-to-end tests need Debian's python3 with numpy, h5py and matplotlib. A python3
# earlier on PATH (pyenv, a venv) usually lacks them, so the Debian interpreter is the default.
set(TRACKBOUND_PYTHON "/usr/bin/python3" CACHE FILEPATH "python3 with numpy, h5py, matplotlib")

# Version and revision recorded in every results file.
execute_process(COMMAND git rev-parse --short=12 HEAD
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE TRACKBOUND_GIT_REVISION
  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT TRACKBOUND_GIT_REVISION)
  set(TRACKBOUND_GIT_REVISION "unknown")
endif()
# The revision is read when CMake configures. A commit or a checkout changes the files below, and
# the build then configures again, so a results file never carries an older revision than the
# code that wrote it. Only simulate_io.cpp sees the revision, so only it recompiles.
if(EXISTS "${CMAKE_SOURCE_DIR}/.git/HEAD")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/.git/HEAD")
  file(READ "${CMAKE_SOURCE_DIR}/.git/HEAD" TRACKBOUND_GIT_HEAD)
  # (${CMAKE_MATCH_1} is expanded before if() runs, so the match and its use are two steps.)
  if(TRACKBOUND_GIT_HEAD MATCHES "^ref: ([^\n]+)")
    set(TRACKBOUND_GIT_REF "${CMAKE_SOURCE_DIR}/.git/${CMAKE_MATCH_1}")
    if(EXISTS "${TRACKBOUND_GIT_REF}")
      set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${TRACKBOUND_GIT_REF}")
    endif()
  endif()
endif()

add_subdirectory(src/core)
add_subdirectory(src/sim)
add_subdirectory(src/study)
add_subdirectory(src/tune)
add_subdirectory(src/falsify)
if(TRACKBOUND_WITH_MPI)
  add_subdirectory(src/mpi)
endif()
add_subdirectory(src/io)
add_subdirectory(src/cli)

if(TRACKBOUND_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(TRACKBOUND_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(TRACKBOUND_FUZZ)
  add_executable(fuzz_study_file tests/fuzz/fuzz_study_file.cpp)
  target_link_libraries(fuzz_study_file PRIVATE trackbound_io)
  target_link_options(fuzz_study_file PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_study_file PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  add_executable(fuzz_expression tests/fuzz/fuzz_expression.cpp)
  target_link_libraries(fuzz_expression PRIVATE trackbound_core)
  target_link_options(fuzz_expression PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_expression PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()
