# Falsification: NLopt search of the uncertainty box for the worst case, against random sampling.
add_library(trackbound_falsify falsifier.cpp)
target_link_libraries(trackbound_falsify PUBLIC trackbound_tune PRIVATE TBB::tbb trackbound_warnings)
