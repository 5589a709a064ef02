// The fast-cell loops of GasSolver's assembly passes (gas_solver.cpp,
// GasSolver::along_runs): m cells q of one line, each with its low and high
// neighbours along the pass's direction, over restrict parameters so that GCC
// vectorises them. Tested against per-cell references (tests/gas/test_face_runs.cpp).
#pragma once

#include <algorithm>
#include <cstddef>

namespace slugflow::gas::runs {

// In the passes' lambdas GCC must assume that every store may change what the
// next cell reads, and keeps the loops scalar. Each computes the expressions of
// its pass's own interior() (the edge cells' path) in the same order.

// cell_gradient: the weighted face values (w_c p_c + w_n p_n)/(w_c + w_n),
// the mean where both weights are 0, as one select of numerator and
// denominator (the division is taken in every lane).
[[gnu::noinline]] inline void gradient_run(std::size_t m, std::size_t st, double inv_h, const double* __restrict p,
                                           const double* __restrict w, double* __restrict gp) {
  auto face = [&](std::size_t c, std::size_t nb) {
    const double wc = w[c], wn = w[nb];
    const bool weighted = wc + wn > 0.0;
    const double num = weighted ? wc * p[c] + wn * p[nb] : 0.5 * (p[c] + p[nb]);
    return num / (weighted ? wc + wn : 1.0);
  };
  for (std::size_t q = st; q < m + st; ++q) gp[q] = (face(q, q + st) - face(q, q - st)) * inv_h;
}

// assemble_momentum: a_N = D_f + max(−F_out, 0) on the low and the high face,
// added to a_P. eps, eps_lo, eps_hi: the cell's and its neighbours' porosity;
// flux_lo, flux_hi: its faces' fluxes; lo, hi, sum_aP at the cell.
[[gnu::noinline]] inline void momentum_faces_run(std::size_t m, double face_diffusion, const double* __restrict eps,
                                                 const double* __restrict eps_lo, const double* __restrict eps_hi,
                                                 const double* __restrict flux_lo, const double* __restrict flux_hi,
                                                 double* __restrict lo, double* __restrict hi,
                                                 double* __restrict sum_aP) {
  for (std::size_t q = 0; q < m; ++q) {
    const double Fout_lo = -1.0 * flux_lo[q], Fout_hi = 1.0 * flux_hi[q];
    const double a_lo = face_diffusion * 0.5 * (eps[q] + eps_lo[q]) + std::max(-Fout_lo, 0.0);
    const double a_hi = face_diffusion * 0.5 * (eps[q] + eps_hi[q]) + std::max(-Fout_hi, 0.0);
    lo[q] = a_lo;
    hi[q] = a_hi;
    double aP = sum_aP[q];
    aP += a_lo;
    aP += a_hi;
    sum_aP[q] = aP;
  }
}

// assemble_pressure_correction: a_P, the imbalance and b1 (with the periodic
// wrap's G' column) from the low and the high face. aP, b0, b1, lo and hi at
// the cell, flux and pcoef at its low face.
[[gnu::noinline]] inline void pressure_faces_run(std::size_t m, std::size_t st, bool wrap, double hx,
                                                 const double* __restrict flux, const double* __restrict pcoef,
                                                 double* __restrict aPv, double* __restrict b0, double* __restrict b1v,
                                                 double* __restrict lo, double* __restrict hi) {
  for (std::size_t q = 0; q < m; ++q) {
    double aP = aPv[q], imb = b0[q], b1 = b1v[q];
    imb += -1.0 * flux[q];
    lo[q] = pcoef[q];
    aP += pcoef[q];
    if (wrap) b1 -= -1.0 * hx * pcoef[q];
    imb += 1.0 * flux[q + st];
    hi[q] = pcoef[q + st];
    aP += pcoef[q + st];
    if (wrap) b1 -= 1.0 * hx * pcoef[q + st];
    aPv[q] = aP;
    b0[q] = imb;
    b1v[q] = b1;
  }
}

// correct: F_f += c_f (p'_L − p'_H) (+ c_f h G' across x in a periodic
// channel) on each cell's high face. pp at the cell, flux and pcoef at its
// high face.
[[gnu::noinline]] inline void correct_run(std::size_t m, std::size_t st, bool wrap, double hx, double Gp,
                                          const double* __restrict pp, const double* __restrict pcoef,
                                          double* __restrict flux) {
  for (std::size_t q = 0; q < m; ++q) {
    double dF = pcoef[q] * (pp[q] - pp[q + st]);
    if (wrap) dF += pcoef[q] * hx * Gp;
    flux[q] += dF;
  }
}

// interior() of rhie_chow_fluxes over m fast cells q, each with its high
// neighbour q + st and its high face (flux, coef, fn indexed by q), for a
// vectorised loop: the arrays through restrict parameters.
[[gnu::noinline]] inline void rhie_chow_run(std::size_t m, std::size_t st, double rA, double inv_h, double relax,
                                            bool history, const double* __restrict eps, const double* __restrict u,
                                            const double* __restrict dc, const double* __restrict gp,
                                            const double* __restrict p, const double* __restrict v0,
                                            const double* __restrict vk, const double* __restrict e0,
                                            const double* __restrict r0, const double* __restrict fn,
                                            double* __restrict flux, double* __restrict coef) {
  if (!history) {
    for (std::size_t q = 0; q < m; ++q) {
      const double ed = 0.5 * (eps[q] * dc[q] + eps[q + st] * dc[q + st]);
      const double offset = -rA * ed * ((p[q + st] - p[q]) * inv_h - 0.5 * (gp[q] + gp[q + st]));
      flux[q] = rA * 0.5 * (eps[q] * u[q] + eps[q + st] * u[q + st]) + offset;
      coef[q] = rA * ed * inv_h;
    }
    return;
  }
  for (std::size_t q = 0; q < m; ++q) {
    const double ed = 0.5 * (eps[q] * dc[q] + eps[q + st] * dc[q + st]);
    double offset = -rA * ed * ((p[q + st] - p[q]) * inv_h - 0.5 * (gp[q] + gp[q + st]));
    const double c0 = 0.5 * (r0[q] + r0[q + st]);
    const double Fbar_n = rA * 0.5 * (e0[q] * v0[q] + e0[q + st] * v0[q + st]);
    const double Fbar_k = rA * 0.5 * (eps[q] * vk[q] + eps[q + st] * vk[q + st]);
    offset += c0 * (fn[q] - Fbar_n) + relax * (flux[q] - Fbar_k);
    flux[q] = rA * 0.5 * (eps[q] * u[q] + eps[q + st] * u[q + st]) + offset;
    coef[q] = rA * ed * inv_h;
  }
}

// deferred_quick along an x-line (stride 1): the corrections C_f = F (φ_f − φ_U)
// of m faces with both upwind-upwind cells on the line, φ_f = ¾ φ_U + ⅜ φ_D −
// ⅛ φ_UU (U, D, UU chosen by the sign of F); face j lies between phi[j] and
// phi[j + 1] and has flux[j]; phi[−1] and phi[m + 1] are read.
[[gnu::noinline]] inline void quick_corrections_run(std::size_t m, const double* __restrict phi,
                                                    const double* __restrict flux, double* __restrict C) {
  for (std::size_t j = 0; j < m; ++j) {
    const double F = flux[j];
    const bool forward = F >= 0.0;
    const double up = forward ? phi[j] : phi[j + 1], down = forward ? phi[j + 1] : phi[j];
    const double upup = forward ? phi[j - 1] : phi[j + 2];
    const double phif = 0.75 * up + 0.375 * down - 0.125 * upup;
    C[j] = F * (phif - up);
  }
}

// ... and their sums into b in the order the face loop made them: face j
// subtracts C_j from its low cell j and adds it to its high cell j + 1, so cell
// j ≥ 1 gets (b + C_{j−1}) − C_j (cell 0's earlier terms and cell m's later ones
// come from the caller's other faces).
[[gnu::noinline]] inline void quick_sums_run(std::size_t m, const double* __restrict C, double* __restrict b) {
  if (m == 0) return;
  b[0] -= C[0];
  for (std::size_t j = 1; j < m; ++j) b[j] = (b[j] + C[j - 1]) - C[j];
  b[m] += C[m - 1];
}

}  // namespace slugflow::gas::runs
