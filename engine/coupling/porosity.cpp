#include "engine/coupling/porosity.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <stdexcept>

#include "engine/analysis.hpp"
#include "kernels/simd_arch.hpp"
#include "kernels/sphere_lens_simd.hpp"

namespace slugflow {

namespace {

// compute_porosity's per-particle bound on the cells a reach can meet
// (namespace scope: GCC 12 fails on these as locals in the generic lambda,
// internal compiler error).
constexpr std::size_t kMaxSlots = static_cast<std::size_t>(kMaxReachSpan) * kMaxReachSpan * kMaxReachSpan;
// Lens distances buffered per kernel call (≥ kMaxSlots: one particle always fits), and
// the particles per call.
constexpr std::size_t kChunk = 1024, kMaxPending = 128;
static_assert(kChunk >= kMaxSlots);

// Measuring-sphere volume inside the bounded extent: the sphere is cut by the
// planes of every non-periodic axis (sphere–slab volume; the sphere is smaller
// than a cell pair, so cuts along different axes do not meet in the paper's
// channel — for corners this takes the slab of the most-cut axis only).
double measuring_volume(const CellLattice& g, int i, int j, int k, double radius) {
  const int idx[3] = {i, j, k};
  double v = 4.0 / 3.0 * std::numbers::pi * radius * radius * radius;
  for (int a = 0; a < 3; ++a) {
    if (g.periodic[a]) continue;
    const double c = g.centre(a, idx[a]);
    const double lo = g.lo[a], hi = g.lo[a] + g.n[a] * g.h[a];
    v = std::min(v, sphere_slab_volume(c, radius, lo, hi));
  }
  return v;
}


}  // namespace

void compute_porosity(const ParticleStore& p, const CellLattice& g, const PorosityOptions& opt, PorosityField& out) {
  const std::size_t nc = g.cells();
  out.solid_volume.assign(nc, 0.0);
  out.porosity.resize(nc);
  out.measuring_volume.resize(nc);
  out.offsets.assign(p.size() + 1, 0);
  out.cell.clear();
  out.weight.clear();
  const double rm = 0.5 * opt.sphere_diameter;

  if (opt.model == PorosityModel::centroid) {
    for (int k = 0; k < g.n[2]; ++k)
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i) out.measuring_volume[g.index(i, j, k)] = g.cell_volume();
    for (std::size_t q = 0; q < p.size(); ++q) {
      const double pos[3] = {p.x[q], p.y[q], p.z[q]};
      int idx[3];
      const std::size_t c = g.cell_of(pos, idx);
      out.solid_volume[c] += 4.0 / 3.0 * std::numbers::pi * p.radius[q] * p.radius[q] * p.radius[q];
      out.cell.push_back(static_cast<std::int32_t>(c));
      out.weight.push_back(1.0);
      out.offsets[q + 1] = static_cast<std::int32_t>(out.cell.size());
    }
  } else {
    // The measuring volumes depend on the lattice and the sphere only.
    const bool same = out.cached_sphere_radius == rm && out.measuring_volume.size() == nc &&
                      std::equal(g.n, g.n + 3, out.cached_n) && std::equal(g.h, g.h + 3, out.cached_h) &&
                      std::equal(g.lo, g.lo + 3, out.cached_lo);
    if (!same) {
      for (int k = 0; k < g.n[2]; ++k)
        for (int j = 0; j < g.n[1]; ++j)
          for (int i = 0; i < g.n[0]; ++i) out.measuring_volume[g.index(i, j, k)] = measuring_volume(g, i, j, k, rm);
      out.cached_sphere_radius = rm;
      std::copy(g.n, g.n + 3, out.cached_n);
      std::copy(g.h, g.h + 3, out.cached_h);
      std::copy(g.lo, g.lo + 3, out.cached_lo);
    }
    const std::size_t n = p.size();
    // One pass over the particles, each writing its lens volumes into S fixed
    // slots (S bounds the cells any particle's reach can span), then a
    // compaction into the CSR. The cell range is separable: per axis, the
    // wrapped cell index and the squared minimum-image distance of its centre,
    // so the inner loop is an add, a compare and (for the cells the particle
    // meets) the lens formula — no integer division, no recomputed centres.
    double r_max = 0;
    for (std::size_t q = 0; q < n; ++q) r_max = std::max(r_max, p.radius[q]);
    constexpr int kAxisMax = kMaxReachSpan;
    int span[3];
    for (int a = 0; a < 3; ++a) {
      span[a] = reach_span(rm + r_max, g.h[a], g.n[a]);
      if (span[a] > kAxisMax)  // the scene loader refuses such grids; a direct caller gets this
        throw std::invalid_argument("porosity: the measuring sphere spans more than 8 gas cells along an axis");
    }
    const std::size_t slots = static_cast<std::size_t>(span[0]) * span[1] * span[2];
    struct AxisSearch {
      double inv_h;
      bool whole;  // periodic, and a reach can span the period: visit every cell
    } axis[3];
    for (int a = 0; a < 3; ++a) {
      axis[a].inv_h = 1.0 / g.h[a];
      axis[a].whole = g.periodic[a] && span[a] == g.n[a];
    }
    out.slot_cell.resize(n * slots);
    out.slot_lens.resize(n * slots);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const auto& r) {
      // The lens volumes of many particles are evaluated in one kernel call:
      // per particle (~2 lenses in the slug scene) the square roots and
      // divisions of a batch form a chain the core waits on; over a chunk of ~100 particles
      // they overlap (perf, 1 thread: per-particle calls took ~38 ns per particle,
      // ~7x the kernel's throughput in bench_coupling BM_SphereLens). Each
      // particle's distances and radii go to the chunk buffer, its cells
      // straight to its slots.
      alignas(64) double chunk_d2[kChunk], chunk_rb[kChunk];
      struct Pending {
        std::size_t q;
        std::int32_t begin, met;
      };
      Pending pending[kMaxPending];
      std::size_t npending = 0, fill = 0;
      auto flush = [&] {
        if (fill == 0) {  // only particles that meet no measuring sphere
        } else if (opt.simd) {
          sphere_intersection_volumes_from_dist2<NativeArch>(rm, chunk_rb, chunk_d2, fill);
        } else {
          for (std::size_t e = 0; e < fill; ++e)
            chunk_d2[e] = sphere_intersection_volume(rm, chunk_rb[e], std::sqrt(chunk_d2[e]));
        }
        for (std::size_t k = 0; k < npending; ++k) {
          const std::size_t q = pending[k].q;
          std::int32_t* slot_cell = out.slot_cell.data() + q * slots;
          double* slot_lens = out.slot_lens.data() + q * slots;
          const double* lens = chunk_d2 + pending[k].begin;
          // Keep the cells with a positive volume (√d² may round up to the reach).
          std::int32_t e = 0;
          double total = 0;
          for (std::int32_t m = 0; m < pending[k].met; ++m) {  // branch-free compaction
            const double vol = lens[m];
            slot_cell[e] = slot_cell[m];
            slot_lens[e] = vol;
            total += vol;  // (vol ≥ 0)
            e += vol > 0;
          }
          if (total == 0) {
            // The measuring spheres do not cover the domain: in the paper's
            // channel (spheres of 6 mm radius on a 10 x 7.1 mm lattice, centred
            // in a 13 mm thickness) a particle near y = 0 can miss all of them.
            // Its volume is then absent from ε, as in eq. 6, but its force must
            // still reach the gas: it goes whole to the cell holding its centre
            // (the centroid rule).
            const double pos[3] = {p.x[q], p.y[q], p.z[q]};
            int idx[3];
            slot_cell[0] = static_cast<std::int32_t>(g.cell_of(pos, idx));
            slot_lens[0] = 0.0;
            e = 1;
          }
          out.offsets[q + 1] = e;
        }
        npending = fill = 0;
      };
      for (std::size_t q = r.begin(); q != r.end(); ++q) {
        if (fill + slots > kChunk || npending == kMaxPending) flush();
        const double pos[3] = {p.x[q], p.y[q], p.z[q]};
        const double radius = p.radius[q];
        const double reach = rm + radius, reach2 = reach * reach;
        int cells[3][kAxisMax];
        double dist2[3][kAxisMax];
        for (int a = 0; a < 3; ++a) {
          if (axis[a].whole) {  // the reach can wrap onto itself: every cell once, at its nearest image
            for (int c = 0; c < g.n[a]; ++c) {
              const double d = g.min_image(a, g.centre(a, c) - pos[a]);
              cells[a][c] = c;
              dist2[a][c] = d * d;
            }
            continue;
          }
          // In cell units the point sits at t (cell c's centre at c), and the
          // cells within reach are the integers c with |c − t| < w = reach / h,
          // at most span[a] of them from lo = ⌈t − w⌉. Multiplying by 1/h may
          // round the ends across an integer: w is widened by a relative
          // kReachWidening so that every such cell is in (the d² < reach² test drops the extra
          // ones; one the rounding adds past span[a] lies on the reach, where
          // its lens is 0 to round-off). The stencil has the fixed length
          // span[a], its cells past the range or outside a bounded axis
          // pushed past the reach: no data-dependent trip counts, so no
          // mispredicted loop exits.
          const double t = (pos[a] - g.lo[a]) * axis[a].inv_h - 0.5;
          const double w = reach * axis[a].inv_h * (1.0 + kReachWidening);
          // On a bounded axis the stencil starts at cell 0 at the lowest: its
          // span may be capped at n (a reach longer than the axis), and a
          // start below 0 would then leave the top cells out.
          int lo = static_cast<int>(std::ceil(t - w));
          if (!g.periodic[a]) lo = std::max(lo, 0);
          const int hi = static_cast<int>(std::floor(t + w));
          // Written as arithmetic, not as branches (GCC turned `in ? d² : ∞` into
          // a branch on c ≤ hi, mispredicted for ~1 particle in 2): a cell out of
          // range gets d² + 1e300. Unwrapped, cell lo + m is the image within
          // reach, at (lo + m − t) h; on a periodic axis it is within one period
          // of [0, n) (positions are wrapped at every neighbour build and drift
          // less than a skin), so one shift wraps it (the clamp only keeps a
          // stray index inside the array).
          const int na = g.n[a];
          for (int m = 0; m < span[a]; ++m) {
            const int c = lo + m;
            const double d = (c - t) * g.h[a];
            int out_of_range = c > hi;
            int cw = c;
            if (g.periodic[a]) {
              cw += na * (static_cast<int>(c < 0) - static_cast<int>(c >= na));
            } else {
              out_of_range |= static_cast<int>(c < 0) | static_cast<int>(c >= na);
            }
            cells[a][m] = std::clamp(cw, 0, na - 1);
            dist2[a][m] = d * d + out_of_range * 1e300;
          }
        }
        // The cells the particle's reach meets, with their squared distances;
        // misses (~2/3 of the paper grid's 6-cell stencil) are left out before the lens volumes.
        // Branch-free: every candidate is written, and the fill advances only
        // for a hit (the misses are unpredictable; a branch on them cost more
        // than the stores).
        std::int32_t* slot_cell = out.slot_cell.data() + q * slots;
        const std::size_t begin = fill;
        for (int k = 0; k < span[2]; ++k)
          for (int j = 0; j < span[1]; ++j) {
            const std::int32_t row = static_cast<std::int32_t>(g.index(0, cells[1][j], cells[2][k]));
            const double d2_jk = dist2[1][j] + dist2[2][k];
            for (int i = 0; i < span[0]; ++i) {
              const double d2 = dist2[0][i] + d2_jk;
              slot_cell[fill - begin] = row + cells[0][i];
              chunk_d2[fill] = d2;
              chunk_rb[fill] = radius;
              fill += d2 < reach2;
            }
          }
        pending[npending++] = {q, static_cast<std::int32_t>(begin), static_cast<std::int32_t>(fill - begin)};
      }
      flush();
    });
    std::partial_sum(out.offsets.begin(), out.offsets.end(), out.offsets.begin());
    // The entry count moves with the particles: grow with 1/8 slack, so a new
    // maximum by a few entries does not reallocate in the time loop.
    const std::size_t entries = static_cast<std::size_t>(out.offsets[n]);
    for (auto* v : {&out.weight, &out.lens})
      if (entries > v->capacity()) v->reserve(entries + entries / 8);
    if (entries > out.cell.capacity()) out.cell.reserve(entries + entries / 8);
    out.cell.resize(entries);
    out.weight.resize(entries);
    out.lens.resize(entries);
    // Compact and normalise the force weights, w_ic = a_i(c) / Σ_c a_i(c).
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const auto& r) {
      for (std::size_t q = r.begin(); q != r.end(); ++q) {
        const std::int32_t b = out.offsets[q], m = out.offsets[q + 1] - b;
        const std::int32_t* slot_cell = out.slot_cell.data() + q * slots;
        const double* slot_lens = out.slot_lens.data() + q * slots;
        double total = 0;
        for (std::int32_t e = 0; e < m; ++e) total += slot_lens[e];
        const double inv = total > 0 ? 1.0 / total : 0.0;
        for (std::int32_t e = 0; e < m; ++e) {
          out.cell[b + e] = slot_cell[e];
          out.lens[b + e] = slot_lens[e];
          out.weight[b + e] = total > 0 ? slot_lens[e] * inv : 1.0;
        }
      }
    });
    // Solid volumes summed serially in particle order: independent of the
    // thread count (and cheap beside the lens evaluations).
    for (std::size_t e = 0; e < out.cell.size(); ++e) out.solid_volume[static_cast<std::size_t>(out.cell[e])] += out.lens[e];
  }
  for (std::size_t c = 0; c < nc; ++c) out.porosity[c] = 1.0 - out.solid_volume[c] / out.measuring_volume[c];
}

void spread_particle_forces(const PorosityField& field, const CellLattice& g, std::span<const double> fx,
                            std::span<const double> fy, std::span<const double> fz, std::span<double> Fx,
                            std::span<double> Fy, std::span<double> Fz) {
  std::fill(Fx.begin(), Fx.end(), 0.0);
  std::fill(Fy.begin(), Fy.end(), 0.0);
  std::fill(Fz.begin(), Fz.end(), 0.0);
  const double inv_v = 1.0 / g.cell_volume();
  for (std::size_t q = 0; q + 1 < field.offsets.size(); ++q)
    for (std::int32_t e = field.offsets[q]; e < field.offsets[q + 1]; ++e) {
      const std::size_t c = static_cast<std::size_t>(field.cell[e]);
      const double w = field.weight[e] * inv_v;
      Fx[c] += w * fx[q];
      Fy[c] += w * fy[q];
      Fz[c] += w * fz[q];
    }
}

}  // namespace slugflow
