#include "engine/insertion.hpp"

#include <fmt/format.h>

#include <cmath>
#include <random>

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
  int n[3];
  for (int a = 0; a < 3; ++a) n[a] = std::max(1, static_cast<int>(std::floor(len[a] / (2.0 * r))));
  const double cell[3] = {len[0] / n[0], len[1] / n[1], len[2] / n[2]};
  std::vector<std::vector<std::int32_t>> grid(static_cast<std::size_t>(n[0]) * n[1] * n[2]);
  auto coord = [&](double v, int a) {
    int c = static_cast<int>(std::floor((v - lo[a]) / cell[a]));
    return per[a] ? ((c % n[a]) + n[a]) % n[a] : std::clamp(c, 0, n[a] - 1);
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
    const std::int64_t budget = reg.max_attempts_per_particle * reg.count;
    std::int64_t placed = 0, attempts = 0;
    while (placed < reg.count && attempts < budget) {
      ++attempts;
      const double c[3] = {ux(rng), uy(rng), uz(rng)};
      const int ci[3] = {coord(c[0], 0), coord(c[1], 1), coord(c[2], 2)};
      bool free = true;
      for (int dz = -1; dz <= 1 && free; ++dz)
        for (int dy = -1; dy <= 1 && free; ++dy)
          for (int dx = -1; dx <= 1 && free; ++dx) {
            int q[3] = {ci[0] + dx, ci[1] + dy, ci[2] + dz};
            bool skip = false;
            for (int a = 0; a < 3; ++a) {
              if (per[a]) q[a] = ((q[a] % n[a]) + n[a]) % n[a];
              else if (q[a] < 0 || q[a] >= n[a]) skip = true;
            }
            if (skip) continue;
            for (std::int32_t j : grid[q[0] + static_cast<std::size_t>(n[0]) * (q[1] + static_cast<std::size_t>(n[1]) * q[2])]) {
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
      grid[ci[0] + static_cast<std::size_t>(n[0]) * (ci[1] + static_cast<std::size_t>(n[1]) * ci[2])].push_back(
          static_cast<std::int32_t>(i));
      ++placed;
    }
    if (placed < reg.count)
      throw SceneError(fmt::format(
          "{}: insert[{}].count = {}: placed only {} non-overlapping particles in {} attempts "
          "(insert[{}].max_attempts_per_particle = {}); lower the count or enlarge the region",
          scene.source, k, reg.count, placed, attempts, k, reg.max_attempts_per_particle));
  }
  return p;
}

}  // namespace slugflow
