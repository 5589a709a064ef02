#pragma once
// The gas as particles see it, over xsimd batches (STYLE §8): the same
// contract as the scalar reference sample_gas (kernels/gas_sample.hpp), one
// particle per lane: the cell (floor, wrap or clamp per axis, as doubles), the
// minimum-image offset from its centre, and φ_c + ∇φ_c · Δr for u, v, w and ε
// from hardware gathers (4 values and 12 gradient components per lane).
//
// Why: the scalar loop (~17 ns per particle on the slug scene, perf: a third of
// the drag phase) is a chain of a floor, a wrap, an index and four dependent
// gather-and-dot steps per particle; here W particles share each instruction.
//
// Same expressions as the reference, so the cells are identical and the values
// bitwise equal. A lane whose cell is more than one period away on a periodic
// axis (a particle far outside the domain: never between neighbour builds)
// sends its batch to the reference.
//
// With AVX-512 and GasCellFields::rows (the cells' values packed as two rows
// of 8 doubles, pack_gas_row) the 12–16 gathers become 16 row loads and two
// 8 x 8 transpositions per batch: the same values, the same expressions, so
// the same bits (BM_GasSample: 35.7 vs 69.1 us per 11 000 sorted particles).
//
// Tail: the last count mod W lanes are loaded masked (idle lanes read 0; their
// cells are clamped into the lattice, so their gathers stay inside the arrays)
// and all W lanes are stored: the outputs must hold count rounded up to a
// multiple of W.
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "kernels/contact_forces_simd.hpp"  // xsimd, intrinsics; simd_detail: Batch, IndexBatch, gather, load_lanes, load_indices, lane_bits
#include "kernels/gas_sample.hpp"

namespace slugflow {

namespace simd_detail {

// W doubles holding exact integers, stored as int32.
template <class Arch>
inline void store_as_i32(std::int32_t* dst, const Batch<Arch>& v) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    // (the masked form: GCC 12 warns of _mm512_cvttpd_epi32's undefined pass-through when inlined)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), _mm512_maskz_cvttpd_epi32(0xFF, v));
    return;
  }
#endif
#if XSIMD_WITH_AVX
  if constexpr (std::is_base_of_v<xsimd::avx, Arch>) {
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst), _mm256_cvttpd_epi32(v));
    return;
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) double value[W];
  v.store_aligned(value);
  for (std::size_t l = 0; l < W; ++l) dst[l] = static_cast<std::int32_t>(value[l]);
}

// The cell along one axis as a double, and the lanes it could not wrap.
template <class Arch>
inline Batch<Arch> sample_cell(const LatticeAxis& ax, const Batch<Arch>& x, unsigned& stray) {
  using B = Batch<Arch>;
  const B c = xsimd::floor((x - B(ax.lo)) * B(ax.inv_h));
  const B n(static_cast<double>(ax.n)), zero(0.0);
  if (!ax.periodic) return xsimd::min(xsimd::max(c, zero), B(static_cast<double>(ax.n - 1)));
  const B wrapped = xsimd::select(c < zero, c + n, xsimd::select(c >= n, c - n, c));
  stray |= lane_bits<Arch>((wrapped < zero) | (wrapped >= n));
  // clamped as well: a no-op for the lanes that wrapped, and it keeps a stray
  // idle lane (of a tail) inside the arrays it gathers from
  return xsimd::min(xsimd::max(wrapped, zero), B(static_cast<double>(ax.n - 1)));
}

template <class Arch>
inline Batch<Arch> sample_offset(const LatticeAxis& ax, const Batch<Arch>& x, const Batch<Arch>& cell) {
  using B = Batch<Arch>;
  const B d = x - mul_add(cell + B(0.5), B(ax.h), B(ax.lo));
  if (!ax.periodic) return d;
  const B period(ax.period), half(0.5 * ax.period);
  return xsimd::select(d > half, d - period, xsimd::select(d < -half, d + period, d));
}

template <class Arch>
inline Batch<Arch> sample_along(const double* grad, const IndexBatch<Arch>& c3, const Vec3<Batch<Arch>>& dr) {
  const IndexBatch<Arch> one(1);
  return dot(Vec3<Batch<Arch>>{gather<Arch>(grad, c3), gather<Arch>(grad, c3 + one), gather<Arch>(grad, c3 + one + one)},
             dr);
}

}  // namespace simd_detail

// Whether sample_gas_batch<Arch> reads GasCellFields::rows (else it gathers
// from the separate arrays and the rows need not exist).
template <class Arch>
inline constexpr bool samples_gas_by_rows = simd_detail::has_transpose_8x8<Arch>;

// sample_gas for particles l < count: cell[l], eps[l] and the slip (sx, sy, sz)[l].
template <class Arch>
void sample_gas_batch(const GasCellFields& f, const double* x, const double* y, const double* z, const double* vx,
                      const double* vy, const double* vz, std::size_t count, std::int32_t* cell, double* eps,
                      double* sx, double* sy, double* sz) {
  using B = simd_detail::Batch<Arch>;
  using I = simd_detail::IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  const LatticeAxis* ax = f.axis;
  for (std::size_t l = 0; l < count; l += W) {
    const bool full = l + W <= count;
    const unsigned valid = full ? (1u << W) - 1u : (1u << (count - l)) - 1u;
    auto load = [&](const double* src) {
      return full ? B::load_unaligned(src + l) : simd_detail::load_lanes<Arch>(src + l, valid);
    };
    const B px = load(x), py = load(y), pz = load(z);
    unsigned stray = 0;
    const B ci = simd_detail::sample_cell<Arch>(ax[0], px, stray);
    const B cj = simd_detail::sample_cell<Arch>(ax[1], py, stray);
    const B ck = simd_detail::sample_cell<Arch>(ax[2], pz, stray);
    if (stray & valid) {  // the reference wraps them by a modulo
      for (std::size_t m = l; m < l + W && m < count; ++m) {
        const GasSample s = sample_gas(f, {x[m], y[m], z[m]}, {vx[m], vy[m], vz[m]});
        cell[m] = s.cell, eps[m] = s.eps, sx[m] = s.slip.x, sy[m] = s.slip.y, sz[m] = s.slip.z;
      }
      continue;
    }
    // c = i + n_x (j + n_y k): integers, exact in doubles whatever the contraction
    simd_detail::store_as_i32<Arch>(cell + l,
                                    ci + B(static_cast<double>(ax[0].n)) * (cj + B(static_cast<double>(ax[1].n)) * ck));
    const I c = simd_detail::load_indices<Arch>(cell + l);
    const I c3 = c + c + c;
    const Vec3<B> dr{simd_detail::sample_offset<Arch>(ax[0], px, ci), simd_detail::sample_offset<Arch>(ax[1], py, cj),
                     simd_detail::sample_offset<Arch>(ax[2], pz, ck)};
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
    if constexpr (samples_gas_by_rows<Arch>)
      if (f.rows) {  // 16 row loads and two transpositions for the 12–16 gathers below
        __m512d a[8], b[8];
        for (std::size_t q = 0; q < W; ++q) {
          const double* row = f.rows + 16 * static_cast<std::size_t>(cell[l + q]);
          a[q] = _mm512_load_pd(row);
          b[q] = _mm512_load_pd(row + 8);
        }
        simd_detail::transpose_8x8(a);  // u, ∇u, w, ∇w
        simd_detail::transpose_8x8(b);  // ε, ∇ε, v, ∇v
        const B ux = B(a[0]) + dot(Vec3<B>{a[1], a[2], a[3]}, dr);
        const B uz = B(a[4]) + dot(Vec3<B>{a[5], a[6], a[7]}, dr);
        const B e = B(b[0]) + dot(Vec3<B>{b[1], b[2], b[3]}, dr);
        const B uy = f.v ? B(b[4]) + dot(Vec3<B>{b[5], b[6], b[7]}, dr) : B(0.0);
        xsimd::min(xsimd::max(e, B(f.eps_min)), B(1.0)).store_unaligned(eps + l);
        (ux - load(vx)).store_unaligned(sx + l);
        (uy - load(vy)).store_unaligned(sy + l);
        (uz - load(vz)).store_unaligned(sz + l);
        continue;
      }
#endif
    using simd_detail::gather;
    using simd_detail::sample_along;
    const B ux = gather<Arch>(f.u, c) + sample_along<Arch>(f.grad_u, c3, dr);
    const B uy = f.v ? gather<Arch>(f.v, c) + sample_along<Arch>(f.grad_v, c3, dr) : B(0.0);
    const B uz = gather<Arch>(f.w, c) + sample_along<Arch>(f.grad_w, c3, dr);
    const B e = gather<Arch>(f.eps, c) + sample_along<Arch>(f.grad_eps, c3, dr);
    xsimd::min(xsimd::max(e, B(f.eps_min)), B(1.0)).store_unaligned(eps + l);
    (ux - load(vx)).store_unaligned(sx + l);
    (uy - load(vy)).store_unaligned(sy + l);
    (uz - load(vz)).store_unaligned(sz + l);
  }
}

}  // namespace slugflow
