#include "engine/coupling/porosity.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>

#include "engine/analysis.hpp"

namespace slugflow {

double sphere_intersection_volume(double ra, double rb, double d) {
  if (d >= ra + rb) return 0.0;
  const double rmin = std::min(ra, rb);
  if (d <= std::abs(ra - rb)) return 4.0 / 3.0 * std::numbers::pi * rmin * rmin * rmin;
  // Lens: two caps. V = π (ra + rb − d)² (d² + 2d(ra + rb) − 3(ra − rb)²) / (12 d)
  const double s = ra + rb - d;
  return std::numbers::pi * s * s * (d * d + 2.0 * d * (ra + rb) - 3.0 * (ra - rb) * (ra - rb)) / (12.0 * d);
}

namespace {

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

// Positions are wrapped at every neighbour build and drift less than skin/2
// between builds, so |d| < 1.5 L and one compare-and-shift is the minimum image.
double min_image(const CellLattice& g, int a, double d) {
  if (!g.periodic[a]) return d;
  const double len = g.n[a] * g.h[a];
  return d > 0.5 * len ? d - len : (d < -0.5 * len ? d + len : d);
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
    for (int k = 0; k < g.n[2]; ++k)
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i) out.measuring_volume[g.index(i, j, k)] = measuring_volume(g, i, j, k, rm);
    // Calls emit(cell, lens volume) for every measuring sphere particle q meets.
    auto visit = [&](std::size_t q, auto&& emit) {
      const double pos[3] = {p.x[q], p.y[q], p.z[q]};
      const double reach = rm + p.radius[q];
      int lo[3], hi[3];  // cell index range whose centres can lie within `reach`
      for (int a = 0; a < 3; ++a) {
        lo[a] = static_cast<int>(std::floor((pos[a] - reach - g.lo[a]) / g.h[a] - 0.5));
        hi[a] = static_cast<int>(std::ceil((pos[a] + reach - g.lo[a]) / g.h[a] - 0.5));
        if (!g.periodic[a]) {
          lo[a] = std::max(lo[a], 0);
          hi[a] = std::min(hi[a], g.n[a] - 1);
        } else if (hi[a] - lo[a] + 1 > g.n[a]) {  // range wraps onto itself: visit each cell once
          lo[a] = 0;
          hi[a] = g.n[a] - 1;
        }
      }
      for (int k = lo[2]; k <= hi[2]; ++k)
        for (int j = lo[1]; j <= hi[1]; ++j)
          for (int i = lo[0]; i <= hi[0]; ++i) {
            const int w[3] = {i, j, k};
            int c[3];
            double d2 = 0;
            for (int a = 0; a < 3; ++a) {
              c[a] = g.periodic[a] ? ((w[a] % g.n[a]) + g.n[a]) % g.n[a] : w[a];
              const double d = min_image(g, a, g.centre(a, c[a]) - pos[a]);
              d2 += d * d;
            }
            const double vol = sphere_intersection_volume(rm, p.radius[q], std::sqrt(d2));
            if (vol > 0) emit(g.index(c[0], c[1], c[2]), vol);
          }
    };
    // Two parallel passes (count, fill) build the CSR in particle order, so the
    // result does not depend on the thread count; the solid volumes are then
    // summed serially in that order (cheap beside the lens evaluations).
    const std::size_t n = p.size();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const auto& r) {
      for (std::size_t q = r.begin(); q != r.end(); ++q) {
        std::int32_t count = 0;
        visit(q, [&](std::size_t, double) { ++count; });
        out.offsets[q + 1] = std::max<std::int32_t>(count, 1);  // 1: the centroid fallback below
      }
    });
    std::partial_sum(out.offsets.begin(), out.offsets.end(), out.offsets.begin());
    out.cell.resize(static_cast<std::size_t>(out.offsets[n]));
    out.weight.resize(out.cell.size());
    out.lens.resize(out.cell.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const auto& r) {
      for (std::size_t q = r.begin(); q != r.end(); ++q) {
        std::int32_t e = out.offsets[q];
        double total = 0;
        visit(q, [&](std::size_t cell, double vol) {
          out.cell[e] = static_cast<std::int32_t>(cell);
          out.lens[e++] = vol;
          total += vol;
        });
        // Normalise the force weights. The measuring spheres do not cover the
        // domain: in the paper's channel (spheres of 6 mm radius on a 10 x 7.1 mm
        // lattice, centred in a 13 mm thickness) a particle near y = 0 can miss
        // all of them. Its volume is then absent from ε, as in eq. 6, but its
        // force must still reach the gas: it goes whole to the cell holding its
        // centre (the centroid rule).
        if (total > 0) {
          for (std::int32_t k = out.offsets[q]; k < out.offsets[q + 1]; ++k) out.weight[k] = out.lens[k] / total;
        } else {
          const double pos[3] = {p.x[q], p.y[q], p.z[q]};
          int idx[3];
          out.cell[e] = static_cast<std::int32_t>(g.cell_of(pos, idx));
          out.lens[e] = 0.0;
          out.weight[e] = 1.0;
        }
      }
    });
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
