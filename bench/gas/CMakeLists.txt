# Gas linear-solver benchmarks (issue 3): SIP vs ADI (line TDMA) vs Eigen BiCGSTAB.
add_executable(bench_gas bench_gas.cpp)
target_link_libraries(bench_gas PRIVATE benchmark::benchmark slugflow_gas)
