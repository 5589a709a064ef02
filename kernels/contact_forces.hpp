#pragma once
// Contact-force kernels over SoA spans and an index range (STYLE §1). They are
// blind to threading: the engine hands each a block of Morton-ordered particles
// from tbb::parallel_for. Each particle i sums its own contacts in neighbour-list
// order and writes only its own force, torque, history and diagnostics, so the
// result does not depend on how the range is split.
//
// Cost per listed pair (scalar reference): one minimum image and distance test;
// for a touching pair ~150 flops (two sqrt for the normal, history rotation and
// one sqrt + one division for the Mindlin law, one sqrt for rolling).
#include <cstddef>
#include <cstdint>

#include "kernels/box.hpp"
#include "kernels/contact_laws.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

// CSR neighbour list with the tangential history of each entry beside it.
struct NeighborView {
  const std::int32_t* offsets;
  const std::int32_t* neighbor;
  double *hist_x, *hist_y, *hist_z;
};

// An axis-aligned rigid plane; the particles live on the side the normal points to.
struct Wall {
  int axis = 2;          // 0, 1, 2 for x, y, z
  double position = 0;   // plane at x_axis = position
  double normal = 1.0;   // +1: domain on the + side; −1: on the − side
};

// Particle–particle contacts: overwrites f and τ of particles [begin, end).
template <class Tangential, class Rolling>
void pair_contact_forces(ParticleView p, NeighborView nl, const Box& box, const ContactParams& cp, std::size_t begin,
                         std::size_t end, ContactDiagnosticsView diag) {
  for (std::size_t i = begin; i != end; ++i) {
    const Vec3d xi{p.x[i], p.y[i], p.z[i]};
    const Vec3d vi{p.vx[i], p.vy[i], p.vz[i]};
    const Vec3d wi{p.wx[i], p.wy[i], p.wz[i]};
    const double ri = p.radius[i];
    Vec3d force{0, 0, 0}, torque{0, 0, 0};
    std::int32_t touching = 0;
    double max_overlap = 0.0;
    for (std::int32_t k = nl.offsets[i]; k < nl.offsets[i + 1]; ++k) {
      const std::int32_t j = nl.neighbor[k];
      const Vec3d d = box.min_image(Vec3d{p.x[j], p.y[j], p.z[j]} - xi);
      const double rsum = ri + p.radius[j];
      const double dist2 = norm2(d);
      if (dist2 >= rsum * rsum) {  // apart: the contact, and its history, end
        if constexpr (Tangential::uses_history) nl.hist_x[k] = nl.hist_y[k] = nl.hist_z[k] = 0.0;
        continue;
      }
      const double dist = std::sqrt(dist2);
      const double overlap = rsum - dist;
      const double rj = p.radius[j];
      ContactGeometry g;
      g.n = (1.0 / dist) * d;
      g.overlap = overlap;
      g.r_eff = ri * rj / rsum;
      g.m_eff = 1.0 / (p.inv_mass[i] + p.inv_mass[j] > 0 ? p.inv_mass[i] + p.inv_mass[j] : 1.0 / p.mass[i]);
      g.arm_i = ri - 0.5 * overlap;
      g.arm_j = rj - 0.5 * overlap;
      g.diameter_i = 2.0 * ri;
      g.inv_inertia_sum = p.inv_inertia[i] + p.inv_inertia[j];
      ContactKinematics kin{vi, {p.vx[j], p.vy[j], p.vz[j]}, wi, {p.wx[j], p.wy[j], p.wz[j]}};
      Vec3d h{0, 0, 0};
      if constexpr (Tangential::uses_history) h = {nl.hist_x[k], nl.hist_y[k], nl.hist_z[k]};
      const ContactResult res = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
      if constexpr (Tangential::uses_history) {
        nl.hist_x[k] = h.x;
        nl.hist_y[k] = h.y;
        nl.hist_z[k] = h.z;
      }
      force += res.force_on_i;
      torque += res.torque_on_i;
      ++touching;
      max_overlap = overlap > max_overlap ? overlap : max_overlap;
    }
    p.fx[i] = force.x;
    p.fy[i] = force.y;
    p.fz[i] = force.z;
    p.tx[i] = torque.x;
    p.ty[i] = torque.y;
    p.tz[i] = torque.z;
    diag.contacts[i] = touching;
    diag.max_overlap[i] = max_overlap;
  }
}

// Particle–wall contacts: a wall is a sphere of infinite radius at rest
// (R* = R_i, m_ij = m_i; SPEC §2). Adds to f and τ of particles [begin, end)
// and writes its own diagnostics (wall contacts are counted apart from pairs).
// history[3w + c][i] is component c of particle i's displacement at wall w.
template <class Tangential, class Rolling>
void wall_contact_forces(ParticleView p, const Wall* walls, std::size_t wall_count, double* const* history,
                         const ContactParams& cp, std::size_t begin, std::size_t end, ContactDiagnosticsView diag) {
  const double* pos[3] = {p.x, p.y, p.z};
  for (std::size_t i = begin; i != end; ++i) {
    const double ri = p.radius[i];
    Vec3d force{0, 0, 0}, torque{0, 0, 0};
    std::int32_t touching = 0;
    double max_overlap = 0.0;
    for (std::size_t w = 0; w < wall_count; ++w) {
      const Wall& wall = walls[w];
      const double gap = (pos[wall.axis][i] - wall.position) * wall.normal;  // centre to plane
      const double overlap = ri - gap;
      double* hx = history[3 * w];
      double* hy = history[3 * w + 1];
      double* hz = history[3 * w + 2];
      if (overlap <= 0.0) {
        if constexpr (Tangential::uses_history) hx[i] = hy[i] = hz[i] = 0.0;
        continue;
      }
      ContactGeometry g;
      g.n = {0, 0, 0};
      (wall.axis == 0 ? g.n.x : wall.axis == 1 ? g.n.y : g.n.z) = -wall.normal;
      g.overlap = overlap;
      g.r_eff = ri;
      g.m_eff = p.mass[i];
      g.arm_i = ri - overlap;  // the contact point lies on the plane
      g.arm_j = 0.0;
      g.diameter_i = 2.0 * ri;
      g.inv_inertia_sum = p.inv_inertia[i] > 0 ? p.inv_inertia[i] : 1.0;
      ContactKinematics kin{{p.vx[i], p.vy[i], p.vz[i]}, {0, 0, 0}, {p.wx[i], p.wy[i], p.wz[i]}, {0, 0, 0}};
      Vec3d h{0, 0, 0};
      if constexpr (Tangential::uses_history) h = {hx[i], hy[i], hz[i]};
      const ContactResult res = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
      if constexpr (Tangential::uses_history) {
        hx[i] = h.x;
        hy[i] = h.y;
        hz[i] = h.z;
      }
      force += res.force_on_i;
      torque += res.torque_on_i;
      ++touching;
      max_overlap = overlap > max_overlap ? overlap : max_overlap;
    }
    p.fx[i] += force.x;
    p.fy[i] += force.y;
    p.fz[i] += force.z;
    p.tx[i] += torque.x;
    p.ty[i] += torque.y;
    p.tz[i] += torque.z;
    if (diag.force_x) diag.force_x[i] = force.x;
    diag.contacts[i] = touching;
    diag.max_overlap[i] = max_overlap;
  }
}

}  // namespace slugflow
