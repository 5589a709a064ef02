#include "engine/coupling/porosity.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "engine/analysis.hpp"
#include "kernels/measuring_stencil_simd.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow {

namespace {

// Slots per kernel call in compute_porosity (namespace scope: GCC 12 fails on
// such constants as locals in the generic lambda, internal compiler error):
// two 32 kB arrays, within L2, holding one block of the largest stencil.
constexpr std::size_t kBlockEntries = 4096;
static_assert(kBlockEntries >= 8 * kMaxReachSpan * kMaxReachSpan * kMaxReachSpan);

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

// max_q R_q over batches: the serial max is a chain of ~n dependent compares.
double largest_radius(const aligned_vector<double>& radius) {
  using B = xsimd::batch<double, NativeArch>;
  constexpr std::size_t W = B::size;
  const std::size_t n = radius.size(), whole = n / W * W;
  B acc(0.0);
  for (std::size_t q = 0; q < whole; q += W) acc = xsimd::max(acc, B::load_unaligned(radius.data() + q));
  alignas(64) double lane[W];  // (xsimd 8.1 has no reduce_max)
  acc.store_aligned(lane);
  double r_max = 0;
  for (double r : lane) r_max = std::max(r_max, r);
  for (std::size_t q = whole; q < n; ++q) r_max = std::max(r_max, radius[q]);
  return r_max;
}

}  // namespace

void compute_porosity(const ParticleStore& p, const CellLattice& g, const PorosityOptions& opt, PorosityField& out,
                      const double* const* positions, PorosityThreads threads) {
  const double* px = positions ? positions[0] : p.x.data();
  const double* py = positions ? positions[1] : p.y.data();
  const double* pz = positions ? positions[2] : p.z.data();
  const std::size_t nc = g.cells();
  out.solid_volume.assign(nc, 0.0);
  out.porosity.resize(nc);
  out.measuring_volume.resize(nc);
  out.offsets.resize(p.size() + 1);  // both models write every offset past the first
  out.offsets[0] = 0;
  const double rm = 0.5 * opt.sphere_diameter;

  if (opt.model == PorosityModel::centroid) {
    out.cell.clear();
    out.weight.clear();
    for (int k = 0; k < g.n[2]; ++k)
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i) out.measuring_volume[g.index(i, j, k)] = g.cell_volume();
    for (std::size_t q = 0; q < p.size(); ++q) {
      const double pos[3] = {px[q], py[q], pz[q]};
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
    // compaction into the CSR. The stencil and its lenses come from the kernel
    // (kernels/measuring_stencil*.hpp) for a block of particles at a time, slot-major.
    const double r_max = largest_radius(p.radius);
    MeasuringStencil stencil;
    stencil.measuring_radius = rm;
    for (int a = 0; a < 3; ++a) {
      stencil.axis[a] = make_stencil_axis(g.axis(a), rm + r_max);
      if (stencil.axis[a].span > kMaxReachSpan)  // the scene loader refuses such grids; a direct caller gets this
        throw std::invalid_argument("porosity: the measuring sphere spans more than 8 gas cells along an axis");
    }
    const std::size_t slots = static_cast<std::size_t>(stencil.slots());
    // Particles per kernel call: as many as kBlockEntries slots hold (256 on
    // the paper's grid, 6 slots), a multiple of every batch width. The blocks
    // are fixed (not TBB's pieces), so each block compacts its entries into one
    // contiguous run: of its slot region, the CSR then one copy per block
    // (PorosityThreads::all), or straight into the CSR in block order (this_one).
    const std::size_t block = std::clamp<std::size_t>(kBlockEntries / slots / 8 * 8, 8, 256);
    const std::size_t blocks = (n + block - 1) / block;
    // Block b's lenses, then the hits with their force weights packed into
    // the run at run_cell, run_lens, run_weight (room for m · slots entries),
    // and its particles' offsets within the run; a particle that misses every
    // measuring sphere goes whole to the cell holding its centre
    // (kernels/measuring_stencil.hpp). Returns the run's entry count.
    auto fill_block = [&](std::size_t b, double* block_cell, double* block_lens, std::int32_t* run_cell,
                          double* run_lens, double* run_weight) {
      const std::size_t b0 = b * block, m = std::min(block, n - b0);
      auto centre_cell = [&](std::size_t l) {
        const double pos[3] = {px[b0 + l], py[b0 + l], pz[b0 + l]};
        int idx[3];
        return static_cast<std::int32_t>(g.cell_of(pos, idx));
      };
      std::int32_t* counts = out.offsets.data() + b0 + 1;
      if (opt.simd) {
        measuring_lenses_batch<NativeArch>(stencil, px + b0, py + b0, pz + b0, p.radius.data() + b0, m, block_cell,
                                           block_lens, block);
        compact_lenses_batch<NativeArch>(block_cell, block_lens, block, slots, m, centre_cell, run_cell, run_lens,
                                         run_weight, counts);
      } else {
        for (std::size_t l = 0; l < m; ++l)
          measuring_lenses(stencil, px[b0 + l], py[b0 + l], pz[b0 + l], p.radius[b0 + l], block_cell + l,
                           block_lens + l, block);
        compact_lenses(block_cell, block_lens, block, slots, m, centre_cell, run_cell, run_lens, run_weight, counts);
      }
      std::partial_sum(counts, counts + m, counts);  // the counts to offsets within the run
      return counts[m - 1];
    };
    // The entry count moves with the particles: grow with 1/8 slack, so a new
    // maximum by a few entries does not reallocate in the time loop.
    auto size_csr = [&](std::size_t entries) {
      for (auto* v : {&out.weight, &out.lens})
        if (entries > v->capacity()) v->reserve(entries + entries / 8);
      if (entries > out.cell.capacity()) out.cell.reserve(entries + entries / 8);
      out.cell.resize(entries);
      out.weight.resize(entries);
      out.lens.resize(entries);
    };
    std::size_t entries = 0;
    if (threads == PorosityThreads::this_one) {
      // In block order the run of block b starts where the runs before it end:
      // each block packs straight into the CSR, with no slot region and no copy
      // (the CSR holds room for the block's m · slots entries beyond that point).
      alignas(64) double block_cell[kBlockEntries], block_lens[kBlockEntries];
      for (std::size_t b = 0; b < blocks; ++b) {
        const std::size_t b0 = b * block, m = std::min(block, n - b0);
        if (entries + m * slots > out.cell.size()) size_csr(entries + m * slots);
        const std::int32_t count = fill_block(b, block_cell, block_lens, out.cell.data() + entries,
                                              out.lens.data() + entries, out.weight.data() + entries);
        const std::int32_t first = static_cast<std::int32_t>(entries);
        for (std::size_t q = b0 + 1, q_end = b0 + m + 1; q < q_end; ++q) out.offsets[q] += first;
        entries += static_cast<std::size_t>(count);
      }
      size_csr(entries);
    } else {
      // Each block into its slot region, on any thread; then each run copied
      // to its place in the CSR.
      for (auto* v : {&out.slot_lens, &out.slot_weight}) v->resize(blocks * block * slots);
      out.slot_cell.resize(blocks * block * slots);
      out.block_entries.resize(blocks);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& r) {
        alignas(64) double block_cell[kBlockEntries], block_lens[kBlockEntries];
        for (std::size_t b = r.begin(); b != r.end(); ++b) {
          const std::size_t at = b * block * slots;
          out.block_entries[b] = fill_block(b, block_cell, block_lens, out.slot_cell.data() + at,
                                            out.slot_lens.data() + at, out.slot_weight.data() + at);
        }
      });
      // Each block's base: its place in the CSR (a few hundred blocks, serial).
      std::int32_t base = 0;
      for (std::size_t b = 0; b < blocks; ++b) base += std::exchange(out.block_entries[b], base);
      entries = static_cast<std::size_t>(base);
      size_csr(entries);
      // Each block's offsets made global, and its run copied to its place in the CSR.
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& r) {
        for (std::size_t b = r.begin(); b != r.end(); ++b) {
          const std::size_t b0 = b * block, from = b0 * slots;
          const std::int32_t first = out.block_entries[b];
          const std::size_t count = static_cast<std::size_t>(b + 1 < blocks ? out.block_entries[b + 1] : base) -
                                    static_cast<std::size_t>(first);
          for (std::size_t q = b0 + 1, q_end = std::min(b0 + block, n) + 1; q < q_end; ++q) out.offsets[q] += first;
          const std::size_t dst = static_cast<std::size_t>(first);
          std::copy_n(out.slot_cell.data() + from, count, out.cell.data() + dst);
          std::copy_n(out.slot_lens.data() + from, count, out.lens.data() + dst);
          std::copy_n(out.slot_weight.data() + from, count, out.weight.data() + dst);
        }
      });
    }
    // Solid volumes: Σ of the lenses per cell. In entry order this is a chain
    // of adds through memory (the particles that follow one another share
    // their cells: ~3 cycles per entry, ~20 µs on the slug scene, serial).
    // Instead the entries' four quarters are summed into four arrays in one
    // interleaved loop, whose chains are independent, and the four sums are
    // added per cell: ((q0 + q1) + q2) + q3, in each quarter entry order. A
    // fixed grouping of the entries: independent of the thread count.
    constexpr std::size_t kParts = 4;
    out.solid_partial.assign(kParts * nc, 0.0);
    const std::size_t quarter = entries / kParts;
    double* part[kParts];
    for (std::size_t k = 0; k < kParts; ++k) part[k] = out.solid_partial.data() + k * nc;
    const std::int32_t* cell = out.cell.data();
    const double* lens = out.lens.data();
    for (std::size_t e = 0; e < quarter; ++e)
      for (std::size_t k = 0; k < kParts; ++k) {
        const std::size_t at = k * quarter + e;
        part[k][static_cast<std::size_t>(cell[at])] += lens[at];
      }
    for (std::size_t e = kParts * quarter; e < entries; ++e)
      part[kParts - 1][static_cast<std::size_t>(cell[e])] += lens[e];
    for (std::size_t c = 0; c < nc; ++c) out.solid_volume[c] = ((part[0][c] + part[1][c]) + part[2][c]) + part[3][c];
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
  // Each entry is a read-modify-write per component of a cell that the
  // entries before it (the same cells, Morton neighbours) have just written:
  // ~1.5 ns per entry for the three. So a y the gas does not solve is skipped
  // (Fy empty), a third of the work on the paper's 2D grid.
  auto spread = [&]<bool with_y>() {
    for (std::size_t q = 0; q + 1 < field.offsets.size(); ++q)
      for (std::int32_t e = field.offsets[q]; e < field.offsets[q + 1]; ++e) {
        const std::size_t c = static_cast<std::size_t>(field.cell[e]);
        const double w = field.weight[e] * inv_v;
        Fx[c] += w * fx[q];
        if constexpr (with_y) Fy[c] += w * fy[q];
        Fz[c] += w * fz[q];
      }
  };
  if (Fy.empty())
    spread.template operator()<false>();
  else
    spread.template operator()<true>();
}

}  // namespace slugflow
