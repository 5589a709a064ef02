#pragma once
// The particle–wall contact kernel over xsimd batches of particles (STYLE §8):
// the same contract as the scalar reference wall_contact_forces<Tangential,
// Rolling> (kernels/contact_forces.hpp), so the engine can swap one for the
// other. It adds to f and τ of particles [begin, end), keeps each particle's
// tangential history at each wall (zeroing it when apart), and writes
// diag.contacts, diag.max_overlap and, when asked for, diag.force_x. The laws are
// those of kernels/contact_laws.hpp instantiated for T = xsimd::batch<double,
// Arch>: one lane per particle, the wall a sphere of infinite radius at rest.
//
// Strategy: W consecutive particles per batch, contiguous loads, no compaction.
// A wall contact belongs to one particle, so (unlike the pair kernel) there are
// no partners to gather: per batch and wall one load of the coordinate and the
// test; a batch with no touching lane only clears the histories that are still
// live and moves on; a batch with one evaluates the laws on all W lanes and
// blends the touching ones in (select). Why not compact the touching particles
// as the pair kernel does: the settled pile has 0.10 wall contacts per
// particle, clustered in the Morton order (the cells of the bottom layer), so
// 70 % of the batches of 8 are idle and the others run 35 % full (measured,
// bench/bench_kernels_simd.cpp, 11 000 particles); compaction would fill
// the lanes but trade the contiguous loads for ~12 gathers and ~9 scatters per
// contact. Estimated gain ≤ 1.2× on the whole kernel: not tried (PERFORMANCE.md).
//
// Rounding: the same expressions in the same order as the scalar loop; the
// two differ only where GCC contracts a·b + c differently inside the laws
// (~1e-16 relative). The sums start at 0 and add each wall in wall order, as
// the scalar loop does, and every lane is a pure function of its particle, so
// the result is bitwise identical for any split of the range.
#include <cstddef>
#include <cstdint>

#include "kernels/contact_forces.hpp"
#include "kernels/contact_forces_simd.hpp"  // simd_detail::LaneRange
#include "kernels/contact_laws.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

namespace simd_detail {
// dst[l] = int32(v[l]) for the lanes in `lanes` (small non-negative integers: exact).
template <class Arch>
inline void store_counts(std::int32_t* dst, unsigned lanes, const Batch<Arch>& v) {
#if XSIMD_WITH_AVX512F && defined(__AVX512VL__)
  if constexpr (std::is_base_of_v<xsimd::avx512f, Arch>) {
    _mm256_mask_storeu_epi32(dst, static_cast<__mmask8>(lanes), _mm512_maskz_cvttpd_epi32(0xFF, v));
    return;
  }
#endif
#if XSIMD_WITH_AVX2
  if constexpr (std::is_base_of_v<xsimd::avx2, Arch>) {
    _mm_maskstore_epi32(reinterpret_cast<int*>(dst), lane_mask_4x32(lanes), _mm256_cvttpd_epi32(v));
    return;
  }
#endif
  constexpr std::size_t W = Batch<Arch>::size;
  alignas(64) double lane[W];
  v.store_aligned(lane);
  for (std::size_t l = 0; l < W; ++l)
    if ((lanes >> l) & 1u) dst[l] = static_cast<std::int32_t>(lane[l]);
}
}  // namespace simd_detail

// Per batch and wall, idle: 5 loads (coordinate, 3 history; the radius is
// shared by the walls), 3 flops, masked stores of zeros only where a history
// was live. Touching: + 11 loads (v, ω, m, 1/I, 3 history), ~150 flops of which
// ~7 sqrt and ~8 divisions (the laws of the pair kernel with R* = R_i: no |d|,
// no R* or m_ij division), 3 masked stores (history). Per batch at the end: 3
// stores (diagnostics), and 6 load-add-stores (f, τ) if a lane touched a wall.
// Settled pile: ~0.10 wall contacts per particle, ~20 B/particle read and
// ~20 B written when idle: the kernel runs at the speed of the stream.
// flatten: the laws are inlined here. Otherwise GCC 12, seeing contact_on_i
// called from this kernel and the pair kernel, keeps one out-of-line copy of it,
// outside the pragma that silences the false -Wuninitialized of GCC's
// _mm512_sqrt_pd (its _mm512_undefined_pd(); see kernels/contact_forces_simd.hpp).
template <class Arch, class Tangential, class Rolling>
[[gnu::flatten]] void wall_contact_forces_simd(ParticleView p, const Wall* walls, std::size_t wall_count, double* const* history,
                              const ContactParams& cp, std::size_t begin, std::size_t end,
                              ContactDiagnosticsView diag) {
  using B = simd_detail::Batch<Arch>;
  constexpr std::size_t W = B::size;
  const double* pos[3] = {p.x, p.y, p.z};
  const B zero(0.0);
  for (std::size_t i = begin; i < end; i += W) {
    const simd_detail::LaneRange<Arch> r = simd_detail::lanes_at<Arch>(i, end);
    const B ri = r.load(p.radius);
    Vec3<B> force{zero, zero, zero}, torque{zero, zero, zero};
    B touching = zero, max_overlap = zero;
    // i's kinematics, loaded at the first wall a lane of the batch touches
    bool loaded = false;
    Vec3<B> v{zero, zero, zero}, w{zero, zero, zero};
    B mass = zero, inv_inertia_sum = zero;
    for (std::size_t k = 0; k < wall_count; ++k) {
      const Wall& wall = walls[k];
      const B gap = (r.load(pos[wall.axis]) - wall.position) * wall.normal;  // centre to plane
      const B overlap = ri - gap;
      const auto touch = overlap > 0.0;
      const unsigned bits = simd_detail::lane_bits<Arch>(touch) & r.valid;
      double* hx = history[3 * k];
      double* hy = history[3 * k + 1];
      double* hz = history[3 * k + 2];
      if constexpr (Tangential::uses_history) {  // apart: the contact, and its history, end
        // Stored only where a history is not zero yet (a contact that just
        // ended): three loads instead of three stores for the many particles
        // that have been apart for a while, whose lines then stay clean.
        const unsigned apart = r.valid & ~bits;
        if (apart != 0) {
          const unsigned live = simd_detail::lane_bits<Arch>((r.load(hx) != 0.0) | (r.load(hy) != 0.0) |
                                                             (r.load(hz) != 0.0)) & apart;
          if (live != 0) {
            simd_detail::zero_lanes<Arch>(hx + i, live);
            simd_detail::zero_lanes<Arch>(hy + i, live);
            simd_detail::zero_lanes<Arch>(hz + i, live);
          }
        }
      }
      if (bits == 0) continue;
      if (!loaded) {
        v = {r.load(p.vx), r.load(p.vy), r.load(p.vz)};
        w = {r.load(p.wx), r.load(p.wy), r.load(p.wz)};
        mass = r.load(p.mass);
        if constexpr (Rolling::needs_spin) {  // only the rolling cap reads 1/I
          const B inv_inertia = r.load(p.inv_inertia);
          inv_inertia_sum = xsimd::select(inv_inertia > 0.0, inv_inertia, B(1.0));
        }
        loaded = true;
      }
      ContactGeometryT<B> g;
      g.n = {zero, zero, zero};
      (wall.axis == 0 ? g.n.x : wall.axis == 1 ? g.n.y : g.n.z) = B(-wall.normal);
      g.overlap = overlap;
      g.r_eff = ri;
      g.m_eff = mass;
      g.arm_i = ri - overlap;  // the contact point lies on the plane
      g.arm_j = zero;
      g.diameter_i = 2.0 * ri;
      g.diameter_j = B(0.0);
      g.inv_inertia_sum = inv_inertia_sum;
      const ContactKinematicsT<B> kin{v, {zero, zero, zero}, w, {zero, zero, zero}};
      Vec3<B> h{zero, zero, zero};
      if constexpr (Tangential::uses_history) h = {r.load(hx), r.load(hy), r.load(hz)};
      const ContactResultT<B> res = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
      if constexpr (Tangential::uses_history) {
        simd_detail::store_lanes<Arch>(hx + i, bits, h.x);
        simd_detail::store_lanes<Arch>(hy + i, bits, h.y);
        simd_detail::store_lanes<Arch>(hz + i, bits, h.z);
      }
      force = select(touch, force + res.force_on_i, force);
      torque = select(touch, torque + res.torque_on_i, torque);
      touching = xsimd::select(touch, touching + 1.0, touching);
      max_overlap = xsimd::select(touch & (overlap > max_overlap), overlap, max_overlap);
    }
    // A batch without any wall contact adds zeros: f and τ are left as they
    // are, which saves 6 loads and 6 stores per particle for most of a pile.
    // (f + 0 is f, except that the scalar loop turns a −0 into +0; no force sum
    // of the engine is −0, they start from +0.)
    if (loaded) {
      r.store(p.fx, r.load(p.fx) + force.x);
      r.store(p.fy, r.load(p.fy) + force.y);
      r.store(p.fz, r.load(p.fz) + force.z);
      r.store(p.tx, r.load(p.tx) + torque.x);
      r.store(p.ty, r.load(p.ty) + torque.y);
      r.store(p.tz, r.load(p.tz) + torque.z);
    }
    if (diag.force_x) r.store(diag.force_x, force.x);
    r.store(diag.max_overlap, max_overlap);
    simd_detail::store_counts<Arch>(diag.contacts + i, r.valid, touching);
  }
}

}  // namespace slugflow
