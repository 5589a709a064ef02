#include "engine/coupling/interpolation.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace slugflow {

LsqGradient::LsqGradient(const CellLattice& g) {
  const std::size_t nc = g.cells();
  offsets_.assign(nc + 1, 0);
  for (int k = 0; k < g.n[2]; ++k)
    for (int j = 0; j < g.n[1]; ++j)
      for (int i = 0; i < g.n[0]; ++i) {
        std::vector<std::pair<std::int32_t, Vec3d>> nb;
        for (int a = 0; a < 3; ++a) {
          if (g.n[a] == 1) continue;  // inactive direction
          for (int s : {-1, 1}) {
            int q[3] = {i, j, k};
            q[a] += s;
            if (g.periodic[a]) q[a] = (q[a] + g.n[a]) % g.n[a];
            else if (q[a] < 0 || q[a] >= g.n[a]) continue;
            if (g.periodic[a] && g.n[a] == 2 && s == 1) continue;  // both sides are the same cell
            Vec3d dr{0, 0, 0};
            (a == 0 ? dr.x : a == 1 ? dr.y : dr.z) = s * g.h[a];
            nb.emplace_back(static_cast<std::int32_t>(g.index(q[0], q[1], q[2])), dr);
          }
        }
        Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
        for (const auto& [c, dr] : nb) {
          const Eigen::Vector3d v(dr.x, dr.y, dr.z);
          m += v * v.transpose() / norm2(dr);
        }
        for (int a = 0; a < 3; ++a)
          if (m(a, a) == 0) m(a, a) = 1;  // no neighbour along a: gradient component stays 0
        const Eigen::Matrix3d minv = m.inverse();
        for (const auto& [c, dr] : nb) {
          const Eigen::Vector3d v = minv * Eigen::Vector3d(dr.x, dr.y, dr.z) / norm2(dr);
          neighbour_.push_back(c);
          coefficient_.push_back({v.x(), v.y(), v.z()});
        }
        offsets_[g.index(i, j, k) + 1] = static_cast<std::int32_t>(neighbour_.size());
      }
}

Vec3d LsqGradient::gradient(std::span<const double> phi, std::size_t c) const {
  Vec3d g{0, 0, 0};
  for (std::int32_t e = offsets_[c]; e < offsets_[c + 1]; ++e) g += (phi[neighbour_[e]] - phi[c]) * coefficient_[e];
  return g;
}

std::size_t cell_of(const CellLattice& g, Vec3d pos, int idx[3]) {
  const double p[3] = {pos.x, pos.y, pos.z};
  return g.cell_of(p, idx);
}

double interpolate(const CellLattice& g, const LsqGradient& grad, InterpolationModel model,
                   std::span<const double> phi, Vec3d pos) {
  int idx[3];
  const std::size_t c = cell_of(g, pos, idx);
  if (model == InterpolationModel::nearest_cell) return phi[c];
  const double p[3] = {pos.x, pos.y, pos.z};
  double d[3];
  for (int a = 0; a < 3; ++a) d[a] = g.min_image(a, p[a] - g.centre(a, idx[a]));
  return phi[c] + dot(grad.gradient(phi, c), Vec3d{d[0], d[1], d[2]});
}

}  // namespace slugflow
