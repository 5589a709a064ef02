#pragma once
// The measuring spheres a particle meets (SPEC §4, the spherical-cell porosity
// of engine/coupling/porosity.hpp): for one particle, the gas cells whose
// measuring sphere of radius r_m its reach r_m + R touches, with the lens
// volume of each intersection. This is the scalar reference;
// kernels/measuring_stencil_simd.hpp does the same over W particles at a time.
//
// The cell range is separable. Per axis, in cell units the particle sits at
// t = (x − lo)/h − ½ (cell c's centre at c), and the cells within reach are
// the integers c with |c − t| < w = reach / h: at most `span` of them, from
// ⌈t − w⌉. The stencil has the fixed length span on every axis (cells past
// the range, or outside a bounded axis, get d² + 1e300, so their lens is 0):
// no data-dependent trip counts, so no mispredicted loop exits. Multiplying by
// 1/h may round the ends across an integer: w is widened by a relative
// kReachWidening so that every cell within reach is in (the d² < reach² test
// drops the extra ones). On a periodic axis cell lo + m is the image within
// reach, at (lo + m − t) h; positions are wrapped at every neighbour build and
// drift less than a skin, so it lies within one period of [0, n) and one shift
// wraps it. An axis whose reach can span the whole period ("whole") lists
// every cell once, at its nearest image, and when the reach exceeds half the
// period also at the image beyond (SPEC §4: periodic images count): the
// paper's one y cell of 13 mm with r_m + R = 8 mm sees a particle near y = 0
// through both of its images (review finding: the nearest alone lost ~0.5 %
// of the solid volume, a bias of ~0.003 in ε at a solid fraction of 0.55).
// A lens is summed over the images in the slot of its cell, nearest first.
// (Two images at most: the far one is ≥ period/2 away and a third ≥ period,
// beyond any reach the scene loader allows, r_m ≤ period/2 and R < period/2.)
//
// Slot s = i + span_x (j + span_y k) of the output holds stencil cell (i, j, k):
// its lattice index (x-fastest) and the lens volume, 0 for a miss. Outputs are
// slot-major with a stride, out[s · stride], so that the SIMD kernel writes
// whole batches of particles per slot.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "kernels/lattice_axis.hpp"  // LatticeAxis; mul_add
#include "kernels/sphere_lens.hpp"   // sphere_intersection_volume

namespace slugflow {

// Cells along one axis that a particle's reach (measuring radius + particle
// radius) can span, at most kMaxReachSpan (the scene loader refuses more): the
// integers within w = reach / h of the particle's coordinate in cell units,
// at most floor(2w) + 1 of them, counted with twice the widening.
constexpr int kMaxReachSpan = 8;
constexpr double kReachWidening = 1e-12;
inline int reach_span(double reach, double cell_size, int cells) {
  return std::min(cells, static_cast<int>(std::floor(2.0 * reach / cell_size * (1.0 + 2 * kReachWidening))) + 1);
}

// A lattice axis with the stencil a reach can span along it.
struct StencilAxis : LatticeAxis {
  int span = 1;        // stencil length, ≤ kMaxReachSpan
  bool whole = false;  // periodic and span == n: every cell once, at its nearest image
  bool far_image = false;  // whole, and a reach can exceed half the period: the image beyond too
  int images() const { return far_image ? 2 : 1; }
};

// The stencil axis of a lattice axis for reaches up to reach_max.
inline StencilAxis make_stencil_axis(const LatticeAxis& lattice, double reach_max) {
  StencilAxis ax;
  static_cast<LatticeAxis&>(ax) = lattice;
  ax.span = reach_span(reach_max, lattice.h, lattice.n);
  ax.whole = lattice.periodic && ax.span == lattice.n;
  ax.far_image = ax.whole && reach_max > 0.5 * lattice.period;
  return ax;
}

struct MeasuringStencil {
  StencilAxis axis[3];
  double measuring_radius = 0.006;  // r_m
  int slots() const { return axis[0].span * axis[1].span * axis[2].span; }
};

// One axis of the stencil: the wrapped cell index and the squared distance of
// its centre to the particle for m < span (+1e300 for a cell out of range);
// with far_image, dist2_far[m] that of the image beyond, period − |d|.
inline void stencil_axis(const StencilAxis& ax, double x, double reach, int* cell, double* dist2, double* dist2_far) {
  if (ax.whole) {
    for (int c = 0; c < ax.n; ++c) {
      const double d = ax.min_image(ax.centre(c) - x);
      cell[c] = c;
      dist2[c] = d * d;
      if (ax.far_image) {
        const double far = ax.period - std::abs(d);
        dist2_far[c] = far * far;
      }
    }
    return;
  }
  const double t = mul_add(x - ax.lo, ax.inv_h, -0.5);
  const double w = reach * ax.inv_h * (1.0 + kReachWidening);
  // On a bounded axis the stencil starts at cell 0 at the lowest: its span may
  // be capped at n (a reach longer than the axis), and a start below 0 would
  // then leave the top cells out.
  int lo = static_cast<int>(std::ceil(t - w));
  if (!ax.periodic) lo = std::max(lo, 0);
  const int hi = static_cast<int>(std::floor(t + w));
  for (int m = 0; m < ax.span; ++m) {
    const int c = lo + m;
    const double d = (c - t) * ax.h;
    bool out_of_range = c > hi;
    int wrapped = c;
    if (ax.periodic)
      wrapped += c < 0 ? ax.n : (c >= ax.n ? -ax.n : 0);
    else
      out_of_range = out_of_range || c < 0 || c >= ax.n;
    cell[m] = std::clamp(wrapped, 0, ax.n - 1);  // the clamp only keeps a stray index inside the array
    dist2[m] = out_of_range ? d * d + 1e300 : d * d;
  }
}

// The stencil of one particle at (x, y, z) with radius `radius`: cell[s · stride]
// its lattice index, volume[s · stride] the lens volume (0 where the reach misses).
inline void measuring_lenses(const MeasuringStencil& st, double x, double y, double z, double radius, double* cell,
                             double* volume, std::size_t stride) {
  const double reach = st.measuring_radius + radius, reach2 = reach * reach;
  int cells[3][kMaxReachSpan];
  double dist2[3][2][kMaxReachSpan];  // [axis][image: nearest, beyond][m]
  const double pos[3] = {x, y, z};
  for (int a = 0; a < 3; ++a) stencil_axis(st.axis[a], pos[a], reach, cells[a], dist2[a][0], dist2[a][1]);
  const StencilAxis* ax = st.axis;
  std::size_t s = 0;
  for (int k = 0; k < ax[2].span; ++k)
    for (int j = 0; j < ax[1].span; ++j) {
      const int row = ax[0].n * (cells[1][j] + ax[1].n * cells[2][k]);
      for (int i = 0; i < ax[0].span; ++i, ++s) {
        cell[s * stride] = row + cells[0][i];
        double vol = 0.0;  // (+0 and the nearest image's lens: that lens's bits)
        for (int kz = 0; kz < ax[2].images(); ++kz)
          for (int jy = 0; jy < ax[1].images(); ++jy) {
            const double d2_jk = dist2[1][jy][j] + dist2[2][kz][k];
            for (int ix = 0; ix < ax[0].images(); ++ix) {
              const double d2 = dist2[0][ix][i] + d2_jk;
              vol += d2 < reach2 ? sphere_intersection_volume(st.measuring_radius, radius, std::sqrt(d2)) : 0.0;
            }
          }
        volume[s * stride] = vol;
      }
    }
}

// The hits of `count` particles' stencils packed into one CSR run: the cells
// and volumes as measuring_lenses leaves them (slot-major, `stride`), and for
// each particle l in order its slots with a positive volume, in slot order,
// with the normalised force weight w = a_s / Σ_s a_s (the misses, ~2/3 of the
// paper grid's stencil, are 0; so is a lens whose √d² rounds up to the reach).
// A particle that meets no measuring sphere (in the paper's channel one near
// y = 0 can miss all of them) gets a single entry: centre_cell(l), the cell
// holding its centre, with volume 0 and weight 1, so that its volume is absent
// from ε as in eq. 6 but its force still reaches the gas. Writes
// entries[l] = the particle's entry count and returns the run's length. The
// outputs need room for count × slots entries (the fixed trip count below
// writes each slot at the fill and advances it only past a hit, so it writes
// up to one junk entry after the run, never past that room).
template <class CentreCell>
std::size_t compact_lenses(const double* cell, const double* volume, std::size_t stride, std::size_t slots,
                           std::size_t count, CentreCell&& centre_cell, std::int32_t* out_cell, double* out_volume,
                           double* out_weight, std::int32_t* entries) {
  std::size_t e = 0;
  for (std::size_t l = 0; l < count; ++l) {
    double total = 0;
    for (std::size_t s = 0; s < slots; ++s) total += volume[s * stride + l];  // (vol ≥ 0)
    const std::size_t first = e;
    if (total > 0) {
      // Branch-free, fixed trip count: the hits are unpredictable.
      const double inv = 1.0 / total;
      for (std::size_t s = 0; s < slots; ++s) {
        const double vol = volume[s * stride + l];
        out_cell[e] = static_cast<std::int32_t>(cell[s * stride + l]);
        out_volume[e] = vol;
        out_weight[e] = vol * inv;
        e += vol > 0;
      }
    } else {
      out_cell[e] = centre_cell(l);
      out_volume[e] = 0.0;
      out_weight[e] = 1.0;
      ++e;
    }
    entries[l] = static_cast<std::int32_t>(e - first);
  }
  return e;
}

}  // namespace slugflow
