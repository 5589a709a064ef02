// Additive x-block (plane) correction (Settari & Aziz 1973; Patankar 1981,
// "Numerical Heat Transfer and Fluid Flow", §7.2-3, "block-correction").
//
// Point and line iterations (SIP, ADI) remove local errors fast but a smooth
// error along a long x direction slowly: for the paper's 180×1×7 channel the
// slowest mode of a pressure-correction matrix decays by 1 − O(1/nx²) per sweep.
// The block correction seeks one additive value c_i per y–z plane such that the
// residual summed over every plane vanishes:
//     Σ_plane (b − A(x + c)) = 0   ⇔   pA_i c_i − pW_i c_{i−1} − pE_i c_{i+1} = R_i,
// pA_i = Σ (aP − aS − aN − aB − aT), pW_i = Σ aW, pE_i = Σ aE, R_i = Σ r.
// The plane system is tridiagonal, cyclic when x is periodic; it is solved
// exactly by eliminating c_0 = t: c = y + t z (two Thomas solves on rows
// 1..nx−1, z precomputed), then row 0 fixes t. If the plane system is singular
// (pure Neumann / periodic pressure correction) t is free and set to 0.
#pragma once

#include <span>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/gas/stencil_matrix.hpp"

namespace slugflow::gas {

class XBlockCorrection {
 public:
  void setup(const StencilMatrix& A);
  // x += c, with c from the plane sums of the residual r = b − A x, and
  // r −= A c (cheap: c is uniform over each plane), so r stays b − A x for the
  // A of setup() (with factors kept past a change of A, SipSolver::solve
  // recomputes r from the current A after every sweep).
  void apply(std::span<double> r, std::span<double> x);
  // Checkpoints: the plane sums of the last setup(); relink() points them at their matrix.
  template <class Ar>
  void serialize(Ar& ar) {
    for (auto* v : {&pA_, &pW_, &pE_, &pR_, &pY_, &pZ_, &pC_, &pD_, &inplane_}) ar(*v);
  }
  void relink(const StencilMatrix& A) { A_ = &A; }
  // Whether the arrays are those of a setup() on a matrix of A's grid.
  [[nodiscard]] bool fits(const StencilMatrix& A) const {
    const std::size_t nx = static_cast<std::size_t>(A.grid.nx);
    for (const auto* v : {&pA_, &pW_, &pE_, &pR_, &pY_, &pZ_, &pC_, &pD_})
      if (v->size() != nx) return false;
    return inplane_.size() == A.size();
  }
  [[nodiscard]] std::size_t memory_bytes() const {
    return capacity_bytes(pA_, pW_, pE_, pR_, pY_, pZ_, pC_, pD_, inplane_);
  }

 private:
  const StencilMatrix* A_ = nullptr;
  std::vector<double> pA_, pW_, pE_, pR_, pY_, pZ_, pC_, pD_;
  std::vector<double> inplane_;  // aP − (aS + aN + aB + aT) per cell
};

}  // namespace slugflow::gas
