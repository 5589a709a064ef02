add_executable(bench_dem bench_dem.cpp)
target_link_libraries(bench_dem PRIVATE slugflow_engine benchmark::benchmark)
add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE slugflow_engine benchmark::benchmark)
add_executable(bench_kernels_simd bench_kernels_simd.cpp)  # walls, integrator, neighbour test: scalar vs SIMD
target_link_libraries(bench_kernels_simd PRIVATE slugflow_engine benchmark::benchmark)
add_executable(bench_coupled bench_coupled.cpp)
target_link_libraries(bench_coupled PRIVATE slugflow_engine benchmark::benchmark)
add_executable(bench_coupling bench_coupling.cpp)
target_link_libraries(bench_coupling PRIVATE slugflow_engine benchmark::benchmark)
add_executable(bench_machine bench_machine.cpp)  # the machine's FMA, divider, gather and bandwidth limits
target_link_libraries(bench_machine PRIVATE slugflow_engine benchmark::benchmark)
add_subdirectory(gas)

# A short smoke run of the benchmarks in the test suite (CI): small pile, few
# iterations. The full sweep: bench/run_benchmarks.sh.
if(SLUGFLOW_BUILD_TESTS)
  add_test(NAME bench_dem_smoke
           COMMAND bench_dem --benchmark_filter=BM_DemStep_SettledPile/1222/2/1 --benchmark_min_time=0.05)
  set_tests_properties(bench_dem_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
  # the kernel sweep at 1k particles (both packings), every kernel once
  add_test(NAME bench_kernels_smoke
           COMMAND bench_kernels "--benchmark_filter=BM_Sweep_.*/1000/" --benchmark_min_time=0.01)
  set_tests_properties(bench_kernels_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
  # the coupled and DEM-only slug steps (11 000 particles: set-up and warm-up dominate)
  add_test(NAME bench_coupled_smoke COMMAND bench_coupled --benchmark_filter=/2/ --benchmark_min_time=0.01)
  set_tests_properties(bench_coupled_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
  add_test(NAME bench_coupling_smoke COMMAND bench_coupling "--benchmark_filter=BM_DragBeta|BM_SphereLens|BM_LsqGradients" --benchmark_min_time=0.05)
  set_tests_properties(bench_coupling_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
  add_test(NAME bench_machine_smoke COMMAND bench_machine --benchmark_min_time=0.01)
  set_tests_properties(bench_machine_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
endif()
