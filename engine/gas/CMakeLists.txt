# Gas solver (issue 3): porous-media SIMPLE, Rhie–Chow, QUICK, SIP.
add_library(slugflow_gas STATIC
  grid.cpp
  stencil_matrix.cpp
  block_correction.cpp
  sip.cpp
  reference_solvers.cpp
  gas_solver.cpp
)
target_include_directories(slugflow_gas PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(slugflow_gas PUBLIC slugflow_options Eigen3::Eigen)
# GCC 12 with -march=native (AVX-512) reports a false -Wmaybe-uninitialized inside
# Eigen's dense GEMM packing (gemm_pack_rhs, pulled in by SparseLU's supernodes);
# the warning is in Eigen's inlined intrinsics, not in our code. Silence it for
# the one translation unit that instantiates SparseLU.
set_source_files_properties(reference_solvers.cpp PROPERTIES COMPILE_OPTIONS "-Wno-maybe-uninitialized")
