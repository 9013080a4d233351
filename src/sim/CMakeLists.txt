# The NDF integrator, adapters over SUNDIALS (CVODE BDF, ARKODE ERK) and Simulate().
add_library(trackbound_sim
  hysteresis_demo.cpp
  integrator.cpp
  ndf.cpp
  sampled.cpp
  simulate.cpp
  trajectory.cpp)
target_link_libraries(trackbound_sim
  PUBLIC trackbound_core
  PRIVATE SUNDIALS::cvode_shared SUNDIALS::arkode_shared SUNDIALS::nvecserial_shared
          SUNDIALS::sunmatrixdense_shared SUNDIALS::sunlinsoldense_shared trackbound_warnings)
# Sanitizer builds instantiate the NDF at fixed sizes 1..4 only (dynamic above; see ndf.cpp).
if(TRACKBOUND_SANITIZE OR TRACKBOUND_FUZZ)
  set_source_files_properties(ndf.cpp PROPERTIES COMPILE_DEFINITIONS TRACKBOUND_NDF_FIXED_MAX=4)
endif()
