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

// y = A x over one x-line [c0, c0+nx). Each neighbour direction is its own
// pass over the line: the passes are branch-free, vectorise (AVX-512: 8 cells
// per instruction), and the line (nx ≤ a few hundred doubles) stays in L1
// between passes. The two line ends of a periodic matrix get the wrap terms.
// Per cell: 7 coefficient loads + 7 x loads (x mostly from cache), 13 flops.
template <bool HasY>
void line_multiply(const StencilMatrix& A, const double* __restrict x, double* __restrict y, std::size_t c0) {
  const Grid& g = A.grid;
  const std::size_t nx = static_cast<std::size_t>(g.nx);
  const std::size_t sy = g.stride(1), sz = g.stride(2);
  const int j = static_cast<int>((c0 / sy) % static_cast<std::size_t>(g.ny));
  const int k = static_cast<int>(c0 / sz);
  const double* aP = A.aP.data() + c0;
  const double* aW = A.aW.data() + c0;
  const double* aE = A.aE.data() + c0;
  const double* xl = x + c0;
  double* yl = y + c0;
  for (std::size_t i = 0; i < nx; ++i) yl[i] = aP[i] * xl[i];
  for (std::size_t i = 1; i < nx; ++i) yl[i] -= aW[i] * xl[i - 1];
  for (std::size_t i = 0; i + 1 < nx; ++i) yl[i] -= aE[i] * xl[i + 1];
  if (A.periodic_x) {
    yl[0] -= aW[0] * xl[nx - 1];
    yl[nx - 1] -= aE[nx - 1] * xl[0];
  }
  if constexpr (HasY) {
    if (j > 0) {
      const double* aS = A.aS.data() + c0;
      const double* xs = xl - sy;
      for (std::size_t i = 0; i < nx; ++i) yl[i] -= aS[i] * xs[i];
    }
    if (j < g.ny - 1) {
      const double* aN = A.aN.data() + c0;
      const double* xn = xl + sy;
      for (std::size_t i = 0; i < nx; ++i) yl[i] -= aN[i] * xn[i];
    }
  }
  if (k > 0) {
    const double* aB = A.aB.data() + c0;
    const double* xb = xl - sz;
    for (std::size_t i = 0; i < nx; ++i) yl[i] -= aB[i] * xb[i];
  }
  if (k < g.nz - 1) {
    const double* aT = A.aT.data() + c0;
    const double* xt = xl + sz;
    for (std::size_t i = 0; i < nx; ++i) yl[i] -= aT[i] * xt[i];
  }
}

// v − a b as the passes of line_multiply round it: their y − a x, with y in
// memory, contracts into one fused multiply-subtract where the target has FMA.
// In one expression the compiler could fuse the other product instead.
inline double minus_product(double v, double a, double b) {
#if defined(__FMA__)
  return std::fma(-a, b, v);
#else
  return v - a * b;
#endif
}

// The same product on a line of a grid without y (ny = 1, nx ≥ 2) in one
// pass: each cell's terms in line_multiply's order (P, W, E, then B and T
// where the line has them), so the same roundings, with y written once instead
// of 3–5 times. The line's two end cells keep line_multiply's order too (E
// before the wrap W at i = 0, W before the wrap E at i = nx − 1).
template <bool Below, bool Above>
void line_multiply_2d(const StencilMatrix& A, const double* __restrict x, double* __restrict y, std::size_t c0,
                      std::size_t nx, std::size_t sz) {
  const double* __restrict aP = A.aP.data() + c0;
  const double* __restrict aW = A.aW.data() + c0;
  const double* __restrict aE = A.aE.data() + c0;
  const double* __restrict aB = A.aB.data() + c0;
  const double* __restrict aT = A.aT.data() + c0;
  const double* __restrict xl = x + c0;
  double* __restrict yl = y + c0;
  auto vertical = [&](std::size_t i, double v) {
    if constexpr (Below) v = minus_product(v, aB[i], xl[i - sz]);
    if constexpr (Above) v = minus_product(v, aT[i], xl[i + sz]);
    return v;
  };
  for (std::size_t i = 1; i + 1 < nx; ++i) {
    double v = aP[i] * xl[i];
    v = minus_product(v, aW[i], xl[i - 1]);
    v = minus_product(v, aE[i], xl[i + 1]);
    yl[i] = vertical(i, v);
  }
  // i = 0 and i = nx − 1 (nx ≥ 2)
  double v0 = aP[0] * xl[0];
  v0 = minus_product(v0, aE[0], xl[1]);
  if (A.periodic_x) v0 = minus_product(v0, aW[0], xl[nx - 1]);
  double vn = aP[nx - 1] * xl[nx - 1];
  vn = minus_product(vn, aW[nx - 1], xl[nx - 2]);
  if (A.periodic_x) vn = minus_product(vn, aE[nx - 1], xl[0]);
  yl[0] = vertical(0, v0);
  yl[nx - 1] = vertical(nx - 1, vn);
}

}  // namespace

void multiply(const StencilMatrix& A, std::span<const double> x, std::span<double> y) {
  const Grid& g = A.grid;
  const std::size_t nx = static_cast<std::size_t>(g.nx), sz = g.stride(2);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t c0 = g.index(0, j, k);
      const bool below = k > 0, above = k < g.nz - 1;
      if (A.has_y())
        line_multiply<true>(A, x.data(), y.data(), c0);
      else if (nx < 2)
        line_multiply<false>(A, x.data(), y.data(), c0);
      else if (below && above)
        line_multiply_2d<true, true>(A, x.data(), y.data(), c0, nx, sz);
      else if (below)
        line_multiply_2d<true, false>(A, x.data(), y.data(), c0, nx, sz);
      else if (above)
        line_multiply_2d<false, true>(A, x.data(), y.data(), c0, nx, sz);
      else
        line_multiply_2d<false, false>(A, x.data(), y.data(), c0, nx, sz);
    }
}

double residual(const StencilMatrix& A, std::span<const double> x, std::span<double> r) {
  multiply(A, x, r);
  return subtract_from(A.b, r);
}

// Σ v² in cell order is one chain of dependent adds (~4 cycles a cell; in the
// SIP solve, where every iteration ends with a residual norm, it was most of
// SipSolver::solve's own time). kLanes interleaved partial sums, s_l = Σ over
// c ≡ l (mod kLanes), run in the lanes of one register and are added in a
// fixed tree at the end: another rounding than the in-order sum, but the same
// for every run, build width and thread count.
namespace {
constexpr std::size_t kLanes = 8;

template <class Square>
double lane_sum(std::size_t n, Square&& square) {
  double part[kLanes] = {};
  std::size_t c = 0;
  for (; c + kLanes <= n; c += kLanes)
    for (std::size_t l = 0; l < kLanes; ++l) part[l] += square(c + l);
  for (std::size_t l = 0; c + l < n; ++l) part[l] += square(c + l);
  return ((part[0] + part[4]) + (part[2] + part[6])) + ((part[1] + part[5]) + (part[3] + part[7]));
}
}  // namespace

double subtract_from(std::span<const double> b, std::span<double> r) {
  const double* __restrict bb = b.data();
  double* __restrict rr = r.data();
  return std::sqrt(lane_sum(r.size(), [&](std::size_t c) {
    rr[c] = bb[c] - rr[c];
    return rr[c] * rr[c];
  }));
}

double norm2(std::span<const double> v) {
  const double* vv = v.data();
  return std::sqrt(lane_sum(v.size(), [&](std::size_t c) { return vv[c] * vv[c]; }));
}

}  // namespace slugflow::gas
