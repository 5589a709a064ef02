cmake_minimum_required(VERSION 3.25)
project(slugflow VERSION 0.1.0 LANGUAGES CXX)

# ---- options ---------------------------------------------------------------
option(SLUGFLOW_NATIVE "Compile with -march=native (AVX-512 on the reference machine)" ON)
option(SLUGFLOW_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SLUGFLOW_BUILD_BENCH "Build the Google Benchmark suite" ON)
set(SLUGFLOW_SANITIZE "" CACHE STRING "Sanitizers for every target, e.g. address,undefined (empty: none)")
option(SLUGFLOW_FUZZ "Build the libFuzzer target fuzz/fuzz_scene (needs clang)" OFF)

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
# -ffp-contract=fast: a*b + c into one fused multiply-add wherever the compiler
# finds it, across statements too. It is GCC's default for C++, and bitwise
# tests lean on it (LsqGradient::gradients against gradient(): the split
# product and sum in one, the fused form in the other). Stated, so that clang
# (whose default, "on", fuses within one expression only) is asked for the same.
target_compile_options(slugflow_options INTERFACE -ffp-contract=fast)
if(SLUGFLOW_NATIVE)
  target_compile_options(slugflow_options INTERFACE -march=native)
endif()
# Sanitizers apply to every target (engine, tests, the binary), so a report
# from the hostile-input tests points into the code that misbehaved. UBSan is
# made fatal (-fno-sanitize-recover) so that ctest sees it as a failure.
if(SLUGFLOW_SANITIZE)
  add_compile_options(-fsanitize=${SLUGFLOW_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${SLUGFLOW_SANITIZE})
endif()

add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(apps)
if(SLUGFLOW_FUZZ)
  add_subdirectory(fuzz)
endif()

if(SLUGFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SLUGFLOW_BUILD_BENCH)
  add_subdirectory(bench)
endif()
