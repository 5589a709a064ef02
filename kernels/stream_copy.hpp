#pragma once
// dst[i] = src[i] for i < count through non-temporal (streaming) stores, and
// the fence that makes such stores visible before a flag that publishes them.
//
// Why: when one core writes an array another core has read, each store must
// first invalidate the other core's copy of its line, and on the reference
// machine these invalidations cost more than the kernels around them (the
// kick-drift of blocks the gas task's thread had sampled: 83-104 us for what
// takes ~30 us on lines no other core holds; PERFORMANCE.md). A copy that
// only the other core reads, written with streaming stores, takes no line
// into this core's cache and does not fetch a line before writing it (the
// other core's copy is still invalidated, without this core waiting for it);
// the reader fetches it from memory. The values are the same, so whoever reads the copy
// computes the same bits.
//
// The scalar head and tail (to the vector alignment, and the last count mod W
// elements) use plain stores; a target without SSE2 (not x86-64, where SSE2
// is always there) copies plainly throughout.
#include <cstddef>
#include <cstdint>
#if defined(__SSE2__)
#include <immintrin.h>
#else
#include <atomic>
#endif

namespace slugflow {

inline void stream_copy(const double* src, double* dst, std::size_t count) {
  std::size_t i = 0;
#if defined(__AVX512F__)
  constexpr std::size_t W = 8;
#elif defined(__AVX__)
  constexpr std::size_t W = 4;
#elif defined(__SSE2__)
  constexpr std::size_t W = 2;
#endif
#if defined(__SSE2__)
  for (; i < count && reinterpret_cast<std::uintptr_t>(dst + i) % (W * sizeof(double)) != 0; ++i) dst[i] = src[i];
  for (; i + W <= count; i += W) {
#if defined(__AVX512F__)
    _mm512_stream_pd(dst + i, _mm512_loadu_pd(src + i));
#elif defined(__AVX__)
    _mm256_stream_pd(dst + i, _mm256_loadu_pd(src + i));
#else
    _mm_stream_pd(dst + i, _mm_loadu_pd(src + i));
#endif
  }
#endif
  for (; i < count; ++i) dst[i] = src[i];
}

// Streaming stores are weakly ordered: this fence orders them before the
// stores (a release, a task spawn) that tell another thread to read them.
inline void stream_fence() {
#if defined(__SSE2__)
  _mm_sfence();
#else
  std::atomic_thread_fence(std::memory_order_seq_cst);
#endif
}

}  // namespace slugflow
