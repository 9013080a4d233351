# The one executable: flags and subcommands live here and nowhere else.
add_executable(trackbound main.cpp commands.cpp study_commands.cpp falsify_command.cpp)
target_link_libraries(trackbound PRIVATE trackbound_io CLI11::CLI11 trackbound_warnings)
if(TRACKBOUND_WITH_MPI)
  target_link_libraries(trackbound PRIVATE trackbound_mpi)
endif()
target_compile_definitions(trackbound PRIVATE
  TRACKBOUND_PLOT_SCRIPT="${PROJECT_SOURCE_DIR}/src/plot/trackbound_plot.py"
  TRACKBOUND_REPORT_SCRIPT="${PROJECT_SOURCE_DIR}/src/plot/trackbound_report.py"
  TRACKBOUND_PYTHON="${TRACKBOUND_PYTHON}")
# build/trackbound, as the README promises.
set_target_properties(trackbound PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
