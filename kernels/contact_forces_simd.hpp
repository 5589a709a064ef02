#pragma once
// The particle–particle contact kernel over xsimd batches (STYLE §8): the same
// contract as the scalar reference pair_contact_forces<Tangential, Rolling, List>
// (kernels/contact_forces.hpp), so the engine can swap one for the other.
// It overwrites f and τ of particles [begin, end) (half list: with the
// reactions from owners in the range added; those leaving it are stored at
// the entry), updates the history of their list entries (zeroing those that
// are apart) and writes diag.contacts and diag.max_overlap. The laws are the ones of kernels/contact_laws.hpp,
// instantiated for T = xsimd::batch<double, Arch>: one lane per contact.
//
// Strategy: compact, then evaluate (measured in bench/bench_kernels.cpp).
// In a settled pile a particle lists ~6.5 partners (half list; ~13 full) of
// which ~2.3 (~4.6) touch, so evaluating the laws over the list entries W at a
// time would waste most of the expensive lanes. Instead, per range:
//   1. distance pass, over the range's list entries as one flat run, W at a
//      time whoever owns them (the owner of each entry comes with the list):
//      gather x, y, z, R of the partners, read the owners' by row loads,
//      minimum image, test; zero the history of the entries that are apart
//      (masked store); append the touching entries (entry k, partner j,
//      owner i, d, |d|², R_i, R_j; compress/permute stores) to a small buffer
//      (~56 kB for AVX-512 with the rows below, on the stack, and 16 kB of
//      RowSums);
//   2. law pass, when the buffer is full and at the end: the laws over the
//      buffer 2W contacts at a time, as two batches interleaved (Twin,
//      kernels/twin_batch.hpp: the same bits as one batch at a time, and the
//      two chains of square roots and divisions overlap), every lane a
//      contact (only the last 2W have a tail: its idle lanes repeat the last
//      contact, whose values they recompute bit for bit, so the history
//      scatter writes each entry once with one value); the owners'
//      velocities, spins and inverse masses and inertias by row loads, the
//      partners' by gathers;
//      With kernels.pair_precision = "float" (AVX-512) the law pass runs
//      on float batches of 2W contacts instead (float_law_pass, below);
//   3. reduction: each particle sums its contacts in list order, starting from
//      0 (full list), exactly as the scalar loop does, so the result depends
//      neither on the lane a contact lands in nor on how [begin, end) is split.
//      Half list: the owner's sum continues from the reactions it has already
//      received from lower owners in the range, and the reaction is added to
//      a partner in the range at once (else stored, stamped, in the entry's
//      crossing line): an order fixed by the list and by `begin` (the
//      engine's chunks are fixed).
//      With AVX-512 and a range of at most 256 particles (the engine's chunk)
//      the law pass writes each contact's results as two rows of 8 doubles,
//      (f, τ_i, δn, 1) and (−f, τ_j, δn, 1), and the sums run on rows too
//      (RowSums: one load, add, masked max and store per contact and side,
//      where the per-component form does ten scalar read-modify-writes), in
//      the same order, so the same bits; the rows go back to the particle
//      arrays at the end. Measured in one process, 10 interleaved repetitions,
//      rows vs per-component, medians, bench_dem's 11 000-particle pile:
//      1 thread 952 vs 964 and 1280 vs 1341 us, 2 threads 637 vs 671 and 669
//      vs 716 us; bench_kernels' 1222-particle section (in L2) 106 vs 102 and
//      115 vs 112 us (slower).
//
// Measured (bench_kernels BM_PairHalfSimd, 1222-particle settled pile, half
// list, 6.53 entries and 4.69 contacts per particle, Mindlin + rolling, 1
// thread, alternating runs of the two builds): the per-particle distance pass
// (each particle's entries W at a time, its fields broadcast into the buffer)
// took 82.8 and 83.8 ns per particle, the flat one 71.9 and 75.2 (AVX2 106.8
// → 94.5); on the 11 000-particle pile the whole DEM step went from 904 and
// 830 µs to 561 and 567 (2 threads). The per-particle loop left most lanes of
// its ~1 batch per particle idle and mispredicted its exit at every particle,
// which exposed the gathers' latency. The law pass has ~8 sqrt and ~9
// divisions per contact but is not bound by them: sharing the divisions (4
// instead of 9) measured the same (PERFORMANCE.md, "Why the targets are out
// of reach").
//
// Determinism: every lane computes a pure function of its own contact, and the
// per-particle sums run in list order, so the result is bitwise identical for
// any split of the range (full list) or for any thread count over fixed chunks
// (half list). It differs from the scalar
// reference only by rounding (FMA contraction and the order the compiler picks
// inside an expression), ~1e-16 relative.
// GCC 12's AVX-512 intrinsics (_mm512_sqrt_pd, _mm512_i64gather_pd, ...) start
// from _mm512_undefined_*(), which -W(maybe-)uninitialized reports at every use
// (the pragma covers them only if this is where <immintrin.h> is first read).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include <algorithm>
#include <bit>
#include <cassert>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "kernels/box.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/contact_laws.hpp"
#include "kernels/particle_view.hpp"
#include "kernels/simd_arch.hpp"
#include "kernels/twin_batch.hpp"

namespace slugflow {

// A true fused multiply-add on a batch of doubles or floats (the float laws),
// so dot() rounds as it does for the scalar (kernels/vec3.hpp).
template <class T, class Arch>
requires std::is_floating_point_v<T>
struct FusedMultiplyAdd<xsimd::batch<T, Arch>> {
  using B = xsimd::batch<T, Arch>;
  static B apply(const B& a, const B& b, const B& c) {
    constexpr bool is_double = std::is_same_v<T, double>;
#if XSIMD_WITH_AVX512F
    if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
      if constexpr (is_double)
        return _mm512_fmadd_pd(a, b, c);
      else
        return _mm512_fmadd_ps(a, b, c);
    }
#endif
#if XSIMD_WITH_AVX && defined(__FMA__)
    if constexpr (std::is_base_of_v<xsimd::avx, Arch>) {
      if constexpr (is_double)
        return _mm256_fmadd_pd(a, b, c);
      else
        return _mm256_fmadd_ps(a, b, c);
    }
#endif
    return xsimd::fma(a, b, c);
  }
};

namespace simd_detail {

template <class Arch>
using Batch = xsimd::batch<double, Arch>;
template <class Arch>
using IndexBatch = xsimd::batch<std::int64_t, Arch>;
template <class Arch>
using Mask = xsimd::batch_bool<double, Arch>;

// Lane l of a mask as bit l.
template <class Arch>
inline unsigned lane_bits(const Mask<Arch>& m) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) return static_cast<unsigned>(static_cast<__mmask8>(m));
#endif
#if XSIMD_WITH_AVX
  if constexpr (std::is_base_of_v<xsimd::avx, Arch>) return static_cast<unsigned>(_mm256_movemask_pd(m));
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) bool b[W];
  m.store_aligned(b);
  unsigned bits = 0;
  for (std::size_t l = 0; l < W; ++l) bits |= static_cast<unsigned>(b[l]) << l;
  return bits;
}

// src[index] lane by lane with the hardware gather (xsimd 8.1's batch::gather
// passes two template arguments to its kernel, which drops the AVX2/AVX-512
// overloads and falls back to W scalar loads).
template <class Arch>
inline Batch<Arch> gather(const double* src, const IndexBatch<Arch>& index) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)  // (the masked form: no _mm512_undefined_pd, see above)
    return _mm512_mask_i64gather_pd(_mm512_setzero_pd(), 0xFF, index, src, sizeof(double));
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) return _mm256_i64gather_pd(src, index, sizeof(double));
#endif
  return Batch<Arch>::gather(src, index);
}

// dst[index] = v lane by lane; equal indices must carry equal values.
template <class Arch>
inline void scatter(const Batch<Arch>& v, double* dst, const IndexBatch<Arch>& index) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    _mm512_i64scatter_pd(dst, index, v, sizeof(double));
    return;
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) double value[W];
  alignas(64) std::int64_t at[W];
  v.store_aligned(value);
  index.store_aligned(at);
  for (std::size_t l = 0; l < W; ++l) dst[at[l]] = value[l];
}

// W consecutive int32 list entries widened to the int64 lanes a double gather takes.
template <class Arch>
inline IndexBatch<Arch> load_indices(const std::int32_t* src) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)
    return _mm512_maskz_cvtepi32_epi64(0xFF, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(src)));
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>)
    return _mm256_cvtepi32_epi64(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src)));
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) std::int64_t wide[W];
  for (std::size_t l = 0; l < W; ++l) wide[l] = src[l];
  return IndexBatch<Arch>::load_aligned(wide);
}

#if XSIMD_WITH_AVX
// AVX2 has no mask registers: the masked loads and stores take a vector whose
// lane l is all ones where bit l of `bits` is set.
inline __m256i lane_mask_4x64(unsigned bits) {
  const __m256i bit = _mm256_setr_epi64x(1, 2, 4, 8);
  return _mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(bits), bit), bit);
}
inline __m128i lane_mask_4x32(unsigned bits) {
  const __m128i bit = _mm_setr_epi32(1, 2, 4, 8);
  return _mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(static_cast<int>(bits)), bit), bit);
}
#endif

// The entries of `valid` (bit l: lane l) among W consecutive int32 list
// entries; the other lanes are 0 (a valid particle) and are not read, so the
// last particle's tail reads nothing past the list.
template <class Arch>
inline IndexBatch<Arch> load_indices_masked(const std::int32_t* src, unsigned valid) {
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)
    return _mm512_maskz_cvtepi32_epi64(0xFF, _mm256_maskz_loadu_epi32(static_cast<__mmask8>(valid), src));
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
    return _mm256_cvtepi32_epi64(_mm_maskload_epi32(reinterpret_cast<const int*>(src), lane_mask_4x32(valid)));
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) std::int64_t wide[W];
  for (std::size_t l = 0; l < W; ++l) wide[l] = ((valid >> l) & 1u) ? src[l] : 0;
  return IndexBatch<Arch>::load_aligned(wide);
}

// The lanes of `valid` (bit l: lane l) from src[0..W); the others are 0 and
// their memory is not read: the masked tail of a range (integrator, walls,
// neighbour test, porosity lenses).
template <class Arch>
inline Batch<Arch> load_lanes(const double* src, unsigned valid) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) return _mm512_maskz_loadu_pd(static_cast<__mmask8>(valid), src);
#endif
#if XSIMD_WITH_AVX
  if constexpr (std::is_base_of_v<xsimd::avx, Arch>) {
    return _mm256_maskload_pd(src, lane_mask_4x64(valid));
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) double lane[W];
  for (std::size_t l = 0; l < W; ++l) lane[l] = ((valid >> l) & 1u) ? src[l] : 0.0;
  return Batch<Arch>::load_aligned(lane);
}

// dst[l] = v[l] for the lanes l in `lanes`; the other slots are not touched.
template <class Arch>
inline void store_lanes(double* dst, unsigned lanes, const Batch<Arch>& v) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    _mm512_mask_storeu_pd(dst, static_cast<__mmask8>(lanes), v);
    return;
  }
#endif
#if XSIMD_WITH_AVX
  if constexpr (std::is_base_of_v<xsimd::avx, Arch>) {
    _mm256_maskstore_pd(dst, lane_mask_4x64(lanes), v);
    return;
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) double lane[W];
  v.store_aligned(lane);
  for (std::size_t l = 0; l < W; ++l)
    if ((lanes >> l) & 1u) dst[l] = lane[l];
}

// W elements from i on, or the `valid` ones of them in the tail batch: the
// masked tail of a range (integrator, walls, neighbour test, pair kernel,
// fluid forces).
template <class Arch>
struct LaneRange {
  static constexpr std::size_t W = Batch<Arch>::size;
  std::size_t i;
  unsigned valid;  // bit l: element i + l is in the range
  bool full;
  Batch<Arch> load(const double* src) const {
    return full ? Batch<Arch>::load_unaligned(src + i) : load_lanes<Arch>(src + i, valid);
  }
  // int32 indices widened to int64 lanes (the idle lanes 0: a valid index)
  IndexBatch<Arch> indices(const std::int32_t* src) const {
    return full ? load_indices<Arch>(src + i) : load_indices_masked<Arch>(src + i, valid);
  }
  void store(double* dst, const Batch<Arch>& v) const {
    if (full)
      v.store_unaligned(dst + i);
    else
      store_lanes<Arch>(dst + i, valid, v);
  }
};

template <class Arch>
inline LaneRange<Arch> lanes_at(std::size_t i, std::size_t end) {
  constexpr std::size_t W = Batch<Arch>::size;
  const std::size_t m = std::min(W, end - i);
  return {i, m == W ? (1u << W) - 1u : (1u << m) - 1u, m == W};
}

// dst[l] = 0 for the lanes l in `lanes`; the others are neither read nor written.
template <class Arch>
inline void zero_lanes(double* dst, unsigned lanes) {
  store_lanes<Arch>(dst, lanes, Batch<Arch>(0.0));
}

#if XSIMD_WITH_AVX2
// For 4 lanes of 64 bits: the 32-bit permutation that packs the lanes of a
// 4-bit mask to the front, in order.
inline __m256i pack_permutation(unsigned bits) {
  alignas(32) static constexpr std::int32_t table[16][8] = {
      {0, 1, 2, 3, 4, 5, 6, 7}, {0, 1, 2, 3, 4, 5, 6, 7}, {2, 3, 0, 1, 4, 5, 6, 7}, {0, 1, 2, 3, 4, 5, 6, 7},
      {4, 5, 0, 1, 2, 3, 6, 7}, {0, 1, 4, 5, 2, 3, 6, 7}, {2, 3, 4, 5, 0, 1, 6, 7}, {0, 1, 2, 3, 4, 5, 6, 7},
      {6, 7, 0, 1, 2, 3, 4, 5}, {0, 1, 6, 7, 2, 3, 4, 5}, {2, 3, 6, 7, 0, 1, 4, 5}, {0, 1, 2, 3, 6, 7, 4, 5},
      {4, 5, 6, 7, 0, 1, 2, 3}, {0, 1, 4, 5, 6, 7, 2, 3}, {2, 3, 4, 5, 6, 7, 0, 1}, {0, 1, 2, 3, 4, 5, 6, 7}};
  return _mm256_load_si256(reinterpret_cast<const __m256i*>(table[bits & 15u]));
}
#endif

// The lanes of v in `bits`, packed to the front in lane order, stored W wide at
// dst (the W − popcount slots after them get junk: dst needs W slots of room).
template <class Arch, class T>
inline void pack_store(T* dst, unsigned bits, const xsimd::batch<T, Arch>& v) {
  static_assert(sizeof(T) == 8);
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    if constexpr (std::is_same_v<T, double>)
      _mm512_storeu_pd(dst, _mm512_maskz_compress_pd(static_cast<__mmask8>(bits), v));
    else
      _mm512_storeu_si512(dst, _mm512_maskz_compress_epi64(static_cast<__mmask8>(bits), v));
    return;
  }
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
    if constexpr (std::is_same_v<T, double>)
      _mm256_storeu_pd(dst, _mm256_castsi256_pd(_mm256_permutevar8x32_epi32(_mm256_castpd_si256(v),
                                                                            pack_permutation(bits))));
    else
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), _mm256_permutevar8x32_epi32(v, pack_permutation(bits)));
    return;
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) T lane[W];
  v.store_aligned(lane);
  for (std::size_t l = 0; l < W; ++l)
    if ((bits >> l) & 1u) *dst++ = lane[l];
}

#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
// r[a][b] → r[b][a] for an 8 × 8 block of doubles held as 8 rows: unpack the
// row pairs, then exchange 128-bit and 256-bit halves (24 shuffles; the
// all-lanes masked forms, which GCC 12 does not flag for _mm512_undefined_pd).
inline void transpose_8x8(__m512d r[8]) {
  __m512d t[8], u[8];
  for (int q = 0; q < 4; ++q) {
    t[2 * q] = _mm512_maskz_unpacklo_pd(0xFF, r[2 * q], r[2 * q + 1]);      // r0_0 r1_0 r0_2 r1_2 …
    t[2 * q + 1] = _mm512_maskz_unpackhi_pd(0xFF, r[2 * q], r[2 * q + 1]);  // r0_1 r1_1 r0_3 r1_3 …
  }
  const __m512i even_pairs = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i odd_pairs = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  for (int q = 0; q < 2; ++q) {  // rows 4q..4q+3: u[4q + c] holds columns c and c + 4
    u[4 * q + 0] = _mm512_permutex2var_pd(t[4 * q], even_pairs, t[4 * q + 2]);
    u[4 * q + 1] = _mm512_permutex2var_pd(t[4 * q + 1], even_pairs, t[4 * q + 3]);
    u[4 * q + 2] = _mm512_permutex2var_pd(t[4 * q], odd_pairs, t[4 * q + 2]);
    u[4 * q + 3] = _mm512_permutex2var_pd(t[4 * q + 1], odd_pairs, t[4 * q + 3]);
  }
  for (int c = 0; c < 4; ++c) {
    r[c] = _mm512_maskz_shuffle_f64x2(0xFF, u[c], u[4 + c], 0x44);      // low halves: column c
    r[c + 4] = _mm512_maskz_shuffle_f64x2(0xFF, u[c], u[4 + c], 0xEE);  // high halves: column c + 4
  }
}
#endif
// Whether transpose_8x8 exists for Arch (AVX-512 with VL in this build): the
// condition of the kernels' row paths (RowSums here, the gas sampling's rows).
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
template <class Arch>
inline constexpr bool has_transpose_8x8 = std::is_base_of_v<xsimd::avx512f, Arch>;
#else
template <class Arch>
inline constexpr bool has_transpose_8x8 = false;
#endif

// Box::min_image on a batch: the same two compares, lane by lane.
template <class Arch>
inline Batch<Arch> min_image(const Box& box, Batch<Arch> d, int axis) {
  if (!box.periodic[axis]) return d;
  const double half = 0.5 * box.len[axis];
  return xsimd::select(d > half, d - box.len[axis], xsimd::select(d < -half, d + box.len[axis], d));
}

// src[l'] for each lane's l' = rel[l] in [0, W), from one load of the W
// doubles at src whose lanes are in `span` (bit l: src[l] may be read; the
// others are neither read nor needed) and one permutation (the masked form:
// no _mm512_undefined_pd, see above). The rows of
// consecutive particles without a gather (see OwnerRows).
template <class Arch>
inline Batch<Arch> load_near(const double* src, const IndexBatch<Arch>& rel, unsigned span) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)
    return _mm512_maskz_permutexvar_pd(0xFF, rel, _mm512_maskz_loadu_pd(static_cast<__mmask8>(span), src));
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
    // 64-bit lane r is the 32-bit pair (2r, 2r + 1) of the 8 x 32 permutation
    const __m256d row = _mm256_maskload_pd(src, lane_mask_4x64(span));
    const __m256i twice = _mm256_slli_epi64(rel, 1);
    const __m256i pair = _mm256_or_si256(twice, _mm256_slli_epi64(_mm256_add_epi64(twice, _mm256_set1_epi64x(1)), 32));
    return _mm256_castsi256_pd(_mm256_permutevar8x32_epi32(_mm256_castpd_si256(row), pair));
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) std::int64_t at[W];
  alignas(64) double lane[W];
  rel.store_aligned(at);
  for (std::size_t l = 0; l < W; ++l) {
    const std::size_t r = static_cast<std::size_t>(at[l]) & (W - 1);
    lane[l] = ((span >> r) & 1u) ? src[r] : 0.0;
  }
  return Batch<Arch>::load_aligned(lane);
}

// Per-particle fields for W lanes of ascending particle indices (list
// entries or contacts in list order: their owners). The lanes mostly belong
// to 1–3 consecutive particles, so when the last lies within W of the first
// a row load and a permutation replace the gather (Zen 5: a gather of 8 is
// ~8 loads); otherwise (particles without entries between them) the gather.
template <class Arch>
struct OwnerRows {
  using I = IndexBatch<Arch>;
  static constexpr std::size_t W = Batch<Arch>::size;
  I index;             // the particles
  std::int64_t first;  // index[0]
  I rel;               // index − first
  unsigned span = 0;   // lanes [0, last − first] of the row at `first` (when near)
  bool near = false;
  OwnerRows() = default;
  // `last`: the largest index among the lanes that are used.
  OwnerRows(const I& particles, std::int64_t first_particle, std::int64_t last_particle)
      : index(particles), first(first_particle), rel(particles - I(first_particle)) {
    const std::int64_t reach = last_particle - first_particle;
    near = reach < static_cast<std::int64_t>(W);
    span = near ? (2u << reach) - 1u : 0u;
  }
  Batch<Arch> load(const double* field) const {
    return near ? load_near<Arch>(field + first, rel, span) : gather<Arch>(field, index);
  }
};

// The touching contacts waiting for the law pass, struct of arrays. `capacity`
// contacts (a multiple of W) plus W slots for the padded tail and for the
// W-wide packed stores.
template <std::size_t W>
struct TouchingContacts {
  static constexpr std::size_t capacity = 192;
  static constexpr std::size_t slots = capacity + W;
  static_assert(capacity % W == 0);
  std::size_t count = 0;
  alignas(64) std::int64_t entry[slots];    // k: list entry, indexes the history
  alignas(64) std::int64_t partner[slots];  // j
  alignas(64) std::int64_t owner[slots];    // i
  // from the distance pass
  alignas(64) double dx[slots], dy[slots], dz[slots], dist2[slots], r_i[slots], r_j[slots];
  // results of the law pass
  alignas(64) double fx[slots], fy[slots], fz[slots], tx[slots], ty[slots], tz[slots], overlap[slots];
  alignas(64) double tjx[slots], tjy[slots], tjz[slots];  // half list: the torque on j
  // AVX-512 (RowSums): the same results as one row of 8 per contact and side,
  // i: (f, τ_i, δn, 1), j: (−f, τ_j, δn, 1) — the layout of a PairReaction line
  // (one slot for the other widths, which do not use them)
  static constexpr std::size_t row_slots = W == 8 ? slots * 8 : 1;
  alignas(64) double row_i[row_slots], row_j[row_slots];
};

// The range's per-particle sums as rows of 8 doubles (f, τ, the largest δn,
// the contact count), for ranges of at most `capacity` particles with AVX-512:
// adding a contact to a particle is then one load, an add, a masked max and a
// store, instead of ten scalar read-modify-writes (f, τ, δn, count) on the
// particle arrays. The sums run in the same order as the scalar reduction
// (list order, from 0), so the results are the same bits; the rows go back to
// the particle arrays once, at the end of the range.
struct RowSums {
  static constexpr std::size_t capacity = 256;  // the engine's chunk (dem.cpp's grain asserts it fits)
  alignas(64) double row[capacity * 8];
};
template <class Arch>
inline constexpr bool has_row_sums = has_transpose_8x8<Arch>;

// One batch's results into the buffer for the reduction. With RowSums
// (AVX-512): one row per contact and side, a transposition of the 8 result
// vectors; else per component (the torque on j too for the half list, for the
// reduction to store beside the entry).
template <class Arch, class List>
[[gnu::always_inline]] inline void store_law_results(TouchingContacts<Batch<Arch>::size>& c, std::size_t s,
                                                     const ContactResultT<Batch<Arch>>& r, const Batch<Arch>& overlap,
                                                     [[maybe_unused]] const RowSums* sums) {
  [[maybe_unused]] constexpr std::size_t W = Batch<Arch>::size;  // (the row path's; not in a build without AVX-512)
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (has_row_sums<Arch>)
    if (sums) {
      const __m512d one = _mm512_set1_pd(1.0);
      __m512d col[8] = {r.force_on_i.x,  r.force_on_i.y,  r.force_on_i.z, r.torque_on_i.x,
                        r.torque_on_i.y, r.torque_on_i.z, overlap,        one};
      transpose_8x8(col);
      for (std::size_t l = 0; l < W; ++l) _mm512_store_pd(c.row_i + 8 * (s + l), col[l]);
      if constexpr (List::half) {  // −f exactly (the sign flipped): x + (−f) rounds as x − f
        __m512d colj[8] = {-r.force_on_i.x, -r.force_on_i.y, -r.force_on_i.z, r.torque_on_j.x,
                           r.torque_on_j.y, r.torque_on_j.z, overlap,         one};
        transpose_8x8(colj);
        for (std::size_t l = 0; l < W; ++l) _mm512_store_pd(c.row_j + 8 * (s + l), colj[l]);
      }
      return;
    }
#endif
  if constexpr (List::half) {
    r.torque_on_j.x.store_aligned(c.tjx + s);
    r.torque_on_j.y.store_aligned(c.tjy + s);
    r.torque_on_j.z.store_aligned(c.tjz + s);
  }
  r.force_on_i.x.store_aligned(c.fx + s);
  r.force_on_i.y.store_aligned(c.fy + s);
  r.force_on_i.z.store_aligned(c.fz + s);
  r.torque_on_i.x.store_aligned(c.tx + s);
  r.torque_on_i.y.store_aligned(c.ty + s);
  r.torque_on_i.z.store_aligned(c.tz + s);
  overlap.store_aligned(c.overlap + s);
}

#if SLUGFLOW_FLOAT_PAIR_LAWS
// Whether the float laws exist for Arch (AVX-512 with VL and DQ in this build).
template <class Arch>
inline constexpr bool has_float_laws = std::is_base_of_v<xsimd::avx512f, Arch>;

// 16 int64 indices as 16 int32 lanes (the float gathers' index).
inline __m512i narrow_16(const std::int64_t* src) {
  const __m256i lo = _mm512_maskz_cvtepi64_epi32(0xFF, _mm512_load_si512(src));
  const __m256i hi = _mm512_maskz_cvtepi64_epi32(0xFF, _mm512_load_si512(src + 8));
  return _mm512_maskz_inserti64x4(0xFF, _mm512_castsi256_si512(lo), hi, 1);
}
// Two batches of 8 doubles as one of 16 floats (rounded to nearest), and back.
// (The all-lanes masked forms: GCC 12 flags the plain ones' _mm512_undefined_*,
// see the top of this file.)
inline __m512 to_f32(__m512d lo, __m512d hi) {
  return _mm512_maskz_insertf32x8(0xFFFF, _mm512_castps256_ps512(_mm512_maskz_cvtpd_ps(0xFF, lo)),
                                  _mm512_maskz_cvtpd_ps(0xFF, hi), 1);
}
inline __m512d low_f64(__m512 v) { return _mm512_maskz_cvtps_pd(0xFF, _mm512_maskz_extractf32x8_ps(0xFF, v, 0)); }
inline __m512d high_f64(__m512 v) { return _mm512_maskz_cvtps_pd(0xFF, _mm512_maskz_extractf32x8_ps(0xFF, v, 1)); }

// OwnerRows for 16 float lanes: a row load and a permutation when the owners
// lie within 16 of the first, else the gather.
struct OwnerRowsF32 {
  __m512i index;
  std::int64_t first;
  __m512i rel;
  __mmask16 span = 0;
  bool near = false;
  OwnerRowsF32(__m512i particles, std::int64_t first_particle, std::int64_t last_particle)
      : index(particles),
        first(first_particle),
        rel(_mm512_sub_epi32(particles, _mm512_set1_epi32(static_cast<int>(first_particle)))) {
    const std::int64_t reach = last_particle - first_particle;
    near = reach < 16;
    span = near ? static_cast<__mmask16>((2u << reach) - 1u) : 0;
  }
  __m512 load(const float* field) const {
    return near ? _mm512_maskz_permutexvar_ps(0xFFFF, rel, _mm512_maskz_loadu_ps(span, field + first))
                : _mm512_mask_i32gather_ps(_mm512_setzero_ps(), 0xFFFF, index, field, sizeof(float));
  }
};
inline __m512 gather_f32(const float* field, __m512i index) {
  return _mm512_mask_i32gather_ps(_mm512_setzero_ps(), 0xFFFF, index, field, sizeof(float));
}

// The law pass in single precision, 16 contacts per batch (the buffer padded
// to a multiple of 16). The geometry that cancels stays in double: |d| and
// δn = R_i + R_j − |d| (3 digits cancel in a settled pile), then rounded to
// float; so do the history (read and written as doubles) and the sums. The
// laws run on float batches; v, ω, 1/m, 1/I come from the particles' float
// copies (ParticleView::f32). The results go back to double per half and into
// the buffer as the double pass's (store_law_results).
// OneSize (Sizes): particle 0's values through the same expressions, rounded to
// float as the copies and the buffer's radii are.
template <class Arch, class Tangential, class Rolling, class List, class Sizes>
void float_law_pass(ParticleView p, NeighborView nl, const ContactParams& cp, TouchingContacts<8>& c, RowSums* sums) {
  using B = Batch<Arch>;
  using I = IndexBatch<Arch>;
  using F = xsimd::batch<float, Arch>;
  constexpr std::size_t W = B::size;
  static_assert(F::size == 2 * W);
  const std::size_t st = p.f32_stride;
  const float* f_vx = p.f32;
  const float *f_vy = f_vx + st, *f_vz = f_vy + st, *f_wx = f_vz + st, *f_wy = f_wx + st, *f_wz = f_wy + st;
  const float *f_inv_mass = f_wz + st, *f_inv_inertia = f_inv_mass + st;
  auto pair = [](const double* src) { return F(to_f32(B::load_aligned(src), B::load_aligned(src + W))); };
  auto lo = [](const Vec3<F>& v) { return Vec3<B>{low_f64(v.x), low_f64(v.y), low_f64(v.z)}; };
  auto hi = [](const Vec3<F>& v) { return Vec3<B>{high_f64(v.x), high_f64(v.y), high_f64(v.z)}; };
  const double r0 = p.radius[0];
  const float r0_f = static_cast<float>(r0);
  const float inv_mass0_f = f_inv_mass[0], inv_inertia0_f = f_inv_inertia[0];
  for (std::size_t s = 0; s < c.count; s += 2 * W) {
    // double: |d| and δn, per half
    const B dist_lo = xsimd::sqrt(B::load_aligned(c.dist2 + s));
    const B dist_hi = xsimd::sqrt(B::load_aligned(c.dist2 + s + W));
    const B overlap_lo = (Sizes::one ? B(r0 + r0) : B::load_aligned(c.r_i + s) + B::load_aligned(c.r_j + s)) - dist_lo;
    const B overlap_hi =
        (Sizes::one ? B(r0 + r0) : B::load_aligned(c.r_i + s + W) + B::load_aligned(c.r_j + s + W)) - dist_hi;
    const F overlap = to_f32(overlap_lo, overlap_hi);
    const F dist = to_f32(dist_lo, dist_hi);
    const F r_i = Sizes::one ? F(r0_f) : pair(c.r_i + s), r_j = Sizes::one ? F(r0_f) : pair(c.r_j + s);
    const Vec3<F> d{pair(c.dx + s), pair(c.dy + s), pair(c.dz + s)};
    ContactGeometryT<F> g;
    g.n = (1.0f / dist) * d;
    g.overlap = overlap;
    g.r_eff = Sizes::one ? F(r0_f * r0_f / (r0_f + r0_f)) : r_i * r_j / (r_i + r_j);
    const __m512i j = narrow_16(c.partner + s);
    const OwnerRowsF32 own(narrow_16(c.owner + s), c.owner[s], c.owner[s + 2 * W - 1]);
    const F inv_mass_sum =
        Sizes::one ? F(inv_mass0_f + inv_mass0_f) : F(own.load(f_inv_mass)) + F(gather_f32(f_inv_mass, j));
    const auto both_fixed = !(inv_mass_sum > 0.0f);  // then 1/m_i, as the double pass
    F inv_m = inv_mass_sum;
    if (!Sizes::one && xsimd::any(both_fixed)) {
      const OwnerRows<Arch> own_lo(I::load_aligned(c.owner + s), c.owner[s], c.owner[s + W - 1]);
      const OwnerRows<Arch> own_hi(I::load_aligned(c.owner + s + W), c.owner[s + W], c.owner[s + 2 * W - 1]);
      inv_m = xsimd::select(both_fixed, F(to_f32(1.0 / own_lo.load(p.mass), 1.0 / own_hi.load(p.mass))), inv_m);
    }
    g.m_eff = 1.0f / inv_m;
    g.arm_i = r_i - 0.5f * overlap;
    g.arm_j = r_j - 0.5f * overlap;
    if constexpr (Rolling::needs_spin) {
      g.diameter_i = 2.0f * r_i;
      g.diameter_j = 2.0f * r_j;
      g.inv_inertia_sum = Sizes::one ? F(inv_inertia0_f + inv_inertia0_f)
                                     : F(own.load(f_inv_inertia)) + F(gather_f32(f_inv_inertia, j));
    } else {
      g.diameter_i = g.diameter_j = g.inv_inertia_sum = F(0.0f);
    }
    const ContactKinematicsT<F> kin{{F(own.load(f_vx)), F(own.load(f_vy)), F(own.load(f_vz))},
                                    {F(gather_f32(f_vx, j)), F(gather_f32(f_vy, j)), F(gather_f32(f_vz, j))},
                                    {F(own.load(f_wx)), F(own.load(f_wy)), F(own.load(f_wz))},
                                    {F(gather_f32(f_wx, j)), F(gather_f32(f_wy, j)), F(gather_f32(f_wz, j))}};
    Vec3<F> h{F(0.0f), F(0.0f), F(0.0f)};
    I k_lo, k_hi;
    if constexpr (Tangential::uses_history) {
      k_lo = I::load_aligned(c.entry + s);
      k_hi = I::load_aligned(c.entry + s + W);
      h = {to_f32(gather<Arch>(nl.hist_x, k_lo), gather<Arch>(nl.hist_x, k_hi)),
           to_f32(gather<Arch>(nl.hist_y, k_lo), gather<Arch>(nl.hist_y, k_hi)),
           to_f32(gather<Arch>(nl.hist_z, k_lo), gather<Arch>(nl.hist_z, k_hi))};
    }
    const ContactResultT<F> r = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
    if constexpr (Tangential::uses_history) {
      const Vec3<B> h_lo = lo(h), h_hi = hi(h);
      scatter<Arch>(h_lo.x, nl.hist_x, k_lo), scatter<Arch>(h_hi.x, nl.hist_x, k_hi);
      scatter<Arch>(h_lo.y, nl.hist_y, k_lo), scatter<Arch>(h_hi.y, nl.hist_y, k_hi);
      scatter<Arch>(h_lo.z, nl.hist_z, k_lo), scatter<Arch>(h_hi.z, nl.hist_z, k_hi);
    }
    store_law_results<Arch, List>(c, s, {lo(r.force_on_i), lo(r.torque_on_i), lo(r.torque_on_j)}, overlap_lo, sums);
    store_law_results<Arch, List>(c, s + W, {hi(r.force_on_i), hi(r.torque_on_i), hi(r.torque_on_j)}, overlap_hi, sums);
  }
}
#else
template <class Arch>
inline constexpr bool has_float_laws = false;
#endif

// Batches of W contacts per step of the double law pass: 2, interleaved
// (kernels/twin_batch.hpp; the same bits as 1). PERFORMANCE.md, "Twin batches".
inline constexpr std::size_t kLawBatches = 2;

// G batches of W contacts as the laws' scalar type: one batch, or two
// interleaved (kernels/twin_batch.hpp). make(f) builds one from f(h) for the
// batches h = 0..G−1, half(v, h) is batch h of v.
template <class Arch, std::size_t G>
struct LawLanes;
template <class Arch>
struct LawLanes<Arch, 1> {
  using T = Batch<Arch>;
  template <class F>
  static T make(F f) {
    return f(std::size_t{0});
  }
  static const Batch<Arch>& half(const T& v, std::size_t) { return v; }
};
template <class Arch>
struct LawLanes<Arch, 2> {
  using T = Twin<Batch<Arch>>;
  template <class F>
  static T make(F f) {
    return {f(std::size_t{0}), f(std::size_t{1})};
  }
  static const Batch<Arch>& half(const T& v, std::size_t h) { return h == 0 ? v.lo : v.hi; }
};

// The law pass in double precision, G batches of W contacts per step (G = 2:
// Twin, kernels/twin_batch.hpp; the buffer is padded to G W).
// Per contact (all lanes busy), Mindlin + rolling: streams 8 doubles from
// the buffer (d, |d|², R_i, R_j, k, j, i: 64 B, L1), reads i's 8 fields
// (v, ω, 1/m, 1/I: a row load and a permutation per field and batch, the
// contacts of a batch belonging to ~3 consecutive owners), gathers 11
// (j's v, ω, 1/m, 1/I and the 3 history components: 88 B from up to 11
// cache lines, L1/L2 for a sorted pile), scatters 3 and stores 7 (80 B).
// OneSize: R_i, R_j not streamed, 1/m and 1/I neither read for i nor
// gathered for j, R* and m_ij constants (2 divisions fewer).
// Arithmetic ~180 flops, of which 8 sqrt (|d|, √(R*δ), c_n, the history
// rescale, |δt|, √(1 − δt/δt,max), c_t, |ω_ij|) and 9 divisions (n̂, R*, m_ij,
// the rescale, δt/δt,max, c_t, the spring, the rolling cap and direction),
// +1 division when a lane slides.
template <class Arch, class Tangential, class Rolling, class List, std::size_t G, class Sizes>
[[gnu::always_inline]] inline void double_law_pass(ParticleView p, NeighborView nl, const ContactParams& cp,
                                                   TouchingContacts<Batch<Arch>::size>& c, RowSums* sums) {
  using B = Batch<Arch>;
  using I = IndexBatch<Arch>;
  using L = LawLanes<Arch, G>;
  using T = typename L::T;
  constexpr std::size_t W = B::size;
  const std::size_t count = c.count;
  // OneSize: particle 0's values through the same expressions as below
  const double r0 = p.radius[0], inv_mass0 = p.inv_mass[0], inv_inertia0 = p.inv_inertia[0];
  for (std::size_t s = 0; s < count; s += G * W) {
    I j[G], k[G];
    OwnerRows<Arch> own[G];
    for (std::size_t h = 0; h < G; ++h) {
      const std::size_t at = s + h * W;
      j[h] = I::load_aligned(c.partner + at);
      own[h] = OwnerRows<Arch>(I::load_aligned(c.owner + at), c.owner[at], c.owner[at + W - 1]);
      if constexpr (Tangential::uses_history) k[h] = I::load_aligned(c.entry + at);
    }
    auto buffered = [&](const double* src) {
      return L::make([&](std::size_t h) { return B::load_aligned(src + s + h * W); });
    };
    auto of_owner = [&](const double* field) { return L::make([&](std::size_t h) { return own[h].load(field); }); };
    auto of_partner = [&](const double* field) {
      return L::make([&](std::size_t h) { return gather<Arch>(field, j[h]); });
    };
    const Vec3<T> d{buffered(c.dx), buffered(c.dy), buffered(c.dz)};
    const T r_i = Sizes::one ? T(r0) : buffered(c.r_i);
    const T r_j = Sizes::one ? T(r0) : buffered(c.r_j);
    // Geometry: the same expressions, in the same order, as the scalar loop.
    const T rsum = Sizes::one ? T(r0 + r0) : r_i + r_j;
    const T dist = sqrt(buffered(c.dist2));
    const T overlap = rsum - dist;
    ContactGeometryT<T> g;
    g.n = (1.0 / dist) * d;
    g.overlap = overlap;
    if constexpr (Sizes::one) {  // (no fixed particles: 1/m > 0)
      g.r_eff = T(r0 * r0 / (r0 + r0));
      g.m_eff = T(1.0 / (inv_mass0 + inv_mass0));
    } else {
      g.r_eff = r_i * r_j / rsum;
      const T inv_mass_sum = of_owner(p.inv_mass) + of_partner(p.inv_mass);
      const auto both_fixed = !(inv_mass_sum > 0.0);  // then the scalar loop's 1/m_i
      g.m_eff = 1.0 / (any(both_fixed) ? select(both_fixed, 1.0 / of_owner(p.mass), inv_mass_sum) : inv_mass_sum);
    }
    g.arm_i = r_i - 0.5 * overlap;
    g.arm_j = r_j - 0.5 * overlap;
    if constexpr (Rolling::needs_spin) {  // only the rolling law reads d_i, d_j and the inertias
      g.diameter_i = Sizes::one ? T(2.0 * r0) : 2.0 * r_i;
      g.diameter_j = Sizes::one ? T(2.0 * r0) : 2.0 * r_j;
      g.inv_inertia_sum =
          Sizes::one ? T(inv_inertia0 + inv_inertia0) : of_owner(p.inv_inertia) + of_partner(p.inv_inertia);
    } else {
      g.diameter_i = g.diameter_j = g.inv_inertia_sum = T(0.0);
    }
    const ContactKinematicsT<T> kin{{of_owner(p.vx), of_owner(p.vy), of_owner(p.vz)},
                                    {of_partner(p.vx), of_partner(p.vy), of_partner(p.vz)},
                                    {of_owner(p.wx), of_owner(p.wy), of_owner(p.wz)},
                                    {of_partner(p.wx), of_partner(p.wy), of_partner(p.wz)}};
    Vec3<T> hist{T(0.0), T(0.0), T(0.0)};
    if constexpr (Tangential::uses_history) {
      auto of_entry = [&](const double* field) {
        return L::make([&](std::size_t h) { return gather<Arch>(field, k[h]); });
      };
      hist = {of_entry(nl.hist_x), of_entry(nl.hist_y), of_entry(nl.hist_z)};
    }
    const ContactResultT<T> r = contact_on_i<Tangential, Rolling>(cp, g, kin, hist);
    for (std::size_t h = 0; h < G; ++h) {
      if constexpr (Tangential::uses_history) {
        scatter<Arch>(L::half(hist.x, h), nl.hist_x, k[h]);
        scatter<Arch>(L::half(hist.y, h), nl.hist_y, k[h]);
        scatter<Arch>(L::half(hist.z, h), nl.hist_z, k[h]);
      }
      auto part = [&](const Vec3<T>& v) { return Vec3<B>{L::half(v.x, h), L::half(v.y, h), L::half(v.z, h)}; };
      store_law_results<Arch, List>(c, s + h * W, {part(r.force_on_i), part(r.torque_on_i), part(r.torque_on_j)},
                                    L::half(overlap, h), sums);
    }
  }
}

// Law pass and reduction over the buffered contacts, then empties the buffer.
// `sums`: the range's RowSums (AVX-512 and a range within its capacity), else
// null: the per-component reduction on the particle arrays.
template <class Arch, class Tangential, class Rolling, class List, class Laws, std::size_t LawBatches, class Sizes>
void evaluate_touching(ParticleView p, NeighborView nl, const ContactParams& cp, ContactDiagnosticsView diag,
                       TouchingContacts<Batch<Arch>::size>& c, std::size_t begin, std::size_t end, RowSums* sums) {
  constexpr std::size_t W = Batch<Arch>::size;
  const std::size_t count = c.count;
  if (count == 0) return;
  // Pad the last step of the law pass (LawBatches double batches of W, or one float batch of 2W) with copies of
  // the last contact (see the header comment).
  constexpr std::size_t lanes = std::is_same_v<Laws, float> ? 2 * W : LawBatches * W;
  for (std::size_t s = count; s % lanes != 0; ++s) {
    const std::size_t l = count - 1;
    c.entry[s] = c.entry[l];
    c.partner[s] = c.partner[l];
    c.owner[s] = c.owner[l];
    c.dx[s] = c.dx[l], c.dy[s] = c.dy[l], c.dz[s] = c.dz[l], c.dist2[s] = c.dist2[l];
    if constexpr (!Sizes::one) c.r_i[s] = c.r_i[l], c.r_j[s] = c.r_j[l];
  }

#if SLUGFLOW_FLOAT_PAIR_LAWS
  if constexpr (std::is_same_v<Laws, float>)
    float_law_pass<Arch, Tangential, Rolling, List, Sizes>(p, nl, cp, c, sums);
  else
#endif
    double_law_pass<Arch, Tangential, Rolling, List, LawBatches, Sizes>(p, nl, cp, c, sums);

#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (has_row_sums<Arch>)
    if (sums) {
      // The same reduction on rows: lanes 0–5 and 7 add, lane 6 takes the max.
      double* row = sums->row;
      const __m512d stamp = _mm512_set1_pd(nl.reactions.stamp);
      auto add = [](__m512d sum, __m512d contact) {
        return _mm512_mask_max_pd(_mm512_add_pd(sum, contact), 0x40, sum, contact);
      };
      for (std::size_t s = 0; s < count;) {
        const std::int64_t i = c.owner[s];
        double* own = row + 8 * (static_cast<std::size_t>(i) - begin);
        __m512d sum = _mm512_load_pd(own);
        for (; s < count && c.owner[s] == i; ++s) {
          sum = add(sum, _mm512_load_pd(c.row_i + 8 * s));
          if constexpr (List::half) {  // the reaction on j: added now if j is in the range, else stored
            const std::size_t j = static_cast<std::size_t>(c.partner[s]);
            const __m512d reaction = _mm512_load_pd(c.row_j + 8 * s);
            if (j >= begin && j < end) {
              double* other = row + 8 * (j - begin);
              _mm512_store_pd(other, add(_mm512_load_pd(other), reaction));
            } else {  // lane 7: this evaluation's stamp instead of the count
              assert(nl.reactions.slot[c.entry[s]] >= 0);  // outside a chunk-sized range: a crossing entry
              _mm512_store_pd(&nl.reactions.pair[nl.reactions.slot[c.entry[s]]].fx,
                              _mm512_mask_mov_pd(reaction, 0x80, stamp));
            }
          }
        }
        _mm512_store_pd(own, sum);
      }
      c.count = 0;
      return;
    }
#endif
  // Reduction in list order. f and τ of the owner were zeroed when the kernel
  // began (half list: reactions may have come since), and its contacts may
  // span several buffers: continue its sums.
  for (std::size_t s = 0; s < count;) {
    const std::int64_t i = c.owner[s];
    Vec3d force{p.fx[i], p.fy[i], p.fz[i]}, torque{p.tx[i], p.ty[i], p.tz[i]};
    double max_overlap = diag.max_overlap[i];
    std::int32_t touching = 0;
    for (; s < count && c.owner[s] == i; ++s) {
      force += Vec3d{c.fx[s], c.fy[s], c.fz[s]};
      torque += Vec3d{c.tx[s], c.ty[s], c.tz[s]};
      max_overlap = c.overlap[s] > max_overlap ? c.overlap[s] : max_overlap;
      ++touching;
      if constexpr (List::half) {  // the reaction on j: added now if j is in the range, else stored
        const std::int64_t j = c.partner[s];
        if (static_cast<std::size_t>(j) >= begin && static_cast<std::size_t>(j) < end) {
          p.fx[j] -= c.fx[s], p.fy[j] -= c.fy[s], p.fz[j] -= c.fz[s];
          p.tx[j] += c.tjx[s], p.ty[j] += c.tjy[s], p.tz[j] += c.tjz[s];
          ++diag.contacts[j];
          diag.max_overlap[j] = std::max(diag.max_overlap[j], c.overlap[s]);
        } else {
          assert(nl.reactions.slot[c.entry[s]] >= 0);
          nl.reactions.pair[nl.reactions.slot[c.entry[s]]] = {-c.fx[s], -c.fy[s], -c.fz[s],     c.tjx[s],
                                                              c.tjy[s], c.tjz[s], c.overlap[s], nl.reactions.stamp};
        }
      }
    }
    p.fx[i] = force.x, p.fy[i] = force.y, p.fz[i] = force.z;
    p.tx[i] = torque.x, p.ty[i] = torque.y, p.tz[i] = torque.z;
    diag.max_overlap[i] = max_overlap;
    diag.contacts[i] += touching;  // (half list: reactions from lower owners may have come first)
  }
  c.count = 0;
}

}  // namespace simd_detail

// LawBatches: the double law pass's batches per step (1 or 2, the same bits;
// kLawBatches is the faster, the tests compare the two). Sizes:
// PerParticleSizes, or OneSize when every particle has particle 0's radius,
// 1/m > 0 and 1/I (kernels/contact_forces.hpp; the same bits, double and float laws).
template <class Arch, class Tangential, class Rolling, class List = FullList, class Laws = double,
          std::size_t LawBatches = simd_detail::kLawBatches, class Sizes = PerParticleSizes>
void pair_contact_forces_simd(ParticleView p, NeighborView nl, const Box& box, const ContactParams& cp,
                              std::size_t begin, std::size_t end, ContactDiagnosticsView diag) {
  using B = simd_detail::Batch<Arch>;
  using I = simd_detail::IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  simd_detail::TouchingContacts<W> c;
  alignas(64) std::int64_t lane_index[W];
  for (std::size_t l = 0; l < W; ++l) lane_index[l] = static_cast<std::int64_t>(l);
  const I lanes = I::load_aligned(lane_index);

  // Every sum starts at 0 before the range's first particle (a half list's
  // reactions from lower owners arrive before a particle's own turn).
  simd_detail::RowSums row_sums;
  simd_detail::RowSums* sums = nullptr;
  if constexpr (simd_detail::has_row_sums<Arch>)
    if (end - begin <= simd_detail::RowSums::capacity) {
      sums = &row_sums;
      std::fill_n(row_sums.row, 8 * (end - begin), 0.0);
    }
  if (!sums)
    for (std::size_t i = begin; i != end; ++i) {
      p.fx[i] = p.fy[i] = p.fz[i] = 0.0;
      p.tx[i] = p.ty[i] = p.tz[i] = 0.0;
      diag.max_overlap[i] = 0.0;
      diag.contacts[i] = 0;
    }
  // Distance pass over the range's entries as one flat run, W at a time
  // whoever owns them (the owners ascend with the entries): the batches are
  // full but for the range's last, and the loop has no per-particle control
  // flow (walking each particle's ~6.5 half-list entries on their own left
  // most lanes idle and a mispredicted loop exit per particle: the header).
  // Per batch of W entries: 2 index loads, 4 gathers (x, y, z, R of the
  // partners; OneSize: R is a constant, and the buffer takes 2 columns fewer),
  // i's x, y, z, R as row loads and permutations (OwnerRows), ~12
  // flops; with history a masked store of zeros to the entries that are
  // apart; 9 packed (compress/permute) stores of the touching lanes into the
  // buffer. Branch-free but for the buffer flush and the range's tail.
  const std::size_t k_end = static_cast<std::size_t>(nl.offsets[end]);
  for (std::size_t k0 = static_cast<std::size_t>(nl.offsets[begin]); k0 < k_end; k0 += W) {
    if (c.count + W > c.capacity)
      simd_detail::evaluate_touching<Arch, Tangential, Rolling, List, Laws, LawBatches, Sizes>(p, nl, cp, diag, c,
                                                                                               begin, end, sums);
    const simd_detail::LaneRange<Arch> r = simd_detail::lanes_at<Arch>(k0, k_end);
    const unsigned valid = r.valid;
    const I j = r.indices(nl.neighbor);
    const I i = r.indices(nl.owner);
    const simd_detail::OwnerRows<Arch> own(i, nl.owner[k0], nl.owner[k0 + std::popcount(valid) - 1]);
    const B ri = Sizes::one ? B(p.radius[0]) : own.load(p.radius);
    const Vec3<B> d{simd_detail::min_image<Arch>(box, simd_detail::gather<Arch>(p.x, j) - own.load(p.x), 0),
                    simd_detail::min_image<Arch>(box, simd_detail::gather<Arch>(p.y, j) - own.load(p.y), 1),
                    simd_detail::min_image<Arch>(box, simd_detail::gather<Arch>(p.z, j) - own.load(p.z), 2)};
    const B rj = Sizes::one ? ri : simd_detail::gather<Arch>(p.radius, j);
    const B rsum = ri + rj;
    const B dist2 = norm2(d);
    // else apart: the contact, and its history, end
    const unsigned bits = simd_detail::lane_bits<Arch>(dist2 < rsum * rsum) & valid;
    if constexpr (Tangential::uses_history) {
      const unsigned apart = valid & ~bits;
      simd_detail::zero_lanes<Arch>(nl.hist_x + k0, apart);
      simd_detail::zero_lanes<Arch>(nl.hist_y + k0, apart);
      simd_detail::zero_lanes<Arch>(nl.hist_z + k0, apart);
    }
    // (half list: an apart crossing entry writes nothing; its reaction line
    // keeps an older stamp, which add_external_reactions skips)
    // the touching lanes, in list order (a batch without any stores junk
    // into the slack and adds nothing)
    const std::size_t at = c.count;
    simd_detail::pack_store<Arch>(c.entry + at, bits, lanes + I(static_cast<std::int64_t>(k0)));
    simd_detail::pack_store<Arch>(c.partner + at, bits, j);
    simd_detail::pack_store<Arch>(c.owner + at, bits, i);
    simd_detail::pack_store<Arch>(c.dx + at, bits, d.x);
    simd_detail::pack_store<Arch>(c.dy + at, bits, d.y);
    simd_detail::pack_store<Arch>(c.dz + at, bits, d.z);
    simd_detail::pack_store<Arch>(c.dist2 + at, bits, dist2);
    if constexpr (!Sizes::one) {
      simd_detail::pack_store<Arch>(c.r_i + at, bits, ri);
      simd_detail::pack_store<Arch>(c.r_j + at, bits, rj);
    }
    c.count += static_cast<std::size_t>(std::popcount(bits));
  }
  simd_detail::evaluate_touching<Arch, Tangential, Rolling, List, Laws, LawBatches, Sizes>(p, nl, cp, diag, c, begin,
                                                                                           end, sums);
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (simd_detail::has_row_sums<Arch>)
    if (sums) {  // the rows back to the particle arrays, 8 particles per transposition
      const double* row = row_sums.row;
      std::size_t i = begin;
      for (; i + W <= end; i += W) {
        __m512d col[8];
        for (std::size_t l = 0; l < W; ++l) col[l] = _mm512_load_pd(row + 8 * (i - begin + l));
        simd_detail::transpose_8x8(col);
        double* out[7] = {p.fx + i, p.fy + i, p.fz + i, p.tx + i, p.ty + i, p.tz + i, diag.max_overlap + i};
        for (int q = 0; q < 7; ++q) _mm512_storeu_pd(out[q], col[q]);
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(diag.contacts + i), _mm512_maskz_cvttpd_epi32(0xFF, col[7]));
      }
      for (; i < end; ++i) {
        const double* r = row + 8 * (i - begin);
        p.fx[i] = r[0], p.fy[i] = r[1], p.fz[i] = r[2];
        p.tx[i] = r[3], p.ty[i] = r[4], p.tz[i] = r[5];
        diag.max_overlap[i] = r[6];
        diag.contacts[i] = static_cast<std::int32_t>(r[7]);
      }
    }
#endif
}

}  // namespace slugflow
