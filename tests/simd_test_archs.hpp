#pragma once
// The instruction sets the SIMD kernel tests run over (STYLE §9: every SIMD
// kernel against its scalar reference, for each instruction set built).
#include <gtest/gtest.h>

#include <type_traits>

#include "kernels/simd_arch.hpp"

namespace slugflow::test {

// Every instruction set this build compiles kernels for, for TYPED_TEST_SUITE.
#if XSIMD_WITH_AVX512F && XSIMD_WITH_AVX2
using BuiltArchs = ::testing::Types<xsimd::avx512f, xsimd::avx2>;
#elif XSIMD_WITH_AVX2
using BuiltArchs = ::testing::Types<xsimd::avx2>;
#else
using BuiltArchs = ::testing::Types<xsimd::default_arch>;
#endif

// Whether this CPU executes Arch (a -march=native build always does).
template <class Arch>
bool cpu_runs() {
  [[maybe_unused]] const auto cpu = xsimd::available_architectures();  // (unused when no x86 set is built)
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_same_v<Arch, xsimd::avx512f>) return cpu.avx512f;
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_same_v<Arch, xsimd::avx2>) return cpu.avx2;
#endif
  return true;
}

}  // namespace slugflow::test
