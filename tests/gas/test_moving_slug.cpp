// The gas solver as the CFD-DEM coupling drives it (engine/coupling/coupled.cpp):
// the paper's 180×1×7 periodic channel, dt = 2.5e-6 s, α_u = α_p = 1, the
// flowrate of U_s = 2.09 m/s held exactly, a porosity that changes every step
// while Σ ε V stays constant, and an explicit particle–fluid force lagged by one
// step (the coupling spreads the particles' drag, computed from the previous gas
// velocity). Here the porosity is a porous slug translating along the channel
// over a settled layer; the force is a linear drag β(ε)(u − v_s).
//
// Regression: before the flowrate predictor targeted the Rhie–Chow flux through
// x = 0 (the flux the pressure correction holds at ṁ), the predictor and the
// correction moved G back and forth by the same amount every SIMPLE iteration and
// left a mass residual that never decreased and grew with the step count; the
// coupled slug run stopped at step 15 (tolerance 1e-6, residual 1.05e-6). The
// slug's rear end sits in cell 0, so the x = 0 faces carry a Rhie–Chow pressure
// bracket and history terms; before the fix both tests below failed at step 0
// (200 iterations, mass residual stuck at 3.4e-5 explicit / 5.5e-4 implicit,
// momentum residual 4e-15). A slug away from the wrap did not show it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "gas_test_util.hpp"

using namespace slugflow::gas;

namespace {

constexpr double kRho = 1.205, kMu = 1.0e-5;  // SPEC §1 table
constexpr double kLa = 1.8, kLth = 0.013, kH = 0.05;
constexpr double kUs = 2.09;     // superficial gas velocity [m/s]
constexpr double kDt = 2.5e-6;   // the paper's time step [s]
constexpr double kEpsLayer = 0.5, kEpsSlug = 0.45, kSlugLength = 0.8;

// Overlap length of the cell [a, a + h) with the periodic interval
// [c − L/2, c + L/2] (period P).
double periodic_overlap(double a, double h, double c, double L, double P) {
  double lo = std::fmod(c - 0.5 * L, P);
  if (lo < 0) lo += P;
  double s = 0.0;
  for (int m = -1; m <= 1; ++m) {  // the interval and its images
    const double l = lo + m * P, r = l + L;
    s += std::max(0.0, std::min(a + h, r) - std::max(a, l));
  }
  return s;
}

// Settled layer (ε = 0.5 in the two lowest cell rows) and, above it, a slug of
// ε = 0.45 and length 0.8 m centred at x_s. Cells cut by the slug ends get the
// volume-weighted porosity, so Σ ε V does not depend on x_s (to round-off): the
// slug moves smoothly and ε changes a little in the end cells at every step.
void slug_porosity(const Grid& g, double x_s, std::vector<double>& eps) {
  const double h = g.dx();
  for (int k = 0; k < g.nz; ++k)
    for (int i = 0; i < g.nx; ++i) {
      double e = kEpsLayer;
      if (k >= 2) {
        const double frac = periodic_overlap(i * h, h, x_s, kSlugLength, g.lx) / h;
        e = 1.0 - (1.0 - kEpsSlug) * frac;
      }
      eps[g.index(i, 0, k)] = e;
    }
}

// β = 2000 (1 − ε)/ε kg/(m³ s): Darcy-like, ~9 kPa over the slug at 2.09 m/s.
double beta(double e) { return 2000.0 * (1.0 - e) / e; }

struct RunResult {
  int steps = 0;
  int max_iterations = 0;
  double mean_iterations = 0;
  double mean_linear_iterations = 0;  // momentum + pressure SIP iterations per step
  double mean_factorizations = 0;     // SIP factorisations per step
  double worst_cell_imbalance = 0;  // / ṁ
  double worst_flow_error = 0;      // |flow through any x-plane − ṁ(+storage)| / ṁ
  double worst_mass_residual = 0;
  double pressure_drop = 0;
  std::vector<double> u, w;  // the gas after the last step
};

// Drive the solver for n steps; the slug moves at v_s. implicit: the drag as
// the solver's implicit β u (ForceField::drag_coefficient) plus the explicit
// −β v_s; otherwise all explicit, β (u^n − v_s) from the previous step's
// velocity, as the coupling does.
RunResult drive(int n, double v_s, bool implicit, double X_S0, bool extrapolate_start = true,
                Factorization factorization = Factorization::PerIteration, int refactor_interval = 1) {
  const Grid g{180, 1, 7, kLa, kLth, kH};
  GasParams prm;
  prm.rho = kRho;
  prm.mu = kMu;
  prm.mass_flow = kRho * kUs * kLth * kH;
  prm.velocity_scale = kUs;
  prm.alpha_u = prm.alpha_p = 1.0;
  prm.tolerance = 1e-6;  // the coupling's default gas.tolerance
  prm.max_iterations = 200;
  prm.extrapolate_start = extrapolate_start;
  prm.factorization = factorization;
  prm.refactor_interval = refactor_interval;
  GasSolver s(g, Boundaries::periodic_channel(), prm);
  const std::size_t nc = g.cells();
  std::vector<double> eps(nc), fx(nc, 0.0), b(nc, 0.0);
  double x_s = X_S0;
  slug_porosity(g, x_s, eps);
  // The coupling's start: ε⁰ = ε, u = U_s/ε, fluxes interpolated.
  GasState& st = s.state();
  for (std::size_t c = 0; c < nc; ++c) {
    st.eps[c] = st.eps_old[c] = eps[c];
    st.u[c] = st.u_old[c] = kUs / eps[c];
  }
  s.reset_fluxes();
  double vol0 = 0;
  for (double e : eps) vol0 += e;
  RunResult r;
  long total_it = 0, total_linear = 0, total_factorizations = 0;
  for (int step = 0; step < n; ++step) {
    x_s += v_s * kDt;
    slug_porosity(g, x_s, eps);
    double vol = 0;
    for (double e : eps) vol += e;
    EXPECT_NEAR(vol, vol0, 1e-12 * vol0) << "test set-up: Σ ε V must be conserved";
    for (std::size_t c = 0; c < nc; ++c) {
      const double bt = beta(eps[c]);
      if (implicit) {
        b[c] = bt;
        fx[c] = -bt * v_s;
      } else {
        fx[c] = bt * (st.u[c] - v_s);
      }
    }
    const ForceField F = implicit ? ForceField{fx, {}, {}, b} : ForceField{fx, {}, {}, {}};
    const SimpleStats ss = s.step(kDt, eps, F);
    EXPECT_TRUE(ss.converged) << "step " << step << ": " << ss.iterations << " iterations, mass residual "
                              << ss.mass_residual << ", momentum residual " << ss.momentum_residual;
    if (!ss.converged) return r;
    r.steps = step + 1;
    total_it += ss.iterations;
    total_linear += ss.momentum_linear_iterations + ss.pressure_linear_iterations;
    total_factorizations += ss.factorizations;
    r.max_iterations = std::max(r.max_iterations, ss.iterations);
    r.worst_mass_residual = std::max(r.worst_mass_residual, ss.mass_residual);
    r.pressure_drop = ss.pressure_drop;
    for (std::size_t c = 0; c < nc; ++c)
      r.worst_cell_imbalance = std::max(r.worst_cell_imbalance, std::abs(s.continuity_imbalance(c)) / prm.mass_flow);
    // The flow through x = 0 is ṁ; through plane i it differs by the storage
    // Σ_{cells left of i} ρ (ε − ε⁰) V/dt (the slug ends fill and empty).
    double storage = 0;
    for (int i = 0; i <= g.nx; ++i) {
      const double q = s.flow_through_x_plane(i);
      r.worst_flow_error = std::max(r.worst_flow_error, std::abs(q + storage - prm.mass_flow) / prm.mass_flow);
      if (i < g.nx)
        for (int k = 0; k < g.nz; ++k) {
          const std::size_t c = g.index(i, 0, k);
          storage += kRho * (st.eps[c] - st.eps_old[c]) * g.volume() / kDt;
        }
    }
  }
  r.mean_iterations = static_cast<double>(total_it) / std::max(r.steps, 1);
  r.mean_linear_iterations = static_cast<double>(total_linear) / std::max(r.steps, 1);
  r.mean_factorizations = static_cast<double>(total_factorizations) / std::max(r.steps, 1);
  r.u = st.u;
  r.w = st.w;
  return r;
}

// Two 400-step runs that must reach the same steps up to the SIMPLE tolerance
// (1e-6 of U_s per step): velocities to 1e-5 U_s, pressure drops to 1e-6
// relative. Returns the largest velocity difference.
double expect_same_steps(const RunResult& a, const RunResult& b) {
  EXPECT_EQ(a.steps, 400);
  EXPECT_EQ(b.steps, 400);
  double du = 0;
  for (std::size_t c = 0; c < std::min(a.u.size(), b.u.size()); ++c)
    du = std::max({du, std::abs(a.u[c] - b.u[c]), std::abs(a.w[c] - b.w[c])});
  EXPECT_LT(du, 1e-5 * kUs);
  EXPECT_NEAR(a.pressure_drop, b.pressure_drop, 1e-6 * std::abs(b.pressure_drop));
  return du;
}

}  // namespace

// 400 steps (1 ms) with the slug moving at 1 m/s (ε of the end cells changes by
// 2.5e-4 × 0.55 per step), centred at 0.405 m: rear end in cell 0, at the wrap.
// Drag explicit and lagged as in the coupling. Every step must converge to 1e-6
// in at most 10 SIMPLE iterations (measured with the default extrapolated
// start: mean 2.98, max 5; implicit drag 2.02, max 5; from the previous step:
// 3.98 and 3.01); per-cell continuity after the step to 1e-10 ṁ (measured 4e-17; the
// correction is solved to 1e-10 of an imbalance SIMPLE has reduced below 1e-6);
// the flow through x = 0 equals ṁ to 1e-12, through every other plane ṁ minus
// the storage upstream of it to 1e-10.
TEST(MovingSlug, PaperTimeStepConvergesEveryStepExplicitDrag) {
  const RunResult r = drive(400, 1.0, false, 0.405);
  ASSERT_EQ(r.steps, 400);
  EXPECT_LE(r.max_iterations, 10);
  EXPECT_LT(r.worst_cell_imbalance, 1e-10);
  EXPECT_LT(r.worst_flow_error, 1e-10);
  EXPECT_GT(r.pressure_drop, 0.0);
  RecordProperty("mean_simple_iterations", sci(r.mean_iterations));
  RecordProperty("max_simple_iterations", r.max_iterations);
  RecordProperty("worst_cell_imbalance_over_mdot", sci(r.worst_cell_imbalance));
  RecordProperty("worst_plane_flow_error", sci(r.worst_flow_error));
  RecordProperty("pressure_drop_Pa", sci(r.pressure_drop));
  std::printf("explicit drag: %d steps, SIMPLE iterations mean %.2f max %d, worst mass residual %.3g, "
              "cell imbalance %.3g mdot, plane flow error %.3g, drop %.1f Pa\n",
              r.steps, r.mean_iterations, r.max_iterations, r.worst_mass_residual, r.worst_cell_imbalance,
              r.worst_flow_error, r.pressure_drop);
}

// The same with the drag implicit (β u in the matrix, −β v_s explicit).
TEST(MovingSlug, PaperTimeStepConvergesEveryStepImplicitDrag) {
  const RunResult r = drive(400, 1.0, true, 0.405);
  ASSERT_EQ(r.steps, 400);
  EXPECT_LE(r.max_iterations, 10);
  EXPECT_LT(r.worst_cell_imbalance, 1e-10);
  EXPECT_LT(r.worst_flow_error, 1e-10);
  EXPECT_GT(r.pressure_drop, 0.0);
  RecordProperty("mean_simple_iterations", sci(r.mean_iterations));
  RecordProperty("max_simple_iterations", r.max_iterations);
  std::printf("implicit drag: %d steps, SIMPLE iterations mean %.2f max %d, worst mass residual %.3g, "
              "cell imbalance %.3g mdot, plane flow error %.3g, drop %.1f Pa\n",
              r.steps, r.mean_iterations, r.max_iterations, r.worst_mass_residual, r.worst_cell_imbalance,
              r.worst_flow_error, r.pressure_drop);
}

// gas.extrapolate_start (the default) starts SIMPLE from the linear
// extrapolation of the last two steps instead of the last step. The converged
// steps must not depend on the start beyond the SIMPLE tolerance (1e-6 of U_s
// per step): after the same 400 steps the two runs' velocities agree to 1e-5
// U_s and their pressure drops to 1e-6 relative (measured: 3.8e-8 U_s and
// 2e-10), while the extrapolated start takes fewer iterations (measured:
// mean 2.98 against 3.98).
TEST(MovingSlug, ExtrapolatedStartConvergesToTheSameStepsInFewerIterations) {
  const RunResult on = drive(400, 1.0, false, 0.405, true);
  const RunResult off = drive(400, 1.0, false, 0.405, false);
  const double du = expect_same_steps(on, off);
  EXPECT_LT(on.mean_iterations, off.mean_iterations - 0.5);
  std::printf("extrapolated start: mean SIMPLE iterations %.2f (previous-step start %.2f), max |du| %.3g U_s, "
              "pressure drop %.6f vs %.6f Pa\n",
              on.mean_iterations, off.mean_iterations, du / kUs, on.pressure_drop, off.pressure_drop);
}

// gas.refactor_interval = N keeps one step's SIP factors for the next N − 1
// steps too. The slug moves ε of its end cells by ~1.4e-4 per step, so after
// 32 steps the preconditioner is that much older than the matrices; the steps
// must still converge to the same solutions as with fresh factors every step
// (the same bounds as above; measured: 1.6e-8 U_s, pressure drops equal to 9
// digits), with at most 10 % more SIP iterations (measured: 183.7 against
// 181.1; SIMPLE 2.985 against 2.975), and factorising at 13 of the 400 steps
// (measured: 0.098 factorisations per step against 3).
TEST(MovingSlug, FactorsKeptAcrossStepsGiveTheSameSteps) {
  const RunResult kept = drive(400, 1.0, false, 0.405, true, Factorization::PerStep, 32);
  const RunResult every_step = drive(400, 1.0, false, 0.405, true, Factorization::PerStep, 1);
  const double du = expect_same_steps(kept, every_step);
  EXPECT_LE(kept.mean_iterations, 1.05 * every_step.mean_iterations);
  EXPECT_LE(kept.mean_linear_iterations, 1.10 * every_step.mean_linear_iterations);
  EXPECT_DOUBLE_EQ(every_step.mean_factorizations, 3.0);
  EXPECT_LE(kept.mean_factorizations,
            3.0 * 13.0 / 400.0 + 0.05);  // 13 of 400 steps factorise; a few replacements allowed
  std::printf(
      "factors kept 32 steps: max |du| %.3g U_s, pressure drop %.10g vs %.10g Pa, SIMPLE iterations %.3f vs "
      "%.3f, SIP iterations %.3f vs %.3f, factorisations %.3f vs %.3f per step\n",
      du / kUs, kept.pressure_drop, every_step.pressure_drop, kept.mean_iterations, every_step.mean_iterations,
      kept.mean_linear_iterations, every_step.mean_linear_iterations, kept.mean_factorizations,
      every_step.mean_factorizations);
}

// gas.factorization = "step" (the coupled scenes' default) keeps the SIP factors of a step's
// first SIMPLE iteration for its later iterations, which then precondition
// with factors of slightly older matrices (the residuals use the current
// ones). The steps must converge to the same solutions as with factors of
// every iteration ("iteration") up to the SIMPLE tolerance, with the same
// bounds as the start test above (measured: 1.0e-8 U_s; the pressure drops
// agree to 10 digits), and with at most 5 % more SIMPLE or SIP iterations
// (measured: 2.975 SIMPLE iterations per step in both, 181.09 against 181.06
// SIP iterations), while factorising three matrices per step (u, w, p′; no
// kept factors had to be replaced) instead of three per SIMPLE iteration.
TEST(MovingSlug, FactorsOfTheStepsFirstIterationGiveTheSameSteps) {
  const RunResult per_step = drive(400, 1.0, false, 0.405, true, Factorization::PerStep);
  const RunResult per_iteration = drive(400, 1.0, false, 0.405, true, Factorization::PerIteration);
  const double du = expect_same_steps(per_step, per_iteration);
  EXPECT_LE(per_step.mean_iterations, 1.05 * per_iteration.mean_iterations);
  EXPECT_LE(per_step.mean_linear_iterations, 1.05 * per_iteration.mean_linear_iterations);
  EXPECT_DOUBLE_EQ(per_iteration.mean_factorizations, 3.0 * per_iteration.mean_iterations);
  EXPECT_DOUBLE_EQ(per_step.mean_factorizations, 3.0);
  std::printf(
      "factors per step: max |du| %.3g U_s, pressure drop %.10g vs %.10g Pa, SIMPLE iterations %.3f vs "
      "%.3f, SIP iterations %.3f vs %.3f, factorisations %.3f vs %.3f per step\n",
      du / kUs, per_step.pressure_drop, per_iteration.pressure_drop, per_step.mean_iterations,
      per_iteration.mean_iterations, per_step.mean_linear_iterations, per_iteration.mean_linear_iterations,
      per_step.mean_factorizations, per_iteration.mean_factorizations);
}
