#pragma once
// The gas as a particle sees it (SPEC §4, the paper's eq. 5): the cell c
// holding the particle and, from the cell values and their least-squares
// gradients (engine/coupling/interpolation.hpp),
//   φ_p = φ_c + ∇φ_c · Δr,   Δr = x_p − x_c (minimum image on periodic axes),
// for the gas velocity and the porosity (clamped to [ε_min, 1]), returned as
// the slip u_p − v_p. This is the scalar reference; kernels/gas_sample_simd.hpp
// does the same over W particles at a time for the coupling's drag phase.
//
// Both round alike: the centres and the dot products are spelled with mul_add
// and dot (kernels/vec3.hpp: fused where the target has FMA, plain otherwise),
// so the compiler's contraction elsewhere cannot make them differ.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "kernels/lattice_axis.hpp"
#include "kernels/vec3.hpp"

namespace slugflow {

// The cell fields of the last coupling step, x-fastest cell order. Gradients
// are 3 doubles per cell (x, y, z). v and grad_v are null when the lattice has
// a single cell along y (no y velocity: u_y = 0).
struct GasCellFields {
  const double *u, *v, *w, *eps;
  const double *grad_u, *grad_v, *grad_w, *grad_eps;
  LatticeAxis axis[3];
  double eps_min = 0.0;  // the porosity's lower clamp
  // Optional: the same values as rows of 16 doubles per cell, 64-byte aligned
  // (pack_gas_row), for the AVX-512 kernel's row loads; null: gathers.
  const double* rows = nullptr;
};

// Row c of GasCellFields::rows: (u, ∇u, w, ∇w) and (ε, ∇ε, v, ∇v), v and ∇v
// zero without a y velocity. The kernel's row path reads what the reference
// reads from the separate arrays, so it rounds the same.
inline void pack_gas_row(const GasCellFields& f, std::size_t c, double* row) {
  const double* value[4] = {f.u, f.w, f.eps, f.v};
  const double* grad[4] = {f.grad_u, f.grad_w, f.grad_eps, f.grad_v};
  for (int q = 0; q < 4; ++q) {
    row[4 * q] = value[q] ? value[q][c] : 0.0;
    for (int a = 0; a < 3; ++a) row[4 * q + 1 + a] = grad[q] ? grad[q][3 * c + a] : 0.0;
  }
}

// What a particle sees.
struct GasSample {
  std::int32_t cell;
  double eps;
  Vec3d slip;  // u_p − v_p
};

namespace sample_detail {
inline double along(const double* grad, std::size_t c, Vec3d dr) {
  return dot(Vec3d{grad[3 * c], grad[3 * c + 1], grad[3 * c + 2]}, dr);
}
}  // namespace sample_detail

inline GasSample sample_gas(const GasCellFields& f, Vec3d pos, Vec3d vel) {
  const LatticeAxis* ax = f.axis;
  const int i = ax[0].cell(pos.x), j = ax[1].cell(pos.y), k = ax[2].cell(pos.z);
  const std::size_t c = static_cast<std::size_t>(i) + static_cast<std::size_t>(ax[0].n) *
                                                          (static_cast<std::size_t>(j) + static_cast<std::size_t>(ax[1].n) * k);
  const Vec3d dr{ax[0].min_image(pos.x - ax[0].centre(i)), ax[1].min_image(pos.y - ax[1].centre(j)),
                 ax[2].min_image(pos.z - ax[2].centre(k))};
  using sample_detail::along;
  const double ux = f.u[c] + along(f.grad_u, c, dr);
  const double uy = f.v ? f.v[c] + along(f.grad_v, c, dr) : 0.0;
  const double uz = f.w[c] + along(f.grad_w, c, dr);
  const double eps = std::clamp(f.eps[c] + along(f.grad_eps, c, dr), f.eps_min, 1.0);
  return {static_cast<std::int32_t>(c), eps, Vec3d{ux - vel.x, uy - vel.y, uz - vel.z}};
}

}  // namespace slugflow
