cmake_minimum_required(VERSION 3.25)
project(slugflow VERSION 0.1.0 LANGUAGES CXX)

# ---- options ---------------------------------------------------------------
option(SLUGFLOW_NATIVE "Compile with -march=native (AVX-512 on the reference machine)" ON)
option(SLUGFLOW_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SLUGFLOW_BUILD_BENCH "Build the Google Benchmark suite" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

include(cmake/Dependencies.cmake)

add_library(slugflow_options INTERFACE)
# -fno-math-errno: sqrt and friends compile to single instructions; nothing in
# slugflow reads errno after a math call.
target_compile_options(slugflow_options INTERFACE -Wall -Wextra -Wpedantic -fno-math-errno)
if(SLUGFLOW_NATIVE)
  target_compile_options(slugflow_options INTERFACE -march=native)
endif()

add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(apps)

if(SLUGFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SLUGFLOW_BUILD_BENCH)
  add_subdirectory(bench)
endif()
