#pragma once
// The widest xsimd instruction set of this build, used by every SIMD kernel the
// engine dispatches to (pair and wall contacts, integrator, neighbour test,
// drag): AVX-512 on the reference machine (-march=native), AVX2 otherwise,
// xsimd's default for anything else. The kernels stay templated on the
// architecture so the tests can run each one built here.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

namespace slugflow {

#if XSIMD_WITH_AVX512F
using NativeArch = xsimd::avx512f;
#elif XSIMD_WITH_AVX2
using NativeArch = xsimd::avx2;
#else
using NativeArch = xsimd::default_arch;
#endif

// Whether this build has the pair kernel's single-precision laws
// (kernels.pair_precision = "float"): AVX-512 with VL and DQ. The macro for
// the code that exists only then, the constant for everything else.
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__) && defined(__AVX512DQ__)
#define SLUGFLOW_FLOAT_PAIR_LAWS 1
#else
#define SLUGFLOW_FLOAT_PAIR_LAWS 0
#endif
inline constexpr bool kFloatPairLaws = SLUGFLOW_FLOAT_PAIR_LAWS;

}  // namespace slugflow
