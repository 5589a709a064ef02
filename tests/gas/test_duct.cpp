// The 3D path (ny > 1, 7-point SIP, v solved): fully developed laminar flow in
// a periodic square duct with no-slip walls on all four sides, at prescribed
// flowrate.
//
// Analytical (F. M. White, "Viscous Fluid Flow", rectangular duct, −b ≤ y ≤ b,
// −c ≤ z ≤ c, here b = c): with G = −dP/dx,
//   Q = (4 b c³ G / (3 μ)) [1 − (192 c / (π⁵ b)) Σ_{n odd} tanh(nπb/(2c)) / n⁵].
// Tolerances: second-order scheme, so the pressure-drop error must fall by
// 2^p with p ∈ [1.8, 2.2] from 8×8 to 16×16 cells, and be below 2 % at 16×16.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include <cmath>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;


namespace {

double duct_G(double Q, double b, double c, double mu) {
  double s = 0;
  for (int n = 1; n < 200; n += 2) s += std::tanh(n * M_PI * b / (2 * c)) / std::pow(n, 5);
  const double bracket = 1.0 - 192.0 * c / (std::pow(M_PI, 5) * b) * s;
  return Q * 3.0 * mu / (4.0 * b * c * c * c * bracket);
}

struct DuctResult {
  double G_err;
  double v_max;
  SimpleStats st;
};

DuctResult duct(int n) {
  const double side = 0.02, rho = 1.205, mu = 1e-5, U = 0.05;  // Re = 120
  const Grid g{4, n, n, 0.04, side, side};
  Boundaries b;
  b.faces[0][0].type = b.faces[0][1].type = BcType::Periodic;
  for (int d = 1; d < 3; ++d) b.faces[d][0].type = b.faces[d][1].type = BcType::Wall;
  GasParams p;
  p.rho = rho;
  p.mu = mu;
  p.mass_flow = rho * U * side * side;
  p.velocity_scale = U;
  p.tolerance = 1e-10;
  p.max_iterations = 3000;
  GasSolver s(g, b, p);
  std::vector<double> e(g.cells(), 1.0);
  DuctResult r{};
  r.st = s.step(1e12, e, {});
  const double G = duct_G(U * side * side, side / 2, side / 2, mu);
  r.G_err = s.state().mean_pressure_gradient / G - 1.0;
  for (double v : s.state().v) r.v_max = std::max(r.v_max, std::abs(v));
  for (double w : s.state().w) r.v_max = std::max(r.v_max, std::abs(w));
  return r;
}

}  // namespace

TEST(SquareDuct3D, PressureDropSecondOrder) {
  const auto r8 = duct(8);
  const auto r16 = duct(16);
  ASSERT_TRUE(r8.st.converged && r16.st.converged) << r8.st.iterations << " " << r16.st.iterations;
  const double p = std::log2(std::abs(r8.G_err) / std::abs(r16.G_err));
  EXPECT_GT(p, 1.8);
  EXPECT_LT(p, 2.2);
  EXPECT_LT(std::abs(r16.G_err), 0.02);
  // the secondary velocities of laminar duct flow are zero
  EXPECT_LT(r16.v_max, 1e-9 * 0.05);
  RecordProperty("G_err_8", sci(r8.G_err));
  RecordProperty("G_err_16", sci(r16.G_err));
  RecordProperty("order", sci(p));
}

// The non-periodic 3D path: a velocity inlet, a pressure outlet, no-slip walls
// on y and z, and a porous block across part of the section that sends the gas
// around it along y and z. Two properties that need no analytical solution:
// (1) continuity in every cell after a converged steady solve, checked with
// continuity_imbalance (which reads the face fluxes through face_index, not
// through the solver's loops): the pressure correction holds it to its solve
// tolerance (rel_tol 1e-10 of an initial imbalance ~ρUA): measured 3.0e-16
// ρ U A_x, asked ≤ 1e-12 ρ U A_x. (2) Mirror symmetry: block and boundaries are
// symmetric under j → ny − 1 − j, so u, w and p are even and v is odd, up to
// the solver tolerances (SIP's sweep order is not symmetric; SIMPLE stops at
// 1e-9 U): measured 2.8e-14 U and 3.0e-14 of the pressure range, asked ≤ 1e-9
// of each. A face index or a neighbour taken on the wrong side along y or z
// breaks either; the block drives |v| up to 0.28 U.
TEST(DuctInletOutlet3D, BlockedFlowConservesMassInEveryCellAndKeepsItsMirrorSymmetry) {
  const Grid g{16, 6, 6, 0.08, 0.02, 0.02};
  const double U = 0.05, rho = 1.205;
  Boundaries b;
  b.faces[0][0].type = BcType::Inlet;
  b.faces[0][0].velocity = {U, 0.0, 0.0};
  b.faces[0][1].type = BcType::Outlet;
  b.faces[0][1].pressure = 0.0;
  for (int d = 1; d < 3; ++d) b.faces[d][0].type = b.faces[d][1].type = BcType::Wall;
  GasParams p;
  p.rho = rho;
  p.mu = 1.0e-5;
  p.gravity = {0, 0, 0};
  p.velocity_scale = U;
  p.tolerance = 1e-9;
  p.max_iterations = 5000;
  GasSolver s(g, b, p);
  std::vector<double> eps(g.cells(), 1.0), beta(g.cells(), 0.0);
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 6; i < 10; ++i)
        if (j < 2 || j >= 4) {
          eps[g.index(i, j, k)] = 0.5;
          beta[g.index(i, j, k)] = 1.0e4;
        }
  s.state().eps = eps;
  const SimpleStats st = s.step(1e12, eps, ForceField{{}, {}, {}, beta});
  ASSERT_TRUE(st.converged) << st.iterations << " SIMPLE iterations, mass " << st.mass_residual;
  const double flux_scale = rho * U * g.area(0);
  double worst_imbalance = 0;
  for (std::size_t c = 0; c < g.cells(); ++c)
    worst_imbalance = std::max(worst_imbalance, std::abs(s.continuity_imbalance(c)));
  EXPECT_LE(worst_imbalance, 1e-12 * flux_scale) << "measured " << sci(worst_imbalance / flux_scale) << " rho U A";
  const GasState& gs = s.state();
  double p_min = gs.p[0], p_max = gs.p[0], v_max = 0, asym_uvw = 0, asym_p = 0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const std::size_t c = g.index(i, j, k), m = g.index(i, g.ny - 1 - j, k);
        p_min = std::min(p_min, gs.p[c]);
        p_max = std::max(p_max, gs.p[c]);
        v_max = std::max(v_max, std::abs(gs.v[c]));
        asym_uvw =
            std::max({asym_uvw, std::abs(gs.u[c] - gs.u[m]), std::abs(gs.v[c] + gs.v[m]), std::abs(gs.w[c] - gs.w[m])});
        asym_p = std::max(asym_p, std::abs(gs.p[c] - gs.p[m]));
      }
  ASSERT_GT(v_max, 0.05 * U) << "the block must drive a flow along y for the symmetry to test anything";
  EXPECT_LE(asym_uvw, 1e-9 * U) << "measured " << sci(asym_uvw / U) << " U";
  EXPECT_LE(asym_p, 1e-9 * (p_max - p_min)) << "measured " << sci(asym_p / (p_max - p_min)) << " of the range";
}

// Steady results of an inlet/outlet case do not depend on the momentum
// under-relaxation (review finding: the outlet face's flux lacked the
// Rhie–Chow history terms the interior faces have, so the last cell's
// pressure scaled with α). A 2D channel (one y cell) with a porous block,
// solved to 1e-10 at α_u = 0.5 and 0.8: the pressures agree to 1e-6 of the
// drop across the block.
TEST(DuctInletOutlet3D, SteadyPressureDoesNotDependOnTheUnderRelaxation) {
  auto solve = [](double alpha) {
    const Grid g{24, 1, 6, 0.12, 0.02, 0.03};
    const double U = 0.05;
    Boundaries b;
    b.faces[0][0].type = BcType::Inlet;
    b.faces[0][0].velocity = {U, 0.0, 0.0};
    b.faces[0][1].type = BcType::Outlet;
    b.faces[0][1].pressure = 0.0;
    b.faces[1][0].type = b.faces[1][1].type = BcType::Symmetry;
    b.faces[2][0].type = b.faces[2][1].type = BcType::Wall;
    GasParams p;
    p.rho = 1.205;
    p.mu = 1.0e-5;
    p.gravity = {0, 0, 0};
    p.velocity_scale = U;
    p.tolerance = 1e-10;
    p.max_iterations = 20000;
    p.alpha_u = alpha;
    GasSolver s(g, b, p);
    std::vector<double> eps(g.cells(), 1.0), beta(g.cells(), 0.0);
    for (int k = 0; k < 4; ++k)
      for (int i = 10; i < 14; ++i) {
        eps[g.index(i, 0, k)] = 0.5;
        beta[g.index(i, 0, k)] = 1.0e4;
      }
    s.state().eps = eps;
    const SimpleStats st = s.step(1e12, eps, ForceField{{}, {}, {}, beta});
    EXPECT_TRUE(st.converged) << alpha << ": " << st.iterations << " SIMPLE iterations";
    return s.state().p;
  };
  const std::vector<double> a = solve(0.5), b = solve(0.8);
  double drop = 0, worst = 0;
  for (std::size_t c = 0; c < a.size(); ++c) {
    drop = std::max(drop, std::abs(a[c]));
    worst = std::max(worst, std::abs(a[c] - b[c]));
  }
  ASSERT_GT(drop, 0.0);
  EXPECT_LE(worst, 1e-6 * drop) << "measured " << sci(worst / drop) << " of the largest pressure";
  std::printf("alpha_u 0.5 vs 0.8: max |dp| = %s of the largest pressure\n", sci(worst / drop).c_str());
}
