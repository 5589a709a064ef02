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
  // The coefficients by axis, read off the list above (the same doubles).
  nx_ = g.n[0];
  for (int a = 0; a < 3; ++a) {
    active_[a] = g.n[a] > 1;
    if (!active_[a]) continue;
    AxisNeighbours& ax = axis_[a];
    ax.low.resize(nc);
    ax.high.resize(nc);
    ax.low_coefficient.assign(nc, 0.0);
    ax.high_coefficient.assign(nc, 0.0);
    for (std::size_t c = 0; c < nc; ++c) {
      ax.low[c] = ax.high[c] = static_cast<std::int32_t>(c);
      for (std::int32_t e = offsets_[c]; e < offsets_[c + 1]; ++e) {
        const double along = a == 0 ? coefficient_[e].x : a == 1 ? coefficient_[e].y : coefficient_[e].z;
        if (along == 0.0) continue;  // a neighbour along another axis
        // the low-side neighbour has Δr < 0, so its coefficient M⁻¹ w Δr is negative
        (along < 0 ? ax.low : ax.high)[c] = neighbour_[e];
        (along < 0 ? ax.low_coefficient : ax.high_coefficient)[c] = along;
      }
    }
  }
}

Vec3d LsqGradient::gradient(std::span<const double> phi, std::size_t c) const {
  Vec3d g{0, 0, 0};
  for (std::int32_t e = offsets_[c]; e < offsets_[c + 1]; ++e) g += (phi[neighbour_[e]] - phi[c]) * coefficient_[e];
  return g;
}

// Per cell and active axis: ((0 + (φ_low − φ_c) c_low) + (φ_high − φ_c) c_high),
// the terms of gradient()'s sum that are not zero, in its order (low side
// first), so the same roundings (with GCC's contraction, as there, into fused
// multiply-adds); a missing side adds (φ_c − φ_c)·0 = +0. gradient() walks ~4
// neighbours per cell through an index list and accumulates all 3 components
// of each, two of them zeros: 12 multiply-adds per cell in 2D, against 4 here.
// The cells go in pieces of one x row: along x the neighbours are the cells
// next in memory but at the row's ends (the wrap, or a wall), along y and z
// the same row one plane over (or the row itself, with coefficient 0, at a
// wall), so every loop below reads contiguous memory and vectorises; each
// axis goes into a buffer of its own and the three are interleaved into out.
void LsqGradient::gradients(std::span<const double> phi, Vec3d* out, std::size_t begin, std::size_t end) const {
  constexpr std::size_t kPiece = 64;
  alignas(64) double g[3][kPiece];
  const double* f = phi.data();
  const std::size_t nx = static_cast<std::size_t>(nx_);
  for (std::size_t c0 = begin; c0 < end;) {
    const std::size_t i0 = c0 % nx, m = std::min({kPiece, end - c0, nx - i0});
    for (int a = 0; a < 3; ++a) {
      double* ga = g[a];
      if (!active_[a]) {
        std::fill(ga, ga + m, 0.0);
        continue;
      }
      const AxisNeighbours& ax = axis_[a];
      const double* cl = ax.low_coefficient.data() + c0;
      const double* ch = ax.high_coefficient.data() + c0;
      const double* fc = f + c0;
      // the cell l of the piece from its neighbours' values lo, hi
      auto at = [&](std::size_t l, double lo, double hi) {
        double s = 0.0;
        s += (lo - fc[l]) * cl[l];
        s += (hi - fc[l]) * ch[l];
        return s;
      };
      if (a == 0) {
        // the row's first and last cells through the index lists, the rest next in memory
        const bool row_start = i0 == 0, row_end = i0 + m == nx;
        for (std::size_t l = row_start ? 1 : 0; l < (row_end ? m - 1 : m); ++l) ga[l] = at(l, fc[l - 1], fc[l + 1]);
        auto listed = [&](std::size_t l) { ga[l] = at(l, f[ax.low[c0 + l]], f[ax.high[c0 + l]]); };
        if (row_start) listed(0);
        if (row_end) listed(m - 1);
      } else {
        // along y or z the whole piece has its neighbours in one row each
        const double* lo = f + ax.low[c0];
        const double* hi = f + ax.high[c0];
        for (std::size_t l = 0; l < m; ++l) ga[l] = at(l, lo[l], hi[l]);
      }
    }
    for (std::size_t l = 0; l < m; ++l) out[c0 + l] = {g[0][l], g[1][l], g[2][l]};
    c0 += m;
  }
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
