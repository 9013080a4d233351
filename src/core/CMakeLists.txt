# Numeric core: plant (1), actuators (2)-(3), controller (15)-(22), closed loop, Theorem 1 bounds.
# Eigen only: no I/O, no CLI, no ODE library.
add_library(trackbound_core
  closed_loop.cpp
  implementation.cpp
  controller.cpp
  bounds.cpp
  examples.cpp
  expression.cpp
  time_function.cpp
  plant.cpp)
target_include_directories(trackbound_core PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(trackbound_core PUBLIC Eigen3::Eigen PRIVATE trackbound_warnings)
