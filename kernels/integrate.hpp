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

// What a drift's particles moved since a list's build, for its rebuild test:
// the bounding box of their displacement vectors Δ, with the origin in it
// (lo ≤ 0 ≤ hi on each axis), or the largest |Δ|² of one particle: the drift
// measures the one its rebuild test reads (RebuildTest) and leaves the other zero.
//
// Why the box: a pair the list left out was at least `skin` apart at the build
// and can only touch once |Δ_i − Δ_j| ≥ skin, and |Δ_i − Δ_j|² ≤ the box's
// squared diagonal (spread2) for any two particles. The usual test (any
// particle past skin/2, i.e. 2 max|Δ|) bounds the same thing by twice the
// largest displacement; when the particles move one way together, as a slug
// into a resting layer does, the diagonal is about max|Δ|, so the list lasts
// about twice as many steps. The origin in the box makes spread2 ≥ |Δ_i|² as
// well, which a wall (it does not move) and the wrapped positions need.
// Min and max are exact, so combining blocks in any order gives the same box.
struct DisplacementBox {
  double lo[3] = {0.0, 0.0, 0.0};
  double hi[3] = {0.0, 0.0, 0.0};
  double max_norm2 = 0.0;  // max |Δ|² (the displacement test, neighbor.rebuild_test = "displacement")
  double spread2() const {
    double s = 0.0;
    for (int a = 0; a < 3; ++a) s += (hi[a] - lo[a]) * (hi[a] - lo[a]);
    return s;
  }
  // The largest displacement along axis a (bounds the drift past a periodic face).
  double reach(int a) const { return hi[a] > -lo[a] ? hi[a] : -lo[a]; }
};

// neighbor.rebuild_test: when a list built with a skin s is stale.
//   spread (the default): the box of the particles' displacements since the
//     build has a diagonal past 2 f s (DisplacementBox: no two particles have
//     closed in by more than that, nor has one moved more). Exact for any
//     motion, and ~2x the steps of the other test when the particles move one
//     way together.
//   displacement: any particle has moved more than f s (LAMMPS's and
//     LIGGGHTS's neigh_modify check yes, with f = 1/2).
// f: the fraction of the skin a particle may use, 1/2 for the exact bound
// (engine/neighbor.hpp, list_stale). Chosen once at scene load; the drift is
// templated on it so that each test's drift measures only what the test reads:
// the box for spread, the largest |Δ|² for displacement.
enum class RebuildTest { spread, displacement };

// The displacements since the neighbour list's build and since the near list's
// (engine/near_list.hpp; all zero when the drift had no near reference).
struct Displacements {
  DisplacementBox since_build;
  DisplacementBox since_near;
};

// Where a drift measures displacements from: the positions at the neighbour
// list's build and, when the scene has a near list, at its build (else null).
struct DriftReference {
  const double *x_build, *y_build, *z_build;
  const double *x_near = nullptr, *y_near = nullptr, *z_near = nullptr;
};

namespace detail {
inline double max_of(double a, double b) { return a > b ? a : b; }
inline double min_of(double a, double b) { return a < b ? a : b; }
// Δ = (dx, dy, dz) of one particle into what test T reads
template <RebuildTest T>
inline void include(DisplacementBox& box, double dx, double dy, double dz) {
  if constexpr (T == RebuildTest::spread) {
    const double d[3] = {dx, dy, dz};
    for (int a = 0; a < 3; ++a) box.lo[a] = min_of(d[a], box.lo[a]), box.hi[a] = max_of(d[a], box.hi[a]);
  } else {
    box.max_norm2 = max_of(dx * dx + dy * dy + dz * dz, box.max_norm2);
  }
}
}  // namespace detail
inline DisplacementBox merge(const DisplacementBox& a, const DisplacementBox& b) {
  DisplacementBox m;
  for (int k = 0; k < 3; ++k) m.lo[k] = detail::min_of(a.lo[k], b.lo[k]), m.hi[k] = detail::max_of(a.hi[k], b.hi[k]);
  m.max_norm2 = detail::max_of(a.max_norm2, b.max_norm2);
  return m;
}
inline Displacements merge(const Displacements& a, const Displacements& b) {
  return {merge(a.since_build, b.since_build), merge(a.since_near, b.since_near)};
}

// Drift; the displacements since the builds, as test T reads them (Displacements).
template <RebuildTest T>
Displacements drift(ParticleView p, const DriftReference& ref, double dt, std::size_t begin, std::size_t end) {
  Displacements m;
  const bool near = ref.x_near != nullptr;
  for (std::size_t i = begin; i != end; ++i) {
    p.x[i] += dt * p.vx[i];
    p.y[i] += dt * p.vy[i];
    p.z[i] += dt * p.vz[i];
    detail::include<T>(m.since_build, p.x[i] - ref.x_build[i], p.y[i] - ref.y_build[i], p.z[i] - ref.z_build[i]);
    if (near) detail::include<T>(m.since_near, p.x[i] - ref.x_near[i], p.y[i] - ref.y_near[i], p.z[i] - ref.z_near[i]);
  }
  return m;
}

}  // namespace slugflow
