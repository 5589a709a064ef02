#pragma once
// Volume of the intersection of two spheres (radii ra, rb, centres d apart):
// the particle's share of a measuring sphere in the porosity of SPEC §4
// (eq. 6). For |ra − rb| < d < ra + rb it is a lens of two caps,
//   V = π (ra + rb − d)² (d² + 2d(ra + rb) − 3(ra − rb)²) / (12 d),
// the whole smaller sphere for d ≤ |ra − rb|, and 0 for d ≥ ra + rb.
// lens_volume<T> is written once for double and for xsimd batches, so the
// scalar reference and the SIMD kernel (kernels/sphere_lens_simd.hpp) evaluate
// the same expression in the same order.
#include <algorithm>
#include <cmath>
#include <numbers>

namespace slugflow {

// The two-cap formula alone; valid for |ra − rb| < d < ra + rb.
template <class T>
inline T lens_volume(T ra, T rb, T d) {
  const T s = ra + rb - d;
  return T(std::numbers::pi) * s * s * (d * d + T(2.0) * d * (ra + rb) - T(3.0) * (ra - rb) * (ra - rb)) /
         (T(12.0) * d);
}

inline double sphere_intersection_volume(double ra, double rb, double d) {
  if (d >= ra + rb) return 0.0;
  const double rmin = std::min(ra, rb);
  if (d <= std::abs(ra - rb)) return 4.0 / 3.0 * std::numbers::pi * rmin * rmin * rmin;
  return lens_volume(ra, rb, d);
}

}  // namespace slugflow
