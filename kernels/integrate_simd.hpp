#pragma once
// Velocity Verlet over xsimd batches of particles (STYLE §8): the same contract,
// policies and expressions as the scalar reference half_kick / drift
// (kernels/integrate.hpp), W particles per batch, the last batch of a range
// masked (masked loads read nothing past `end`, masked stores write nothing
// past it). Tested lane by lane in tests/test_kernels_simd.cpp.
//
// Per particle the half kick streams 15 doubles in (f, τ, v, ω, m, 1/m, 1/I;
// +3 with the fluid force) and 6 out, ~12 flops; the drift 9 in, 3 out, ~12
// flops and 6 min/max (the box) or a max. Both are memory-streaming loops: for the pile (11 000
// particles, ~2.3 MB of fields) they run from L2/L3, for 100 000 from DRAM.
//
// Why an explicit version at all: GCC 12 -O3 does not vectorise either scalar
// loop. half_kick touches 15–18 distinct pointers, more runtime alias checks
// than GCC versions a loop for (--param vect-max-version-for-alias-checks=10,
// "number of versioning for alias run-time tests exceeds 10"), and drift's
// `d2 > max ? d2 : max` reduction is refused ("unsupported use in stmt"): both
// compile to scalar vmulsd/vfmadd…sd code (-fopt-info-vec-missed, GCC 12.2,
// -O3 -march=native). Measured ratios: PERFORMANCE.md.
//
// Rounding: the expressions are the scalar ones, in the same order; GCC
// contracts a·b + c into an FMA in the same places for double and for a batch
// (except |x − x_build|², spelled out below), so the results are bitwise equal
// to the scalar reference (tested bitwise).
// GCC 12's AVX-512 intrinsics start from _mm512_undefined_*() (see
// kernels/contact_forces_simd.hpp).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cstddef>
#include <type_traits>

#include "kernels/contact_forces_simd.hpp"  // simd_detail: Batch, LaneRange; FusedMultiplyAdd for batches
#include "kernels/integrate.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

namespace simd_detail {

}  // namespace simd_detail

// v ← v + ½Δt (f/m + g [+ f_pf/m]), ω ← ω + ½Δt τ/I for particles [begin, end).
template <class Arch, class G, class F = NoFluidForce>
void half_kick_simd(ParticleView p, double half_dt, const G& g, std::size_t begin, std::size_t end,
                    const F& fluid = {}) {
  using B = simd_detail::Batch<Arch>;
  constexpr std::size_t W = B::size;
  for (std::size_t i = begin; i < end; i += W) {
    const simd_detail::LaneRange<Arch> r = simd_detail::lanes_at<Arch>(i, end);
    const B s = half_dt * r.load(p.inv_mass);
    B ax = r.load(p.fx), ay = r.load(p.fy), az = r.load(p.fz);
    if constexpr (std::is_same_v<G, Gravity>) {
      const B m = r.load(p.mass);
      ax += m * g.gx;
      ay += m * g.gy;
      az += m * g.gz;
    }
    if constexpr (std::is_same_v<F, FluidForce>) {
      ax += r.load(fluid.fx);
      ay += r.load(fluid.fy);
      az += r.load(fluid.fz);
    }
    r.store(p.vx, r.load(p.vx) + s * ax);
    r.store(p.vy, r.load(p.vy) + s * ay);
    r.store(p.vz, r.load(p.vz) + s * az);
    const B q = half_dt * r.load(p.inv_inertia);
    r.store(p.wx, r.load(p.wx) + q * r.load(p.tx));
    r.store(p.wy, r.load(p.wy) + q * r.load(p.ty));
    r.store(p.wz, r.load(p.wz) + q * r.load(p.tz));
  }
}

namespace simd_detail {
// |a − b|² over a batch. GCC contracts the scalar dx·dx + dy·dy + dz·dz as
// fma(dz, dz, fma(dx, dx, dy·dy)) but the batch expression otherwise: spelled
// out, so both round alike.
template <class B>
inline B squared_distance(const B& x, const B& y, const B& z, const B& rx, const B& ry, const B& rz) {
  const B dx = x - rx, dy = y - ry, dz = z - rz;
#ifdef FP_FAST_FMA
  return FusedMultiplyAdd<B>::apply(dz, dz, FusedMultiplyAdd<B>::apply(dx, dx, dy * dy));
#else
  return dx * dx + dy * dy + dz * dz;
#endif
}
// The largest and the smallest lane (exact: the lane order does not matter).
template <class B>
inline double max_lane(const B& v) {
  alignas(64) double lane[B::size];
  v.store_aligned(lane);
  double m = lane[0];
  for (std::size_t l = 1; l < B::size; ++l) m = lane[l] > m ? lane[l] : m;
  return m;
}
template <class B>
inline double min_lane(const B& v) {
  alignas(64) double lane[B::size];
  v.store_aligned(lane);
  double m = lane[0];
  for (std::size_t l = 1; l < B::size; ++l) m = lane[l] < m ? lane[l] : m;
  return m;
}

// DisplacementBox over batches: per lane, then across the lanes, what test T
// reads. The accumulators start at 0 and a tail's idle lanes load 0
// (Δ = 0), so neither changes the result (the box holds the origin anyway).
// xsimd::min(a, b) and max are vminpd / vmaxpd, a < b ? a : b and a > b ? a : b
// (b for a NaN), the scalar reference's expressions: one instruction each
// where a select is two.
template <class B, RebuildTest T>
struct DisplacementLanes {
  B lo[3] = {B(0.0), B(0.0), B(0.0)}, hi[3] = {B(0.0), B(0.0), B(0.0)}, max_norm2 = B(0.0);
  void include(const B& x, const B& y, const B& z, const B& rx, const B& ry, const B& rz) {
    if constexpr (T == RebuildTest::spread) {
      const B d[3] = {x - rx, y - ry, z - rz};
      for (int a = 0; a < 3; ++a) lo[a] = xsimd::min(d[a], lo[a]), hi[a] = xsimd::max(d[a], hi[a]);
    } else {
      max_norm2 = xsimd::max(squared_distance(x, y, z, rx, ry, rz), max_norm2);
    }
  }
  DisplacementBox reduce() const {
    DisplacementBox box;
    if constexpr (T == RebuildTest::spread) {
      for (int a = 0; a < 3; ++a) box.lo[a] = min_lane(lo[a]), box.hi[a] = max_lane(hi[a]);
    } else {
      box.max_norm2 = max_lane(max_norm2);
    }
    return box;
  }
};

// The drift, measuring from the near list's build too when Near.
template <class Arch, RebuildTest T, bool Near>
Displacements drift_batches(ParticleView p, const DriftReference& ref, double dt, std::size_t begin, std::size_t end) {
  using B = Batch<Arch>;
  constexpr std::size_t W = B::size;
  DisplacementLanes<B, T> since_build, since_near;
  for (std::size_t i = begin; i < end; i += W) {
    const LaneRange<Arch> r = lanes_at<Arch>(i, end);
    const B x = r.load(p.x) + dt * r.load(p.vx);
    const B y = r.load(p.y) + dt * r.load(p.vy);
    const B z = r.load(p.z) + dt * r.load(p.vz);
    r.store(p.x, x);
    r.store(p.y, y);
    r.store(p.z, z);
    since_build.include(x, y, z, r.load(ref.x_build), r.load(ref.y_build), r.load(ref.z_build));
    if constexpr (Near) since_near.include(x, y, z, r.load(ref.x_near), r.load(ref.y_near), r.load(ref.z_near));
  }
  return {since_build.reduce(), Near ? since_near.reduce() : DisplacementBox{}};
}
}  // namespace simd_detail

// x ← x + Δt v; the displacements since the builds (Displacements; the near
// list's only when ref has it: else no extra loads).
template <class Arch, RebuildTest T>
Displacements drift_simd(ParticleView p, const DriftReference& ref, double dt, std::size_t begin, std::size_t end) {
  return ref.x_near ? simd_detail::drift_batches<Arch, T, true>(p, ref, dt, begin, end)
                    : simd_detail::drift_batches<Arch, T, false>(p, ref, dt, begin, end);
}

}  // namespace slugflow
