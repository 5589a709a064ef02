#pragma once
// Porosity of gas cells from particles (SPEC §4, the paper's eq. 6), and the
// per-particle weights used to hand particle–fluid forces to the same cells.
//
// Spherical cell: around each gas-cell centre a measuring sphere of diameter
// 3 d; particle i contributes the exact lens volume of its intersection with
// that sphere, a_i V_p,i; the part of the measuring sphere outside the domain's
// bounded extent (below z = lo, above z = lo + H) is left out of ΔV_sphere;
// periodic images count (minimum image; the sphere is smaller than a period).
//   ε_c = 1 − Σ_i a_i V_p,i / ΔV_sphere,c
// Centroid: a particle counts whole in the cell holding its centre (cheap model).
//
// Measuring spheres overlap and leave gaps, so Σ_c a_i(c) ≠ 1: the force
// weights are normalised per particle, w_ic = a_i(c) / Σ_c a_i(c), which
// makes Σ_c F_c V_c = Σ_i f_i exactly (Newton's third law for the exchange).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "engine/particles.hpp"
#include "kernels/measuring_stencil.hpp"  // kMaxReachSpan, reach_span (the scene loader checks them); LatticeAxis
#include "kernels/sphere_lens.hpp"        // sphere_intersection_volume

namespace slugflow {

// A uniform Cartesian gas grid over the domain, x-fastest cell numbering.
struct CellLattice {
  int n[3] = {1, 1, 1};
  double lo[3] = {0, 0, 0};
  double h[3] = {1, 1, 1};  // cell sizes
  bool periodic[3] = {false, false, false};
  std::size_t cells() const { return static_cast<std::size_t>(n[0]) * n[1] * n[2]; }
  double cell_volume() const { return h[0] * h[1] * h[2]; }
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(n[0]) * (j + static_cast<std::size_t>(n[1]) * k);
  }
  double centre(int axis, int i) const { return lo[axis] + (i + 0.5) * h[axis]; }
  // Cell index i wrapped into [0, n) on a periodic axis. Particles are wrapped
  // at every neighbour build and drift less than a skin in between, so one
  // compare-and-shift almost always suffices; the integer division (~25
  // cycles, which dominated the coupling when it ran per lookup) is the rare
  // fallback.
  int wrap(int axis, int i) const {
    if (i < 0) i += n[axis];
    else if (i >= n[axis]) i -= n[axis];
    if (i < 0 || i >= n[axis]) i = ((i % n[axis]) + n[axis]) % n[axis];
    return i;
  }
  // Minimum image of a separation along a periodic axis (d itself otherwise).
  // Positions are wrapped at every neighbour build and drift less than L/4
  // between builds (NeighborBuilder::rebuild_due), so |d| < 1.5 L and one
  // compare-and-shift suffices.
  double min_image(int axis, double d) const {
    if (!periodic[axis]) return d;
    const double len = n[axis] * h[axis];
    return d > 0.5 * len ? d - len : (d < -0.5 * len ? d + len : d);
  }
  // The cell holding a point: wrapped on periodic axes, clamped on bounded ones.
  std::size_t cell_of(const double pos[3], int idx[3]) const {
    for (int a = 0; a < 3; ++a) idx[a] = cell_along(a, (pos[a] - lo[a]) / h[a]);
    return index(idx[0], idx[1], idx[2]);
  }
  // Axis a as the coupling kernels take it (kernels/lattice_axis.hpp).
  LatticeAxis axis(int a) const { return lattice_axis(lo[a], h[a], n[a], periodic[a]); }
  // The cell index along an axis of a coordinate in cell units (x − lo)/h.
  int cell_along(int axis, double cell_units) const {
    const int c = static_cast<int>(std::floor(cell_units));
    return periodic[axis] ? wrap(axis, c) : std::clamp(c, 0, n[axis] - 1);
  }
};

enum class PorosityModel { spherical_cell, centroid };

// Particle → cell weights in CSR form (per particle, in cell order), plus ε.
struct PorosityField {
  std::vector<double> porosity;             // per cell
  std::vector<double> solid_volume;         // Σ a_i V_p,i per cell [m³]
  std::vector<double> measuring_volume;     // ΔV_sphere (or cell volume) per cell [m³]
  std::vector<std::int32_t> offsets;        // per particle, size N + 1
  std::vector<std::int32_t> cell;           // cell of each weight
  std::vector<double> weight;               // normalised w_ic, Σ_c w_ic = 1 per particle
  std::vector<double> lens;                 // a_i V_p,i per weight [m³] (0 for the centroid fallback)
  // Scratch and cache of compute_porosity (kept so the time loop does not allocate).
  std::vector<std::int32_t> slot_cell;
  std::vector<double> slot_lens, slot_weight;
  std::vector<double> solid_partial;        // the solid volumes of the entries' four quarters, per cell
  std::vector<std::int32_t> block_entries;  // per block of particles: its entry count, then its first entry
  double cached_sphere_radius = -1, cached_h[3] = {}, cached_lo[3] = {};
  int cached_n[3] = {};
};

// Exchanges the scratch of compute_porosity (the slot arrays and the partial
// sums: nothing of a field's result) between two fields, so that a second
// field can be computed with the first one's grown scratch and no allocation.
inline void swap_scratch(PorosityField& a, PorosityField& b) {
  a.slot_cell.swap(b.slot_cell);
  a.slot_lens.swap(b.slot_lens);
  a.slot_weight.swap(b.slot_weight);
  a.solid_partial.swap(b.solid_partial);
  a.block_entries.swap(b.block_entries);
}

struct PorosityOptions {
  PorosityModel model = PorosityModel::spherical_cell;
  double sphere_diameter = 0.012;  // 3 d
  bool simd = true;  // the stencil search and its lens volumes with xsimd (kernels.simd; false: the scalar reference)
};

// Where compute_porosity runs its blocks of particles: on every thread (TBB),
// or all on the calling one (the porosity ahead on the gas task, whose data
// then stays in one core's cache: CoupledSystem::porosity_ahead).
enum class PorosityThreads { all, this_one };

// Fills `out` (reusing its storage). The blocks are fixed, so the result is
// the same bits on any thread count and either PorosityThreads. `positions`,
// if given, holds x, y, z arrays of p.size() to read in place of p's (the same
// values, copied for a reader on another core; see CoupledSystem::step).
void compute_porosity(const ParticleStore& p, const CellLattice& grid, const PorosityOptions& opt, PorosityField& out,
                      const double* const* positions = nullptr, PorosityThreads threads = PorosityThreads::all);

// Spreads per-particle forces onto cells as a volumetric force density
// F_c = Σ_i w_ic f_i / V_c [N/m³] with the weights of the last compute_porosity.
// An empty Fy skips the y component (for a gas that does not solve it: one y cell).
void spread_particle_forces(const PorosityField& field, const CellLattice& grid, std::span<const double> fx,
                            std::span<const double> fy, std::span<const double> fz, std::span<double> Fx,
                            std::span<double> Fy, std::span<double> Fz);

}  // namespace slugflow
