#include "engine/gas/sip.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace slugflow::gas {

// Factorisation, written with Ferziger & Perić's signed coefficients
// (A_nb = −a_nb, so A_P φ_P + Σ A_nb φ_nb = b). For cell P with lower
// neighbours W (i−1), S (j−1), B (k−1):
//   L_B = A_B / (1 + α(U_E,B + U_N,B))
//   L_S = A_S / (1 + α(U_E,S + U_T,S))
//   L_W = A_W / (1 + α(U_N,W + U_T,W))
//   P1 = α(L_B U_E,B + L_S U_E,S)      (fill-in cancelled into E)
//   P2 = α(L_B U_N,B + L_W U_N,W)      (into N)
//   P3 = α(L_S U_T,S + L_W U_T,W)      (into T)
//   D  = A_P + P1 + P2 + P3 − (L_B U_T,B + L_S U_N,S + L_W U_E,W),  bp = 1/D
//   U_E = (A_E − P1) bp,  U_N = (A_N − P2) bp,  U_T = (A_T − P3) bp
// (F&P's 3D SIP with their stride-1 "S" renamed to our stride-1 "W".)
// A neighbour outside the domain has no factors; factors that would point
// outside the domain are set to zero, which is SIP applied to the matrix of the
// interior unknowns alone. The periodic wrap couplings are left out here.
template <bool HasY>
void SipSolver::factorize_impl() {
  const StencilMatrix& A = *A_;
  const Grid& g = A.grid;
  const double al = opt_.alpha;
  const std::size_t sy = g.stride(1), sz = g.stride(2);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const std::size_t c = g.index(i, j, k);
        double ueW = 0, unW = 0, utW = 0, ueS = 0, unS = 0, utS = 0, ueB = 0, unB = 0, utB = 0;
        double AW = 0, AS = 0, AB = 0;
        if (i > 0) {
          ueW = ue_[c - 1];
          utW = ut_[c - 1];
          if constexpr (HasY) unW = un_[c - 1];
          AW = -A.aW[c];
        }
        if constexpr (HasY) {
          if (j > 0) {
            ueS = ue_[c - sy];
            unS = un_[c - sy];
            utS = ut_[c - sy];
            AS = -A.aS[c];
          }
        }
        if (k > 0) {
          ueB = ue_[c - sz];
          utB = ut_[c - sz];
          if constexpr (HasY) unB = un_[c - sz];
          AB = -A.aB[c];
        }
        const double LB = AB / (1.0 + al * (ueB + unB));
        const double LS = AS / (1.0 + al * (ueS + utS));
        const double LW = AW / (1.0 + al * (unW + utW));
        const double P1 = al * (LB * ueB + LS * ueS);
        const double P2 = al * (LB * unB + LW * unW);
        const double P3 = al * (LS * utS + LW * utW);
        const double D = A.aP[c] + P1 + P2 + P3 - (LB * utB + LS * unS + LW * ueW);
        if (!(std::abs(D) > 0.0)) throw std::runtime_error("SipSolver::factorize: zero pivot");
        const double bp = 1.0 / D;
        lw_[c] = LW;
        lb_[c] = LB;
        bp_[c] = bp;
        ue_[c] = (i < g.nx - 1) ? (-A.aE[c] - P1) * bp : 0.0;
        ut_[c] = (k < g.nz - 1) ? (-A.aT[c] - P3) * bp : 0.0;
        if constexpr (HasY) {
          ls_[c] = LS;
          un_[c] = (j < g.ny - 1) ? (-A.aN[c] - P2) * bp : 0.0;
        }
      }
}

void SipSolver::factorize(const StencilMatrix& A) {
  A_ = &A;
  const Grid& g = A.grid;
  n_ = A.size();
  pad_ = g.stride(2);  // ≥ any backward/forward neighbour offset
  const bool hy = g.has_y();
  for (auto* v : {&lw_, &lb_, &ue_, &ut_, &bp_}) v->assign(n_, 0.0);
  ls_.assign(hy ? n_ : 0, 0.0);
  un_.assign(hy ? n_ : 0, 0.0);
  work_.assign(n_ + 2 * pad_, 0.0);
  r_.assign(n_, 0.0);
  if (hy)
    factorize_impl<true>();
  else
    factorize_impl<false>();

  use_block_ = opt_.block_correction == SipOptions::BlockCorrection::On ||
               (opt_.block_correction == SipOptions::BlockCorrection::Auto && A.periodic_x);
  if (use_block_) {
    // Plane sums: applying A to a field uniform over plane i gives, summed over
    // the plane, pA_i c_i − pW_i c_{i−1} − pE_i c_{i+1} with
    // pA_i = Σ (aP − aS − aN − aB − aT), pW_i = Σ aW, pE_i = Σ aE.
    const int nx = g.nx;
    for (auto* v : {&pA_, &pW_, &pE_, &pR_, &pY_, &pZ_, &pC_, &pD_}) v->assign(static_cast<std::size_t>(nx), 0.0);
    for (int k = 0; k < g.nz; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const std::size_t c = g.index(i, j, k);
          double off = 0.0;
          if (hy) {
            if (j > 0) off += A.aS[c];
            if (j < g.ny - 1) off += A.aN[c];
          }
          if (k > 0) off += A.aB[c];
          if (k < g.nz - 1) off += A.aT[c];
          pA_[i] += A.aP[c] - off;
          if (i > 0 || A.periodic_x) pW_[i] += A.aW[c];
          if (i < nx - 1 || A.periodic_x) pE_[i] += A.aE[c];
        }
    // Thomas factors for rows 1..nx−1 (row 0 is eliminated through c_0 = t).
    // pC_ holds the modified super-diagonal, pD_ the inverse modified diagonal.
    for (int i = 1; i < nx; ++i) {
      const double sub = (i > 1) ? -pW_[i] : 0.0;
      const double prev_c = (i > 1) ? pC_[i - 1] : 0.0;
      const double den = pA_[i] - sub * prev_c;
      pD_[i] = 1.0 / den;
      pC_[i] = (i < nx - 1) ? -pE_[i] * pD_[i] : 0.0;
    }
    // z: response of rows 1..nx−1 to c_0 = 1 (enters row 1 via W and row nx−1 via E).
    auto thomas = [&](std::vector<double>& rhs, std::vector<double>& out) {
      for (int i = 1; i < nx; ++i) {
        const double sub = (i > 1) ? -pW_[i] : 0.0;
        const double prev = (i > 1) ? out[i - 1] : 0.0;
        out[i] = (rhs[i] - sub * prev) * pD_[i];
      }
      for (int i = nx - 2; i >= 1; --i) out[i] -= pC_[i] * out[i + 1];
    };
    std::fill(pR_.begin(), pR_.end(), 0.0);
    if (nx > 1) {
      pR_[1] += pW_[1];
      pR_[nx - 1] += pE_[nx - 1];
    }
    thomas(pR_, pZ_);
  }
}

void SipSolver::block_correct(std::span<const double> r, std::span<double> x) {
  const Grid& g = A_->grid;
  const int nx = g.nx;
  std::fill(pR_.begin(), pR_.end(), 0.0);
  for (std::size_t c = 0; c < n_; c += static_cast<std::size_t>(nx))
    for (int i = 0; i < nx; ++i) pR_[i] += r[c + static_cast<std::size_t>(i)];
  // y: rows 1..nx−1 with c_0 = 0.
  for (int i = 1; i < nx; ++i) {
    const double sub = (i > 1) ? -pW_[i] : 0.0;
    const double prev = (i > 1) ? pY_[i - 1] : 0.0;
    pY_[i] = (pR_[i] - sub * prev) * pD_[i];
  }
  for (int i = nx - 2; i >= 1; --i) pY_[i] -= pC_[i] * pY_[i + 1];
  // Row 0: pA_0 t − pW_0 c_{nx−1} − pE_0 c_1 = R_0 with c = y + t z.
  const double wrapW = A_->periodic_x ? pW_[0] : 0.0;
  const double den = pA_[0] - wrapW * pZ_[nx - 1] - pE_[0] * pZ_[1];
  const double num = pR_[0] + wrapW * pY_[nx - 1] + pE_[0] * pY_[1];
  // A singular plane system (pure Neumann/periodic pressure correction) has
  // den = 0 up to round-off; any t is then a solution, take t = 0.
  const double t = (std::abs(den) > 1e-12 * std::abs(pA_[0])) ? num / den : 0.0;
  pY_[0] = t;
  for (int i = 1; i < nx; ++i) pY_[i] += t * pZ_[i];
  for (std::size_t c = 0; c < n_; c += static_cast<std::size_t>(nx))
    for (int i = 0; i < nx; ++i) x[c + static_cast<std::size_t>(i)] += pY_[i];
}

// Forward sweep  R_P ← (R_P − L_B R_B − L_S R_S − L_W R_W) bp_P,  c = 0 … n−1
// Backward sweep R_P ← R_P − U_E R_E − U_N R_N − U_T R_T,        c = n−1 … 0
// Per cell and sweep pair (2D): 5 factor loads + 1 load/store of R (the
// neighbours are in L1: R_W was just written, R_B one x-line back), 8 flops:
// 6 × 8 B = 48 B of streamed traffic per cell. 3D: 7 factors, 12 flops, 64 B.
// The recurrence along x (R_W) makes the sweep latency-bound rather than
// bandwidth-bound; see README.md for the measured ns per cell.
template <bool HasY>
void SipSolver::sweep_impl(double* R) {
  const std::size_t n = n_;
  const std::size_t sy = A_->grid.stride(1), sz = A_->grid.stride(2);
  const double* __restrict lw = lw_.data();
  const double* __restrict lb = lb_.data();
  const double* __restrict bp = bp_.data();
  const double* __restrict ue = ue_.data();
  const double* __restrict ut = ut_.data();
  const double* ls = ls_.data();
  const double* un = un_.data();
  for (std::size_t c = 0; c < n; ++c) {
    double v = R[c] - lb[c] * R[c - sz] - lw[c] * R[c - 1];
    if constexpr (HasY) v -= ls[c] * R[c - sy];
    R[c] = v * bp[c];
  }
  for (std::size_t cc = n; cc-- > 0;) {
    double v = R[cc] - ue[cc] * R[cc + 1] - ut[cc] * R[cc + sz];
    if constexpr (HasY) v -= un[cc] * R[cc + sy];
    R[cc] = v;
  }
}

void SipSolver::apply_preconditioner(std::span<double> r) {
  double* R = work_.data() + pad_;
  std::copy(r.begin(), r.end(), R);
  if (A_->has_y())
    sweep_impl<true>(R);
  else
    sweep_impl<false>(R);
  std::copy(R, R + n_, r.begin());
}

SolveStats SipSolver::solve(std::span<const double> b, std::span<double> x, const SolveControl& ctl) {
  if (A_ == nullptr) throw std::logic_error("SipSolver::solve called before factorize()");
  if (b.size() != n_ || x.size() != n_) throw std::invalid_argument("SipSolver::solve: size mismatch");
  // residual() reads the right-hand side from the matrix; use a view with b.
  const StencilMatrix& A = *A_;
  auto resid = [&](std::span<double> r) {
    multiply(A, x, r);
    double s = 0.0;
    for (std::size_t c = 0; c < n_; ++c) {
      r[c] = b[c] - r[c];
      s += r[c] * r[c];
    }
    return std::sqrt(s);
  };
  SolveStats st;
  double* R = work_.data() + pad_;
  double res = resid(r_);
  st.initial_residual = res;
  const double target = std::max(ctl.rel_tol * res, ctl.abs_tol);
  const bool hy = A.has_y();
  while (true) {
    if (res <= target || res == 0.0) {
      st.converged = true;
      break;
    }
    if (st.iterations >= ctl.max_iterations) break;
    if (use_block_) {
      block_correct(r_, x);
      resid(r_);
    }
    std::copy(r_.begin(), r_.end(), R);
    if (hy)
      sweep_impl<true>(R);
    else
      sweep_impl<false>(R);
    for (std::size_t c = 0; c < n_; ++c) x[c] += R[c];
    ++st.iterations;
    res = resid(r_);
  }
  st.final_residual = res;
  return st;
}

}  // namespace slugflow::gas
