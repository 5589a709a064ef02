#pragma once
// Di Felice drag coefficients over xsimd batches (STYLE §8): the same contract
// as the scalar reference di_felice_beta (kernels/drag.hpp), one lane per
// particle, so the coupling can evaluate the drag of a block of particles from
// SoA spans. Tested lane by lane against the scalar reference, masked tails
// included (tests/test_coupling_simd.cpp).
//
// Per particle the scalar law costs two square roots, a division, log10, exp
// and pow (= exp·log): ~150 cycles of libm calls that do not vectorise. xsimd's
// batch versions of the same functions (Cephes-style polynomials, ~1 ulp; exp
// and log in place of pow) run 8 lanes (AVX-512) or 4 (AVX2) at a time. The
// finite form at w → 0 carries over: log10(0) = −∞ in xsimd as in libm, so
// χ → 3.7 and β stays finite.
//
// Tail: the last n mod W lanes are loaded from a padded copy whose idle lanes
// hold a harmless particle (R = 1, ε = 1, w = 1) and are not stored back.
// xsimd's AVX-512 math starts from _mm512_undefined_*(), which GCC 12 reports
// as used uninitialised wherever it is inlined: silence it for this header.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <algorithm>
#include <array>
#include <cstddef>
#include <numbers>
#include <xsimd/xsimd.hpp>

#include "kernels/contact_forces_simd.hpp"  // simd_detail: gather, LaneRange
#include "kernels/drag.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow {

// β for N independent batches of lanes of (radius, porosity, slip speed);
// see di_felice_beta. Each statement runs on all N batches before the next:
// one batch is a chain through log10, exp and exp (xsimd's, each a polynomial
// with a division; ~5 ns per particle, one batch at a time, about the chain's
// latency), and the next batch's chain starts only when its instructions
// enter the reorder window. Issued side by side, N chains overlap. Every lane
// computes the same operations in the same order for any N, so the same bits.
template <class Arch, std::size_t N>
std::array<xsimd::batch<double, Arch>, N> di_felice_beta(const DragParams& p,
                                                         const std::array<xsimd::batch<double, Arch>, N>& radius,
                                                         const std::array<xsimd::batch<double, Arch>, N>& porosity,
                                                         const std::array<xsimd::batch<double, Arch>, N>& slip_speed) {
  using B = xsimd::batch<double, Arch>;
  std::array<B, N> a, re_p, root, l, chi, log_eps, beta;
  for (std::size_t k = 0; k < N; ++k)
    a[k] = B(2.0 * p.gas_density / p.gas_viscosity) * radius[k] * porosity[k];  // Re_p = a w
  for (std::size_t k = 0; k < N; ++k) re_p[k] = a[k] * slip_speed[k];
  for (std::size_t k = 0; k < N; ++k) l[k] = B(1.5) - xsimd::log10(re_p[k]);
  for (std::size_t k = 0; k < N; ++k) log_eps[k] = xsimd::log(porosity[k]);
  for (std::size_t k = 0; k < N; ++k) root[k] = B(0.63) * xsimd::sqrt(slip_speed[k]) + B(4.8) / xsimd::sqrt(a[k]);
  for (std::size_t k = 0; k < N; ++k) chi[k] = B(3.7) - B(0.65) * xsimd::exp(B(-0.5) * l[k] * l[k]);
  // ε^{2−χ} as exp((2 − χ) ln ε): ε > 0, so pow's sign and integer-exponent
  // cases are dead weight (BM_DragBeta's batch loop: 68 → 58 µs per 11 000
  // particles; 1.1e-15 of the scalar law's std::pow at the most)
  for (std::size_t k = 0; k < N; ++k)
    beta[k] = B(0.5 * p.gas_density * std::numbers::pi) * radius[k] * radius[k] *
              xsimd::exp((B(2.0) - chi[k]) * log_eps[k]) * root[k] * root[k];
  return beta;
}

// One batch (the lane-by-lane tests' entry point).
template <class Arch>
xsimd::batch<double, Arch> di_felice_beta(const DragParams& p, xsimd::batch<double, Arch> radius,
                                          xsimd::batch<double, Arch> porosity, xsimd::batch<double, Arch> slip_speed) {
  return di_felice_beta<Arch, 1>(p, {radius}, {porosity}, {slip_speed})[0];
}

// beta[i] = di_felice_beta(p, radius[i], porosity[i], slip_speed[i]) for i < n,
// four batches at a time (BM_DragBeta/1, 11 000 particles, medians of 5: one
// batch 56.0 µs, two 45.3, four 36.3, eight 38.1: presumably eight batches'
// live values spill AVX-512's 32 registers; the assembly was not read).
template <class Arch>
void di_felice_beta_batch(const DragParams& p, const double* radius, const double* porosity,
                          const double* slip_speed, double* beta, std::size_t n) {
  using B = xsimd::batch<double, Arch>;
  constexpr std::size_t W = B::size;
  std::size_t i = 0;
  for (; i + 4 * W <= n; i += 4 * W) {
    std::array<B, 4> r, e, w;
    for (std::size_t k = 0; k < 4; ++k) {
      r[k] = B::load_unaligned(radius + i + k * W);
      e[k] = B::load_unaligned(porosity + i + k * W);
      w[k] = B::load_unaligned(slip_speed + i + k * W);
    }
    const auto out = di_felice_beta<Arch, 4>(p, r, e, w);
    for (std::size_t k = 0; k < 4; ++k) out[k].store_unaligned(beta + i + k * W);
  }
  for (; i + W <= n; i += W)
    di_felice_beta<Arch>(p, B::load_unaligned(radius + i), B::load_unaligned(porosity + i),
                         B::load_unaligned(slip_speed + i))
        .store_unaligned(beta + i);
  if (i == n) return;
  alignas(64) double r[W], e[W], w[W], out[W];
  std::fill(r, r + W, 1.0);
  std::fill(e, e + W, 1.0);
  std::fill(w, w + W, 1.0);
  const std::size_t m = n - i;
  std::copy(radius + i, radius + n, r);
  std::copy(porosity + i, porosity + n, e);
  std::copy(slip_speed + i, slip_speed + n, w);
  di_felice_beta<Arch>(p, B::load_aligned(r), B::load_aligned(e), B::load_aligned(w)).store_aligned(out);
  std::copy(out, out + m, beta + i);
}

// fluid_forces over batches (the same contract; tested lane by lane against
// it). Per batch: 3 gathers of ∇p* by cell, the rest lane-wise; the last
// count mod W lanes are loaded and stored masked, so the arrays need no padding.
template <class Arch>
void fluid_forces_batch(const FluidForceParams& fp, const double* radius, const double* eps, const double* beta,
                        const double* sx, const double* sy, const double* sz, const std::int32_t* cell,
                        const double* grad_p, const double* inv_mass, std::size_t count, double* fx, double* fy,
                        double* fz, double* rx, double* ry, double* rz) {
  using B = simd_detail::Batch<Arch>;
  using I = simd_detail::IndexBatch<Arch>;
  constexpr std::size_t W = B::size;
  for (std::size_t l = 0; l < count; l += W) {
    const simd_detail::LaneRange<Arch> lanes = simd_detail::lanes_at<Arch>(l, count);
    // idle lanes read cell 0 (LaneRange::indices): inside the array
    const I c = lanes.indices(cell);
    const I c3 = c + c + c, one(1);
    const Vec3<B> grad_p_star{simd_detail::gather<Arch>(grad_p, c3), simd_detail::gather<Arch>(grad_p, c3 + one),
                              simd_detail::gather<Arch>(grad_p, c3 + one + one)};
    // idle lanes: ε = 0 gives inf/NaN in their lanes only, never stored
    const FluidForceT<B> r = fluid_force<B>(fp, lanes.load(radius), lanes.load(eps), lanes.load(beta),
                                            {lanes.load(sx), lanes.load(sy), lanes.load(sz)}, grad_p_star);
    const auto fixed = lanes.load(inv_mass) == B(0.0);
    const B zero(0.0);
    lanes.store(fx, xsimd::select(fixed, zero, r.on_particle.x));
    lanes.store(fy, xsimd::select(fixed, zero, r.on_particle.y));
    lanes.store(fz, xsimd::select(fixed, zero, r.on_particle.z));
    lanes.store(rx, r.reaction.x);
    lanes.store(ry, r.reaction.y);
    lanes.store(rz, r.reaction.z);
  }
}

using DragArch = NativeArch;  // the coupling's instruction set (kernels/simd_arch.hpp)

}  // namespace slugflow

#pragma GCC diagnostic pop
