// Stone's Strongly Implicit Procedure (Stone 1968), in the form of Ferziger &
// Perić, "Computational Methods for Fluid Dynamics", ch. 5 (5-point in 2D,
// 7-point in 3D).
//
// SIP builds an approximate factorisation M = L U ≈ A whose L and U have the
// sparsity of A's lower and upper triangles. M − A has entries at the
// positions where exact LU would create fill-in; Stone cancels them partly by
// Taylor-expanding the fill-in node around its neighbours, weighted by
// α ∈ [0, 1) (α = 0 is ILU(0)). The iteration is
//     r = b − A x;   δ = U⁻¹ L⁻¹ r;   x ← x + δ.
//
// Layout: L (lw, ls, lb, and the inverse diagonal bp) and U (ue, un, ut) are
// separate contiguous arrays in the x-fastest cell order. Because the natural
// order is x-fastest, the forward sweep is one flat loop c = 0..n−1 and the
// backward sweep one loop c = n−1..0: they stream along contiguous x-lines.
// For ny = 1 the y arrays do not exist and the sweeps are 5-point.
//
// Reuse: factorize() once per matrix; solve() may be called many times with
// new right-hand sides (the SIMPLE loop does two pressure-correction solves
// per factorisation in the periodic case), and, with older factors, after the
// coefficients changed a little (GasParams::factorization = PerStep).
//
// Periodic x couplings (aW at i = 0, aE at i = nx−1) are not in the factors:
// they enter only through the residual r = b − A x, i.e. they are lagged by
// one iteration. Lagging them alone leaves one slowly decaying error mode,
// smooth and nearly uniform over each y–z plane (for a 1D periodic Laplacian
// its decay factor is 1 − 2/(nx+1), 0.989 for nx = 180). So in the periodic case
// every SIP iteration is preceded by an x-block correction (block_correction.hpp):
// the equations summed over each y–z plane give a cyclic tridiagonal system
// for one additive correction per plane, solved exactly. That removes the slow
// mode, periodic wrap included. The same slow x mode exists without the wrap
// in a long channel with a pressure-type matrix, so the correction is on by
// default for those too.
#pragma once

#include <span>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/gas/block_correction.hpp"
#include "engine/gas/stencil_matrix.hpp"

namespace slugflow::gas {

struct SipOptions {
  double alpha = 0.92;  // Ferziger & Perić's recommended value
  // Plane (x-block) correction before every sweep. Auto: for pressure-type
  // matrices (row sums ≈ 0) and for periodic-x matrices that are not strongly
  // dominant (Σ(aP − Σ a_nb) ≤ ½ Σ aP), see sip.cpp.
  enum class BlockCorrection { Auto, On, Off } block_correction = BlockCorrection::Auto;
  // Sweep x-lines in skewed groups of 8 (see sip.cpp); false = plain natural
  // order, kept for the benchmark comparison. Both give bitwise equal results.
  bool skewed_sweeps = true;
  // With skewed_sweeps, on a grid of one y cell and with AVX-512: each group's
  // 8 lines in the 8 lanes of one register, the cells of a wavefront step in
  // one vector operation (sip.cpp, "Lane sweeps"). Bitwise the skewed sweeps
  // for finite values, up to the sign of zero (sip.cpp).
  bool lane_sweeps = true;
};

class SipSolver {
 public:
  explicit SipSolver(SipOptions opt = {}) : opt_(opt) {}

  // Compute L and U for A. A must stay alive until the next factorize(); its
  // coefficients may change in between (GasParams::factorization = PerStep):
  // solve() then preconditions with factors of the older coefficients.
  void factorize(const StencilMatrix& A);
  // Iterate from the given x. The residuals use the current coefficients of
  // the matrix passed to factorize(), so a converged solve solves it as it is
  // now; SolveControl::max_growth stops one whose factors no longer fit.
  SolveStats solve(std::span<const double> b, std::span<double> x, const SolveControl& ctl);
  // Solve with A.b as the right-hand side.
  SolveStats solve(std::span<double> x, const SolveControl& ctl) { return solve(A_->b, x, ctl); }

  // One forward + backward sweep on r in place (δ = M⁻¹ r). Public for benchmarks.
  void apply_preconditioner(std::span<double> r);
  // Checkpoints: the factors (GasParams::refactor_interval lets them outlive a
  // step); relink() then points them at their matrix again.
  template <class Ar>
  void serialize(Ar& ar) {
    ar(n_);
    ar(pad_);
    for (auto* v : {&lw_, &ls_, &lb_, &ue_, &un_, &ut_, &bp_}) ar(*v);
    ar(use_block_);
    ar(block_);
  }
  void relink(const StencilMatrix& A);  // needs fits(A)
  // Points the factors (if any) at A, which must be the matrix they were made
  // for or its copy (GasSolver::step: a copied solver's matrices); no checks.
  void point_at(const StencilMatrix& A) {
    if (n_ == 0) return;
    A_ = &A;
    if (use_block_) block_.relink(A);
  }
  // Whether the factors (if any) are those of a matrix of A's grid: a read
  // checkpoint's must be before relink() (their sizes are the sweeps' bounds).
  [[nodiscard]] bool fits(const StencilMatrix& A) const;
  [[nodiscard]] bool block_correction_active() const { return use_block_; }
  // Bytes of the factors, the work vectors and the block correction's arrays (capacities).
  [[nodiscard]] std::size_t memory_bytes() const;

 private:
  template <bool HasY>
  void factorize_impl();
  template <bool HasY>
  void sweep_impl(double* R);
  // Lane sweeps (sip.cpp): whether they run, the factors and δ in their layout.
  [[nodiscard]] bool lane_sweeps_active() const { return !lane_factors_.empty(); }
  bool prepare_lane_layout();
  void lane_factors_from_arrays();
  void lanes_from(const double* r);
  void lane_sweeps();
  void lanes_to(double* out, bool add) const;

  SipOptions opt_;
  const StencilMatrix* A_ = nullptr;
  std::size_t n_ = 0, pad_ = 0;
  std::vector<double> lw_, ls_, lb_, ue_, un_, ut_, bp_;
  std::vector<double> work_;  // padded δ, [pad | n | pad]
  std::vector<double> r_;
  // Lane sweeps: per line group and wavefront step t, the 8-lane vectors of
  // lb, lw, bp, ue, ut (lane_factors_) and of δ (lane_delta_); empty when off.
  aligned_vector<double> lane_factors_, lane_delta_;
  std::size_t lane_shape_[2] = {0, 0};  // the nx and line count the layout's pads are for
  bool use_block_ = false;
  XBlockCorrection block_;
};

}  // namespace slugflow::gas
