# Gas solver tests (issue 3). Each test states its tolerance and source.
# Tests slower than ~20 s carry the label "long" (CI runs ctest -LE long).
function(slugflow_gas_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE GTest::gtest_main slugflow_gas)
  gtest_discover_tests(${name} PROPERTIES LABELS "gas" DISCOVERY_TIMEOUT 60)
endfunction()

# The same source with SLUGFLOW_GAS_LONG: adds the refined (slow) variants,
# labelled "long" (only: a list value would be split into extra property
# names by gtest_discover_tests); the short variants above run in CI.
function(slugflow_gas_long_test name)
  add_executable(${name}_long ${name}.cpp)
  target_compile_definitions(${name}_long PRIVATE SLUGFLOW_GAS_LONG)
  target_link_libraries(${name}_long PRIVATE GTest::gtest_main slugflow_gas)
  gtest_discover_tests(${name}_long TEST_FILTER "*64*:*Long*" PROPERTIES LABELS long DISCOVERY_TIMEOUT 60)
endfunction()

slugflow_gas_test(test_sip)
slugflow_gas_test(test_channel)
slugflow_gas_test(test_cavity)
slugflow_gas_long_test(test_cavity)
slugflow_gas_test(test_darcy)
slugflow_gas_test(test_duct)
slugflow_gas_test(test_moving_slug)
slugflow_gas_test(test_face_runs)
