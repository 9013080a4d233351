# Benchmarks print figures; they are not tests and assert nothing about speed.
add_executable(bench_closed_loop bench_closed_loop.cpp)
target_link_libraries(bench_closed_loop PRIVATE trackbound_sim trackbound_warnings)
set_target_properties(bench_closed_loop PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
add_executable(bench_study bench_study.cpp)
target_link_libraries(bench_study PRIVATE trackbound_io trackbound_warnings)
target_compile_definitions(bench_study PRIVATE TRACKBOUND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(bench_study PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
