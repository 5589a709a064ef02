// Solvers used to check and benchmark SIP on the same StencilMatrix:
//  - Eigen's BiCGSTAB (diagonal preconditioner) and SparseLU on the assembled
//    sparse matrix (periodic couplings included as ordinary entries);
//  - line-by-line TDMA (ADI): alternating-direction Gauss–Seidel sweeps of
//    tridiagonal solves along x-, y- and z-lines (Patankar 1980, §7.2), with
//    the optional x-block correction of block_correction.hpp.
#pragma once

#include <Eigen/Sparse>
#include <span>
#include <vector>

#include "engine/gas/block_correction.hpp"
#include "engine/gas/stencil_matrix.hpp"

namespace slugflow::gas {

// Row-major would match the stencil loop, but Eigen's iterative solvers are
// fastest with RowMajor for the matrix-vector product: use RowMajor.
using EigenMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor>;

EigenMatrix to_eigen(const StencilMatrix& A);

// BiCGSTAB with Eigen's stopping rule ‖r‖ ≤ tol ‖b‖ (we pass tol so that it
// matches rel_tol ‖r0‖ of the other solvers for the given x0).
SolveStats solve_bicgstab(const EigenMatrix& M, std::span<const double> b, std::span<double> x,
                          const SolveControl& ctl);
// Direct solve (non-singular matrices only).
void solve_sparse_lu(const EigenMatrix& M, std::span<const double> b, std::span<double> x);

class AdiSolver {
 public:
  void setup(const StencilMatrix& A, bool block_correction = false);
  SolveStats solve(std::span<const double> b, std::span<double> x, const SolveControl& ctl);
  // One ADI iteration (x, then y if present, then z line sweeps).
  void iterate(std::span<const double> b, std::span<double> x);

 private:
  void sweep_dir(int d, std::span<const double> b, std::span<double> x);
  const StencilMatrix* A_ = nullptr;
  std::vector<double> cp_, dp_, r_;
  bool use_block_ = false;
  XBlockCorrection block_;
};

}  // namespace slugflow::gas
