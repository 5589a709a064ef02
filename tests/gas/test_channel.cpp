// The paper's periodic channel (SPEC §1, §3): plane Poiseuille flow at a
// prescribed flowrate, its order of accuracy, the periodic condition of eq. 8
// with a non-uniform porosity, and mass conservation in every cell.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;


namespace {

constexpr double kRho = 1.205, kMu = 1.0e-5;  // SPEC §1 table (air as printed)
constexpr double kLa = 1.8, kLth = 0.013, kH = 0.05;

Grid paper_grid(int nx = 180, int nz = 7, double lx = kLa) { return Grid{nx, 1, nz, lx, kLth, kH}; }

struct PoiseuilleResult {
  double G_err;   // G_h / G_exact − 1
  double u_err;   // max |u_h − u_exact| / u_max,exact
  double dp;      // pressure drop over the period [Pa]
  double G_discrete_err;  // G_h / G_discrete − 1 (closed form below)
  double hydro_err;       // max |ΔP_top−bottom − ρ g Δz| [Pa]
  SimpleStats st;
};

// Steady plane Poiseuille flow between walls at z = 0 and z = H at superficial
// velocity Us and uniform porosity eps. Exact: u(z) = 6 U z (H − z)/H², U = Us/eps
// the interstitial mean; the momentum balance 0 = κ G + ε μ u'' gives
// G = 12 μ ε U/(κ H²): 12 μ Us/H² for −∇P, 12 μ Us/(ε H²) for −ε∇P.
PoiseuilleResult poiseuille(int nx, int nz, double Us, double eps, PressureForm form, bool gravity,
                            Factorization factorization = Factorization::PerIteration) {
  const Grid g = paper_grid(nx, nz);
  GasParams prm;
  prm.rho = kRho;
  prm.mu = kMu;
  prm.gravity = gravity ? std::array<double, 3>{0, 0, -9.81} : std::array<double, 3>{0, 0, 0};
  prm.pressure_form = form;
  prm.mass_flow = kRho * Us * kLth * kH;
  prm.velocity_scale = Us;
  prm.tolerance = 1e-10;
  prm.max_iterations = 3000;
  prm.factorization = factorization;
  GasSolver s(g, Boundaries::periodic_channel(), prm);
  std::vector<double> e(g.cells(), eps);
  s.state().eps = e;
  PoiseuilleResult r{};
  r.st = s.step(1e12, e, {});  // dt ≫ H²/ν: the steady problem
  const double U = Us / eps;
  const double kap = form == PressureForm::GradP ? 1.0 : eps;
  const double G = 12.0 * kMu * eps * U / (kap * kH * kH);
  // Discrete solution (derived in README.md): interior central differences are
  // exact for a parabola and the half-cell wall gradient shifts it by a h²/4,
  // so with the flowrate held G_h = G H²/(H² + 2h²).
  const double h = kH / nz;
  const double Gd = G * kH * kH / (kH * kH + 2 * h * h);
  r.G_err = s.state().mean_pressure_gradient / G - 1.0;
  r.G_discrete_err = s.state().mean_pressure_gradient / Gd - 1.0;
  r.dp = r.st.pressure_drop;
  // hydrostatic: P(top) − P(bottom) = −ρ g (z_top − z_bottom) in every column
  r.hydro_err = 0;
  for (int i = 0; i < nx; ++i) {
    const double dP = s.pressure(g.index(i, 0, nz - 1)) - s.pressure(g.index(i, 0, 0));
    const double ex = kRho * prm.gravity[2] * (g.zc(nz - 1) - g.zc(0));
    r.hydro_err = std::max(r.hydro_err, std::abs(dP - ex));
  }
  double emax = 0;
  for (int k = 0; k < nz; ++k)
    for (int i = 0; i < nx; ++i) {
      const double z = g.zc(k);
      emax = std::max(emax, std::abs(s.state().u[g.index(i, 0, k)] - 6 * U * z * (kH - z) / (kH * kH)));
    }
  r.u_err = emax / (1.5 * U);
  return r;
}

}  // namespace

// Paper's grid 180×1×7. Us = 0.05 m/s (Re_H = 300): the paper's 2.09 m/s is
// Re_H = 1.26e4, beyond the stability of laminar plane Poiseuille flow
// (Re_c = 5772 on half-height and centreline speed), so it is no steady target.
// Tolerances: the discrete solution is known in closed form (G_h = G H²/(H²+2h²),
// i.e. −3.92 % at nz = 7); we require it to 1e-6 (SIMPLE converged to 1e-10), and
// the error against the analytical solution within 1.1 × its leading term 2(h/H)².
TEST(Poiseuille, PaperGridProfileAndPressureDrop) {
  const auto r = poiseuille(180, 7, 0.05, 1.0, PressureForm::GradP, true);
  ASSERT_TRUE(r.st.converged) << r.st.iterations << " " << r.st.mass_residual << " " << r.st.momentum_residual;
  const double lead = 2.0 / 49.0;
  EXPECT_NEAR(r.G_discrete_err, 0.0, 1e-6);
  EXPECT_LT(std::abs(r.G_err), 1.1 * lead);
  const double dp_exact = 12 * kMu * 0.05 / (kH * kH) * kLa;  // 4.32e-3 Pa
  EXPECT_NEAR(r.dp / dp_exact, 1.0, 1.1 * lead);
  // profile: the discrete error is (h/H)²/(1 + 2(h/H)²) of u_max (1.96 % at nz = 7)
  EXPECT_LT(r.u_err, 1.1 / 49.0);
  // gravity: hydrostatic to round-off (0.53 Pa top to bottom), no spurious flow
  EXPECT_LT(r.hydro_err, 1e-9);
  // the flowrate is held exactly (to round-off)
  EXPECT_NEAR(r.st.mass_flow / (kRho * 0.05 * kLth * kH), 1.0, 1e-12);
  RecordProperty("G_rel_error", sci(r.G_err));
  RecordProperty("u_rel_error", sci(r.u_err));
}

// Factorization::PerStep on a problem it is not meant for: one huge step from
// rest, whose matrices change completely over its SIMPLE iterations, so the
// first iteration's SIP factors soon stop fitting. The guarded solves must
// notice (residual growth or the 50-iteration cap) and refactorise (measured:
// 10 factorisations, 7 of them replacing kept ones, against 726 with fresh
// factors every iteration), and the step must reach the same discrete
// solution to the same 1e-6 as above.
TEST(Poiseuille, FactorsKeptPastTheirFitAreReplaced) {
  const auto r = poiseuille(180, 7, 0.05, 1.0, PressureForm::GradP, true, Factorization::PerStep);
  ASSERT_TRUE(r.st.converged) << r.st.iterations << " " << r.st.mass_residual << " " << r.st.momentum_residual;
  EXPECT_NEAR(r.G_discrete_err, 0.0, 1e-6);
  EXPECT_LT(r.u_err, 1.1 / 49.0);
  EXPECT_LT(r.hydro_err, 1e-9);
  const auto ref = poiseuille(180, 7, 0.05, 1.0, PressureForm::GradP, true);
  EXPECT_GT(r.st.refactorizations, 0);
  EXPECT_LT(r.st.factorizations, ref.st.factorizations);
  EXPECT_EQ(ref.st.refactorizations, 0);
  std::printf(
      "per step: %d SIMPLE iterations, %d + %d SIP iterations, %d factorisations (%d replacing kept ones); "
      "per iteration: %d, %d + %d, %d\n",
      r.st.iterations, r.st.momentum_linear_iterations, r.st.pressure_linear_iterations, r.st.factorizations,
      r.st.refactorizations, ref.st.iterations, ref.st.momentum_linear_iterations, ref.st.pressure_linear_iterations,
      ref.st.factorizations);
}

// Uniform ε = 0.6 with both pressure formulations: G differs by the factor ε.
TEST(Poiseuille, PorousUniformBothPressureForms) {
  for (PressureForm f : {PressureForm::GradP, PressureForm::EpsGradP}) {
    const auto r = poiseuille(16, 14, 0.05, 0.6, f, false);
    ASSERT_TRUE(r.st.converged);
    EXPECT_NEAR(r.G_discrete_err, 0.0, 1e-6) << (f == PressureForm::GradP ? "GradP" : "EpsGradP");
  }
}

// Observed order of accuracy under refinement nz = 8, 16, 32 (nx = 8, the flow
// is uniform in x). Expected 2 (central differences, half-cell wall gradient);
// we accept p ∈ [1.9, 2.1] for both the pressure drop and the max velocity error.
TEST(Poiseuille, SecondOrderUnderRefinement) {
  std::vector<PoiseuilleResult> r;
  for (int nz : {8, 16, 32}) {
    r.push_back(poiseuille(8, nz, 0.05, 1.0, PressureForm::GradP, false));
    ASSERT_TRUE(r.back().st.converged) << nz;
  }
  for (std::size_t i = 1; i < r.size(); ++i) {
    const double pG = std::log2(std::abs(r[i - 1].G_err) / std::abs(r[i].G_err));
    const double pu = std::log2(r[i - 1].u_err / r[i].u_err);
    EXPECT_GT(pG, 1.9);
    EXPECT_LT(pG, 2.1);
    EXPECT_GT(pu, 1.9);
    EXPECT_LT(pu, 2.1);
    RecordProperty("order_G_" + std::to_string(i), sci(pG));
    RecordProperty("order_u_" + std::to_string(i), sci(pu));
  }
}

namespace {

// A slug-like porosity: a settled layer (ε = 0.5 in the two lowest cells) and a
// slug filling the section (ε = 0.45) over 0.4 m, centred at x_s; ε = 1 elsewhere.
// The particles resist the gas linearly, β = 2000 (1 − ε)/ε kg/(m³ s).
void slug_field(const Grid& g, double x_s, double period, std::vector<double>& eps, std::vector<double>& beta) {
  for (int k = 0; k < g.nz; ++k)
    for (int i = 0; i < g.nx; ++i) {
      const double x = std::fmod(g.xc(i), period);
      double e = (k < 2) ? 0.5 : 1.0;
      double dxs = std::abs(x - x_s);
      dxs = std::min(dxs, period - dxs);
      if (dxs < 0.2) e = 0.45;
      eps[g.index(i, 0, k)] = e;
      beta[g.index(i, 0, k)] = 2000.0 * (1.0 - e) / e;
    }
}

GasParams slug_params() {
  GasParams prm;
  prm.rho = kRho;
  prm.mu = kMu;
  prm.mass_flow = kRho * 2.09 * kLth * kH;  // SPEC base case, 1.64e-3 kg/s
  prm.velocity_scale = 2.09;
  prm.tolerance = 1e-10;
  prm.max_iterations = 400;
  return prm;
}

}  // namespace

// Eq. 8: P(x) − P(x + La) = P(x + La) − P(x + 2La). Solve one period (180 cells)
// and, independently, two periods (360 cells, the ε field repeated) for the same
// transient (5 implicit steps of 1 ms from rest). The two-period solution must
// repeat itself after La, so that its drop over the first and the second period
// agree in every cell, and equal the one-period G·La. Tolerance 1e-6 of the drop
// (SIMPLE converged to 1e-10 in normalised residuals). The pressure inside the
// period must be non-linear (the slug carries most of the drop).
TEST(PeriodicChannel, Eq8HoldsWithNonUniformPorosity) {
  const Grid g1 = paper_grid(180, 7, kLa), g2 = paper_grid(360, 7, 2 * kLa);
  GasSolver s1(g1, Boundaries::periodic_channel(), slug_params());
  GasSolver s2(g2, Boundaries::periodic_channel(), slug_params());
  std::vector<double> e1(g1.cells()), b1(g1.cells()), e2(g2.cells()), b2(g2.cells());
  slug_field(g1, 1.0, kLa, e1, b1);
  slug_field(g2, 1.0, kLa, e2, b2);
  s1.state().eps = e1;
  s2.state().eps = e2;
  for (int n = 0; n < 5; ++n) {
    const auto st1 = s1.step(1e-3, e1, ForceField{{}, {}, {}, b1});
    const auto st2 = s2.step(1e-3, e2, ForceField{{}, {}, {}, b2});
    ASSERT_TRUE(st1.converged && st2.converged) << n;
  }
  const double dp1 = s1.state().mean_pressure_gradient * kLa;
  const double G2 = s2.state().mean_pressure_gradient;
  ASSERT_GT(dp1, 0.0);
  EXPECT_NEAR(G2 * kLa, dp1, 1e-6 * dp1);
  double worst = 0, dev = 0;
  for (int k = 0; k < 7; ++k)
    for (int i = 0; i < 180; ++i) {
      const double D1 = s2.full_pressure(i, 0, k) - s2.full_pressure(i + 180, 0, k);
      const double D2 = s2.full_pressure(i + 180, 0, k) - s2.full_pressure(i + 360, 0, k);
      worst = std::max({worst, std::abs(D1 - D2), std::abs(D1 - dp1)});
      // deviation of P from the linear drop
      dev = std::max(dev, std::abs(s1.state().p[g1.index(i, 0, k)] - s1.state().p[g1.index(0, 0, k)]));
      EXPECT_NEAR(s2.state().u[g2.index(i, 0, k)], s1.state().u[g1.index(i, 0, k)], 1e-6 * 2.09);
      EXPECT_NEAR(s2.state().u[g2.index(i + 180, 0, k)], s1.state().u[g1.index(i, 0, k)], 1e-6 * 2.09);
    }
  EXPECT_LT(worst, 1e-6 * dp1);
  EXPECT_GT(dev, 0.1 * dp1);  // non-linear: the periodic part is not small
  RecordProperty("dp_period_Pa", sci(dp1));
  RecordProperty("eq8_worst_rel", sci(worst / dp1));
  RecordProperty("nonlinear_dev_rel", sci(dev / dp1));
}

// finish_momentum forms 1/(a_P − a0) and 1/a_P from one division of their
// product, and takes the two plain divisions where the product leaves
// [1e-290, 1e290]. A nearly inviscid gas (μ = 1e-300 Pa s: allowed, μ > 0) in
// the periodic channel with symmetry planes and a steady step (dt = 1e12 s)
// leaves a_P − a0 the face diffusion alone, ~1e-302, and the product
// underflows in every cell: there the one-division form gives infinite
// weights and NaN pressures. Exact: plug flow, u = U in every cell, w = 0 and
// no pressure drop (nothing resists the flow). Tolerances: 1e-12 of U, and
// 1e-10 ρU² for the drop (measured 3.6e-12 ρU²: the flowrate predictor divides
// by the response to a unit gradient, ~V/a0, huge at this dt).
TEST(PeriodicChannel, NearlyInviscidPlugFlowTakesThePlainDivisions) {
  const Grid g = paper_grid(20, 6);
  Boundaries b = Boundaries::periodic_channel();
  for (int side = 0; side < 2; ++side) b.faces[2][side].type = BcType::Symmetry;
  GasParams prm;
  prm.rho = kRho;
  prm.mu = 1e-300;
  prm.gravity = {0, 0, 0};
  const double U = 0.5;
  prm.mass_flow = kRho * U * kLth * kH;
  prm.velocity_scale = U;
  prm.tolerance = 1e-10;
  prm.max_iterations = 200;
  GasSolver s(g, b, prm);
  const std::vector<double> e(g.cells(), 1.0);
  const SimpleStats st = s.step(1e12, e, {});
  ASSERT_TRUE(st.converged) << st.iterations << " iterations, mass residual " << st.mass_residual;
  for (std::size_t c = 0; c < g.cells(); ++c) {
    ASSERT_NEAR(s.state().u[c], U, 1e-12 * U) << "cell " << c;
    ASSERT_NEAR(s.state().w[c], 0.0, 1e-12 * U) << "cell " << c;
  }
  EXPECT_NEAR(st.pressure_drop, 0.0, 1e-10 * kRho * U * U);
}

// Mass conservation: (ρε − ρε⁰)V/dt + Σ F_out = 0 in every cell after each step,
// with a porosity field that moves (the slug advances one cell per step) so the
// storage term is active. Tolerance 1e-12 of the throughflow ṁ (round-off: the
// pressure correction is solved to 1e-10 of an imbalance that SIMPLE has already
// reduced to ~1e-10). The flowrate through x = 0 equals ṁ to 1e-12.
TEST(PeriodicChannel, MassConservedInEveryCell) {
  const Grid g = paper_grid();
  const GasParams prm = slug_params();
  GasSolver s(g, Boundaries::periodic_channel(), prm);
  std::vector<double> e(g.cells()), b(g.cells());
  slug_field(g, 1.0, kLa, e, b);
  s.state().eps = e;
  double worst_all = 0;
  for (int n = 0; n < 6; ++n) {
    slug_field(g, 1.0 + 0.01 * n, kLa, e, b);
    const auto st = s.step(1e-3, e, ForceField{{}, {}, {}, b});
    ASSERT_TRUE(st.converged) << n;
    double worst = 0;
    for (std::size_t c = 0; c < g.cells(); ++c) worst = std::max(worst, std::abs(s.continuity_imbalance(c)));
    EXPECT_LT(worst, 1e-12 * prm.mass_flow) << "step " << n;
    worst_all = std::max(worst_all, worst / prm.mass_flow);
    EXPECT_NEAR(s.flow_through_x_plane(0), prm.mass_flow, 1e-12 * prm.mass_flow);
    EXPECT_EQ(s.flow_through_x_plane(0), s.flow_through_x_plane(g.nx));  // the wrap face is one face
  }
  RecordProperty("max_cell_imbalance_over_mdot", sci(worst_all));
}

// A non-finite particle–fluid force is refused naming the field and cell
// (review finding: it ran SIMPLE to max_iterations and stopped with "did not
// converge, residual nan", blaming the gas for a particle's state).
TEST(PeriodicChannel, NonFiniteForceIsRefusedNamingTheCell) {
  const Grid g = paper_grid();
  GasSolver s(g, Boundaries::periodic_channel(), slug_params());
  std::vector<double> e(g.cells()), b(g.cells()), fx(g.cells(), 0.0);
  slug_field(g, 1.0, kLa, e, b);
  s.state().eps = e;
  fx[37] = std::nan("");
  try {
    (void)s.step(1e-3, e, ForceField{fx, {}, {}, b});
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("gas.fpf.x[37] = nan is outside finite", 0), 0u) << e.what();
  }
  b[5] = std::numeric_limits<double>::infinity();
  fx[37] = 0.0;
  EXPECT_THROW((void)s.step(1e-3, e, ForceField{fx, {}, {}, b}), std::invalid_argument);
}

// A state that goes non-finite is never reported converged, and ends the
// step at once with a NaN momentum residual for the caller to name (review
// finding: the velocity change was a std::max reduction, which drops NaN, so
// a state gone NaN in the pressure correction after a predictor that met the
// tolerance could pass; a NaN from the start ran SIMPLE to max_iterations).
// Here one cell's pressure is NaN when the step begins.
TEST(PeriodicChannel, ANonFiniteStateEndsTheStepUnconverged) {
  const Grid g = paper_grid();
  GasSolver s(g, Boundaries::periodic_channel(), slug_params());
  std::vector<double> e(g.cells()), b(g.cells());
  slug_field(g, 1.0, kLa, e, b);
  s.state().eps = e;
  ASSERT_TRUE(s.step(1e-3, e, ForceField{{}, {}, {}, b}).converged);
  s.state().p[37] = std::nan("");
  const SimpleStats st = s.step(1e-3, e, ForceField{{}, {}, {}, b});
  EXPECT_FALSE(st.converged);
  EXPECT_TRUE(std::isnan(st.momentum_residual));
  EXPECT_EQ(st.iterations, 1) << "a non-finite state ends the step at once";
}

// A copy of a solver steps as the original does, also on factors kept across
// steps (review finding: the copy's SIP solvers pointed at the source's
// matrices, so its residuals came from the other object's last assembly). The
// same slug field every step, so that the kept factors keep fitting.
TEST(PeriodicChannel, ACopiedSolverStepsAsTheOriginal) {
  const Grid g = paper_grid();
  GasParams prm = slug_params();
  prm.factorization = Factorization::PerStep;
  prm.refactor_interval = 8;
  GasSolver a(g, Boundaries::periodic_channel(), prm);
  std::vector<double> e(g.cells()), b(g.cells());
  slug_field(g, 1.0, kLa, e, b);
  a.state().eps = e;
  for (int n = 0; n < 3; ++n) {
    ASSERT_TRUE(a.step(1e-3, e, ForceField{{}, {}, {}, b}).converged);
  }
  GasSolver copy = a;
  const SimpleStats sc = copy.step(1e-3, e, ForceField{{}, {}, {}, b});
  const SimpleStats sa = a.step(1e-3, e, ForceField{{}, {}, {}, b});
  EXPECT_EQ(sa.factorizations, 0) << "the step must run on kept factors";
  EXPECT_EQ(sc.iterations, sa.iterations);
  EXPECT_EQ(copy.state().u, a.state().u);
  EXPECT_EQ(copy.state().p, a.state().p);
}

TEST(GasParams, ErrorsNameKeyValueRange) {
  GasParams p;
  p.alpha_u = 1.5;
  try {
    p.validate();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "gas.alpha_u = 1.5 is outside (0, 1]");
  }
  Boundaries b = Boundaries::periodic_channel();
  b.faces[1][0].type = BcType::Wall;
  EXPECT_THROW(b.validate(paper_grid()), std::invalid_argument);
}
