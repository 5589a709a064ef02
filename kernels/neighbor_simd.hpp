#pragma once
// The distance test of the Verlet-list build (engine/neighbor.cpp): particle i
// against a run of candidate particles from its stencil cells, keeping those
// within R_i + R_j + skin (minimum image) in candidate order. A scalar reference
// and an xsimd version over W candidates at a time (STYLE §8), with the accepted
// ones compacted (as kernels/contact_forces_simd.hpp compacts touching pairs).
//
// Candidates: the entries [kb, ke) of the cells' particle array, j = index[k];
// with index == nullptr the array is the identity (the store was just sorted by
// cell, j = k): the SIMD kernel then loads the candidates' fields contiguously
// instead of gathering them.
//
// Both kernels compute the same expressions in the same order: the minimum
// image, |d|² as norm2 (explicit FMAs where the target has them, kernels/
// vec3.hpp, so the two round it identically), cut = (R_i + R_j) + skin and the
// test |d|² < cut². The lists are therefore identical, entry for entry.
//
// The SIMD kernel writes exactly the accepted entries (masked stores, never W
// slots of junk), so threads filling neighbouring particles' lists never touch
// each other's entries.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include <bit>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "kernels/box.hpp"
#include "kernels/contact_forces_simd.hpp"  // simd_detail: Batch, LaneRange, lane_bits, gather, min_image
#include "kernels/vec3.hpp"

namespace slugflow {

// The fields the test reads, for every particle.
struct CandidateFields {
  const double *x, *y, *z, *radius;
};

// Particle i, as the test sees it.
struct NeighborQuery {
  double x, y, z, radius;  // of i
  // i, never its own neighbour; −1 when no candidate can be i (the near list's
  // build tests a Verlet list's entries: the SIMD test then skips the lanes' compare)
  std::int32_t self;
  double skin;
  bool half = false;  // accept only j > i (a half list: each pair once)
};

// Scalar reference: appends the accepted j to out (when out is not null; with
// `positions`, their candidate positions k instead: the near list's build,
// engine/near_list.cpp, keeps the Verlet entries) and returns how many were
// accepted.
inline std::int32_t accept_candidates(const CandidateFields& c, const Box& box, const NeighborQuery& q,
                                      const std::int32_t* index, std::size_t kb, std::size_t ke, std::int32_t* out,
                                      bool positions = false) {
  std::int32_t accepted = 0;
  for (std::size_t k = kb; k < ke; ++k) {
    const std::int32_t j = index ? index[k] : static_cast<std::int32_t>(k);
    if (q.half ? j <= q.self : j == q.self) continue;
    const Vec3d d{box.min_image(c.x[j] - q.x, 0), box.min_image(c.y[j] - q.y, 1), box.min_image(c.z[j] - q.z, 2)};
    const double cut = q.radius + c.radius[j] + q.skin;
    if (norm2(d) < cut * cut) {
      if (out) out[accepted] = positions ? static_cast<std::int32_t>(k) : j;
      ++accepted;
    }
  }
  return accepted;
}

namespace simd_detail {

// The lanes of `bits` among W int32 values (src[l] for the lanes in `valid`, 0
// elsewhere, or first + l when src is null), packed to the front in lane order
// and stored as exactly popcount(bits) int32 at dst.
template <class Arch>
inline void pack_store_exact_i32(std::int32_t* dst, unsigned bits, const std::int32_t* src, std::int32_t first,
                                 [[maybe_unused]] unsigned valid) {
  [[maybe_unused]] const int count = std::popcount(bits);  // (the generic fallback needs neither)
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    const __m256i v = src ? _mm256_maskz_loadu_epi32(static_cast<__mmask8>(valid), src)
                          : _mm256_add_epi32(_mm256_set1_epi32(first), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    _mm256_mask_storeu_epi32(dst, static_cast<__mmask8>((1u << count) - 1u),
                             _mm256_maskz_compress_epi32(static_cast<__mmask8>(bits), v));
    return;
  }
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
    // vpermilps: a 32-bit permutation inside the 128-bit lane, one row per mask
    alignas(16) static constexpr std::int32_t table[16][4] = {
        {0, 1, 2, 3}, {0, 1, 2, 3}, {1, 0, 2, 3}, {0, 1, 2, 3}, {2, 0, 1, 3}, {0, 2, 1, 3}, {1, 2, 0, 3}, {0, 1, 2, 3},
        {3, 0, 1, 2}, {0, 3, 1, 2}, {1, 3, 0, 2}, {0, 1, 3, 2}, {2, 3, 0, 1}, {0, 2, 3, 1}, {1, 2, 3, 0}, {0, 1, 2, 3}};
    const __m128i v = src ? _mm_maskload_epi32(reinterpret_cast<const int*>(src), lane_mask_4x32(valid))
                          : _mm_add_epi32(_mm_set1_epi32(first), _mm_setr_epi32(0, 1, 2, 3));
    const __m128i perm = _mm_load_si128(reinterpret_cast<const __m128i*>(table[bits & 15u]));
    const __m128i packed = _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(v), perm));
    _mm_maskstore_epi32(reinterpret_cast<int*>(dst), lane_mask_4x32((1u << count) - 1u), packed);
    return;
  }
#endif
  for (std::size_t l = 0; l < Batch<Arch>::size; ++l)
    if ((bits >> l) & 1u) *dst++ = src ? src[l] : first + static_cast<std::int32_t>(l);
}

// Bit l set where src[l] == value (or, with `at_most`, src[l] <= value), for
// the lanes in `valid`.
template <class Arch>
inline unsigned excluded_lanes_i32(const std::int32_t* src, unsigned valid, std::int32_t value, bool at_most) {
  unsigned bits = 0;
  for (std::size_t l = 0; l < Batch<Arch>::size; ++l)
    if ((valid >> l) & 1u) bits |= static_cast<unsigned>(at_most ? src[l] <= value : src[l] == value) << l;
  return bits;
}

}  // namespace simd_detail

// Per W candidates: 4 loads (contiguous) or 1 index load and 4 gathers, ~14
// flops (3 minimum images, norm2, cut²), one compare, and for a batch with an
// accepted lane one compress and one masked store of the indices.
template <class Arch>
std::int32_t accept_candidates_simd(const CandidateFields& c, const Box& box, const NeighborQuery& q,
                                    const std::int32_t* index, std::size_t kb, std::size_t ke, std::int32_t* out,
                                    bool positions = false) {
  using B = simd_detail::Batch<Arch>;
  using I = simd_detail::IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  constexpr unsigned all_lanes = (1u << W) - 1u;
  const B xi(q.x), yi(q.y), zi(q.z), ri(q.radius);
  std::int32_t accepted = 0;
  for (std::size_t k0 = kb; k0 < ke; k0 += W) {
    const std::size_t m = ke - k0;  // candidates left
    const unsigned valid = m >= W ? all_lanes : (1u << m) - 1u;
    B xj, yj, zj, rj;
    unsigned self;
    const simd_detail::LaneRange<Arch> r{k0, valid, m >= W};
    if (index) {
      const I j = r.indices(index);
      xj = simd_detail::gather<Arch>(c.x, j);
      yj = simd_detail::gather<Arch>(c.y, j);
      zj = simd_detail::gather<Arch>(c.z, j);
      rj = simd_detail::gather<Arch>(c.radius, j);
      self = q.self < 0 ? 0u : simd_detail::excluded_lanes_i32<Arch>(index + k0, valid, q.self, q.half);
    } else {
      xj = r.load(c.x), yj = r.load(c.y), zj = r.load(c.z), rj = r.load(c.radius);
      const std::size_t s = static_cast<std::size_t>(q.self);
      if (q.self < 0)
        self = 0u;
      else if (q.half)  // the lanes k0 + l <= i
        self = s < k0 ? 0u : s >= k0 + W - 1 ? all_lanes : (2u << (s - k0)) - 1u;
      else
        self = s >= k0 && s < k0 + W ? 1u << (s - k0) : 0u;
    }
    const Vec3<B> d{simd_detail::min_image<Arch>(box, xj - xi, 0), simd_detail::min_image<Arch>(box, yj - yi, 1),
                    simd_detail::min_image<Arch>(box, zj - zi, 2)};
    const B cut = ri + rj + q.skin;
    const unsigned bits = simd_detail::lane_bits<Arch>(norm2(d) < cut * cut) & valid & ~self;
    if (bits == 0) continue;
    if (out)
      simd_detail::pack_store_exact_i32<Arch>(out + accepted, bits, index && !positions ? index + k0 : nullptr,
                                              static_cast<std::int32_t>(k0), valid);
    accepted += std::popcount(bits);
  }
  return accepted;
}

}  // namespace slugflow
