#pragma once
// Velocity Verlet (kick–drift–kick), the integrator of LAMMPS/LIGGGHTS
// fix nve/sphere: one force evaluation per step, second order and time-reversible
// for the conservative part (so an undamped, frictionless test conserves energy
// without drift), and the same scheme as the DEM peer we compare against.
//   v ← v + ½Δt (f/m + g),  ω ← ω + ½Δt τ/I      (half kick)
//   x ← x + Δt v                                   (drift)
//   f, τ ← forces(x, v, ω)                         (contacts use the half-step v)
//   v ← v + ½Δt (f/m + g),  ω ← ω + ½Δt τ/I      (half kick)
// Gravity enters as m g times 1/m, so a fixed particle (1/m = 0) stays put.
#include <cstddef>
#include <type_traits>

#include "kernels/particle_view.hpp"

namespace slugflow {

struct Gravity {
  double gx = 0, gy = 0, gz = -9.81;
};
struct NoGravity {};

// The particle–fluid force f_pf,i [N], held between gas solves (issue 4).
struct FluidForce {
  const double *fx, *fy, *fz;
};
struct NoFluidForce {};

template <class G, class F = NoFluidForce>
void half_kick(ParticleView p, double half_dt, const G& g, std::size_t begin, std::size_t end, const F& fluid = {}) {
  for (std::size_t i = begin; i != end; ++i) {
    const double s = half_dt * p.inv_mass[i];
    double ax = p.fx[i], ay = p.fy[i], az = p.fz[i];
    if constexpr (std::is_same_v<G, Gravity>) {
      ax += p.mass[i] * g.gx;
      ay += p.mass[i] * g.gy;
      az += p.mass[i] * g.gz;
    }
    if constexpr (std::is_same_v<F, FluidForce>) {
      ax += fluid.fx[i];
      ay += fluid.fy[i];
      az += fluid.fz[i];
    }
    p.vx[i] += s * ax;
    p.vy[i] += s * ay;
    p.vz[i] += s * az;
    const double q = half_dt * p.inv_inertia[i];
    p.wx[i] += q * p.tx[i];
    p.wy[i] += q * p.ty[i];
    p.wz[i] += q * p.tz[i];
  }
}

// Drift; returns the largest squared displacement since the last neighbour build.
inline double drift(ParticleView p, const double* x_build, const double* y_build, const double* z_build, double dt,
                    std::size_t begin, std::size_t end) {
  double max_disp2 = 0.0;
  for (std::size_t i = begin; i != end; ++i) {
    p.x[i] += dt * p.vx[i];
    p.y[i] += dt * p.vy[i];
    p.z[i] += dt * p.vz[i];
    const double dx = p.x[i] - x_build[i], dy = p.y[i] - y_build[i], dz = p.z[i] - z_build[i];
    const double d2 = dx * dx + dy * dy + dz * dz;
    max_disp2 = d2 > max_disp2 ? d2 : max_disp2;
  }
  return max_disp2;
}

}  // namespace slugflow
