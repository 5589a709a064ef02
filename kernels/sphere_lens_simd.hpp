#pragma once
// Sphere-intersection volumes over xsimd batches (STYLE §8): the same contract
// as the scalar reference sphere_intersection_volume (kernels/sphere_lens.hpp),
// one lane per (measuring sphere, particle) pair, for the porosity of SPEC §4.
//
// Why: the lens is a square root and a division whose latency a scalar loop
// waits on one at a time; W lanes per instruction overlap them. The porosity's
// stencil kernel (kernels/measuring_stencil_simd.hpp) uses the batch lens
// below directly; the array form is for the lens test and benchmark.
//
// In and out in place: values[e] holds the squared centre distance d² on entry
// and the volume on return; rb[e] is that pair's particle radius (the
// measuring sphere's ra is shared). Tail: the last count mod W lanes are
// loaded and stored masked (a padded copy compiled to memmove calls that cost
// more than the lenses when the kernel ran once per particle).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cstddef>
#include <numbers>

#include "kernels/contact_forces_simd.hpp"  // simd_detail::load_lanes, store_lanes
#include "kernels/sphere_lens.hpp"

namespace slugflow {

template <class Arch>
inline xsimd::batch<double, Arch> sphere_intersection_volume(double ra, xsimd::batch<double, Arch> rb,
                                                             xsimd::batch<double, Arch> d) {
  using B = xsimd::batch<double, Arch>;
  const B rmin = xsimd::min(B(ra), rb);
  const B whole = B(4.0 / 3.0 * std::numbers::pi) * rmin * rmin * rmin;
  const B lens = lens_volume(B(ra), rb, d);  // junk (inf at d = 0) where a branch below takes over
  return xsimd::select(d >= B(ra) + rb, B(0.0), xsimd::select(d <= xsimd::abs(B(ra) - rb), whole, lens));
}

// values[e] = sphere_intersection_volume(ra, rb[e], √values[e]) for e < count.
template <class Arch>
void sphere_intersection_volumes_from_dist2(double ra, const double* rb, double* values, std::size_t count) {
  using B = xsimd::batch<double, Arch>;
  constexpr std::size_t W = B::size;
  std::size_t e = 0;
  for (; e + W <= count; e += W)
    sphere_intersection_volume<Arch>(ra, B::load_unaligned(rb + e), xsimd::sqrt(B::load_unaligned(values + e)))
        .store_unaligned(values + e);
  if (e == count) return;
  // the tail: masked loads (idle lanes 0: rb = 0, d = 0 gives volume 0) and a masked store
  const unsigned valid = (1u << (count - e)) - 1u;
  const B v = sphere_intersection_volume<Arch>(ra, simd_detail::load_lanes<Arch>(rb + e, valid),
                                               xsimd::sqrt(simd_detail::load_lanes<Arch>(values + e, valid)));
  simd_detail::store_lanes<Arch>(values + e, valid, v);
}

}  // namespace slugflow
