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

#include <cassert>
#include <cstddef>

#include "kernels/contact_forces_simd.hpp"  // simd_detail::load_lanes; FusedMultiplyAdd for batches
#include "kernels/measuring_stencil.hpp"
#include "kernels/sphere_lens_simd.hpp"

namespace slugflow {

namespace simd_detail {

template <class Arch>
inline void stencil_axis(const StencilAxis& ax, const Batch<Arch>& x, const Batch<Arch>& reach, Batch<Arch>* cell,
                         Batch<Arch>* dist2) {
  using B = Batch<Arch>;
  if (ax.whole) {
    const B period(ax.period), half(0.5 * ax.period);
    for (int c = 0; c < ax.n; ++c) {
      B d = B(ax.centre(c)) - x;
      d = xsimd::select(d > half, d - period, xsimd::select(d < -half, d + period, d));
      cell[c] = B(static_cast<double>(c));
      dist2[c] = d * d;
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
    B cells[3][kMaxReachSpan], dist2[3][kMaxReachSpan];
    simd_detail::stencil_axis<Arch>(ax[0], load(x), reach, cells[0], dist2[0]);
    simd_detail::stencil_axis<Arch>(ax[1], load(y), reach, cells[1], dist2[1]);
    simd_detail::stencil_axis<Arch>(ax[2], load(z), reach, cells[2], dist2[2]);
    const B nx(static_cast<double>(ax[0].n)), ny(static_cast<double>(ax[1].n));
    std::size_t s = 0;
    for (int k = 0; k < ax[2].span; ++k)
      for (int j = 0; j < ax[1].span; ++j) {
        const B row = nx * (cells[1][j] + ny * cells[2][k]);  // integers: exact whatever the contraction
        const B d2_jk = dist2[1][j] + dist2[2][k];
        for (int i = 0; i < ax[0].span; ++i, ++s) {
          const B d2 = dist2[0][i] + d2_jk;
          (row + cells[0][i]).store_unaligned(cell + s * stride + l);
          const B lens = sphere_intersection_volume<Arch>(rm, rb, xsimd::sqrt(d2));
          xsimd::select(d2 < reach2, lens, B(0.0)).store_unaligned(volume + s * stride + l);
        }
      }
  }
}

}  // namespace slugflow
