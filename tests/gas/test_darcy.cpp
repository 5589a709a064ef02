// Porous block with a prescribed linear (Darcy) resistance, velocity inlet and
// pressure outlet. Symmetry planes on the y and z faces make the flow 1D.
//
// Analytical solution: steady, ε = 1 outside the block and ε_b inside, the
// resistance F_pf = β u (u interstitial, β given). Continuity fixes ε u = U
// (the superficial velocity), so u = U/ε_b in the block. The momentum balance
// inside the block, d(ρ ε u u)/dx = −κ dP/dx − β u, has d(ρ U u)/dx = 0 there,
// so κ dP/dx = −β U/ε_b; the momentum flux jumps at the block faces cancel
// between entry and exit (ε = 1 and u = U at both ends). Hence
//   −∇P:   ΔP = β U L_b / ε_b        (κ = 1, the paper's eq. 4)
//   −ε∇P:  ΔP = β U L_b / ε_b²       (κ = ε)
// between the inlet and the outlet. Tolerance 2e-3 relative. Measured: −8.5e-4
// (−∇P) and −4.2e-4 (−ε∇P). The error sits in the two cells at the ε jumps,
// whose cell velocities fall short of U/ε_b by 0.5 % and 1.8 % (the collocated
// cell velocity next to a resistance jump is only loosely tied to the face
// flux); the gradient inside the block is exact to 1e-4.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include <cmath>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;


namespace {

struct DarcyResult {
  double dp, dp_exact, grad_in_block, grad_exact, u_block;
  SimpleStats st;
};

DarcyResult darcy(PressureForm form) {
  const Grid g{60, 1, 3, 1.2, 0.013, 0.05};
  Boundaries b;
  b.faces[0][0].type = BcType::Inlet;
  const double U = 0.1, eb = 0.5, beta = 1000.0, x0 = 0.4, x1 = 0.8;
  b.faces[0][0].velocity = {U, 0.0, 0.0};
  b.faces[0][1].type = BcType::Outlet;
  b.faces[0][1].pressure = 0.0;
  for (int d = 1; d < 3; ++d) b.faces[d][0].type = b.faces[d][1].type = BcType::Symmetry;
  GasParams p;
  p.rho = 1.205;
  p.mu = 1.0e-5;
  p.gravity = {0, 0, 0};
  p.pressure_form = form;
  p.velocity_scale = U;
  p.tolerance = 1e-10;
  p.max_iterations = 3000;
  GasSolver s(g, b, p);
  std::vector<double> eps(g.cells(), 1.0), bet(g.cells(), 0.0);
  for (int k = 0; k < g.nz; ++k)
    for (int i = 0; i < g.nx; ++i)
      if (g.xc(i) > x0 && g.xc(i) < x1) {
        eps[g.index(i, 0, k)] = eb;
        bet[g.index(i, 0, k)] = beta;
      }
  s.state().eps = eps;
  DarcyResult r{};
  r.st = s.step(1e12, eps, ForceField{{}, {}, {}, bet});
  const auto& P = s.state().p;
  // inlet face pressure by the solver's own linear extrapolation
  const double p_in = P[g.index(0, 0, 1)] + 0.5 * (P[g.index(0, 0, 1)] - P[g.index(1, 0, 1)]);
  r.dp = p_in - b.faces[0][1].pressure;
  const double kap = form == PressureForm::GradP ? 1.0 : eb;
  r.dp_exact = beta * U * (x1 - x0) / (eb * kap);
  // cells 25 and 35 are well inside the block (x = 0.4 … 0.8 ↔ i = 20 … 39)
  r.grad_in_block = -(P[g.index(35, 0, 1)] - P[g.index(25, 0, 1)]) / (10 * g.dx());
  r.grad_exact = beta * U / (eb * kap);
  r.u_block = s.state().u[g.index(30, 0, 1)];
  return r;
}

}  // namespace

TEST(DarcyBlock, PressureDropGradP) {
  const auto r = darcy(PressureForm::GradP);
  ASSERT_TRUE(r.st.converged) << r.st.iterations;
  EXPECT_NEAR(r.dp / r.dp_exact, 1.0, 2e-3);
  EXPECT_NEAR(r.grad_in_block / r.grad_exact, 1.0, 1e-3);
  EXPECT_NEAR(r.u_block, 0.2, 1e-3 * 0.2);  // U/ε_b
  RecordProperty("dp_rel_error", sci(r.dp / r.dp_exact - 1.0));
}

TEST(DarcyBlock, PressureDropEpsGradP) {
  const auto r = darcy(PressureForm::EpsGradP);
  ASSERT_TRUE(r.st.converged) << r.st.iterations;
  EXPECT_NEAR(r.dp / r.dp_exact, 1.0, 2e-3);
  EXPECT_NEAR(r.grad_in_block / r.grad_exact, 1.0, 1e-3);
  RecordProperty("dp_rel_error", sci(r.dp / r.dp_exact - 1.0));
}
