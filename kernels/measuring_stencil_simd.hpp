#pragma once
// The measuring-sphere stencil and its lens volumes over xsimd batches of
// particles (STYLE §8): the same contract as the scalar reference
// measuring_lenses (kernels/measuring_stencil.hpp), one particle per lane.
//
// Why: the scalar search per particle (three short axis loops with a ceil, a
// floor, wraps and clamps, then ~6 slots on the paper's grid) was ~45 ns of the
// porosity's ~55 ns per particle, with a chain of dependent integer and float
// steps the core could not overlap; the lens square roots and divisions,
// evaluated for only the ~2 hits, were 2 ns. Here every step of the search is
// a batch operation over W particles, cell indices are held as doubles (exact
// integers), and the lenses are evaluated for all slots (a miss gives 0): ~3x
// more lens arithmetic, no compaction before it.
//
// Same expressions in the same order as the reference (t and the centres with
// mul_add, fused where the target has FMA: kernels/vec3.hpp), so the cells are identical and the squared
// distances bitwise equal; the lens volumes then differ only by the batch
// lens's rounding (kernels/sphere_lens_simd.hpp).
//
// Tail: the last count mod W lanes are loaded masked (idle lanes read 0) and
// all W lanes are stored: `stride` must be a multiple of W and ≥ count.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include <bit>
#include <cassert>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "kernels/contact_forces_simd.hpp"  // simd_detail::load_lanes; FusedMultiplyAdd for batches
#include "kernels/measuring_stencil.hpp"
#include "kernels/sphere_lens_simd.hpp"

namespace slugflow {

namespace simd_detail {

template <class Arch>
inline void stencil_axis(const StencilAxis& ax, const Batch<Arch>& x, const Batch<Arch>& reach, Batch<Arch>* cell,
                         Batch<Arch>* dist2, Batch<Arch>* dist2_far) {
  using B = Batch<Arch>;
  if (ax.whole) {
    const B period(ax.period), half(0.5 * ax.period);
    for (int c = 0; c < ax.n; ++c) {
      B d = B(ax.centre(c)) - x;
      d = xsimd::select(d > half, d - period, xsimd::select(d < -half, d + period, d));
      cell[c] = B(static_cast<double>(c));
      dist2[c] = d * d;
      if (ax.far_image) {
        const B far = period - xsimd::abs(d);
        dist2_far[c] = far * far;
      }
    }
    return;
  }
  const B t = mul_add(x - B(ax.lo), B(ax.inv_h), B(-0.5));
  const B w = reach * B(ax.inv_h) * B(1.0 + kReachWidening);
  B lo = xsimd::ceil(t - w);
  if (!ax.periodic) lo = xsimd::max(lo, B(0.0));
  const B hi = xsimd::floor(t + w);
  const B n(static_cast<double>(ax.n)), zero(0.0), top(static_cast<double>(ax.n - 1));
  for (int m = 0; m < ax.span; ++m) {
    const B c = lo + B(static_cast<double>(m));
    const B d = (c - t) * B(ax.h);
    auto out_of_range = c > hi;
    B wrapped = c;
    if (ax.periodic)
      wrapped = xsimd::select(c < zero, c + n, xsimd::select(c >= n, c - n, c));
    else
      out_of_range = out_of_range | (c < zero) | (c >= n);
    cell[m] = xsimd::min(xsimd::max(wrapped, zero), top);
    const B d2 = d * d;
    dist2[m] = xsimd::select(out_of_range, d2 + B(1e300), d2);
  }
}

}  // namespace simd_detail

// measuring_lenses for particles l < count (x[l], y[l], z[l], radius[l]):
// cell[s · stride + l] and volume[s · stride + l].
template <class Arch>
void measuring_lenses_batch(const MeasuringStencil& st, const double* x, const double* y, const double* z,
                            const double* radius, std::size_t count, double* cell, double* volume, std::size_t stride) {
  using B = simd_detail::Batch<Arch>;
  constexpr std::size_t W = B::size;
  assert(stride % W == 0 && stride >= count);  // whole batches are stored (see the header)
  const StencilAxis* ax = st.axis;
  const double rm = st.measuring_radius;
  for (std::size_t l = 0; l < count; l += W) {
    const bool full = l + W <= count;
    const unsigned valid = full ? ~0u : (1u << (count - l)) - 1u;
    auto load = [&](const double* src) {
      return full ? B::load_unaligned(src + l) : simd_detail::load_lanes<Arch>(src + l, valid);
    };
    const B rb = load(radius);
    const B reach = B(rm) + rb, reach2 = reach * reach;
    B cells[3][kMaxReachSpan], dist2[3][2][kMaxReachSpan];  // [axis][image: nearest, beyond][m]
    simd_detail::stencil_axis<Arch>(ax[0], load(x), reach, cells[0], dist2[0][0], dist2[0][1]);
    simd_detail::stencil_axis<Arch>(ax[1], load(y), reach, cells[1], dist2[1][0], dist2[1][1]);
    simd_detail::stencil_axis<Arch>(ax[2], load(z), reach, cells[2], dist2[2][0], dist2[2][1]);
    const B nx(static_cast<double>(ax[0].n)), ny(static_cast<double>(ax[1].n));
    std::size_t s = 0;
    for (int k = 0; k < ax[2].span; ++k)
      for (int j = 0; j < ax[1].span; ++j) {
        const B row = nx * (cells[1][j] + ny * cells[2][k]);  // integers: exact whatever the contraction
        for (int i = 0; i < ax[0].span; ++i, ++s) {
          (row + cells[0][i]).store_unaligned(cell + s * stride + l);
          B vol(0.0);  // summed over the images as the reference does, nearest first
          for (int kz = 0; kz < ax[2].images(); ++kz)
            for (int jy = 0; jy < ax[1].images(); ++jy) {
              const B d2_jk = dist2[1][jy][j] + dist2[2][kz][k];
              for (int ix = 0; ix < ax[0].images(); ++ix) {
                const B d2 = dist2[0][ix][i] + d2_jk;
                const auto reached = d2 < reach2;
                // an image beyond the nearest reaches a slot for few particles
                // (those within r_m + R − period/2 of the period's ends): skip
                // the lens where no lane's does (adding its 0s changes no bit)
                if ((ix | jy | kz) != 0 && !xsimd::any(reached)) continue;
                const B lens = sphere_intersection_volume<Arch>(rm, rb, xsimd::sqrt(d2));
                vol += xsimd::select(reached, lens, B(0.0));
              }
            }
          vol.store_unaligned(volume + s * stride + l);
        }
      }
  }
}

namespace simd_detail {

#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
// (transpose_8x8: kernels/contact_forces_simd.hpp)

// compact_lenses for stencils of at most 8 slots, 8 particles at a time: the
// slot rows of a batch are loaded whole (Σ_s a_s and 1/Σ as batch operations,
// in the reference's order), transposed to one vector per particle, and each
// particle's hits are packed by a register compress and one masked store per
// output (AVX-512's compress to memory is microcoded on Zen 4; the register
// form is not). Bitwise the reference's outputs: the same sums, the same
// division and product per weight, the same truncation of the cells.
template <class CentreCell>
std::size_t compact_lenses_avx512(const double* cell, const double* volume, std::size_t stride, std::size_t slots,
                                  std::size_t count, CentreCell&& centre_cell, std::int32_t* out_cell,
                                  double* out_volume, double* out_weight, std::int32_t* entries) {
  std::size_t e = 0;
  for (std::size_t l0 = 0; l0 < count; l0 += 8) {
    __m512d v[8], c[8];
    __m512d total = _mm512_setzero_pd();
    for (std::size_t s = 0; s < 8; ++s) {
      if (s < slots) {
        v[s] = _mm512_loadu_pd(volume + s * stride + l0);
        c[s] = _mm512_loadu_pd(cell + s * stride + l0);
        total = _mm512_add_pd(total, v[s]);
      } else {
        v[s] = c[s] = _mm512_setzero_pd();  // no slot: a miss
      }
    }
    alignas(64) double tot[8], inv[8];
    _mm512_store_pd(tot, total);
    _mm512_store_pd(inv, _mm512_div_pd(_mm512_set1_pd(1.0), total));  // (lanes with Σ = 0 are not read)
    transpose_8x8(v);
    transpose_8x8(c);
    const std::size_t lanes = std::min<std::size_t>(8, count - l0);
    for (std::size_t l = 0; l < lanes; ++l) {
      if (tot[l] > 0) {
        const __mmask8 hit = _mm512_cmp_pd_mask(v[l], _mm512_setzero_pd(), _CMP_GT_OQ);
        const unsigned n = static_cast<unsigned>(std::popcount(static_cast<unsigned>(hit)));
        const __mmask8 first = static_cast<__mmask8>((1u << n) - 1u);
        _mm512_mask_storeu_pd(out_volume + e, first, _mm512_maskz_compress_pd(hit, v[l]));
        _mm512_mask_storeu_pd(out_weight + e, first,
                              _mm512_maskz_compress_pd(hit, _mm512_mul_pd(v[l], _mm512_set1_pd(inv[l]))));
        _mm256_mask_storeu_epi32(out_cell + e, first,
                                 _mm256_maskz_compress_epi32(hit, _mm512_maskz_cvttpd_epi32(0xFF, c[l])));
        entries[l0 + l] = static_cast<std::int32_t>(n);
        e += n;
      } else {
        out_cell[e] = centre_cell(l0 + l);
        out_volume[e] = 0.0;
        out_weight[e] = 1.0;
        entries[l0 + l] = 1;
        ++e;
      }
    }
  }
  return e;
}
#endif

}  // namespace simd_detail

// compact_lenses over batches (the same contract and bitwise the same run),
// for the outputs of measuring_lenses_batch: it reads whole batches of every
// slot row, so `stride` must be a multiple of W and ≥ count with all W lanes
// of the last batch written (the kernel above stores them). AVX-512 with at
// most 8 slots (the paper grid has 6); otherwise the scalar reference (AVX2
// has no compress instruction).
template <class Arch, class CentreCell>
std::size_t compact_lenses_batch(const double* cell, const double* volume, std::size_t stride, std::size_t slots,
                                 std::size_t count, CentreCell&& centre_cell, std::int32_t* out_cell,
                                 double* out_volume, double* out_weight, std::int32_t* entries) {
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)
    if (slots <= 8) {
      assert(stride % 8 == 0 && stride >= count);  // whole batches of every slot row are read
      return simd_detail::compact_lenses_avx512(cell, volume, stride, slots, count, centre_cell, out_cell, out_volume,
                                                out_weight, entries);
    }
#endif
  return compact_lenses(cell, volume, stride, slots, count, centre_cell, out_cell, out_volume, out_weight, entries);
}

}  // namespace slugflow
