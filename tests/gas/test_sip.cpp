// SIP against Eigen's direct (SparseLU) and Krylov (BiCGSTAB) solvers on the
// same StencilMatrix: synthetic 5-point (ny = 1) and 7-point matrices, with and
// without the periodic x coupling, and the momentum / pressure-correction
// matrices the gas solver itself assembles.
//
// Tolerance: SIP is run to ‖r‖ ≤ 1e-12 ‖r0‖; the solution error is then
// bounded by cond(A) × 1e-12. The matrices here have cond(A) ≲ 1e4, so we ask
// for ‖x_SIP − x_LU‖ / ‖x_LU‖ ≤ 1e-8 (a margin of ~100 over that bound).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "engine/gas/reference_solvers.hpp"
#include "engine/gas/sip.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;


namespace {

// Random M-matrix: a_nb ∈ [0.5, 1.5], aP = Σ a_nb (1 + s) with s > 0.
StencilMatrix random_matrix(const Grid& g, bool periodic, double shift, unsigned seed) {
  StencilMatrix A(g, periodic);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0.5, 1.5), B(-1.0, 1.0);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const std::size_t c = g.index(i, j, k);
        double s = 0;
        if (i > 0 || periodic) s += A.aW[c] = U(rng);
        if (i < g.nx - 1 || periodic) s += A.aE[c] = U(rng);
        if (g.has_y()) {
          if (j > 0) s += A.aS[c] = U(rng);
          if (j < g.ny - 1) s += A.aN[c] = U(rng);
        }
        if (k > 0) s += A.aB[c] = U(rng);
        if (k < g.nz - 1) s += A.aT[c] = U(rng);
        A.aP[c] = s * (1.0 + shift);
        A.b[c] = B(rng);
      }
  return A;
}

double rel_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    num += (a[i] - b[i]) * (a[i] - b[i]);
    den += b[i] * b[i];
  }
  return std::sqrt(num / den);
}

void remove_mean(std::vector<double>& v) {
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  for (auto& x : v) x -= m;
}

// Singular (pure Neumann / periodic) matrix with a compatible rhs: the
// equations of all cells but one already determine x up to the constant, so
// replacing row 0 by x_0 = 0 gives a non-singular system with the same
// solution (up to the constant). Solved with SparseLU.
std::vector<double> pinned_lu(const StencilMatrix& A, std::vector<double> b) {
  EigenMatrix M = to_eigen(A);
  for (EigenMatrix::InnerIterator it(M, 0); it; ++it) it.valueRef() = (it.col() == 0) ? 1.0 : 0.0;
  b[0] = 0.0;
  std::vector<double> x(A.size(), 0.0);
  solve_sparse_lu(M, b, x);
  return x;
}

struct Case {
  int nx, ny, nz;
  bool periodic;
};

}  // namespace

class SipVsEigen : public ::testing::TestWithParam<Case> {};

TEST_P(SipVsEigen, RandomMMatrixMatchesSparseLU) {
  const Case cs = GetParam();
  Grid g{cs.nx, cs.ny, cs.nz, 1.0, 1.0, 1.0};
  const StencilMatrix A = random_matrix(g, cs.periodic, 0.01, 42);
  SipSolver sip;
  sip.factorize(A);
  std::vector<double> x(A.size(), 0.0), ref(A.size(), 0.0);
  const SolveStats st = sip.solve(x, {1e-12, 0.0, 5000});
  ASSERT_TRUE(st.converged) << "iterations " << st.iterations << " final " << st.final_residual;
  solve_sparse_lu(to_eigen(A), A.b, ref);
  EXPECT_LT(rel_diff(x, ref), 1e-8);
  RecordProperty("rel_diff", sci(rel_diff(x, ref)));
  RecordProperty("sip_iterations", st.iterations);
  std::vector<double> r(A.size());
  EXPECT_LE(residual(A, x, r), 1e-12 * st.initial_residual * (1 + 1e-9));
}

INSTANTIATE_TEST_SUITE_P(Grids, SipVsEigen,
                         ::testing::Values(Case{180, 1, 7, false}, Case{180, 1, 7, true},
                                           Case{24, 10, 8, false}, Case{24, 10, 8, true},
                                           Case{3, 1, 5, true}));

// The multiply used by every residual agrees with Eigen's sparse product,
// periodic wrap included: a 3D grid (the per-direction passes) and grids
// without y (the one-pass lines, stencil_matrix.cpp), with 1, 2 and 5 z
// lines (below, above, both, neither) and lines of 2, 3, 9 and 17 cells.
TEST(StencilMatrix, MultiplyMatchesEigen) {
  for (bool per : {false, true})
    for (const Grid g : {Grid{9, 4, 5, 1.0, 1.0, 1.0}, Grid{9, 1, 5, 1.0, 1.0, 1.0}, Grid{2, 1, 2, 1.0, 1.0, 1.0},
                         Grid{3, 1, 5, 1.0, 1.0, 1.0}, Grid{17, 1, 1, 1.0, 1.0, 1.0}}) {
      const StencilMatrix A = random_matrix(g, per, 0.3, 7);
      std::vector<double> x(A.size()), y(A.size());
      for (std::size_t i = 0; i < x.size(); ++i) x[i] = std::sin(0.37 * static_cast<double>(i));
      multiply(A, x, y);
      const Eigen::VectorXd ye =
          to_eigen(A) * Eigen::Map<Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
      for (std::size_t i = 0; i < x.size(); ++i) EXPECT_NEAR(y[i], ye[static_cast<Eigen::Index>(i)], 1e-13);
    }
}

// norm2 and subtract_from sum the squares in 8 interleaved partial sums
// (stencil_matrix.cpp) instead of in order. Against the in-order sum in long
// double for every length from 0 to 40 (every tail of the 8 lanes, several
// full rounds): each partial sum and their tree are ordinary double sums of
// positive terms, so the relative error is below (n + 3) u ≈ 1e-14 for n ≤ 40;
// a lane or tail entry left out or counted twice is off by ≥ 1e-4 here.
TEST(StencilMatrix, LaneSummedNormsMatchTheInOrderSum) {
  for (std::size_t n = 0; n <= 40; ++n) {
    std::vector<double> v(n), b(n), r(n);
    long double sum = 0, sum_r = 0;
    for (std::size_t i = 0; i < n; ++i) {
      v[i] = 1.0 + 0.5 * std::sin(1.7 * static_cast<double>(i));  // each term ≥ 0.25 of the largest
      b[i] = 2.0 * v[i];
      r[i] = v[i];
      sum += static_cast<long double>(v[i]) * v[i];
      sum_r += static_cast<long double>(b[i] - v[i]) * (b[i] - v[i]);
    }
    const double expected = std::sqrt(static_cast<double>(sum)), expected_r = std::sqrt(static_cast<double>(sum_r));
    EXPECT_NEAR(norm2(v), expected, 1e-14 * expected) << "n = " << n;
    EXPECT_NEAR(subtract_from(b, r), expected_r, 1e-14 * expected_r) << "n = " << n;
    for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(r[i], b[i] - v[i]) << "r = b - r, n = " << n << ", entry " << i;
  }
}

// A singular periodic Laplacian (pressure-correction type, all row sums zero)
// with a compatible right-hand side: SIP with the x-block correction and
// SparseLU on the pinned system agree up to the free constant.
TEST(SipVsEigen, SingularPeriodicLaplacianMatchesPinnedLU) {
  Grid g{180, 1, 7, 1.8, 0.013, 0.05};
  StencilMatrix A = random_matrix(g, true, 0.0, 3);
  // symmetric coefficients: aE(c) = aW(east neighbour)
  for (int k = 0; k < g.nz; ++k)
    for (int i = 0; i < g.nx; ++i) {
      const std::size_t c = g.index(i, 0, k), e = g.index((i + 1) % g.nx, 0, k);
      A.aW[e] = A.aE[c];
      if (k + 1 < g.nz) A.aB[g.index(i, 0, k + 1)] = A.aT[c];
    }
  for (std::size_t c = 0; c < A.size(); ++c) A.aP[c] = A.aW[c] + A.aE[c] + A.aB[c] + A.aT[c];
  remove_mean(A.b);
  SipSolver sip;
  sip.factorize(A);
  ASSERT_TRUE(sip.block_correction_active());
  std::vector<double> x(A.size(), 0.0), ref(A.size(), 0.0);
  const SolveStats st = sip.solve(x, {1e-12, 0.0, 5000});
  ASSERT_TRUE(st.converged) << st.iterations;
  ref = pinned_lu(A, A.b);
  remove_mean(x);
  remove_mean(ref);
  EXPECT_LT(rel_diff(x, ref), 1e-8);
  RecordProperty("rel_diff", sci(rel_diff(x, ref)));
  RecordProperty("sip_iterations", st.iterations);
}

// The block correction's Auto rule on periodic matrices (sip.cpp): on for a
// mildly dominant one (Σ(aP − Σa_nb) ≈ 5 % of Σ aP, where the lagged wrap
// couplings decay slowly), off for a strongly dominant one (2/3 of Σ aP, as the
// paper's momentum matrices with their time term); both still converge to the
// direct solution (1e-8, the file's tolerance).
TEST(SipVsEigen, BlockCorrectionSkipsOnlyStronglyDominantPeriodicMatrices) {
  const Grid g{180, 1, 7, 1.8, 0.013, 0.05};
  for (const double shift : {0.05, 2.0}) {
    const StencilMatrix A = random_matrix(g, true, shift, 11);
    SipSolver sip;
    sip.factorize(A);
    EXPECT_EQ(sip.block_correction_active(), shift < 1.0) << "shift " << shift;
    std::vector<double> x(A.size(), 0.0), ref(A.size(), 0.0);
    const SolveStats st = sip.solve(x, {1e-12, 0.0, 5000});
    ASSERT_TRUE(st.converged) << "shift " << shift << ": " << st.iterations << " iterations";
    solve_sparse_lu(to_eigen(A), A.b, ref);
    EXPECT_LT(rel_diff(x, ref), 1e-8) << "shift " << shift;
  }
}

// The matrices the gas solver assembles in the paper's periodic channel.
TEST(SipVsEigen, GasSolverMatricesMatch) {
  Grid g{180, 1, 7, 1.8, 0.013, 0.05};
  GasParams prm;
  prm.mass_flow = 1.205 * 2.09 * 0.013 * 0.05;
  prm.max_iterations = 3;
  GasSolver s(g, Boundaries::periodic_channel(), prm);
  std::vector<double> eps(g.cells());
  for (int k = 0; k < g.nz; ++k)
    for (int i = 0; i < g.nx; ++i) eps[g.index(i, 0, k)] = 0.6 + 0.35 * std::sin(6.283185307 * i / g.nx) * (k < 3);
  s.step(1e-3, eps, {});
  // Momentum (last assembled component, w): non-singular → SparseLU.
  {
    const StencilMatrix& M = s.momentum_matrix();
    SipSolver sip;
    sip.factorize(M);
    std::vector<double> x(M.size(), 0.0), ref(M.size(), 0.0);
    ASSERT_TRUE(sip.solve(x, {1e-12, 0.0, 2000}).converged);
    solve_sparse_lu(to_eigen(M), M.b, ref);
    EXPECT_LT(rel_diff(x, ref), 1e-8);
    RecordProperty("momentum_rel_diff", sci(rel_diff(x, ref)));
  }
  // Pressure correction (singular, periodic) with a compatible test rhs → pinned SparseLU.
  {
    StencilMatrix P = s.pressure_matrix();
    for (std::size_t c = 0; c < P.size(); ++c) P.b[c] = std::cos(0.1 * static_cast<double>(c));
    remove_mean(P.b);
    SipSolver sip;
    sip.factorize(P);
    std::vector<double> x(P.size(), 0.0), ref(P.size(), 0.0);
    const SolveStats st = sip.solve(x, {1e-12, 0.0, 5000});
    ASSERT_TRUE(st.converged) << st.iterations;
    ref = pinned_lu(P, P.b);
    remove_mean(x);
    remove_mean(ref);
    EXPECT_LT(rel_diff(x, ref), 1e-8);
    RecordProperty("pressure_rel_diff", sci(rel_diff(x, ref)));
  }
}

// The factorisation is reused: a second right-hand side on the same factors
// gives the same answer as a fresh factorisation.
TEST(Sip, FactorisationReuse) {
  Grid g{30, 1, 9, 1.0, 1.0, 1.0};
  StencilMatrix A = random_matrix(g, false, 0.05, 11);
  SipSolver sip;
  sip.factorize(A);
  std::vector<double> x1(A.size(), 0.0), b2(A.size()), x2(A.size(), 0.0), x3(A.size(), 0.0);
  ASSERT_TRUE(sip.solve(x1, {1e-12, 0.0, 2000}).converged);
  for (std::size_t c = 0; c < b2.size(); ++c) b2[c] = 1.0 + 0.01 * static_cast<double>(c % 7);
  ASSERT_TRUE(sip.solve(b2, x2, {1e-12, 0.0, 2000}).converged);
  SipSolver fresh;
  fresh.factorize(A);
  ASSERT_TRUE(fresh.solve(b2, x3, {1e-12, 0.0, 2000}).converged);
  EXPECT_LT(rel_diff(x2, x3), 1e-12);
}

// Bytes in and out for SipSolver::serialize, as the checkpoint's reader and
// writer (engine/checkpoint.hpp, not in this library) move them.
struct ByteArchive {
  std::string bytes;
  std::size_t pos = 0;
  bool reading = false;
  template <class T>
  void operator()(T& v) {
    if constexpr (requires { v.serialize(*this); }) {
      v.serialize(*this);
    } else if constexpr (requires {
                           v.data();
                           v.resize(std::size_t{0});
                         }) {
      std::size_t n = v.size();
      (*this)(n);
      if (reading) v.resize(n);
      raw(v.data(), n * sizeof(*v.data()));
    } else {
      raw(&v, sizeof v);
    }
  }
  void raw(void* p, std::size_t n) {
    if (reading) {
      ASSERT_LE(pos + n, bytes.size());
      std::memcpy(p, bytes.data() + pos, n);
      pos += n;
    } else {
      bytes.append(static_cast<const char*>(p), n);
    }
  }
};

// The three sweep orders (SipOptions: natural, skewed line groups, the lane
// sweeps with a line group in the lanes of one register) compute every cell
// from the same inputs in the same fused order, so their δ and their solves
// are the same bits (for finite values; a zero's sign may differ at the line
// ends, which random right-hand sides do not produce): the paper's grid (7
// lines: one group, a lane of pads), 20 lines (groups of 8, 8 and 4: a line's B and T neighbours in the next
// group), a line of one cell, the periodic coupling (through the residual
// and the x-block correction), and a 3D grid (the lane sweeps do not apply).
// And for factors read back through serialize() and relink(), which rebuilds
// the lane layout from the factor arrays (a checkpoint's write and read).
TEST(Sip, SweepOrdersAreBitwiseEqual) {
  struct Order {
    bool skewed, lanes;
  };
  for (const Case cs : {Case{180, 1, 7, true}, Case{37, 1, 20, false}, Case{1, 1, 9, false}, Case{24, 10, 8, true}}) {
    const Grid g{cs.nx, cs.ny, cs.nz, 1.0, 1.0, 1.0};
    const StencilMatrix A = random_matrix(g, cs.periodic, 0.01, 7);
    std::vector<std::vector<double>> deltas, solutions;
    for (const Order o : {Order{false, false}, Order{true, false}, Order{true, true}}) {
      SipOptions opt;
      opt.skewed_sweeps = o.skewed;
      opt.lane_sweeps = o.lanes;
      SipSolver sip(opt);
      sip.factorize(A);
      std::vector<double> d(A.b);
      sip.apply_preconditioner(d);
      deltas.push_back(d);
      std::vector<double> x(A.size(), 0.0);
      sip.solve(x, {1e-10, 0.0, 40});
      solutions.push_back(x);
    }
    // factors read back as a checkpoint reads them (serialize, then relink(), which
    // rebuilds the lane layout from the factor arrays) into a solver that never factorised
    SipSolver original;
    original.factorize(A);
    ByteArchive archive;
    original.serialize(archive);
    archive.reading = true;
    SipSolver restored;
    restored.serialize(archive);
    restored.relink(A);
    deltas.emplace_back(A.b);
    restored.apply_preconditioner(deltas.back());
#if defined(__AVX512F__)
    // (the lane layout is there on a grid of one y cell: the comparison above covers it)
    SipOptions scalar;
    scalar.lane_sweeps = false;
    SipSolver without(scalar);
    without.factorize(A);
    if (!g.has_y()) {
      EXPECT_GT(restored.memory_bytes(), without.memory_bytes()) << "no lane layout";
    }
#endif
    for (std::size_t o = 1; o < deltas.size(); ++o) {
      EXPECT_EQ(std::memcmp(deltas[o].data(), deltas[0].data(), A.size() * sizeof(double)), 0)
          << cs.nx << "x" << cs.ny << "x" << cs.nz << ", order " << o;
      if (o < solutions.size()) {
        EXPECT_EQ(std::memcmp(solutions[o].data(), solutions[0].data(), A.size() * sizeof(double)), 0)
            << cs.nx << "x" << cs.ny << "x" << cs.nz << ", order " << o;
      }
    }
  }
}

// BiCGSTAB (the benchmark's reference) on a non-singular matrix agrees too.
TEST(SipVsEigen, BiCGSTABAgrees) {
  Grid g{40, 6, 8, 1.0, 1.0, 1.0};
  const StencilMatrix A = random_matrix(g, true, 0.02, 5);
  SipSolver sip;
  sip.factorize(A);
  std::vector<double> x(A.size(), 0.0), ref(A.size(), 0.0);
  ASSERT_TRUE(sip.solve(x, {1e-12, 0.0, 5000}).converged);
  ASSERT_TRUE(solve_bicgstab(to_eigen(A), A.b, ref, {1e-12, 0.0, 5000}).converged);
  EXPECT_LT(rel_diff(x, ref), 1e-8);
  RecordProperty("rel_diff", sci(rel_diff(x, ref)));
}

// The deferred QUICK correction (GasSolver::deferred_quick, walked line by
// line since deecaee) against a cell-order reference written here from its
// definition: per interior face, F ≥ 0 from U = low to D = high cell, the
// upwind-upwind cell UU the low cell's low neighbour (else, for F < 0, the
// high cell's high neighbour), over the periodic wrap when x is periodic;
// φ_f = 6/8 φ_U + 3/8 φ_D − 1/8 φ_UU, or ½(φ_U + φ_D) where UU does not exist;
// C = F (φ_f − φ_U), b_low −= C, b_high += C. The correction is the difference
// of the w matrices' right-hand sides after one SIMPLE iteration with and
// without QUICK (everything else the same), on a 7 × 1 × 6 grid with a field
// and face fluxes of both signs: with an inlet and an outlet in x (the end
// faces fall back to central), and periodic in x (the wrap face, both signs).
// b without QUICK is ~1e-12 here (a0 w⁰ with Δt = 1e6 s) and the corrections
// ~1e-5, so the two sums differ by rounding only: measured 8.0e-17 (inlet and
// outlet) and 7.1e-17 (periodic) of the largest correction, asked ≤ 1e-12. An
// upwind-upwind cell taken across the inlet or a wall, or the wrong one over the
// wrap, is off by 0.08–0.29.
TEST(GasSolverQuick, DeferredCorrectionMatchesACellOrderReference) {
  const Grid g{7, 1, 6, 0.07, 0.01, 0.06};
  // the field and the fluxes the assembly sees (w before the step's solve), by index
  auto w_at = [](int i, int k) { return std::sin(1.3 * i + 0.7 * k) + 0.2 * i; };
  auto flux_x = [](std::size_t f) { return 1e-4 * std::cos(2.1 * static_cast<double>(f)); };
  auto flux_z = [](std::size_t f) { return 1e-4 * std::sin(1.7 * static_cast<double>(f) + 0.3); };
  for (const bool periodic : {false, true}) {
    Boundaries bc = Boundaries::periodic_channel();
    if (!periodic) {
      bc.faces[0][0].type = BcType::Inlet;
      bc.faces[0][0].velocity = {0.5, 0.0, 0.0};
      bc.faces[0][1].type = BcType::Outlet;
    }
    auto rhs = [&](bool quick) {
      GasParams prm;
      prm.rho = 1.0;
      prm.gravity = {0, 0, 0};
      prm.alpha_u = prm.alpha_p = 1.0;
      prm.max_iterations = 1;
      prm.extrapolate_start = false;
      prm.quick = quick;
      GasSolver s(g, bc, prm);
      GasState& st = s.state();
      for (int k = 0; k < g.nz; ++k)
        for (int i = 0; i < g.nx; ++i) st.w[g.index(i, 0, k)] = w_at(i, k);
      for (std::size_t f = 0; f < st.flux[0].size(); ++f) st.flux[0][f] = flux_x(f);
      for (std::size_t f = 0; f < st.flux[2].size(); ++f) st.flux[2][f] = flux_z(f);
      if (periodic)  // the wrap face is stored at both ends of each x-line
        for (int k = 0; k < g.nz; ++k)
          st.flux[0][static_cast<std::size_t>(k) * (g.nx + 1)] =
              st.flux[0][static_cast<std::size_t>(k) * (g.nx + 1) + g.nx];
      const std::vector<double> eps(g.cells(), 1.0);
      s.step(1e6, eps, {});
      return s.momentum_matrix().b;  // w is the last component assembled
    };
    const std::vector<double> with_quick = rhs(true), without = rhs(false);
    std::vector<double> w(g.cells());
    for (int k = 0; k < g.nz; ++k)
      for (int i = 0; i < g.nx; ++i) w[g.index(i, 0, k)] = w_at(i, k);
    std::vector<double> ref(g.cells(), 0.0);
    auto face = [&](std::size_t lo, std::size_t hi, double F, long uu_of_lo, long uu_of_hi) {
      const std::size_t U = F >= 0 ? lo : hi, D = F >= 0 ? hi : lo;
      const long uu = F >= 0 ? uu_of_lo : uu_of_hi;
      const double phif =
          uu >= 0 ? 0.75 * w[U] + 0.375 * w[D] - 0.125 * w[static_cast<std::size_t>(uu)] : 0.5 * (w[U] + w[D]);
      const double C = F * (phif - w[U]);
      ref[lo] -= C;
      ref[hi] += C;
    };
    const int nx = g.nx, nz = g.nz;
    auto cell = [&](int i, int k) { return static_cast<long>(g.index(i, 0, k)); };
    auto x_cell = [&](int i, int k) -> long {  // -1: none (no wrap)
      if (i >= 0 && i < nx) return cell(i, k);
      return periodic ? cell((i + nx) % nx, k) : -1;
    };
    for (int k = 0; k < nz; ++k)
      for (int i = 0; i < (periodic ? nx : nx - 1); ++i) {  // the face between i and i + 1 (mod nx)
        const double Fx = flux_x(static_cast<std::size_t>(k) * (nx + 1) + static_cast<std::size_t>(i) + 1);
        face(static_cast<std::size_t>(cell(i, k)), static_cast<std::size_t>(x_cell(i + 1, k)), Fx, x_cell(i - 1, k),
             x_cell(i + 2, k));
      }
    for (int k = 0; k + 1 < nz; ++k)
      for (int i = 0; i < nx; ++i) {  // the face between k and k + 1
        const double Fz = flux_z(g.index(i, 0, k + 1));
        face(static_cast<std::size_t>(cell(i, k)), static_cast<std::size_t>(cell(i, k + 1)), Fz,
             k >= 1 ? cell(i, k - 1) : -1, k + 2 < nz ? cell(i, k + 2) : -1);
      }
    double largest = 0, worst = 0;
    for (std::size_t c = 0; c < g.cells(); ++c) {
      largest = std::max(largest, std::abs(ref[c]));
      worst = std::max(worst, std::abs((with_quick[c] - without[c]) - ref[c]));
    }
    ASSERT_GT(largest, 1e-7) << "the corrections must dominate the rest of b";
    EXPECT_LE(worst, 1e-12 * largest) << (periodic ? "periodic" : "inlet/outlet") << ": measured "
                                      << sci(worst / largest);
  }
}
