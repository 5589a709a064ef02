// Lid-driven cavity at Re = 100 against the centreline tables of
// U. Ghia, K. N. Ghia, C. T. Shin, "High-Re solutions for incompressible flow
// using the Navier–Stokes equations and a multigrid method", J. Comput. Phys.
// 48 (1982) 387–411: Table I (u along the vertical centreline x = 0.5) and
// Table II (v along the horizontal centreline y = 0.5), Re = 100 columns,
// typed in below. Their vertical axis y is our z (the cavity is an x–z plane,
// ny = 1 with symmetry planes), their v is our w.
//
// Tolerance: the max deviation over all tabulated points, interpolated
// linearly from our cell centres, must stay below 0.01 U_lid. Measured
// (α_u = 0.8, α_p = 0.2, QUICK): u 0.0034 / v 0.0084 on 32×32, u 0.0038 /
// v 0.0087 on 64×64. The largest v deviation sits in the down-flow near the
// right wall (x ≈ 0.86) and does not shrink under refinement, so it is not
// dominated by our grid error; we attribute it to the accuracy of the reference
// table itself (a 129×129 multigrid solution) — an assumption, not verified here.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include <algorithm>
#include <cmath>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;


namespace {

// Ghia et al. (1982), Table I, Re = 100 (walls y = 0, 1 omitted: trivially met).
constexpr double kGhiaY[] = {0.9766, 0.9688, 0.9609, 0.9531, 0.8516, 0.7344, 0.6172, 0.5000,
                             0.4531, 0.2813, 0.1719, 0.1016, 0.0703, 0.0625, 0.0547};
constexpr double kGhiaU[] = {0.84123,  0.78871,  0.73722,  0.68717,  0.23151,  0.00332,  -0.13641, -0.20581,
                             -0.21090, -0.15662, -0.10150, -0.06434, -0.04775, -0.04192, -0.03717};
// Ghia et al. (1982), Table II, Re = 100.
constexpr double kGhiaX[] = {0.9688, 0.9609, 0.9531, 0.9453, 0.9063, 0.8594, 0.8047, 0.5000,
                             0.2344, 0.2266, 0.1563, 0.0938, 0.0781, 0.0703, 0.0625};
constexpr double kGhiaV[] = {-0.05906, -0.07391, -0.08864, -0.10313, -0.16914, -0.22445, -0.24533, 0.05454,
                             0.17527,  0.17507,  0.16077,  0.12317,  0.10890,  0.10091,  0.09233};

// Linear interpolation of a centreline profile given at cell centres
// (s_k = (k + ½)/n), with the wall value at s = 0 and s = 1.
double interp(const std::vector<double>& prof, double wall0, double wall1, double s) {
  const int n = static_cast<int>(prof.size());
  const double f = s * n - 0.5;
  if (f <= 0) return wall0 + (prof[0] - wall0) * (s * n / 0.5);
  if (f >= n - 1) return prof[n - 1] + (wall1 - prof[n - 1]) * ((s - (n - 0.5) / n) * n / 0.5);
  const int k = static_cast<int>(std::floor(f));
  const double w = f - k;
  return prof[k] * (1 - w) + prof[k + 1] * w;
}

struct CavityErrors {
  double u, v;
  SimpleStats st;
};

CavityErrors cavity(int n) {
  const Grid g{n, 1, n, 1.0, 1.0, 1.0};
  Boundaries b;
  b.faces[0][0].type = b.faces[0][1].type = BcType::Wall;
  b.faces[1][0].type = b.faces[1][1].type = BcType::Symmetry;
  b.faces[2][0].type = b.faces[2][1].type = BcType::Wall;
  b.faces[2][1].velocity = {1.0, 0.0, 0.0};  // the lid
  GasParams p;
  p.rho = 1.0;
  p.mu = 0.01;  // Re = ρ U L / μ = 100
  p.gravity = {0, 0, 0};
  p.alpha_u = 0.8;
  p.alpha_p = 0.2;
  p.tolerance = 1e-7;
  p.max_iterations = 5000;
  p.pressure_solve.rel_tol = 1e-6;  // steady problem: inner solves need not be tight
  GasSolver s(g, b, p);
  std::vector<double> e(g.cells(), 1.0);
  CavityErrors r{};
  r.st = s.step(1e12, e, {});
  // n even: the centrelines are face lines; average the two adjacent cells.
  std::vector<double> u(n), w(n);
  for (int k = 0; k < n; ++k) u[k] = 0.5 * (s.state().u[g.index(n / 2 - 1, 0, k)] + s.state().u[g.index(n / 2, 0, k)]);
  for (int i = 0; i < n; ++i) w[i] = 0.5 * (s.state().w[g.index(i, 0, n / 2 - 1)] + s.state().w[g.index(i, 0, n / 2)]);
  for (int q = 0; q < 15; ++q) {
    r.u = std::max(r.u, std::abs(interp(u, 0.0, 1.0, kGhiaY[q]) - kGhiaU[q]));
    r.v = std::max(r.v, std::abs(interp(w, 0.0, 0.0, kGhiaX[q]) - kGhiaV[q]));
  }
  return r;
}

}  // namespace

TEST(LidDrivenCavity, Re100MatchesGhia32) {
  const auto r = cavity(32);
  ASSERT_TRUE(r.st.converged) << r.st.iterations;
  EXPECT_LT(r.u, 0.01);
  EXPECT_LT(r.v, 0.01);
  RecordProperty("max_dev_u", sci(r.u));
  RecordProperty("max_dev_v", sci(r.v));
}

#ifdef SLUGFLOW_GAS_LONG
// 64×64: the same comparison one refinement further (15–30 s; label "long").
TEST(LidDrivenCavity, Re100MatchesGhia64) {
  const auto r = cavity(64);
  ASSERT_TRUE(r.st.converged) << r.st.iterations;
  EXPECT_LT(r.u, 0.01);
  EXPECT_LT(r.v, 0.01);
  RecordProperty("max_dev_u", sci(r.u));
  RecordProperty("max_dev_v", sci(r.v));
}
#endif
