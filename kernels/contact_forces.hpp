#pragma once
// Contact-force kernels over SoA spans and an index range (STYLE §1). They are
// blind to threading: the engine hands each a block of Morton-ordered particles
// from tbb::parallel_for. With the full list each particle i sums its own
// contacts in neighbour-list order and writes only its own force, torque,
// history and diagnostics, so the result does not depend on how the range is
// split. With the half list a kernel also writes the particles of its range
// that are partners (and the reaction lines of its owners' entries), so the
// order of the sums depends on the range, and the ranges must be exactly the
// chunks the list's crossing entries were sorted for: the engine uses fixed
// chunks (HalfList below, engine/dem.cpp).
//
// Cost per listed pair (scalar reference): one minimum image and distance test;
// for a touching pair ~150 flops (two sqrt for the normal, history rotation and
// one sqrt + one division for the Mindlin law, one sqrt for rolling).
#include <bit>
#include <cassert>
#include <cstddef>
#include <cstdint>

#include "kernels/box.hpp"
#include "kernels/contact_laws.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

// What one half-list entry's contact puts on the partner j, stored when j lies
// outside the pair kernel's range (a crossing entry), one cache line per
// crossing entry, in the crossing entries' order: add_external_reactions reads
// those naming j, which lie scattered over the owners' lists, as one run.
struct alignas(64) PairReaction {
  double fx, fy, fz;  // −(force on i)
  double tx, ty, tz;  // torque on j
  double overlap;     // δn
  double stamp;       // PairReactionView::stamp of the evaluation that wrote it
};

// The half list's crossing entries, those whose owner lies in another of the
// pair kernel's fixed chunks than their partner, sorted by partner and within
// a partner by entry (the order of the owners), with their reactions: the pair
// kernel writes the line of each touching one, stamped; add_external_reactions
// walks them flat and adds the lines that carry the current stamp. An entry
// that is apart writes nothing: its line keeps an older stamp (zeroing it was
// ~6 % of a pile's 1-thread DEM step: one 64-byte line per apart entry).
struct PairReactionView {
  PairReaction* pair = nullptr;           // one per crossing entry
  const std::int32_t* offsets = nullptr;  // size n + 1: partner j's crossing entries are [offsets[j], offsets[j + 1])
  const std::int32_t* entry = nullptr;    // per crossing entry: k
  const std::int32_t* partner = nullptr;  // per crossing entry: j
  const std::int32_t* slot = nullptr;     // per list entry k: its crossing entry (−1: not crossing)
  std::size_t chunk = 0;                  // the pair kernel's ranges: [c chunk, (c + 1) chunk)
  // This evaluation's stamp: the caller makes it differ from every stamp the
  // lines already hold (the engine counts evaluations from 1; new lines are 0).
  double stamp = 1.0;
};

// CSR neighbour list with the tangential history of each entry beside it.
struct NeighborView {
  const std::int32_t* offsets;
  const std::int32_t* neighbor;
  const std::int32_t* owner;  // per entry, the particle whose entry it is (the SIMD kernel walks the entries flat)
  double *hist_x, *hist_y, *hist_z;
  PairReactionView reactions{};  // half list only
};

// owner[k] = i for the entries offsets[i] <= k < offsets[i + 1] of particles [0, n).
inline void fill_owners(const std::int32_t* offsets, std::size_t n, std::int32_t* owner) {
  for (std::size_t i = 0; i < n; ++i)
    for (std::int32_t k = offsets[i]; k < offsets[i + 1]; ++k) owner[k] = static_cast<std::int32_t>(i);
}

// Which list a pair kernel walks.
// FullList: every pair twice (i→j and j→i); each side evaluates its own
//   contact and writes only its own particle, in one pass.
// HalfList: every pair once (the build lists j > i only). The kernel over
//   [begin, end) evaluates each contact once, adds it to i and, when j is in
//   the range too, the reaction to j; a reaction leaving the range is stored
//   in the entry's crossing line (PairReactionView), and
//   add_external_reactions over the same range adds those afterwards. Half
//   the distance tests and half the laws, exact Newton's third law
//   (f_j = −f_i). The ranges must be the chunks of
//   PairReactionView::chunk particles (a smaller range would drop reactions,
//   a larger one add some twice). Every sum runs in an order fixed by the
//   list and the chunks, so the result is bitwise independent of the thread
//   count (not of the chunk size).
struct FullList {
  static constexpr bool half = false;
};
struct HalfList {
  static constexpr bool half = true;
};

// What the SIMD pair kernel reads of the particles' sizes. PerParticleSizes:
// each contact's R_i, R_j, 1/m and 1/I from the store (any mix of sizes and
// fixed particles). OneSize: every particle has particle 0's radius, 1/m > 0
// and 1/I (the paper's monodisperse beds; DemSystem checks that at every
// neighbour build), so R_i + R_j, R*, m_ij, the diameters and 1/I_i + 1/I_j are
// one constant each. Per contact with rolling: 3 gathers (R_j; 1/m_j, 1/I_j),
// 3 owner-row loads (R_i; 1/m_i, 1/I_i), 2 divisions (R*, m_ij) and 2 buffer
// columns fewer (without rolling the laws read no 1/I anyway). The constants
// are the per-contact expressions evaluated once on particle 0's values, so the
// results are the same bits (double and float laws).
struct PerParticleSizes {
  static constexpr bool one = false;
};
struct OneSize {
  static constexpr bool one = true;
};

// An axis-aligned rigid plane; the particles live on the side the normal points to.
struct Wall {
  int axis = 2;          // 0, 1, 2 for x, y, z
  double position = 0;   // plane at x_axis = position
  double normal = 1.0;   // +1: domain on the + side; −1: on the − side
};

// Particle–particle contacts: overwrites f and τ of particles [begin, end)
// (with a half list: their contacts as owners and the reactions from owners in
// the range, which must be one of the list's chunks; add_external_reactions
// over the same range adds the rest).
template <class Tangential, class Rolling, class List = FullList>
void pair_contact_forces(ParticleView p, NeighborView nl, const Box& box, const ContactParams& cp, std::size_t begin,
                         std::size_t end, ContactDiagnosticsView diag) {
  // Half list: a partner inside [begin, end) receives its reaction here (so
  // every sum starts at 0 before the range's first particle); one outside it
  // gets the reaction stored in the entry's crossing line, with this
  // evaluation's stamp, for add_external_reactions.
  auto inside = [&](std::int32_t j) {
    return static_cast<std::size_t>(j) >= begin && static_cast<std::size_t>(j) < end;
  };
  for (std::size_t i = begin; i != end; ++i) {
    p.fx[i] = p.fy[i] = p.fz[i] = p.tx[i] = p.ty[i] = p.tz[i] = diag.max_overlap[i] = 0.0;
    diag.contacts[i] = 0;
  }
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
        continue;  // (half list: a crossing entry's line keeps its old stamp: no reaction)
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
      g.diameter_j = 2.0 * rj;
      ContactKinematics kin{vi, {p.vx[j], p.vy[j], p.vz[j]}, wi, {p.wx[j], p.wy[j], p.wz[j]}};
      Vec3d h{0, 0, 0};
      if constexpr (Tangential::uses_history) h = {nl.hist_x[k], nl.hist_y[k], nl.hist_z[k]};
      const ContactResult res = contact_on_i<Tangential, Rolling>(cp, g, kin, h);
      if constexpr (Tangential::uses_history) {
        nl.hist_x[k] = h.x;
        nl.hist_y[k] = h.y;
        nl.hist_z[k] = h.z;
      }
      if constexpr (List::half) {
        if (inside(j)) {
          p.fx[j] -= res.force_on_i.x, p.fy[j] -= res.force_on_i.y, p.fz[j] -= res.force_on_i.z;
          p.tx[j] += res.torque_on_j.x, p.ty[j] += res.torque_on_j.y, p.tz[j] += res.torque_on_j.z;
          ++diag.contacts[j];
          diag.max_overlap[j] = std::max(diag.max_overlap[j], overlap);
        } else {
          assert(nl.reactions.slot[k] >= 0);  // outside a chunk-sized range: a crossing entry
          nl.reactions.pair[nl.reactions.slot[k]] = {-res.force_on_i.x, -res.force_on_i.y, -res.force_on_i.z,
                                                     res.torque_on_j.x, res.torque_on_j.y, res.torque_on_j.z,
                                                     overlap,           nl.reactions.stamp};
        }
      }
      force += res.force_on_i;
      torque += res.torque_on_i;
      ++touching;
      max_overlap = overlap > max_overlap ? overlap : max_overlap;
    }
    // onto 0 (full list), or onto the reactions from lower owners in the range
    p.fx[i] += force.x, p.fy[i] += force.y, p.fz[i] += force.z;
    p.tx[i] += torque.x, p.ty[i] += torque.y, p.tz[i] += torque.z;
    diag.contacts[i] += touching;
    diag.max_overlap[i] = std::max(diag.max_overlap[i], max_overlap);
  }
}

// Half list: adds to f, τ and the diagnostics of particles [begin, end) the
// reactions stored at the entries that name them as the partner and whose
// owner lies in another chunk (the pair kernel over [begin, end) added the
// others itself), in list order. [begin, end) must be one of the chunks the
// crossing entries were sorted for (NeighborList::chunk; the engine calls both
// kernels over those fixed chunks, engine/dem.cpp). One cache line per
// crossing entry, read in order; a line without the current stamp (the pair
// is apart) adds +0 (as the zero line it used to be). The loop is flat over
// the range's crossing entries (~20 % of a settled pile's entries with chunks
// of 256): walking every particle's entries as a partner and skipping the
// ones inside mispredicted its loop exits at every particle. It is
// branch-free: a branch on a loaded value (`overlap > 0 ? f : 0` compiled to
// one) waits for each miss in turn instead of overlapping them; the stamp
// selects by a bit mask.
inline void add_external_reactions(ParticleView p, NeighborView nl, std::size_t begin, std::size_t end,
                                   ContactDiagnosticsView diag) {
  const PairReactionView& r = nl.reactions;
  assert(r.chunk > 0 && begin % r.chunk == 0 && (end == begin + r.chunk || (end == p.n && end - begin < r.chunk)));
  for (std::int32_t c = r.offsets[begin], c_end = r.offsets[end]; c != c_end; ++c) {
    const std::size_t j = static_cast<std::size_t>(r.partner[c]);
    const PairReaction& q = r.pair[c];
    const std::uint64_t keep = 0 - static_cast<std::uint64_t>(q.stamp == r.stamp);  // all bits, or none
    auto kept = [keep](double v) { return std::bit_cast<double>(std::bit_cast<std::uint64_t>(v) & keep); };
    p.fx[j] += kept(q.fx), p.fy[j] += kept(q.fy), p.fz[j] += kept(q.fz);
    p.tx[j] += kept(q.tx), p.ty[j] += kept(q.ty), p.tz[j] += kept(q.tz);
    diag.contacts[j] += static_cast<std::int32_t>(keep & 1u);
    diag.max_overlap[j] = std::max(kept(q.overlap), diag.max_overlap[j]);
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
      g.diameter_j = 0.0;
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
