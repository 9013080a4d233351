# Optional: the MPI Distributor (OpenMPI). Built when TRACKBOUND_MPI is on.
add_library(trackbound_mpi mpi_distributor.cpp)
target_link_libraries(trackbound_mpi PUBLIC trackbound_study PRIVATE MPI::MPI_C trackbound_warnings)
target_compile_definitions(trackbound_mpi PUBLIC TRACKBOUND_HAVE_MPI=1
  PRIVATE OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)  # the C API only: no deprecated C++ bindings
