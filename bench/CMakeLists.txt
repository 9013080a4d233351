# Benchmarks print figures; they are not tests and assert nothing about speed.
add_executable(bench_closed_loop bench_closed_loop.cpp)
target_link_libraries(bench_closed_loop PRIVATE trackbound_sim trackbound_warnings)
set_target_properties(bench_closed_loop PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
