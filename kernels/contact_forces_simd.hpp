#pragma once
// The particle–particle contact kernel over xsimd batches (STYLE §8): the same
// contract as the scalar reference pair_contact_forces<Tangential, Rolling>
// (kernels/contact_forces.hpp), so the engine can swap one for the other.
// It overwrites f and τ of particles [begin, end), updates the history of their
// list entries (zeroing those that are apart) and writes diag.contacts and
// diag.max_overlap. The laws are the ones of kernels/contact_laws.hpp,
// instantiated for T = xsimd::batch<double, Arch>: one lane per contact.
//
// Strategy: compact, then evaluate (measured in bench/bench_kernels.cpp).
// In a settled pile a particle lists ~15 partners of which ~4.6 touch, so
// evaluating the laws over i's entries W at a time (2 AVX-512 batches of which
// ~30 % of the lanes carry a contact) wastes most of the expensive lanes.
// Instead, per block of the range:
//   1. distance pass, over each particle's contiguous list entries W at a time:
//      gather x, y, z, R of the partners, minimum image, test; zero the history
//      of the entries that are apart (contiguous, masked by select); append the
//      touching entries (entry k, partner j, d, |d|², R_j) and i's own fields to
//      a small buffer (~40 kB, L1/L2 resident);
//   2. law pass, when the buffer is full and at the end: the laws over the
//      buffer W contacts at a time, every lane a contact (only the last batch
//      has a masked tail: its idle lanes repeat the last contact, whose values
//      they recompute bit for bit, so the history scatter writes each entry
//      once with one value);
//   3. reduction: each particle sums its contacts in list order, starting from
//      0, exactly as the scalar loop does, so the result depends neither on
//      the lane a contact lands in nor on how [begin, end) is split.
//
// Determinism: every lane computes a pure function of its own contact, and the
// per-particle sums run in list order, so the result is bitwise identical for
// any split of the range (any thread count). It differs from the scalar
// reference only by rounding (FMA contraction and the order the compiler picks
// inside an expression), ~1e-16 relative.
#include <xsimd/xsimd.hpp>

#include <bit>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "kernels/box.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/contact_laws.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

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

// W consecutive int32 list entries widened to the int64 lanes a double gather takes.
template <class Arch>
inline IndexBatch<Arch> load_indices(const std::int32_t* src) {
#if XSIMD_WITH_AVX512F
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>)
    return _mm512_cvtepi32_epi64(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(src)));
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

// The last m < W entries of a particle: the idle lanes repeat entry 0 (a valid
// index), so nothing past the list is read.
template <class Arch>
inline IndexBatch<Arch> load_indices_tail(const std::int32_t* src, std::size_t m) {
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) std::int64_t wide[W];
  for (std::size_t l = 0; l < W; ++l) wide[l] = src[l < m ? l : 0];
  return IndexBatch<Arch>::load_aligned(wide);
}

// Box::min_image on a batch: the same two compares, lane by lane.
template <class Arch>
inline Batch<Arch> min_image(const Box& box, Batch<Arch> d, int axis) {
  if (!box.periodic[axis]) return d;
  const double half = 0.5 * box.len[axis];
  return xsimd::select(d > half, d - box.len[axis], xsimd::select(d < -half, d + box.len[axis], d));
}

// The touching contacts waiting for the law pass, struct of arrays. `capacity`
// contacts (a multiple of W) plus W slots for the padded tail and for the
// W-wide broadcast stores of i's fields.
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
  alignas(64) double dx[slots], dy[slots], dz[slots], dist2[slots], r_j[slots];
  // i's own fields, stored once per batch of i's entries
  alignas(64) double r_i[slots], vx_i[slots], vy_i[slots], vz_i[slots], wx_i[slots], wy_i[slots], wz_i[slots];
  alignas(64) double inv_mass_i[slots], mass_i[slots], inv_inertia_i[slots];
  // results of the law pass
  alignas(64) double fx[slots], fy[slots], fz[slots], tx[slots], ty[slots], tz[slots], overlap[slots];
};

// Law pass and reduction over the buffered contacts, then empties the buffer.
template <class Arch, class Tangential, class Rolling>
void evaluate_touching(ParticleView p, NeighborView nl, const ContactParams& cp, ContactDiagnosticsView diag,
                       TouchingContacts<Batch<Arch>::size>& c) {
  using B = Batch<Arch>;
  using I = IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  const std::size_t count = c.count;
  if (count == 0) return;
  // Pad the last batch with copies of the last contact (see the header comment).
  for (std::size_t s = count; s % W != 0; ++s) {
    const std::size_t l = count - 1;
    c.entry[s] = c.entry[l];
    c.partner[s] = c.partner[l];
    c.owner[s] = c.owner[l];
    c.dx[s] = c.dx[l], c.dy[s] = c.dy[l], c.dz[s] = c.dz[l], c.dist2[s] = c.dist2[l], c.r_j[s] = c.r_j[l];
    c.r_i[s] = c.r_i[l], c.vx_i[s] = c.vx_i[l], c.vy_i[s] = c.vy_i[l], c.vz_i[s] = c.vz_i[l];
    c.wx_i[s] = c.wx_i[l], c.wy_i[s] = c.wy_i[l], c.wz_i[s] = c.wz_i[l];
    c.inv_mass_i[s] = c.inv_mass_i[l], c.mass_i[s] = c.mass_i[l];
    if constexpr (Rolling::needs_spin) c.inv_inertia_i[s] = c.inv_inertia_i[l];  // else never written
  }

  // Per contact (all lanes busy): loads 5 doubles + 3 indices from the buffer
  // and 10 of i's broadcast fields (streamed, L1), gathers 8 doubles of j (9 with
  // rolling) and 3 of history, scatters 3 and stores 7 results: ~300 B, ~30
  // gathered cache lines per batch of W. Arithmetic ~170 flops, of which 7
  // sqrt and 8 divisions (Mindlin + rolling), the divider being the limit.
  for (std::size_t s = 0; s < count; s += W) {
    const I j = I::load_aligned(c.partner + s);
    const Vec3<B> d{B::load_aligned(c.dx + s), B::load_aligned(c.dy + s), B::load_aligned(c.dz + s)};
    const B r_i = B::load_aligned(c.r_i + s);
    const B r_j = B::load_aligned(c.r_j + s);
    // Geometry: the same expressions, in the same order, as the scalar loop.
    const B rsum = r_i + r_j;
    const B dist = xsimd::sqrt(B::load_aligned(c.dist2 + s));
    const B overlap = rsum - dist;
    ContactGeometryT<B> g;
    g.n = (1.0 / dist) * d;
    g.overlap = overlap;
    g.r_eff = r_i * r_j / rsum;
    const B inv_mass_sum = B::load_aligned(c.inv_mass_i + s) + B::gather(p.inv_mass, j);
    g.m_eff = 1.0 / xsimd::select(inv_mass_sum > 0.0, inv_mass_sum, 1.0 / B::load_aligned(c.mass_i + s));
    g.arm_i = r_i - 0.5 * overlap;
    g.arm_j = r_j - 0.5 * overlap;
    if constexpr (Rolling::needs_spin) {  // only the rolling law reads d_i and the inertias
      g.diameter_i = 2.0 * r_i;
      g.inv_inertia_sum = B::load_aligned(c.inv_inertia_i + s) + B::gather(p.inv_inertia, j);
    } else {
      g.diameter_i = g.inv_inertia_sum = B(0.0);
    }
    const ContactKinematicsT<B> kin{
        {B::load_aligned(c.vx_i + s), B::load_aligned(c.vy_i + s), B::load_aligned(c.vz_i + s)},
        {B::gather(p.vx, j), B::gather(p.vy, j), B::gather(p.vz, j)},
        {B::load_aligned(c.wx_i + s), B::load_aligned(c.wy_i + s), B::load_aligned(c.wz_i + s)},
        {B::gather(p.wx, j), B::gather(p.wy, j), B::gather(p.wz, j)}};
    Vec3<B> h{B(0.0), B(0.0), B(0.0)};
    I k;
    if constexpr (Tangential::uses_history) {
      k = I::load_aligned(c.entry + s);
      h = {B::gather(nl.hist_x, k), B::gather(nl.hist_y, k), B::gather(nl.hist_z, k)};
    }
    const ContactResultT<B> r = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
    if constexpr (Tangential::uses_history) {
      h.x.scatter(nl.hist_x, k);
      h.y.scatter(nl.hist_y, k);
      h.z.scatter(nl.hist_z, k);
    }
    r.force_on_i.x.store_aligned(c.fx + s);
    r.force_on_i.y.store_aligned(c.fy + s);
    r.force_on_i.z.store_aligned(c.fz + s);
    r.torque_on_i.x.store_aligned(c.tx + s);
    r.torque_on_i.y.store_aligned(c.ty + s);
    r.torque_on_i.z.store_aligned(c.tz + s);
    overlap.store_aligned(c.overlap + s);
  }

  // Reduction in list order. f and τ of the owner were zeroed when its distance
  // pass began, and its contacts may span several buffers: continue its sums.
  for (std::size_t s = 0; s < count;) {
    const std::int64_t i = c.owner[s];
    Vec3d force{p.fx[i], p.fy[i], p.fz[i]}, torque{p.tx[i], p.ty[i], p.tz[i]};
    double max_overlap = diag.max_overlap[i];
    for (; s < count && c.owner[s] == i; ++s) {
      force += Vec3d{c.fx[s], c.fy[s], c.fz[s]};
      torque += Vec3d{c.tx[s], c.ty[s], c.tz[s]};
      max_overlap = c.overlap[s] > max_overlap ? c.overlap[s] : max_overlap;
    }
    p.fx[i] = force.x, p.fy[i] = force.y, p.fz[i] = force.z;
    p.tx[i] = torque.x, p.ty[i] = torque.y, p.tz[i] = torque.z;
    diag.max_overlap[i] = max_overlap;
  }
  c.count = 0;
}

}  // namespace simd_detail

template <class Arch, class Tangential, class Rolling>
void pair_contact_forces_simd(ParticleView p, NeighborView nl, const Box& box, const ContactParams& cp,
                              std::size_t begin, std::size_t end, ContactDiagnosticsView diag) {
  using B = simd_detail::Batch<Arch>;
  using I = simd_detail::IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  simd_detail::TouchingContacts<W> c;
  alignas(64) double lane_index[W];
  for (std::size_t l = 0; l < W; ++l) lane_index[l] = static_cast<double>(l);
  const B lanes = B::load_aligned(lane_index);
  alignas(64) std::int64_t j_of[W];
  alignas(64) double dx_of[W], dy_of[W], dz_of[W], dist2_of[W], rj_of[W];

  // Distance pass, per listed pair: 1 index load, 4 gathers (x, y, z, R_j),
  // ~12 flops, and with history 3 loads + 3 stores of the entry (48 B); per
  // touching pair ~8 scalar copies into the buffer.
  for (std::size_t i = begin; i != end; ++i) {
    p.fx[i] = p.fy[i] = p.fz[i] = 0.0;
    p.tx[i] = p.ty[i] = p.tz[i] = 0.0;
    diag.max_overlap[i] = 0.0;
    const B xi(p.x[i]), yi(p.y[i]), zi(p.z[i]), ri(p.radius[i]);
    std::int32_t touching = 0;
    const std::size_t k_end = static_cast<std::size_t>(nl.offsets[i + 1]);
    for (std::size_t k0 = static_cast<std::size_t>(nl.offsets[i]); k0 < k_end; k0 += W) {
      if (c.count + W > c.capacity) simd_detail::evaluate_touching<Arch, Tangential, Rolling>(p, nl, cp, diag, c);
      const std::size_t m = k_end - k0;  // entries left
      const bool full = m >= W;
      const I j = full ? simd_detail::load_indices<Arch>(nl.neighbor + k0)
                       : simd_detail::load_indices_tail<Arch>(nl.neighbor + k0, m);
      const Vec3<B> d{simd_detail::min_image<Arch>(box, B::gather(p.x, j) - xi, 0),
                      simd_detail::min_image<Arch>(box, B::gather(p.y, j) - yi, 1),
                      simd_detail::min_image<Arch>(box, B::gather(p.z, j) - zi, 2)};
      const B rj = B::gather(p.radius, j);
      const B rsum = ri + rj;
      const B dist2 = norm2(d);
      auto touch = dist2 < rsum * rsum;  // else apart: the contact, and its history, end
      if (!full) touch = touch & (lanes < static_cast<double>(m));
      unsigned bits = simd_detail::lane_bits<Arch>(touch);
      if constexpr (Tangential::uses_history) {
        if (full) {
          const B zero(0.0);
          xsimd::select(touch, B::load_unaligned(nl.hist_x + k0), zero).store_unaligned(nl.hist_x + k0);
          xsimd::select(touch, B::load_unaligned(nl.hist_y + k0), zero).store_unaligned(nl.hist_y + k0);
          xsimd::select(touch, B::load_unaligned(nl.hist_z + k0), zero).store_unaligned(nl.hist_z + k0);
        } else {
          for (std::size_t l = 0; l < m; ++l)
            if (!((bits >> l) & 1u)) nl.hist_x[k0 + l] = nl.hist_y[k0 + l] = nl.hist_z[k0 + l] = 0.0;
        }
      }
      if (bits == 0) continue;
      // i's fields for the contacts appended now: W-wide broadcasts at the slot
      // the first lands in (the buffer has W slots of slack for this).
      const std::size_t at = c.count;
      ri.store_unaligned(c.r_i + at);
      B(p.vx[i]).store_unaligned(c.vx_i + at);
      B(p.vy[i]).store_unaligned(c.vy_i + at);
      B(p.vz[i]).store_unaligned(c.vz_i + at);
      B(p.wx[i]).store_unaligned(c.wx_i + at);
      B(p.wy[i]).store_unaligned(c.wy_i + at);
      B(p.wz[i]).store_unaligned(c.wz_i + at);
      B(p.inv_mass[i]).store_unaligned(c.inv_mass_i + at);
      B(p.mass[i]).store_unaligned(c.mass_i + at);
      if constexpr (Rolling::needs_spin) B(p.inv_inertia[i]).store_unaligned(c.inv_inertia_i + at);
      j.store_aligned(j_of);
      d.x.store_aligned(dx_of);
      d.y.store_aligned(dy_of);
      d.z.store_aligned(dz_of);
      dist2.store_aligned(dist2_of);
      rj.store_aligned(rj_of);
      touching += std::popcount(bits);
      for (; bits != 0; bits &= bits - 1) {  // append the touching lanes in list order
        const unsigned l = static_cast<unsigned>(std::countr_zero(bits));
        const std::size_t s = c.count++;
        c.entry[s] = static_cast<std::int64_t>(k0 + l);
        c.partner[s] = j_of[l];
        c.owner[s] = static_cast<std::int64_t>(i);
        c.dx[s] = dx_of[l], c.dy[s] = dy_of[l], c.dz[s] = dz_of[l];
        c.dist2[s] = dist2_of[l], c.r_j[s] = rj_of[l];
      }
    }
    diag.contacts[i] = touching;
  }
  simd_detail::evaluate_touching<Arch, Tangential, Rolling>(p, nl, cp, diag, c);
}

}  // namespace slugflow
