// Porous-media SIMPLE on a collocated grid (SPEC §3). See README.md in this
// directory for the discretisation, the periodic method and measured results.
//
// Equations, per unit volume, ε the porosity, u the interstitial gas velocity:
//   ∂(ρ ε)/∂t + ∇·(ρ ε u) = 0
//   ∂(ρ ε u)/∂t + ∇·(ρ ε u u) = −κ ∇P − F_pf + ∇·(ε μ ∇u) + ρ ε g
// with κ = 1 (the paper's eq. 4, PressureForm::GradP) or κ = ε
// (PressureForm::EpsGradP). F_pf = F_explicit + β ⊙ u: an explicit field plus an
// optional implicit linear resistance β ≥ 0 (the usual semi-implicit drag split;
// the Darcy test uses it).
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "engine/gas/grid.hpp"
#include "engine/gas/sip.hpp"
#include "engine/gas/stencil_matrix.hpp"

namespace slugflow::gas {

enum class PressureForm {
  GradP,     // −∇P, the paper's eq. 4 (set I / III of SPEC §3)
  EpsGradP,  // −ε∇P (set II, "model A")
};

// When the SIMPLE loop recomputes the SIP factors of its momentum and
// pressure-correction matrices (see GasSolver::step).
enum class Factorization {
  PerIteration,  // every SIMPLE iteration, for its own matrices
  // The first iteration of each time step; the later ones precondition with
  // those factors while they fit (a solve whose residual grows tenfold, or
  // that needs more than 50 iterations, starts again with fresh ones, which
  // then serve in their place; GasParams::refactor_interval > 1 carries them
  // into later steps too). Meant
  // for small time steps, where the time term dominates the matrices and they
  // change little between iterations (the coupled slug run's default).
  PerStep,
};

struct GasParams {
  double rho = 1.205;   // gas density [kg/m³]
  double mu = 1.0e-5;   // dynamic viscosity [Pa s] (SPEC table value)
  std::array<double, 3> gravity{0.0, 0.0, -9.81};
  PressureForm pressure_form = PressureForm::GradP;
  // Periodic x only: gas mass flowrate [kg/s], held exactly through the x = 0
  // plane (as the paper holds it at its inlet); through another plane it
  // differs by the storage between them, ∂/∂t ∫ρε, which a moving slug makes
  // 30–45 % of it (a review's estimate from the base case's series).
  double mass_flow = 0.0;
  double alpha_u = 0.7;  // momentum under-relaxation, (0, 1]
  double alpha_p = 0.3;  // pressure under-relaxation, (0, 1]
  bool quick = true;     // QUICK by deferred correction; false = first-order upwind
  // Rhie–Chow face flux with the relaxation and time-step history terms
  // (Majumdar 1988; Choi 1999): steady results independent of α_u and dt.
  bool rhie_chow_history = true;
  int max_iterations = 500;      // SIMPLE iterations per time step
  // Start SIMPLE from the linear extrapolation of the last two time levels,
  // φ⁰ = φⁿ + (Δt/Δt_prev)(φⁿ − φⁿ⁻¹), instead of from φⁿ (u, v, w, p, G and the
  // face fluxes). The converged step does not depend on the start (up to the
  // tolerance); at small Δt the extrapolation is much closer, so SIMPLE needs
  // fewer iterations. The first step (and the first after reset_fluxes())
  // starts from φⁿ.
  bool extrapolate_start = true;
  double tolerance = 1e-8;       // on both normalised residuals (see SimpleStats)
  double velocity_scale = 1.0;   // [m/s], normalises the residuals
  SolveControl momentum_solve{1e-4, 0.0, 100};   // inner solves: SIMPLE iterates anyway
  SolveControl pressure_solve{1e-10, 0.0, 2000};
  SipOptions sip{};
  Factorization factorization = Factorization::PerIteration;
  // PerStep only: the factors of a step's first iteration (or those that
  // replaced them) also serve the next refactor_interval − 1 gas steps (1:
  // every step refactorises), guarded as within a step (a solve whose residual
  // grows tenfold, or that needs more than 50 iterations, starts again with
  // fresh ones).
  int refactor_interval = 1;

  void validate() const;  // throws std::invalid_argument naming key, value, range
};

// Cell fields, x-fastest, plus the face mass fluxes [kg/s] in +x, +y, +z.
// p is the modified pressure p* = P_periodic − ρ g·r (r the cell centre): the
// solver works with it so that gravity acts only through ρ(1 − ε)g (GradP) or
// not at all (EpsGradP). GasSolver::pressure() and full_pressure() return P.
struct GasState {
  std::vector<double> u, v, w, p, eps;
  std::vector<double> u_old, v_old, w_old, eps_old;
  std::array<std::vector<double>, 3> flux;  // flux[d] on the faces normal to d
  // Periodic x: P(x) = p(x) − G x with p periodic; G [Pa/m] is the mean
  // pressure drop per unit length, so the drop over one period is G·Lx.
  double mean_pressure_gradient = 0.0;

  void resize(const Grid& g);

  template <class Ar>
  void serialize(Ar& ar) {  // checkpoints (engine/checkpoint.hpp)
    for (auto* f : {&u, &v, &w, &p, &eps, &u_old, &v_old, &w_old, &eps_old}) ar(*f);
    ar(flux);
    ar(mean_pressure_gradient);
  }
};

struct SimpleStats {
  int iterations = 0;
  double mass_residual = 0.0;      // Σ|cell mass imbalance| / (ρ U_scale A_x), before the last correction
  double momentum_residual = 0.0;  // max |Δu| over the last iteration / U_scale
  bool converged = false;
  double pressure_drop = 0.0;      // periodic: G·Lx [Pa]
  double mass_flow = 0.0;          // through the x = 0 plane [kg/s]
  int momentum_linear_iterations = 0;
  int pressure_linear_iterations = 0;
  int factorizations = 0;    // SIP factorisations in the step
  int refactorizations = 0;  // of them, those that replaced kept factors that no longer fit (PerStep)
  SolveStats last_pressure_solve{};
};

// Volumetric particle–fluid force [N/m³]; any span may be empty (= zero).
struct ForceField {
  std::span<const double> x, y, z;
  std::span<const double> drag_coefficient;  // β [kg/(m³ s)], implicit part β u
};

class GasSolver {
 public:
  GasSolver(const Grid& g, const Boundaries& bc, const GasParams& prm);

  GasState& state() { return s_; }
  const GasState& state() const { return s_; }
  const Grid& grid() const { return g_; }
  const GasParams& params() const { return prm_; }

  // Face fluxes from the current cell velocities by linear interpolation
  // (call after writing an initial state by hand).
  void reset_fluxes();

  // One implicit-Euler step of length dt with porosity eps (new time level)
  // and force Fpf. No allocation.
  SimpleStats step(double dt, std::span<const double> eps, const ForceField& fpf);

  // Diagnostics for tests.
  // (ρε − ρε⁰)V/dt + Σ outward face fluxes for cell c, with the last dt.
  double continuity_imbalance(std::size_t c) const;
  // Σ of x-face fluxes through face plane i (0 … nx).
  double flow_through_x_plane(int i) const;
  // Full pressure P = p* + ρ g·r − G x at a cell centre; i may be shifted by
  // whole periods: P(i + m nx) = p*(i) + ρ g·r − G (x_i + m Lx).
  double full_pressure(int i, int j, int k) const;
  // P at a cell centre without the periodic mean drop: p* + ρ g·r.
  double pressure(std::size_t c) const;

  // Bytes the solver holds (capacities): the state, both matrices, the SIP
  // factors of the pressure correction and of each momentum component, and the
  // SIMPLE loop's per-cell and per-face arrays.
  [[nodiscard]] std::size_t memory_bytes() const;

  // The matrices of the last SIMPLE iteration (for the SIP-vs-Eigen test).
  const StencilMatrix& momentum_matrix() const { return mom_; }
  const StencilMatrix& pressure_matrix() const { return pc_; }

  // Checkpoints: the state and every array that outlives a step. cell_gradient
  // reads the previous step's interpolation weights wgt_ at a step's first
  // iteration; the other arrays are rewritten before use but are kept too, so
  // that a resumed run cannot depend on what a fresh solver holds; so are the
  // SIP factors, which GasParams::refactor_interval > 1 keeps across steps.
  template <class Ar>
  void serialize(Ar& ar) {
    ar(s_);
    ar(dt_);
    for (auto* a : {&dcoef_, &gradp_, &pcoef_, &wgt_, &ratio0_, &flux_n_, &start_}) ar(*a);
    for (auto* f : {&b0_, &b1_, &pp0_, &pp1_, &ug_}) ar(*f);
    for (auto* m : {&mom_, &pc_})
      for (auto* f : {&m->aP, &m->aW, &m->aE, &m->aS, &m->aN, &m->aB, &m->aT, &m->b}) ar(*f);
    ar(plin_);
    ar(last_pstats_);
    for (auto* f : {&hist_u_, &hist_v_, &hist_w_, &hist_p_}) ar(*f);
    ar(hist_flux_);
    ar(hist_g_);
    ar(have_history_);
    ar(dt_prev_);
    // the SIP factors and their age, which refactor_interval > 1 carries into later steps
    ar(steps_on_factors_);
    for (auto& sip : sip_mom_) ar(sip);
    ar(sip_p_);
    if constexpr (requires { ar.fail(std::string()); }) {  // reading: the sizes bound the sweeps
      // and every cell loop runs over g_.cells(): the state and the matrices must be this grid's (a
      // review found a 180 x 1 x 7 state accepted into 180 x 1 x 8, the factors' test comparing the
      // checkpoint's matrix with itself and nx ny alone)
      GasState shape;
      shape.resize(g_);
      bool cells_fit = s_.flux[0].size() == shape.flux[0].size() && s_.flux[1].size() == shape.flux[1].size() &&
                       s_.flux[2].size() == shape.flux[2].size();
      for (const auto* f : {&s_.u, &s_.v, &s_.w, &s_.p, &s_.eps, &s_.u_old, &s_.v_old, &s_.w_old, &s_.eps_old, &mom_.aP,
                            &pc_.aP, &mom_.b, &pc_.b})
        cells_fit = cells_fit && f->size() == g_.cells();
      if (!cells_fit) ar.fail("the gas solver's state does not fit its grid");
      bool fit = steps_on_factors_ >= 0 && sip_p_.fits(pc_);
      for (const auto& sip : sip_mom_) fit = fit && sip.fits(mom_);
      if (!fit) ar.fail("the gas solver's SIP factors do not fit its grid");
    }
    for (auto& sip : sip_mom_) sip.relink(mom_);  // (after a write: the matrices they had)
    sip_p_.relink(pc_);
  }

 private:
  [[nodiscard]] std::size_t face_index(int d, int i, int j, int k) const;
  // The face on side s (0 low, 1 high) along d of cell q = (i, j, k).
  [[nodiscard]] std::size_t side_face(int d, int s, const int q[3]) const;
  [[nodiscard]] double kappa(std::size_t c) const;
  [[nodiscard]] double outlet_pstar(int d, int s, const int q[3]) const;
  void cell_gradient(const std::vector<double>& p, bool correction, std::array<std::vector<double>, 3>& gp) const;
  void assemble_momentum(int m, double dt, const ForceField& fpf);
  void finish_momentum(int m, double storage, const ForceField& fpf);
  void deferred_quick(int m);
  // inline (and always inlined): defined and used in gas_solver.cpp only
  [[nodiscard]] inline double face_flux_offset(int d, std::size_t L, std::size_t H, std::size_t fi) const;
  void rhie_chow_fluxes();
  void assemble_pressure_correction(double dt);
  double solve_pressure_correction(bool refactorize);  // returns G'
  void correct(double Gp);
  double predict_flowrate(std::span<const double> vel, bool rhie_chow) const;
  int flowrate_predictor(bool& fresh);  // fresh: whether sip_mom_[0] holds u's current factors (updated)
  // factorize() counted; solve_guarded: sip.solve(b, x, ctl) with fresh factors,
  // else a guarded solve with the kept ones that, failing, restarts from
  // `restart` (null: 0) with fresh factors of A (and sets fresh).
  void factorize(SipSolver& sip, const StencilMatrix& A);
  SolveStats solve_guarded(SipSolver& sip, const StencilMatrix& A, std::span<const double> b, std::span<double> x,
                           const std::vector<double>* restart, const SolveControl& ctl, bool& fresh);
  int factorizations_ = 0, refactorizations_ = 0;  // of the current step

  // Every cell once for direction d: run(c0, c1, lo0) for each line's cells
  // c0 … c1 − 1 with both neighbours along d on the grid without a wrap
  // (c ± stride(d); their low faces lo0 …, contiguous: the runs of
  // face_runs.hpp stream them through restrict pointers and vectorise),
  // edge(c, i, j, k) at the ends of the lines along d (gas_solver.cpp). The
  // two paths are the same expressions, but GCC may contract them into FMAs
  // differently, so which cells are fast can move results by an ulp.
  template <class Run, class Edge>
  void along_runs(int d, Run&& run, Edge&& edge) const;

  Grid g_;
  // g_'s cell sizes, their reciprocals and the face areas, computed once (Grid derives
  // each from lx/nx… on every call: several divisions per face in the flux loop)
  std::array<double, 3> h_{}, inv_h_{}, area_{};
  Boundaries bc_;
  GasParams prm_;
  GasState s_;
  double dt_ = 1.0;
  std::array<int, 3> active_{};  // active directions
  int nactive_ = 0;

  StencilMatrix mom_, pc_;
  // steps since the SIP factors were last computed at a step's start (refactor_interval)
  int steps_on_factors_ = 0;
  std::array<SipSolver, 3> sip_mom_;  // one per momentum component (their factors may outlive an iteration)
  SipSolver sip_p_;
  std::array<std::vector<double>, 3> dcoef_;   // V κ / aP per momentum component
  std::array<std::vector<double>, 3> gradp_;   // cell pressure gradient
  std::array<std::vector<double>, 3> pcoef_;   // pressure-correction face coefficients (per face)
  std::array<std::vector<double>, 3> wgt_;     // ε Vκ/(a_P − a0): pressure interpolation weights
  std::array<std::vector<double>, 3> ratio0_;  // a0 / aR per momentum component (Rhie–Chow history)
  std::array<std::vector<double>, 3> flux_n_;  // face fluxes at the start of the step
  std::vector<double> b0_, b1_, pp0_, pp1_, ug_;
  // assemble_momentum's per-cell sums of the faces (rewritten every call, not
  // in checkpoints; finish_momentum leaves each cell's a_P − a0 in sum_b_ for
  // its fallback) and the zero force or β of a scene without them
  std::vector<double> sum_aP_, sum_b_, zeros_;
  std::vector<double> quick_c_;               // deferred_quick's corrections along one line (scratch)
  std::array<std::vector<double>, 3> start_;  // velocities at the start of a SIMPLE iteration
  int plin_ = 0;
  SolveStats last_pstats_{};
  // The previous time level φⁿ⁻¹ for extrapolate_start.
  void extrapolate_start_guess(double dt);
  std::vector<double> hist_u_, hist_v_, hist_w_, hist_p_;
  std::array<std::vector<double>, 3> hist_flux_;
  double hist_g_ = 0.0, dt_prev_ = 0.0;
  bool have_history_ = false;
};

}  // namespace slugflow::gas
