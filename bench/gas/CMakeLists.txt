# Gas linear-solver benchmarks (issue 3): SIP vs ADI (line TDMA) vs Eigen BiCGSTAB.
add_executable(bench_gas bench_gas.cpp)
target_link_libraries(bench_gas PRIVATE benchmark::benchmark slugflow_gas)

# Smoke run in the test suite: the paper's 2D grid only, few iterations.
if(SLUGFLOW_BUILD_TESTS)
  add_test(NAME bench_gas_smoke COMMAND bench_gas "--benchmark_filter=BM_(Sip|Adi|BiCGSTAB)/0/.*|BM_BiCGSTAB/0|BM_SimpleStep/1"
                                        --benchmark_min_time=0.01)
  set_tests_properties(bench_gas_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 300)
endif()
