#include "engine/gas/reference_solvers.hpp"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseLU>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace slugflow::gas {

EigenMatrix to_eigen(const StencilMatrix& A) {
  const Grid& g = A.grid;
  std::vector<Eigen::Triplet<double>> t;
  t.reserve(A.size() * (g.has_y() ? 7 : 5));
  const auto idx = [](std::size_t c) { return static_cast<int>(c); };
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const std::size_t c = g.index(i, j, k);
        t.emplace_back(idx(c), idx(c), A.aP[c]);
        if (i > 0) t.emplace_back(idx(c), idx(c - 1), -A.aW[c]);
        else if (A.periodic_x && g.nx > 1) t.emplace_back(idx(c), idx(g.index(g.nx - 1, j, k)), -A.aW[c]);
        if (i < g.nx - 1) t.emplace_back(idx(c), idx(c + 1), -A.aE[c]);
        else if (A.periodic_x && g.nx > 1) t.emplace_back(idx(c), idx(g.index(0, j, k)), -A.aE[c]);
        if (g.has_y()) {
          if (j > 0) t.emplace_back(idx(c), idx(c - g.stride(1)), -A.aS[c]);
          if (j < g.ny - 1) t.emplace_back(idx(c), idx(c + g.stride(1)), -A.aN[c]);
        }
        if (k > 0) t.emplace_back(idx(c), idx(c - g.stride(2)), -A.aB[c]);
        if (k < g.nz - 1) t.emplace_back(idx(c), idx(c + g.stride(2)), -A.aT[c]);
      }
  EigenMatrix M(static_cast<Eigen::Index>(A.size()), static_cast<Eigen::Index>(A.size()));
  M.setFromTriplets(t.begin(), t.end());  // duplicates (nx = 2 periodic) are summed
  return M;
}

SolveStats solve_bicgstab(const EigenMatrix& M, std::span<const double> b, std::span<double> x,
                          const SolveControl& ctl) {
  const auto n = static_cast<Eigen::Index>(b.size());
  Eigen::Map<const Eigen::VectorXd> bb(b.data(), n);
  Eigen::Map<Eigen::VectorXd> xx(x.data(), n);
  SolveStats st;
  st.initial_residual = (bb - M * xx).norm();
  const double bnorm = bb.norm();
  Eigen::BiCGSTAB<EigenMatrix, Eigen::DiagonalPreconditioner<double>> solver;
  solver.setMaxIterations(ctl.max_iterations);
  const double target = std::max(ctl.rel_tol * st.initial_residual, ctl.abs_tol);
  solver.setTolerance(bnorm > 0.0 ? target / bnorm : 0.0);
  solver.compute(M);
  Eigen::VectorXd sol = solver.solveWithGuess(bb, xx);
  xx = sol;
  st.iterations = static_cast<int>(solver.iterations());
  st.final_residual = (bb - M * xx).norm();
  st.converged = st.final_residual <= target * (1.0 + 1e-12);
  return st;
}

void solve_sparse_lu(const EigenMatrix& M, std::span<const double> b, std::span<double> x) {
  Eigen::SparseMatrix<double> Mc(M);  // SparseLU wants column-major
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(Mc);
  if (lu.info() != Eigen::Success) throw std::runtime_error("SparseLU: factorisation failed (singular matrix?)");
  const auto n = static_cast<Eigen::Index>(b.size());
  Eigen::Map<const Eigen::VectorXd> bb(b.data(), n);
  Eigen::Map<Eigen::VectorXd> xx(x.data(), n);
  xx = lu.solve(bb);
}

void AdiSolver::setup(const StencilMatrix& A, bool block_correction) {
  A_ = &A;
  const Grid& g = A.grid;
  const std::size_t m = static_cast<std::size_t>(std::max({g.nx, g.ny, g.nz}));
  cp_.assign(m, 0.0);
  dp_.assign(m, 0.0);
  r_.assign(A.size(), 0.0);
  use_block_ = block_correction;
  if (use_block_) block_.setup(A);
}

// Line-by-line TDMA (Gauss–Seidel over lines): for each line of direction d in
// natural order, solve exactly
//   aP φ_P − a_lo φ_lo − a_hi φ_hi = b + Σ_(other dirs) a_nb φ_nb
// with the off-line neighbours at their latest values (lines already swept in
// this pass are new). The periodic x wrap sits at the line ends and is lagged.
void AdiSolver::sweep_dir(int d, std::span<const double> b, std::span<double> x) {
  const StencilMatrix& A = *A_;
  const Grid& g = A.grid;
  const auto n = g.n();
  const std::size_t s = g.stride(d);
  const int len = n[d];
  const std::size_t sy = g.stride(1), sz = g.stride(2);
  const std::vector<double>* lo[3] = {&A.aW, &A.aS, &A.aB};
  const std::vector<double>* hi[3] = {&A.aE, &A.aN, &A.aT};
  const auto& L = *lo[d];
  const auto& H = *hi[d];
  const bool hy = g.has_y();
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const int p0[3] = {i, j, k};
        if (p0[d] != 0) continue;  // line start
        const std::size_t c0 = g.index(i, j, k);
        for (int q = 0; q < len; ++q) {
          int p[3] = {i, j, k};
          p[d] = q;
          const std::size_t c = c0 + s * static_cast<std::size_t>(q);
          // right-hand side with the off-line neighbours
          double rhs = b[c];
          if (d != 0) {
            if (p[0] > 0) rhs += A.aW[c] * x[c - 1];
            else if (A.periodic_x) rhs += A.aW[c] * x[c + static_cast<std::size_t>(g.nx - 1)];
            if (p[0] < g.nx - 1) rhs += A.aE[c] * x[c + 1];
            else if (A.periodic_x) rhs += A.aE[c] * x[c - static_cast<std::size_t>(g.nx - 1)];
          } else if (A.periodic_x) {
            if (q == 0) rhs += A.aW[c] * x[c + static_cast<std::size_t>(g.nx - 1)];
            if (q == len - 1) rhs += A.aE[c] * x[c - static_cast<std::size_t>(g.nx - 1)];
          }
          if (d != 1 && hy) {
            if (p[1] > 0) rhs += A.aS[c] * x[c - sy];
            if (p[1] < g.ny - 1) rhs += A.aN[c] * x[c + sy];
          }
          if (d != 2) {
            if (p[2] > 0) rhs += A.aB[c] * x[c - sz];
            if (p[2] < g.nz - 1) rhs += A.aT[c] * x[c + sz];
          }
          const double sub = (q > 0) ? -L[c] : 0.0;
          const double den = A.aP[c] - sub * (q > 0 ? cp_[q - 1] : 0.0);
          cp_[q] = (q < len - 1) ? -H[c] / den : 0.0;
          dp_[q] = (rhs - sub * (q > 0 ? dp_[q - 1] : 0.0)) / den;
        }
        for (int q = len - 1; q >= 0; --q) {
          const std::size_t c = c0 + s * static_cast<std::size_t>(q);
          x[c] = dp_[q] - (q < len - 1 ? cp_[q] * x[c + s] : 0.0);
        }
      }
}

void AdiSolver::iterate(std::span<const double> b, std::span<double> x) {
  const Grid& g = A_->grid;
  sweep_dir(0, b, x);
  if (g.has_y()) sweep_dir(1, b, x);
  if (g.nz > 1) sweep_dir(2, b, x);
}

SolveStats AdiSolver::solve(std::span<const double> b, std::span<double> x, const SolveControl& ctl) {
  std::vector<double>& r = r_;
  auto resid = [&] {
    multiply(*A_, x, r);
    double s2 = 0.0;
    for (std::size_t c = 0; c < r.size(); ++c) {
      r[c] = b[c] - r[c];
      s2 += r[c] * r[c];
    }
    return std::sqrt(s2);
  };
  SolveStats st;
  double res = resid();
  st.initial_residual = res;
  const double target = std::max(ctl.rel_tol * res, ctl.abs_tol);
  while (res > target && res > 0.0 && st.iterations < ctl.max_iterations) {
    if (use_block_) block_.apply(r, x);
    iterate(b, x);
    ++st.iterations;
    res = resid();
  }
  st.final_residual = res;
  st.converged = res <= target;
  return st;
}

}  // namespace slugflow::gas
