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

// The largest squared displacements of a drift's particles: since the
// neighbour list's build (its rebuild test, skin/2) and since the near list's
// (engine/near_list.hpp; 0 when the scene has none). Max is exact, so combining
// blocks in any order gives the same value.
struct Displacement2 {
  double since_build = 0.0;
  double since_near = 0.0;
};

// Where a drift measures displacements from: the positions at the neighbour
// list's build and, when the scene has a near list, at its build (else null).
struct DriftReference {
  const double *x_build, *y_build, *z_build;
  const double *x_near = nullptr, *y_near = nullptr, *z_near = nullptr;
};

namespace detail {
inline double max_of(double a, double b) { return a > b ? a : b; }
}  // namespace detail
inline Displacement2 max(const Displacement2& a, const Displacement2& b) {
  return {detail::max_of(a.since_build, b.since_build), detail::max_of(a.since_near, b.since_near)};
}

// Drift; the largest squared displacements since the builds (Displacement2).
inline Displacement2 drift(ParticleView p, const DriftReference& ref, double dt, std::size_t begin, std::size_t end) {
  Displacement2 m;
  const bool near = ref.x_near != nullptr;
  for (std::size_t i = begin; i != end; ++i) {
    p.x[i] += dt * p.vx[i];
    p.y[i] += dt * p.vy[i];
    p.z[i] += dt * p.vz[i];
    const double dx = p.x[i] - ref.x_build[i], dy = p.y[i] - ref.y_build[i], dz = p.z[i] - ref.z_build[i];
    m.since_build = detail::max_of(dx * dx + dy * dy + dz * dz, m.since_build);
    if (near) {
      const double nx = p.x[i] - ref.x_near[i], ny = p.y[i] - ref.y_near[i], nz = p.z[i] - ref.z_near[i];
      m.since_near = detail::max_of(nx * nx + ny * ny + nz * nz, m.since_near);
    }
  }
  return m;
}

}  // namespace slugflow
