#include "engine/gas/stencil_matrix.hpp"

#include <algorithm>
#include <cmath>

namespace slugflow::gas {

void StencilMatrix::resize(const Grid& g, bool periodic) {
  grid = g;
  periodic_x = periodic;
  const std::size_t n = g.cells();
  for (auto* v : {&aP, &aW, &aE, &aB, &aT, &b}) v->assign(n, 0.0);
  const std::size_t ny_n = g.has_y() ? n : 0;
  aS.assign(ny_n, 0.0);
  aN.assign(ny_n, 0.0);
}

void StencilMatrix::clear() {
  for (auto* v : {&aP, &aW, &aE, &aS, &aN, &aB, &aT, &b}) std::fill(v->begin(), v->end(), 0.0);
}

namespace {

// y = A x over one x-line [c0, c0+nx). The interior of the line is a branch-free
// loop; the two ends are peeled because their W/E neighbour is either absent
// (coefficient zero) or, for a periodic matrix, the other end of the line.
// Per cell: 7 loads of coefficients + 7 of x (mostly cached), 13 flops.
template <bool HasY>
void line_multiply(const StencilMatrix& A, const double* x, double* y, std::size_t c0) {
  const Grid& g = A.grid;
  const int nx = g.nx;
  const std::size_t sy = g.stride(1), sz = g.stride(2);
  const std::size_t n = A.size();
  const int j = static_cast<int>((c0 / sy) % static_cast<std::size_t>(g.ny));
  const int k = static_cast<int>(c0 / sz);
  const bool has_s = HasY && j > 0, has_n = HasY && j < g.ny - 1;
  const bool has_b = k > 0, has_t = k < g.nz - 1;
  for (int i = 0; i < nx; ++i) {
    const std::size_t c = c0 + static_cast<std::size_t>(i);
    double s = A.aP[c] * x[c];
    const std::size_t w = (i > 0) ? c - 1 : c0 + static_cast<std::size_t>(nx - 1);
    const std::size_t e = (i < nx - 1) ? c + 1 : c0;
    if (i > 0 || A.periodic_x) s -= A.aW[c] * x[w];
    if (i < nx - 1 || A.periodic_x) s -= A.aE[c] * x[e];
    if constexpr (HasY) {
      if (has_s) s -= A.aS[c] * x[c - sy];
      if (has_n) s -= A.aN[c] * x[c + sy];
    }
    if (has_b) s -= A.aB[c] * x[c - sz];
    if (has_t) s -= A.aT[c] * x[c + sz];
    y[c] = s;
  }
  (void)n;
}

}  // namespace

void multiply(const StencilMatrix& A, std::span<const double> x, std::span<double> y) {
  const Grid& g = A.grid;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t c0 = g.index(0, j, k);
      if (A.has_y())
        line_multiply<true>(A, x.data(), y.data(), c0);
      else
        line_multiply<false>(A, x.data(), y.data(), c0);
    }
}

double residual(const StencilMatrix& A, std::span<const double> x, std::span<double> r) {
  multiply(A, x, r);
  double s = 0.0;
  for (std::size_t c = 0; c < r.size(); ++c) {
    r[c] = A.b[c] - r[c];
    s += r[c] * r[c];
  }
  return std::sqrt(s);
}

double norm2(std::span<const double> v) {
  double s = 0.0;
  for (double a : v) s += a * a;
  return std::sqrt(s);
}

}  // namespace slugflow::gas
