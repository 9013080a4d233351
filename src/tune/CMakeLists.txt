# Tuning and worst-case search: NLopt behind an exception-safe minimax wrapper.
add_library(trackbound_tune optimizer.cpp tuner.cpp)
target_link_libraries(trackbound_tune PUBLIC trackbound_study PRIVATE NLopt::nlopt TBB::tbb trackbound_warnings)
