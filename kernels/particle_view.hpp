#pragma once
// Non-owning views of the particle SoA arrays handed to kernels (STYLE §1).
#include <cstddef>
#include <cstdint>

namespace slugflow {

struct ParticleView {
  std::size_t n = 0;
  double *x, *y, *z;
  double *vx, *vy, *vz;
  double *wx, *wy, *wz;
  double *fx, *fy, *fz;
  double *tx, *ty, *tz;
  const double *radius, *mass, *inv_mass, *inv_inertia;
  // Single-precision copies of vx, vy, vz, wx, wy, wz, 1/m, 1/I, in that order,
  // `f32_stride` floats apart: read only by the pair kernel's float laws
  // (kernels.pair_precision = "float"), which the engine refreshes before each
  // force evaluation. Null otherwise.
  const float *f32 = nullptr;
  std::size_t f32_stride = 0;
};

// Per-particle contact diagnostics written by the contact kernels.
struct ContactDiagnosticsView {
  std::int32_t* contacts;  // number of touching partners (particles and walls)
  double* max_overlap;     // largest δn over those contacts [m]
  double* force_x = nullptr;  // x force of these contacts on the particle [N], when asked for
};

}  // namespace slugflow
