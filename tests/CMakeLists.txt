include(GoogleTest)

# slugflow_test(NAME): tests/NAME.cpp -> executable linked to the engine,
# registered with ctest test by test, label `core`. Tests slower than ~20 s
# carry the label `long` instead (CI runs `ctest -LE long`) and come with a
# short variant. slugflow_test(NAME LABEL input) labels a scene / command-line /
# output test `input` instead: those are core tests too, and the ones CI also
# runs under AddressSanitizer and UBSan (.ci/run; one label per test, see below).
function(slugflow_test name)
  cmake_parse_arguments(arg "" "LABEL" "" ${ARGN})
  if(NOT arg_LABEL)
    set(arg_LABEL core)
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE slugflow_engine GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE SLUGFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             SLUGFLOW_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} PROPERTIES LABELS ${arg_LABEL} DISCOVERY_TIMEOUT 60)
endfunction()

foreach(t IN ITEMS test_contact_laws test_impact test_sliding_rolling test_neighbor test_dem_invariants test_coupling_kernels test_coupled test_slug_diagnostics test_slug_run test_contact_simd test_kernels_simd test_coupling_simd test_insertion test_near_list)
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

# Scene / command-line / output behaviour, hostile input and failing writes
# (label `input`: also run under the sanitizers in CI).
foreach(t IN ITEMS test_scene test_cli test_output test_hostile_input test_write_failures)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}.cpp)
    slugflow_test(${t} LABEL input)
  endif()
endforeach()
foreach(t IN ITEMS test_cli test_hostile_input test_write_failures)
  if(TARGET ${t})
    add_dependencies(${t} slugflow)
    target_compile_definitions(${t} PRIVATE SLUGFLOW_EXE="$<TARGET_FILE:slugflow>")
  endif()
endforeach()

# Checkpoint / resume in process; signals and kill -9 with the real binary.
slugflow_test(test_checkpoint)
slugflow_test(test_signals)
add_library(flock_unsupported MODULE flock_unsupported.cpp)  # (LD_PRELOAD: a file system without flock)
add_dependencies(test_signals slugflow flock_unsupported)
target_compile_definitions(test_signals PRIVATE SLUGFLOW_EXE="$<TARGET_FILE:slugflow>"
                                                FLOCK_UNSUPPORTED_SHIM="$<TARGET_FILE:flock_unsupported>")

# Profiling view and the no-allocation check (issue 5). test_no_alloc replaces the
# global operator new/delete with counting versions: its own binary, nothing else in it.
foreach(t IN ITEMS test_trace test_no_alloc)
  slugflow_test(${t})
endforeach()

add_subdirectory(gas)
