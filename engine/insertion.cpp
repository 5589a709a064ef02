#include "engine/insertion.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

namespace slugflow {

ParticleStore insert_particles(const Scene& scene) {
  ParticleStore p;
  p.set_wall_count(scene.walls.size());
  const double r = 0.5 * scene.material.diameter;
  const double lo[3] = {scene.domain_lo[0], scene.domain_lo[1], scene.domain_lo[2]};
  const double len[3] = {scene.domain_length[0], scene.domain_length[1], scene.domain_length[2]};
  const bool per[3] = {scene.periodic[0], scene.periodic[1], scene.periodic[2]};
  const Box box = make_box(lo, len, per);

  // Hash grid of placed centres, cell side ≥ d, so a candidate checks 27 cells.
  // At most 1024 cells per axis (larger cells stay correct, only slower): a
  // sparse scene in a long domain must not allocate a cell per diameter
  // (estimate_memory in engine/scene.cpp counts the same grid).
  int n[3];
  for (int a = 0; a < 3; ++a) n[a] = static_cast<int>(std::clamp(std::floor(len[a] / (2.0 * r)), 1.0, 1024.0));
  const double cell[3] = {len[0] / n[0], len[1] / n[1], len[2] / n[2]};
  std::vector<std::vector<std::int32_t>> grid(static_cast<std::size_t>(n[0]) * n[1] * n[2]);
  auto coord = [&](double v, int a) {
    int c = static_cast<int>(std::floor((v - lo[a]) / cell[a]));
    return per[a] ? ((c % n[a]) + n[a]) % n[a] : std::clamp(c, 0, n[a] - 1);
  };
  auto cell_index = [&](double x, double y, double z) {
    return coord(x, 0) + static_cast<std::size_t>(n[0]) * (coord(y, 1) + static_cast<std::size_t>(n[1]) * coord(z, 2));
  };
  // The cell at offset (dx, dy, dz) from ci, wrapped on periodic axes; −1 past
  // a bounded one. The three neighbours of every cell along each axis are
  // tabulated once: the packed fill asks for 27 cells per centre and sweep,
  // each of which cost two integer modulos per periodic axis.
  std::array<std::vector<std::ptrdiff_t>, 3> along;
  for (int a = 0; a < 3; ++a) {
    along[a].resize(3 * static_cast<std::size_t>(n[a]));
    for (int q = 0; q < n[a]; ++q)
      for (int d = -1; d <= 1; ++d) {
        int t = q + d;
        if (per[a]) t = ((t % n[a]) + n[a]) % n[a];
        along[a][static_cast<std::size_t>(3 * q + d + 1)] = per[a] || (t >= 0 && t < n[a]) ? t : -1;
      }
  }
  auto offset_cell = [&](const int ci[3], int dx, int dy, int dz) -> std::ptrdiff_t {
    const std::ptrdiff_t qx = along[0][static_cast<std::size_t>(3 * ci[0] + dx + 1)];
    const std::ptrdiff_t qy = along[1][static_cast<std::size_t>(3 * ci[1] + dy + 1)];
    const std::ptrdiff_t qz = along[2][static_cast<std::size_t>(3 * ci[2] + dz + 1)];
    if (qx < 0 || qy < 0 || qz < 0) return -1;
    return qx + static_cast<std::ptrdiff_t>(n[0]) * (qy + static_cast<std::ptrdiff_t>(n[1]) * qz);
  };

  for (std::size_t k = 0; k < scene.inserts.size(); ++k) {
    const InsertRegion& reg = scene.inserts[k];
    std::mt19937_64 rng(reg.seed);
    double a_lo[3], a_hi[3];
    for (int a = 0; a < 3; ++a) {
      const bool spans_periodic = per[a] && reg.lo[a] <= lo[a] && reg.hi[a] >= lo[a] + len[a];
      a_lo[a] = spans_periodic ? reg.lo[a] : reg.lo[a] + r;
      a_hi[a] = spans_periodic ? reg.hi[a] : reg.hi[a] - r;
      if (a_hi[a] < a_lo[a])
        throw SceneError(fmt::format("{}: insert[{}] is thinner than one particle diameter along {}", scene.source, k,
                                     "xyz"[a]));
    }
    std::uniform_real_distribution<double> ux(a_lo[0], a_hi[0]), uy(a_lo[1], a_hi[1]), uz(a_lo[2], a_hi[2]);
    if (reg.packed) {
      // Random dense packing by overlap relaxation: `count` centres uniform in
      // the region, then repeated Gauss–Seidel sweeps that move every
      // overlapping pair apart along its normal, each particle by 0.9 of the
      // overlap (over-relaxed: plain halves, which just close the gap, took 4x
      // more sweeps in a 4 d thick layer at φ = 0.555), a whole overlap against
      // particles of earlier regions, which stay put, keeping the centres
      // inside the region, until a pass without moves on a fresh cell list
      // finds no overlap above 1e-4 d (a Hertz force of a fifth of the particle
      // weight for the paper's spheres). Each sweep is a cell-list pass over
      // the new centres, O(count); the scene loader refuses counts above 0.62
      // of the region, where the sweeps stall.
      const std::size_t m = static_cast<std::size_t>(reg.count);
      std::vector<std::array<double, 3>> c(m);
      for (auto& q : c) q = {ux(rng), uy(rng), uz(rng)};
      const std::size_t ncell = grid.size();
      // The cell list of each sweep as runs of one array (counting sort), each
      // cell's run in descending index: the order the head-inserted linked
      // list it replaces visited (so the sweeps move the centres exactly as
      // before, bit for bit), read sequentially instead of by pointer chasing,
      // and the partners j > i of a cell are a prefix of its run.
      std::vector<std::int32_t> run_start(ncell + 1), run(m), fill(ncell);
      std::vector<std::size_t> bin(m);
      const double dd = 2 * r, tol = 1e-4 * dd;
      constexpr int kMaxSweeps = 20000;
      double worst = 0;
      int sweep = 0;
      bool verify = false;
      for (; sweep < kMaxSweeps; ++sweep) {
        std::fill(run_start.begin(), run_start.end(), 0);
        for (std::size_t i = 0; i < m; ++i) {
          bin[i] = cell_index(c[i][0], c[i][1], c[i][2]);
          ++run_start[bin[i] + 1];
        }
        for (std::size_t q = 0; q < ncell; ++q) run_start[q + 1] += run_start[q];
        std::copy(run_start.begin(), run_start.end() - 1, fill.begin());
        for (std::size_t i = m; i-- > 0;) run[static_cast<std::size_t>(fill[bin[i]]++)] = static_cast<std::int32_t>(i);
        worst = 0;
        for (std::size_t i = 0; i < m; ++i) {
          const int ci[3] = {coord(c[i][0], 0), coord(c[i][1], 1), coord(c[i][2], 2)};
          for (int dz = -1; dz <= 1; ++dz)
            for (int dy = -1; dy <= 1; ++dy)
              for (int dx = -1; dx <= 1; ++dx) {
                const std::ptrdiff_t oc = offset_cell(ci, dx, dy, dz);
                if (oc < 0) continue;
                const std::size_t cc = static_cast<std::size_t>(oc);
                // the other new centres (each pair once: j > i), moved both ways
                for (std::int32_t e = run_start[cc]; e < run_start[cc + 1]; ++e) {
                  const std::int32_t j = run[static_cast<std::size_t>(e)];
                  if (static_cast<std::size_t>(j) <= i) break;
                  const Vec3d d = box.min_image(Vec3d{c[i][0] - c[j][0], c[i][1] - c[j][1], c[i][2] - c[j][2]});
                  const double dist2 = norm2(d);
                  if (dist2 >= dd * dd) continue;
                  const double dist = std::sqrt(dist2);
                  const double overlap = dd - dist;
                  worst = std::max(worst, overlap);
                  // coincident centres: separate them along x
                  const Vec3d nrm = dist > 0 ? (1.0 / dist) * d : Vec3d{1, 0, 0};
                  const double move = 0.9 * overlap;
                  for (int a = 0; a < 3; ++a) {
                    const double v = move * (a == 0 ? nrm.x : a == 1 ? nrm.y : nrm.z);
                    if (verify) continue;
                    c[i][a] += v;
                    c[static_cast<std::size_t>(j)][a] -= v;
                  }
                }
                // particles of earlier regions: obstacles
                for (std::int32_t j : grid[cc]) {
                  const Vec3d d = box.min_image(Vec3d{c[i][0] - p.x[j], c[i][1] - p.y[j], c[i][2] - p.z[j]});
                  const double s = r + p.radius[j];
                  const double dist2 = norm2(d);
                  if (dist2 >= s * s) continue;
                  const double dist = std::sqrt(dist2);
                  const double overlap = s - dist;
                  worst = std::max(worst, overlap);
                  const Vec3d nrm = dist > 0 ? (1.0 / dist) * d : Vec3d{0, 0, 1};
                  if (verify) continue;
                  c[i][0] += 1.01 * overlap * nrm.x;
                  c[i][1] += 1.01 * overlap * nrm.y;
                  c[i][2] += 1.01 * overlap * nrm.z;
                }
              }
        }
        if (verify) {  // a pass without moves, on a fresh cell list
          if (worst < tol) break;
          verify = false;
          continue;
        }
        verify = worst < tol;
        for (std::size_t i = 0; i < m; ++i)
          for (int a = 0; a < 3; ++a) {
            const double v = c[i][a];
            const bool spans_periodic = per[a] && reg.lo[a] <= lo[a] && reg.hi[a] >= lo[a] + len[a];
            c[i][a] = spans_periodic ? v - len[a] * std::floor((v - lo[a]) / len[a]) : std::clamp(v, a_lo[a], a_hi[a]);
          }
      }
      if (worst >= tol)
        throw SceneError(fmt::format("{}: insert[{}].count = {}: fill = \"packed\" still has overlaps of {:.3g} d after "
                                     "{} sweeps; lower the count or enlarge the region",
                                     scene.source, k, reg.count, worst / dd, kMaxSweeps));
      for (const auto& q : c) {
        const std::size_t i = p.add(q[0], q[1], q[2], r, scene.material.density);
        grid[cell_index(q[0], q[1], q[2])].push_back(static_cast<std::int32_t>(i));
      }
      continue;
    }
    // Lattice fill: triangular in x–z (rows along x, alternate rows shifted by
    // half a spacing), layers stacked along y; every spacing ≥ d (1 + gap), a
    // periodic axis spanned whole gets a whole number of sites. The sites are
    // taken in a seeded random order and jittered by up to half the gap.
    std::vector<std::array<double, 3>> sites;
    if (reg.lattice) {
      const double s0 = 2 * r * (1 + reg.lattice_gap);
      auto spacing = [&](int a, double want) {  // (count, spacing) along axis a
        const double span = a_hi[a] - a_lo[a];
        const bool spans_periodic = per[a] && reg.lo[a] <= lo[a] && reg.hi[a] >= lo[a] + len[a];
        if (spans_periodic) {
          const int m = std::max(1, static_cast<int>(std::floor(span / want)));
          return std::pair{m, span / m};
        }
        return std::pair{static_cast<int>(std::floor(span / want)) + 1, want};
      };
      const auto [nx, sx] = spacing(0, s0);
      const auto [ny, sy] = spacing(1, s0);
      const auto [nz, sz] = spacing(2, s0 * std::sqrt(3.0) / 2);
      const bool x_wraps = per[0] && reg.lo[0] <= lo[0] && reg.hi[0] >= lo[0] + len[0];
      const bool y_wraps = per[1] && reg.lo[1] <= lo[1] && reg.hi[1] >= lo[1] + len[1];
      for (int k = 0; k < nz; ++k)
        for (int j = 0; j < ny; ++j)
          for (int i = 0; i < nx; ++i) {
            double x = a_lo[0] + (x_wraps ? 0.5 * sx : 0.0) + (i + 0.5 * (k % 2)) * sx;
            if (!x_wraps && x > a_hi[0]) continue;
            const double y = a_lo[1] + (y_wraps ? 0.5 * sy : 0.0) + j * sy;
            const double z = a_lo[2] + k * sz;
            sites.push_back({x, y, z});
          }
      std::shuffle(sites.begin(), sites.end(), rng);
    }
    std::uniform_real_distribution<double> jitter(-0.5 * reg.lattice_gap * r, 0.5 * reg.lattice_gap * r);
    const std::int64_t budget =
        reg.lattice ? static_cast<std::int64_t>(sites.size()) : reg.max_attempts_per_particle * reg.count;
    std::int64_t placed = 0, attempts = 0;
    while (placed < reg.count && attempts < budget) {
      double c[3];
      if (reg.lattice) {
        const auto& site = sites[static_cast<std::size_t>(attempts)];
        for (int a = 0; a < 3; ++a) c[a] = std::clamp(site[a] + jitter(rng), a_lo[a], a_hi[a]);
      } else {
        c[0] = ux(rng);
        c[1] = uy(rng);
        c[2] = uz(rng);
      }
      ++attempts;
      const int ci[3] = {coord(c[0], 0), coord(c[1], 1), coord(c[2], 2)};
      bool free = true;
      for (int dz = -1; dz <= 1 && free; ++dz)
        for (int dy = -1; dy <= 1 && free; ++dy)
          for (int dx = -1; dx <= 1 && free; ++dx) {
            const std::ptrdiff_t oc = offset_cell(ci, dx, dy, dz);
            if (oc < 0) continue;
            for (std::int32_t j : grid[static_cast<std::size_t>(oc)]) {
              const Vec3d d = box.min_image(Vec3d{p.x[j] - c[0], p.y[j] - c[1], p.z[j] - c[2]});
              const double s = r + p.radius[j];
              if (norm2(d) < s * s) {
                free = false;
                break;
              }
            }
          }
      if (!free) continue;
      const std::size_t i = p.add(c[0], c[1], c[2], r, scene.material.density);
      grid[cell_index(c[0], c[1], c[2])].push_back(static_cast<std::int32_t>(i));
      ++placed;
    }
    if (placed < reg.count && reg.lattice)
      throw SceneError(fmt::format("{}: insert[{}].count = {}: the lattice (spacing d (1 + {:g})) has room for {} "
                                   "particles in this region; lower the count, the lattice_gap, or enlarge the region",
                                   scene.source, k, reg.count, reg.lattice_gap, placed));
    if (placed < reg.count)
      throw SceneError(fmt::format(
          "{}: insert[{}].count = {}: placed only {} non-overlapping particles in {} attempts "
          "(insert[{}].max_attempts_per_particle = {}); lower the count or enlarge the region",
          scene.source, k, reg.count, placed, attempts, k, reg.max_attempts_per_particle));
  }
  return p;
}

}  // namespace slugflow
