#pragma once
// Gas properties at particle positions (SPEC §4, the paper's eq. 5):
//   φ_p = φ_c + ∇φ_c · Δr,   Δr = x_p − x_c,  c the cell holding the particle,
// with ∇φ_c the weighted least-squares gradient over the face-neighbour cell
// centres, weight 1/|Δr_k|²:
//   minimise Σ_k w_k (φ_k − φ_c − g·Δr_k)²  ⇒  (Σ_k w_k Δr_k Δr_kᵀ) g = Σ_k w_k Δr_k (φ_k − φ_c),
// so g = Σ_k c_k (φ_k − φ_c) with c_k = M⁻¹ w_k Δr_k, which depends on the grid
// only and is built once. Exact for fields linear in the active directions
// (the test). Directions with one cell (the paper's y) have no neighbours and
// no gradient. Periodic axes use the neighbour across the boundary at its
// image distance; a field with a mean jump over the period (the pressure of
// SPEC eq. 8) is interpolated as its periodic part plus the known mean gradient.
// Nearest-cell (φ_p = φ_c) is the cheap alternative.
#include <cstdint>
#include <span>
#include <vector>

#include "engine/coupling/porosity.hpp"
#include "kernels/vec3.hpp"

namespace slugflow {

enum class InterpolationModel { least_squares, nearest_cell };

class LsqGradient {
 public:
  LsqGradient() = default;
  explicit LsqGradient(const CellLattice& g);

  Vec3d gradient(std::span<const double> phi, std::size_t cell) const;
  // out[c] = gradient(phi, c) for the cells c in [begin, end): the same values
  // for finite φ (up to the sign of a zero component; gradient()'s zero
  // coefficients turn an inf or NaN neighbour along another axis into NaN in
  // every component, this does not), at a fraction of the cost.
  void gradients(std::span<const double> phi, Vec3d* out, std::size_t begin, std::size_t end) const;

 private:
  std::vector<std::int32_t> offsets_, neighbour_;
  std::vector<Vec3d> coefficient_;
  // The same coefficients by axis: the neighbours are face neighbours, so the
  // normal matrix Σ w Δr Δrᵀ is diagonal and each c_k has one non-zero
  // component, that of its axis. Per active axis a and cell c, the cell on
  // the low and the high side and their coefficients; a side without a
  // neighbour (a wall, or the high side of a periodic axis of 2 cells, which
  // is the low one) holds the cell itself and the coefficient 0.
  struct AxisNeighbours {
    std::vector<std::int32_t> low, high;
    std::vector<double> low_coefficient, high_coefficient;
  };
  AxisNeighbours axis_[3];
  bool active_[3] = {false, false, false};
  int nx_ = 1;  // cells per x row (the lattice's index is x-fastest)
};

// Index of the cell holding a point (wrapped on periodic axes, clamped on bounded ones).
std::size_t cell_of(const CellLattice& g, Vec3d pos, int idx[3]);

// φ at `pos` (a periodic field; add a known mean gradient · x outside).
double interpolate(const CellLattice& g, const LsqGradient& grad, InterpolationModel model,
                   std::span<const double> phi, Vec3d pos);

}  // namespace slugflow
