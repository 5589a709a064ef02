// A 7-point (3D) or 5-point (ny = 1) finite-volume matrix stored by field.
//
// Convention (Patankar): for every cell P
//     aP φP = aW φW + aE φE + aS φS + aN φN + aB φB + aT φT + b
// with neighbour coefficients ≥ 0 for an M-matrix. W/E are x (stride 1),
// S/N are y (stride nx), B/T are z (stride nx*ny). Each coefficient is its own
// contiguous array so a sweep along an x-line streams a handful of arrays.
//
// aS/aN are empty when ny = 1: the 2D case carries no y storage and no y work.
//
// Periodic x: aW at i = 0 couples to i = nx-1 and aE at i = nx-1 couples to
// i = 0 (flag `periodic_x`). These two couplings sit outside the band that an
// incomplete factorisation in natural order can hold; SipSolver treats them
// explicitly (see sip.hpp). For a non-periodic matrix they must be zero.
#pragma once

#include <cstddef>
#include <span>
#include <vector>

#include "engine/gas/grid.hpp"

namespace slugflow::gas {

struct StencilMatrix {
  Grid grid;
  bool periodic_x = false;
  std::vector<double> aP, aW, aE, aS, aN, aB, aT, b;

  StencilMatrix() = default;
  explicit StencilMatrix(const Grid& g, bool periodic = false) { resize(g, periodic); }
  void resize(const Grid& g, bool periodic);
  // Zero all coefficients and the right-hand side (no reallocation).
  void clear();
  [[nodiscard]] bool has_y() const { return grid.has_y(); }
  [[nodiscard]] std::size_t size() const { return aP.size(); }
};

// r = b − A x, including the periodic couplings. Returns ‖r‖₂.
double residual(const StencilMatrix& A, std::span<const double> x, std::span<double> r);
// y = A x (for tests).
void multiply(const StencilMatrix& A, std::span<const double> x, std::span<double> y);
// ‖v‖₂, summed in 8 interleaved partial sums (stencil_matrix.cpp).
double norm2(std::span<const double> v);
// r ← b − r; returns ‖r‖₂ as norm2 sums it.
double subtract_from(std::span<const double> b, std::span<double> r);

struct SolveStats {
  int iterations = 0;
  double initial_residual = 0.0;  // ‖b − A x0‖₂
  double final_residual = 0.0;    // ‖b − A x‖₂
  bool converged = false;
};

// Stopping rule shared by all solvers: ‖r‖₂ ≤ max(rel_tol ‖r0‖₂, abs_tol).
struct SolveControl {
  double rel_tol = 1e-8;
  double abs_tol = 0.0;
  int max_iterations = 1000;
  // > 0: give up (converged = false) as soon as ‖r‖₂ > max_growth ‖r0‖₂, the
  // sign of a preconditioner that no longer fits the matrix (SIP factors kept
  // from an earlier SIMPLE iteration); 0: iterate to max_iterations.
  double max_growth = 0.0;
};

}  // namespace slugflow::gas
