include(GoogleTest)

# slugflow_test(NAME): tests/NAME.cpp -> executable linked to the engine,
# registered with ctest test by test, label `core`. Tests slower than ~20 s
# carry the label `long` instead (CI runs `ctest -LE long`) and come with a
# short variant.
function(slugflow_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE slugflow_engine GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE SLUGFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             SLUGFLOW_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} PROPERTIES LABELS core DISCOVERY_TIMEOUT 60)
endfunction()

foreach(t IN ITEMS test_contact_laws test_impact test_sliding_rolling test_neighbor test_dem_invariants test_coupling_kernels test_coupled test_slug_diagnostics test_slug_run test_contact_simd)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.cpp)
    slugflow_test(${t})
  endif()
endforeach()
# The settling pile: the short section runs in CI; the full channel (same
# source, SLUGFLOW_LONG) carries the label `long`.
slugflow_test(test_pile)
add_executable(test_pile_long test_pile.cpp)
target_link_libraries(test_pile_long PRIVATE slugflow_engine GTest::gtest_main)
target_compile_definitions(test_pile_long PRIVATE SLUGFLOW_LONG=1)
# one label only: a ";" list would be split into separate PROPERTIES arguments
gtest_discover_tests(test_pile_long PROPERTIES LABELS long TIMEOUT 3600)

# Scene / command-line / output behaviour.
foreach(t IN ITEMS test_scene test_cli test_output)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.cpp)
    slugflow_test(${t})
  endif()
endforeach()
if(TARGET test_cli)
  add_dependencies(test_cli slugflow)
  target_compile_definitions(test_cli PRIVATE SLUGFLOW_EXE="$<TARGET_FILE:slugflow>")
endif()

add_subdirectory(gas)
