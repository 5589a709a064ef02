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
};

// Per-particle contact diagnostics written by the contact kernels.
struct ContactDiagnosticsView {
  std::int32_t* contacts;  // number of touching partners (particles and walls)
  double* max_overlap;     // largest δn over those contacts [m]
  double* force_x = nullptr;  // x force of these contacts on the particle [N], when asked for
};

}  // namespace slugflow
