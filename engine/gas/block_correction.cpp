#include "engine/gas/block_correction.hpp"

#include <algorithm>
#include <cmath>

namespace slugflow::gas {

void XBlockCorrection::setup(const StencilMatrix& A) {
  A_ = &A;
  const Grid& g = A.grid;
  const bool hy = g.has_y();
  // Plane sums: applying A to a field uniform over plane i gives, summed over
  // the plane, pA_i c_i − pW_i c_{i−1} − pE_i c_{i+1} with
  // pA_i = Σ (aP − aS − aN − aB − aT), pW_i = Σ aW, pE_i = Σ aE.
  const int nx = g.nx;
  for (auto* v : {&pA_, &pW_, &pE_, &pR_, &pY_, &pZ_, &pC_, &pD_}) v->assign(static_cast<std::size_t>(nx), 0.0);
  inplane_.assign(A.size(), 0.0);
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
        inplane_[c] = A.aP[c] - off;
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

void XBlockCorrection::apply(std::span<double> r, std::span<double> x) {
  const Grid& g = A_->grid;
  const int nx = g.nx;
  const std::size_t n = A_->size();
  std::fill(pR_.begin(), pR_.end(), 0.0);
  for (std::size_t c = 0; c < n; c += static_cast<std::size_t>(nx))
    for (int i = 0; i < nx; ++i) pR_[i] += r[c + static_cast<std::size_t>(i)];
  if (nx == 1) {  // one plane: a single scalar equation
    const double t = (std::abs(pA_[0]) > 0.0) ? pR_[0] / pA_[0] : 0.0;
    for (std::size_t c = 0; c < n; ++c) {
      x[c] += t;
      r[c] -= inplane_[c] * t;
    }
    return;
  }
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
  // x += c and r −= A c with (A c)_P = inplane_P c_i − aW c_{i−1} − aE c_{i+1}.
  const double* ip = inplane_.data();
  const double* aW = A_->aW.data();
  const double* aE = A_->aE.data();
  const double* cc = pY_.data();
  for (std::size_t c0 = 0; c0 < n; c0 += static_cast<std::size_t>(nx)) {
    for (int i = 0; i < nx; ++i) {
      const std::size_t c = c0 + static_cast<std::size_t>(i);
      x[c] += cc[i];
      r[c] -= ip[c] * cc[i];
    }
    for (int i = 1; i < nx; ++i) r[c0 + i] += aW[c0 + i] * cc[i - 1];
    for (int i = 0; i + 1 < nx; ++i) r[c0 + i] += aE[c0 + i] * cc[i + 1];
    if (A_->periodic_x) {
      r[c0] += aW[c0] * cc[nx - 1];
      r[c0 + nx - 1] += aE[c0 + nx - 1] * cc[0];
    }
  }
}

}  // namespace slugflow::gas
