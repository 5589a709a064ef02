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
