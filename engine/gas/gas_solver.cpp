#include "engine/gas/gas_solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include "engine/aligned.hpp"
#include "engine/gas/face_runs.hpp"

namespace slugflow::gas {

namespace {
// A solve with SIP factors kept from an earlier SIMPLE iteration gives up
// once its residual has grown tenfold or after 50 iterations: those factors no
// longer fit the matrix (a stationary iteration with a poor preconditioner
// diverges or crawls), and GasSolver::solve_guarded starts it again with fresh
// ones. (The slug run's solves take ~1.5 momentum and ~8 pressure iterations;
// a solve that needs more than 50 even with fresh factors always pays for a
// failed try first: Factorization::PerStep does not suit such matrices.)
SolveControl guarded(SolveControl c) {
  c.max_growth = 10.0;
  c.max_iterations = std::min(c.max_iterations, 50);
  return c;
}

[[noreturn]] void fail(const std::string& key, double value, const std::string& range) {
  std::ostringstream o;
  o << key << " = " << value << " is outside " << range;
  throw std::invalid_argument(o.str());
}
}  // namespace

void GasParams::validate() const {
  if (!(rho > 0) || !std::isfinite(rho)) fail("gas.rho", rho, "(0, inf) kg/m^3");
  if (!(mu > 0) || !std::isfinite(mu)) fail("gas.mu", mu, "(0, inf) Pa s");
  if (!(alpha_u > 0 && alpha_u <= 1)) fail("gas.alpha_u", alpha_u, "(0, 1]");
  if (!(alpha_p > 0 && alpha_p <= 1)) fail("gas.alpha_p", alpha_p, "(0, 1]");
  if (max_iterations < 1) fail("gas.max_iterations", max_iterations, "[1, inf)");
  if (!(tolerance > 0)) fail("gas.tolerance", tolerance, "(0, inf)");
  if (!(velocity_scale > 0)) fail("gas.velocity_scale", velocity_scale, "(0, inf) m/s");
  if (!(sip.alpha >= 0 && sip.alpha < 1)) fail("gas.sip.alpha", sip.alpha, "[0, 1)");
  if (!std::isfinite(mass_flow)) fail("gas.mass_flow", mass_flow, "(-inf, inf) kg/s");
  if (refactor_interval < 1) fail("gas.refactor_interval", refactor_interval, "[1, inf)");
}

void GasState::resize(const Grid& g) {
  const std::size_t n = g.cells();
  for (auto* f : {&u, &v, &w, &p, &u_old, &v_old, &w_old}) f->assign(n, 0.0);
  eps.assign(n, 1.0);
  eps_old.assign(n, 1.0);
  flux[0].assign(static_cast<std::size_t>(g.nx + 1) * g.ny * g.nz, 0.0);
  flux[1].assign(g.has_y() ? static_cast<std::size_t>(g.nx) * (g.ny + 1) * g.nz : 0u, 0.0);
  flux[2].assign(static_cast<std::size_t>(g.nx) * g.ny * (g.nz + 1), 0.0);
}

GasSolver::GasSolver(const Grid& g, const Boundaries& bc, const GasParams& prm)
    : g_(g), bc_(bc), prm_(prm), sip_mom_{SipSolver(prm.sip), SipSolver(prm.sip), SipSolver(prm.sip)}, sip_p_(prm.sip) {
  g_.validate();
  bc_.validate(g_);
  prm_.validate();
  h_ = g_.h();
  for (int d = 0; d < 3; ++d) {
    inv_h_[d] = 1.0 / h_[d];
    area_[d] = g_.area(d);
  }
  s_.resize(g_);
  nactive_ = 0;
  active_[nactive_++] = 0;
  if (g_.has_y()) active_[nactive_++] = 1;
  active_[nactive_++] = 2;
  const bool per = bc_.periodic_x();
  mom_.resize(g_, per);
  pc_.resize(g_, per);
  const std::size_t n = g_.cells();
  for (int d = 0; d < 3; ++d) {
    const bool act = (d != 1) || g_.has_y();
    dcoef_[d].assign(act ? n : 0, 0.0);
    ratio0_[d].assign(act ? n : 0, 0.0);
    wgt_[d].assign(act ? n : 0, 0.0);
    flux_n_[d].assign(s_.flux[d].size(), 0.0);
    gradp_[d].assign(act ? n : 0, 0.0);
    pcoef_[d].assign(s_.flux[d].size(), 0.0);
  }
  for (auto* f : {&b0_, &b1_, &pp0_, &pp1_, &ug_, &sum_aP_, &sum_b_, &zeros_}) f->assign(n, 0.0);
  quick_c_.assign(static_cast<std::size_t>(std::max({g.nx, g.ny, g.nz})), 0.0);
  for (int d = 0; d < 3; ++d) start_[d].assign(n, 0.0);
  for (auto* f : {&hist_u_, &hist_v_, &hist_w_, &hist_p_}) f->assign(n, 0.0);
  for (int d = 0; d < 3; ++d) hist_flux_[d].assign(s_.flux[d].size(), 0.0);
}

std::size_t GasSolver::side_face(int d, int s, const int q[3]) const {
  int f[3] = {q[0], q[1], q[2]};
  f[d] += s;
  return face_index(d, f[0], f[1], f[2]);
}

std::size_t GasSolver::face_index(int d, int i, int j, int k) const {
  const auto nx = static_cast<std::size_t>(g_.nx), ny = static_cast<std::size_t>(g_.ny);
  const auto I = static_cast<std::size_t>(i), J = static_cast<std::size_t>(j), K = static_cast<std::size_t>(k);
  if (d == 0) return I + (nx + 1) * (J + ny * K);
  if (d == 1) return I + nx * (J + (ny + 1) * K);
  return I + nx * (J + ny * K);
}

// Modified pressure at an outlet face: p* = p_out − ρ g·r_face.
double GasSolver::outlet_pstar(int d, int s, const int q[3]) const {
  const auto h = g_.h();
  const std::array<double, 3> len{g_.lx, g_.ly, g_.lz};
  double gr = 0.0;
  for (int e = 0; e < 3; ++e) {
    const double r = (e == d) ? (s ? len[e] : 0.0) : (q[e] + 0.5) * h[e];
    gr += prm_.gravity[e] * r;
  }
  return bc_.faces[d][s].pressure - prm_.rho * gr;
}

double GasSolver::pressure(std::size_t c) const {
  const int i = static_cast<int>(c % static_cast<std::size_t>(g_.nx));
  const int j = static_cast<int>((c / static_cast<std::size_t>(g_.nx)) % static_cast<std::size_t>(g_.ny));
  const int k = static_cast<int>(c / (static_cast<std::size_t>(g_.nx) * g_.ny));
  const auto& gv = prm_.gravity;
  return s_.p[c] + prm_.rho * (gv[0] * g_.xc(i) + gv[1] * g_.yc(j) + gv[2] * g_.zc(k));
}

double GasSolver::kappa(std::size_t c) const {
  return prm_.pressure_form == PressureForm::GradP ? 1.0 : s_.eps[c];
}

// Neighbour of cell (p) across its side s (0 = low, 1 = high) in direction d.
// interior = true for an ordinary or periodic neighbour.
namespace {
struct Side {
  bool interior;
  std::size_t nb;
};
inline Side side_of(const Grid& g, bool periodic_x, int d, int s, const int p[3], std::size_t c) {
  const auto n = g.n();
  const int q = p[d] + (s ? 1 : -1);
  const std::size_t st = g.stride(d);
  if (q >= 0 && q < n[d]) return {true, s ? c + st : c - st};
  if (d == 0 && periodic_x) return {true, s ? c - st * (n[0] - 1) : c + st * (n[0] - 1)};
  return {false, c};
}
}  // namespace

// The cells for direction d, each once: run(c0, c1, lo0) for each line's cells
// c0 … c1 − 1 with both neighbours along d on the grid without a wrap
// (c ± stride(d); lo0 … their low faces along d in flux[d]'s numbering,
// face_index, the high face of each lo + stride(d)), edge(c, i, j, k) for the
// first and last cell of every line along d (a boundary or periodic side). Per
// direction, so that a cell next to a wall in z is still a fast cell for x: on
// the paper's 180 × 1 × 7 grid the x pass has 14 edge cells and the z pass 360,
// where the cells with any boundary side were 370 in every pass. A pass that sums over the directions of a cell
// runs one direction after the other, in the order of active_, as a cell loop
// over the directions did.
template <class Run, class Edge>
void GasSolver::along_runs(int d, Run&& run, Edge&& edge) const {
  const std::size_t nx = static_cast<std::size_t>(g_.nx), ny = static_cast<std::size_t>(g_.ny);
  const std::size_t nz = static_cast<std::size_t>(g_.nz);
  auto id = [](std::size_t q) { return static_cast<int>(q); };
  for (std::size_t k = 0; k < nz; ++k)
    for (std::size_t j = 0; j < ny; ++j) {
      const std::size_t line = j + ny * k, base = line * nx;
      const bool edge_line = d == 1 ? (j == 0 || j + 1 == ny) : d == 2 ? (k == 0 || k + 1 == nz) : false;
      if (edge_line) {
        for (std::size_t i = 0; i < nx; ++i) edge(base + i, id(i), id(j), id(k));
      } else if (d == 0) {
        edge(base, 0, id(j), id(k));
        if (nx > 2) run(base + 1, base + nx - 1, base + 1 + line);
        if (nx > 1) edge(base + nx - 1, id(nx - 1), id(j), id(k));
      } else {
        run(base, base + nx, d == 1 ? base + nx * k : base);
      }
    }
}

void GasSolver::reset_fluxes() {
  have_history_ = false;  // a state written by hand: nothing to extrapolate from
  const double rho = prm_.rho;
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const double A = g_.area(d);
    const std::vector<double>& vel = d == 0 ? s_.u : d == 1 ? s_.v : s_.w;
    std::fill(s_.flux[d].begin(), s_.flux[d].end(), 0.0);
    for (int k = 0; k < g_.nz; ++k)
      for (int j = 0; j < g_.ny; ++j)
        for (int i = 0; i < g_.nx; ++i) {
          const int p[3] = {i, j, k};
          const std::size_t c = g_.index(i, j, k);
          for (int s = 0; s < 2; ++s) {
            const Side sd = side_of(g_, bc_.periodic_x(), d, s, p, c);
            const std::size_t fi = side_face(d, s, p);
            if (sd.interior) {
              // s == 0 only for the periodic wrap face, which is stored twice
              if (s == 1 || p[d] == 0) s_.flux[d][fi] = rho * 0.5 * (s_.eps[c] * vel[c] + s_.eps[sd.nb] * vel[sd.nb]) * A;
            } else {
              const FaceBc& b = bc_.faces[d][s];
              if (b.type == BcType::Inlet) s_.flux[d][fi] = rho * s_.eps[c] * b.velocity[d] * A;
              else if (b.type == BcType::Outlet) s_.flux[d][fi] = rho * s_.eps[c] * vel[c] * A;
            }
          }
        }
  }
}

// Cell-centre gradient (∂p/∂x_d)_P = (p_hi − p_lo)/h with face values
//   interior/periodic: p_f = (w_P p_P + w_N p_N)/(w_P + w_N), w = ε Vκ/(a_P − a0)
//                      of the momentum component normal to the face (a_P without
//                      relaxation and time term: the steady mobility)
//   outlet:            p_f = p_out (0 for the correction p')
//   wall/symm/inlet:   p_f = p_P + (p_P − p_opp)/2, linear extrapolation from
//                      the opposite neighbour (exact for a hydrostatic p, so
//                      gravity leaves no spurious velocity next to a wall).
// Why the weights: at a jump of the resistance (a porous block, a settled
// layer) the pressure has a kink at the face. The superficial velocity through
// the face is continuous, w_L (p_f − p_L) = w_H (p_H − p_f), which gives the
// weighted p_f above; the plain average would hand the unresisted cell half of
// the block's gradient and drive a large spurious velocity there. For uniform
// coefficients the weights are equal and p_f is the arithmetic mean. Before the
// first momentum solve (d = 0) the arithmetic mean is used.
void GasSolver::cell_gradient(const std::vector<double>& p, bool correction,
                              std::array<std::vector<double>, 3>& gp) const {
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const std::vector<double>& wg = wgt_[d];
    // the face value between c and an interior neighbour nb
    auto interior = [&](std::size_t c, std::size_t nb) {
      const double wc = wg[c], wn = wg[nb];
      if (wc + wn > 0.0) return (wc * p[c] + wn * p[nb]) / (wc + wn);
      return 0.5 * (p[c] + p[nb]);
    };
    const std::size_t st = g_.stride(d);
    auto run = [&](std::size_t c0, std::size_t c1, std::size_t) {
      runs::gradient_run(c1 - c0, st, inv_h_[d], p.data() + c0 - st, wg.data() + c0 - st, gp[d].data() + c0 - st);
    };
    auto edge = [&](std::size_t c, int i, int j, int k) {
      const int q[3] = {i, j, k};
      const Side lo = side_of(g_, bc_.periodic_x(), d, 0, q, c);
      const Side hi = side_of(g_, bc_.periodic_x(), d, 1, q, c);
      auto face_value = [&](const Side& sd, const Side& opp, int s) {
        if (sd.interior) return interior(c, sd.nb);
        const FaceBc& b = bc_.faces[d][s];
        if (b.type == BcType::Outlet) return correction ? 0.0 : outlet_pstar(d, s, q);
        return opp.interior ? p[c] + 0.5 * (p[c] - p[opp.nb]) : p[c];
      };
      gp[d][c] = (face_value(hi, lo, 1) - face_value(lo, hi, 0)) * inv_h_[d];
    };
    along_runs(d, run, edge);
  }
}

// Momentum for component m (0 = u, 1 = v, 2 = w). Implicit Euler, the
// non-conservative form obtained by subtracting φ_P × continuity:
//   ρ ε⁰_P V (φ_P − φ⁰_P)/dt + Σ_f F_f (φ_f − φ_P) − Σ_f D_f (φ_N − φ_P) = S_P
// Upwind φ_f gives a_N = D_f + max(−F_f, 0), a_P = Σ a_N + ρ ε⁰ V/dt (+ β V);
// QUICK enters as the deferred source −Σ_f F_f (φ_f^QUICK − φ_f^UD) built
// from the previous iterate (deferred_quick). D_f = μ ε_f A_f / h.
// Sources: −V κ_P ∂p/∂x_m (+ V κ_P G for m = x, periodic), ρ ε_P g_m V,
// −F_pf,m V. Under-relaxation (Patankar): a_P ← a_P/α, b += (1−α) a_P φ_prev.
//
// Two passes: the faces (a_N, and the sums a_P = a0 + Σ a_N and b of the time
// term and the boundaries, per cell) and then finish_momentum(), the sources
// and the derived coefficients of every cell in one straight loop. The second
// holds the step's only division per cell; as one loop over contiguous arrays
// it runs in SIMD lanes (in the cell loop with the faces it was scalar: the
// split took assemble_momentum from 16.5 to 10.6 % of bench_gas's gas step).
void GasSolver::assemble_momentum(int m, double dt, const ForceField& fpf) {
  StencilMatrix& M = mom_;
  const double V = g_.volume(), rho = prm_.rho, mu = prm_.mu;
  const std::vector<double>& phi0 = m == 0 ? s_.u_old : m == 1 ? s_.v_old : s_.w_old;
  const bool per = bc_.periodic_x();
  double* lo_arr[3] = {M.aW.data(), M.aS.data(), M.aB.data()};
  double* hi_arr[3] = {M.aE.data(), M.aN.data(), M.aT.data()};
  double* sum_aP = sum_aP_.data();
  double* sum_b = sum_b_.data();
  const double storage = rho * V / dt;  // a0 = ρ ε⁰ V/dt
  std::array<double, 3> face_diffusion{}, wall_diffusion{};  // μA/h (× ε_f), μA/(h/2) (× ε_P)
  for (int d = 0; d < 3; ++d) {
    face_diffusion[d] = mu * area_[d] / h_[d];
    wall_diffusion[d] = mu * area_[d] / (0.5 * h_[d]);
  }
  // An interior face: a_N = D_f + max(−F_out, 0).
  auto interior = [&](int d, int s, std::size_t c, std::size_t nb, std::size_t fi) {
    const double Fout = (s ? 1.0 : -1.0) * s_.flux[d][fi];
    const double D = face_diffusion[d] * 0.5 * (s_.eps[c] + s_.eps[nb]);
    const double anb = D + std::max(-Fout, 0.0);
    (s ? hi_arr[d] : lo_arr[d])[c] = anb;
    return anb;
  };
  // the time term, then each direction's faces in turn
  const std::size_t n = g_.cells();
  for (std::size_t c = 0; c < n; ++c) {
    const double a0 = storage * s_.eps_old[c];
    sum_aP[c] = a0;
    sum_b[c] = a0 * phi0[c];
  }
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const std::size_t st = g_.stride(d);
    auto run = [&](std::size_t c0, std::size_t c1, std::size_t lo0) {
      const double* eps = s_.eps.data() + c0;
      const double* flux = s_.flux[d].data() + lo0;
      runs::momentum_faces_run(c1 - c0, face_diffusion[d], eps, eps - st, eps + st, flux, flux + st, lo_arr[d] + c0,
                               hi_arr[d] + c0, sum_aP + c0);
    };
    auto edge = [&](std::size_t c, int i, int j, int k) {
      const int q[3] = {i, j, k};
      double aP = sum_aP[c], b = sum_b[c];
      for (int s = 0; s < 2; ++s) {
        const Side sd = side_of(g_, per, d, s, q, c);
        const std::size_t fi = side_face(d, s, q);
        if (sd.interior) {
          aP += interior(d, s, c, sd.nb, fi);
          continue;
        }
        const double Fout = (s ? 1.0 : -1.0) * s_.flux[d][fi];
        (s ? hi_arr[d] : lo_arr[d])[c] = 0.0;
        const FaceBc& bcf = bc_.faces[d][s];
        const double Db = wall_diffusion[d] * s_.eps[c];
        switch (bcf.type) {
          case BcType::Wall:  // no slip: φ_b = wall velocity (normal part 0)
            aP += Db;
            b += Db * (m == d ? 0.0 : bcf.velocity[m]);
            break;
          case BcType::Symmetry:  // normal component 0, tangential zero gradient
            if (m == d) aP += Db;
            break;
          case BcType::Inlet: {  // φ_b given, inflow F_out < 0
            const double ab = Db + std::max(-Fout, 0.0);
            aP += ab;
            b += ab * bcf.velocity[m];
            break;
          }
          case BcType::Outlet:  // zero gradient: no diffusion, F_out (φ_P − φ_P) = 0
          case BcType::Periodic:
            break;
        }
      }
      sum_aP[c] = aP;
      sum_b[c] = b;
    };
    along_runs(d, run, edge);
  }
  finish_momentum(m, storage, fpf);
}

// The cell's sources, relaxation and derived coefficients from its sums a_P
// (the time term a0 and the faces) and b, for every cell in one loop. What a
// scene leaves out adds an exact zero (a zero force or β array, G = 0 for
// m ≠ x), so the loop has no branch but the rare range test below and gives
// the sums the cell loop with its ifs gave.
void GasSolver::finish_momentum(int m, double storage, const ForceField& fpf) {
  StencilMatrix& M = mom_;
  const std::size_t n = g_.cells();
  const double V = g_.volume(), rho = prm_.rho;
  const double* __restrict phi = (m == 0 ? s_.u : m == 1 ? s_.v : s_.w).data();
  std::span<const double> force = m == 0 ? fpf.x : m == 1 ? fpf.y : fpf.z;
  const double* __restrict force_of = force.empty() ? zeros_.data() : force.data();
  const double* __restrict beta = fpf.drag_coefficient.empty() ? zeros_.data() : fpf.drag_coefficient.data();
  const double* __restrict eps = s_.eps.data();
  const double* __restrict eps_old = s_.eps_old.data();
  const double* __restrict gradp = gradp_[m].data();
  const double* __restrict sum_aP = sum_aP_.data();
  double* __restrict sum_b = sum_b_.data();  // read, then holds a_P − a0 for the fallback below
  double* __restrict aP_out = M.aP.data();
  double* __restrict b_out = M.b.data();
  double* __restrict wgt = wgt_[m].data();
  double* __restrict dcoef = dcoef_[m].data();
  double* __restrict ratio0 = ratio0_[m].data();
  const bool kappa_is_eps = prm_.pressure_form == PressureForm::EpsGradP;
  const double G = m == 0 && bc_.periodic_x() ? s_.mean_pressure_gradient : 0.0;
  const double inv_alpha = 1.0 / prm_.alpha_u, keep = 1.0 - prm_.alpha_u;
  const double gravity_source = prm_.pressure_form == PressureForm::GradP ? rho * prm_.gravity[m] * V : 0.0;
  int out_of_range = 0;
  // (ivdep: the arrays are distinct members; GCC does not vectorise on the
  // locals' __restrict alone, and the run-time alias checks it would need
  // instead are more than it allows)
#pragma GCC ivdep
  for (std::size_t c = 0; c < n; ++c) {
    const double a0 = storage * eps_old[c];
    double aP = sum_aP[c], b = sum_b[c];
    const double kap = kappa_is_eps ? eps[c] : 1.0;
    b -= V * kap * gradp[c];
    b += V * kap * G;
    // Gravity through the modified pressure p* = P − ρ g·r (see step()):
    //   −∇P + ρ ε g = −∇p* − ρ (1 − ε) g     (GradP)
    //   −ε∇P + ρ ε g = −ε∇p*                 (EpsGradP)
    // so particle-free gas carries no body force at all and a hydrostatic
    // P is represented exactly whatever the interpolation weights.
    b -= (1.0 - eps[c]) * gravity_source;
    b -= force_of[c] * V;
    aP += beta[c] * V;
    // Interpolation weight of the cell pressure gradient: ε Vκ over the
    // steady part of a_P (no time term, no relaxation), so that the
    // weighted face pressures, and with them a steady state, do not depend
    // on dt or α.
    const double steady = std::max(aP - a0, 1e-300);
    sum_b[c] = steady;
    aP *= inv_alpha;
    b += keep * aP * phi[c];
    // 1/(a_P − a0) and 1/a_P from one division: q = 1/((a_P − a0) a_P); the
    // cells where the product leaves the normal range get the plain pair below
    const double product = steady * aP;
    out_of_range |= static_cast<int>(
        !((product > 1e-290) & (product < 1e290)));  // (an int: GCC 12 does not vectorise a bool reduction)
    const double q = 1.0 / product;
    wgt[c] = eps[c] * V * kap * (aP * q);
    aP_out[c] = aP;
    b_out[c] = b;
    dcoef[c] = V * kap * (steady * q);
    ratio0[c] = a0 * (steady * q);
  }
  if (!out_of_range) return;
  for (std::size_t c = 0; c < n; ++c) {
    const double a0 = storage * eps_old[c];
    const double aP = aP_out[c];
    const double steady = sum_b[c];  // the first loop's value: the same range test, whatever the contraction
    const double product = steady * aP;
    if (product > 1e-290 && product < 1e290) continue;
    const double kap = kappa(c);
    const double inv_aP = 1.0 / aP, inv_steady = 1.0 / steady;
    wgt[c] = eps[c] * V * kap * inv_steady;
    dcoef[c] = V * kap * inv_aP;
    ratio0[c] = a0 * inv_aP;
  }
}

// QUICK (Leonard 1979) on a uniform grid, flux F ≥ 0 from U to D:
//   φ_f = 6/8 φ_U + 3/8 φ_D − 1/8 φ_UU
// Where φ_UU does not exist (next to a wall or an inlet) the face value falls
// back to central differencing, ½(φ_U + φ_D), still second order. Added as a
// deferred correction: C_f = F (φ_f^QUICK − φ_U), b_lo −= C_f, b_hi += C_f.
//
// Walked line by line along d: a line's faces in order, then its wrap face
// (periodic x). Each b gets the same two updates in the same order as in a
// walk of the faces in cell order (its low face's first, except cell 0 of a
// periodic line, whose wrap face comes last in both), so the sums are the
// same. Faces 1 … n − 3 of a line have both upwind-upwind cells without a
// wrap, so they need no boundary logic: 177 of the 180 x faces of a paper
// line, 4 of the 6 z faces. (The cell-order walk, with two side_of() calls
// and a face_index() per face, was 12 % of a gas step.)
void GasSolver::deferred_quick(int m) {
  const double* phi = (m == 0 ? s_.u : m == 1 ? s_.v : s_.w).data();
  double* b = mom_.b.data();
  const std::size_t nx = static_cast<std::size_t>(g_.nx), ny = static_cast<std::size_t>(g_.ny);
  const std::size_t nz = static_cast<std::size_t>(g_.nz);
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const double* flux = s_.flux[d].data();
    const bool wrap = d == 0 && bc_.periodic_x();
    const std::size_t n = static_cast<std::size_t>(g_.n()[d]);
    if (n < 2) continue;  // no interior face (a periodic x has n ≥ 3)
    // Along d, cells and faces have the same stride (face_index): the high
    // face of the line's cell q is f0 + (q + 1) st.
    const std::size_t st = g_.stride(d);
    auto line = [&](std::size_t c0, std::size_t f0) {
      auto correct_face = [&](std::size_t lo, std::size_t hi, double F, double phi_uu, bool has_uu) {
        const std::size_t U = F >= 0.0 ? lo : hi, D = F >= 0.0 ? hi : lo;
        const double phif = has_uu ? 0.75 * phi[U] + 0.375 * phi[D] - 0.125 * phi_uu : 0.5 * (phi[U] + phi[D]);
        const double C = F * (phif - phi[U]);
        b[lo] -= C;
        b[hi] += C;
      };
      // a face next to the line's ends: its high cell and upwind-upwind cell with the wrap, if any
      auto end_face = [&](std::size_t q) {
        const std::size_t qh = q + 1 < n ? q + 1 : 0;
        const double F = flux[f0 + (q + 1) * st];
        const bool has_uu = F >= 0.0 ? q >= 1 || wrap : q + 2 < n || wrap;
        const std::size_t quu = F >= 0.0 ? (q >= 1 ? q - 1 : n - 1) : (q + 2 < n ? q + 2 : q + 2 - n);
        correct_face(c0 + q * st, c0 + qh * st, F, has_uu ? phi[c0 + quu * st] : 0.0, has_uu);
      };
      // the faces in order: 0, then 1 … n − 3 (both upwind-upwind cells on the
      // line), then n − 2 (the last with both cells on the line), then the wrap
      end_face(0);
      if (st == 1 && n > 3) {  // an x-line: the faces 1 … n − 3 as vectorised runs
        double* C = quick_c_.data();
        runs::quick_corrections_run(n - 3, phi + c0 + 1, flux + f0 + 2, C);
        runs::quick_sums_run(n - 3, C, b + c0 + 1);
      } else {
        for (std::size_t q = 1; q + 2 < n; ++q) {
          const std::size_t c = c0 + q * st;
          const double F = flux[f0 + (q + 1) * st];
          correct_face(c, c + st, F, F >= 0.0 ? phi[c - st] : phi[c + 2 * st], true);
        }
      }
      if (n > 2) end_face(n - 2);
      if (wrap) end_face(n - 1);
    };
    if (d == 0) {
      for (std::size_t L = 0; L < ny * nz; ++L) line(L * nx, L * (nx + 1));
    } else if (d == 1) {
      for (std::size_t k = 0; k < nz; ++k)
        for (std::size_t i = 0; i < nx; ++i) line(i + nx * ny * k, i + nx * (ny + 1) * k);
    } else {
      for (std::size_t c0 = 0; c0 < nx * ny; ++c0) line(c0, c0);
    }
  }
}

// The part of the Rhie–Chow flux of an interior face (L low, H high, face fi)
// that does not depend on the current cell velocities: the pressure bracket and
// the history terms,
//   F_f = ρ A ½(ε_L u_L + ε_H u_H) + offset_f.
// Shared by rhie_chow_fluxes() and the periodic flowrate predictor, so that the
// predictor targets the very flux through x = 0 that the pressure correction
// then holds at ṁ (see flowrate_predictor()).
// (always inlined: called per face; GCC stopped inlining it once its geometry came from members)
[[gnu::always_inline]] inline double GasSolver::face_flux_offset(int d, std::size_t L, std::size_t H, std::size_t fi) const {
  const double rho = prm_.rho, A = area_[d];
  const std::vector<double>& dc = dcoef_[d];
  const std::vector<double>& gp = gradp_[d];
  const double ed = 0.5 * (s_.eps[L] * dc[L] + s_.eps[H] * dc[H]);
  double F = -rho * A * ed * ((s_.p[H] - s_.p[L]) * inv_h_[d] - 0.5 * (gp[L] + gp[H]));
  if (prm_.rhie_chow_history) {
    // Relaxation (Majumdar 1988) and time-step (Choi 1999) consistent
    // face flux: the cell equation contains (1−α) u^{k−1} and
    // (a0/aR) u^n; at the face their interpolated values are replaced
    // by the face's own previous values (F^{k−1}, F^n). At a steady
    // state the flux then depends on neither α nor dt.
    const std::vector<double>& v0 = d == 0 ? s_.u_old : d == 1 ? s_.v_old : s_.w_old;
    const std::vector<double>& vk = start_[d];
    const double c0 = 0.5 * (ratio0_[d][L] + ratio0_[d][H]);
    const double Fbar_n = rho * A * 0.5 * (s_.eps_old[L] * v0[L] + s_.eps_old[H] * v0[H]);
    const double Fbar_k = rho * A * 0.5 * (s_.eps[L] * vk[L] + s_.eps[H] * vk[H]);
    F += c0 * (flux_n_[d][fi] - Fbar_n) + (1.0 - prm_.alpha_u) * (s_.flux[d][fi] - Fbar_k);
  }
  return F;
}

// Rhie–Chow (momentum-interpolated) face flux between L and H. The cell
// momentum equation reads u_P = Ĥ_P − d_P (∂p/∂x)_P, d = Vκ/a_P; multiplied by
// ε it gives the superficial velocity. Interpolating ε u linearly and replacing
// the interpolated pressure-gradient part by the compact face gradient gives
//   F_f/(ρA) = ½(ε_L u_L + ε_H u_H) − (εd)_f [ (p_H − p_L)/h − ½((∂p/∂x)_L + (∂p/∂x)_H) ],
//   (εd)_f = ½(ε_L d_L + ε_H d_H).
// The bracket is a third difference of p; it couples neighbouring pressures and
// removes the checkerboard of a collocated grid. Interpolating ε u rather than
// u keeps the flux right across a porosity jump (u jumps there, ε u does not).
// The uniform periodic gradient G drops out of the bracket. Outlet faces use
// the one-sided version with p_b; wall/symmetry faces carry no flux, inlet
// faces the given one. The correction coefficient is c_f = ρ A (εd)_f / h.
void GasSolver::rhie_chow_fluxes() {
  const double rho = prm_.rho;
  const bool per = bc_.periodic_x();
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const double A = area_[d], inv_h = inv_h_[d];
    const std::vector<double>& vel = d == 0 ? s_.u : d == 1 ? s_.v : s_.w;
    const std::vector<double>& dc = dcoef_[d];
    const std::vector<double>& gp = gradp_[d];
    // An interior face, from its low cell L (the wrap face is stored at both 0 and nx).
    auto interior = [&](std::size_t L, std::size_t H, std::size_t fi) {
      const double ed = 0.5 * (s_.eps[L] * dc[L] + s_.eps[H] * dc[H]);
      const double F = rho * A * 0.5 * (s_.eps[L] * vel[L] + s_.eps[H] * vel[H]) + face_flux_offset(d, L, H, fi);
      const double coefp = rho * A * ed * inv_h;
      s_.flux[d][fi] = F;
      pcoef_[d][fi] = coefp;
    };
    const std::size_t st = g_.stride(d);
    // A run of fast cells: interior() on each one's high face, in a free
    // function over restrict pointers (in the lambda GCC must assume that each
    // store may change what the next face reads, and keeps the loop scalar).
    // The same expressions in the same order.
    auto run = [&](std::size_t c0, std::size_t c1, std::size_t lo0) {
      const std::vector<double>& v0 = d == 0 ? s_.u_old : d == 1 ? s_.v_old : s_.w_old;
      runs::rhie_chow_run(c1 - c0, st, rho * A, inv_h, 1.0 - prm_.alpha_u, prm_.rhie_chow_history, s_.eps.data() + c0,
                          vel.data() + c0, dc.data() + c0, gp.data() + c0, s_.p.data() + c0, v0.data() + c0,
                          start_[d].data() + c0, s_.eps_old.data() + c0, ratio0_[d].data() + c0,
                          flux_n_[d].data() + lo0 + st, s_.flux[d].data() + lo0 + st, pcoef_[d].data() + lo0 + st);
    };
    auto edge = [&](std::size_t c, int i, int j, int k) {
      const int q[3] = {i, j, k};
      for (int s = 0; s < 2; ++s) {
        const Side sd = side_of(g_, per, d, s, q, c);
        const std::size_t fi = side_face(d, s, q);
        if (sd.interior) {
          if (s == 0) continue;  // each interior face once, from its low cell (wrap: from nx−1)
          interior(c, sd.nb, fi);
          if (d == 0 && per && i == g_.nx - 1) {  // the wrap face is stored at both 0 and nx
            const std::size_t other = face_index(0, 0, j, k);
            s_.flux[0][other] = s_.flux[d][fi];
            pcoef_[0][other] = pcoef_[d][fi];
          }
          continue;
        }
        const FaceBc& b = bc_.faces[d][s];
        if (b.type == BcType::Outlet) {
          const double sign = s ? 1.0 : -1.0;  // outward direction
          const double gface = sign * (outlet_pstar(d, s, q) - s_.p[c]) / (0.5 * h_[d]);
          const double uf = vel[c] - dc[c] * (gface - gp[c]);
          double F = rho * s_.eps[c] * A * uf;
          if (prm_.rhie_chow_history) {  // face_flux_offset's history terms, one-sided: the cell's values
            const std::vector<double>& v0 = d == 0 ? s_.u_old : d == 1 ? s_.v_old : s_.w_old;
            F += ratio0_[d][c] * (flux_n_[d][fi] - rho * A * s_.eps_old[c] * v0[c]) +
                 (1.0 - prm_.alpha_u) * (s_.flux[d][fi] - rho * A * s_.eps[c] * start_[d][c]);
          }
          s_.flux[d][fi] = F;
          pcoef_[d][fi] = rho * s_.eps[c] * A * dc[c] / (0.5 * h_[d]);
        } else if (b.type == BcType::Inlet) {
          s_.flux[d][fi] = rho * s_.eps[c] * b.velocity[d] * A;
          pcoef_[d][fi] = 0.0;
        } else {
          s_.flux[d][fi] = 0.0;
          pcoef_[d][fi] = 0.0;
        }
      }
    };
    along_runs(d, run, edge);
  }
}

// Pressure correction. With F_f = F*_f + c_f (p'_L − p'_H) [+ c_f h_x G' on x
// faces of a periodic channel], c_f = ρ ε_f A d̄_f / h, continuity in every cell
//   (ρε_P − ρε⁰_P) V/dt + Σ_f F_out,f = 0
// becomes a_P p'_P = Σ a_N p'_N + b0 + G' b1 with a_N = c_f, a_P = Σ a_N (+ the
// outlet's c_b, p'_b = 0), b0 = −(storage + Σ F*_out), b1 = −h_x (c_e − c_w).
void GasSolver::assemble_pressure_correction(double dt) {
  StencilMatrix& M = pc_;
  const double V = g_.volume(), rho = prm_.rho;
  const bool per = bc_.periodic_x();
  std::vector<double>* lo_arr[3] = {&M.aW, &M.aS, &M.aB};
  std::vector<double>* hi_arr[3] = {&M.aE, &M.aN, &M.aT};
  const double hx = g_.dx();
  // Per cell a_P, the imbalance (the storage term, then each direction's
  // faces in turn; b0 is its negative) and b1, in M.aP, b0_ and b1_.
  const std::size_t n = g_.cells();
  for (std::size_t c = 0; c < n; ++c) {
    M.aP[c] = 0.0;
    b0_[c] = rho * (s_.eps[c] - s_.eps_old[c]) * V / dt;
    b1_[c] = 0.0;
  }
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    const std::size_t st = g_.stride(d);
    double* lo_coef = lo_arr[d]->data();
    double* hi_coef = hi_arr[d]->data();
    const double* flux = s_.flux[d].data();
    const double* pcoef = pcoef_[d].data();
    const bool wrap = d == 0 && per;
    auto run = [&](std::size_t c0, std::size_t c1, std::size_t lo0) {
      runs::pressure_faces_run(c1 - c0, st, wrap, hx, flux + lo0, pcoef + lo0, M.aP.data() + c0, b0_.data() + c0,
                               b1_.data() + c0, lo_coef + c0, hi_coef + c0);
    };
    auto edge = [&](std::size_t c, int i, int j, int k) {
      const int q[3] = {i, j, k};
      double aP = M.aP[c], imb = b0_[c], b1 = b1_[c];
      for (int s = 0; s < 2; ++s) {
        const Side sd = side_of(g_, per, d, s, q, c);
        const std::size_t fi = side_face(d, s, q);
        const double sign = s ? 1.0 : -1.0;
        imb += sign * flux[fi];
        double* coef = s ? hi_coef : lo_coef;
        if (sd.interior) {
          coef[c] = pcoef[fi];
          aP += pcoef[fi];
          if (wrap) b1 -= sign * hx * pcoef[fi];
        } else {
          coef[c] = 0.0;
          if (bc_.faces[d][s].type == BcType::Outlet) aP += pcoef[fi];
        }
      }
      M.aP[c] = aP;
      b0_[c] = imb;
      b1_[c] = b1;
    };
    along_runs(d, run, edge);
  }
  for (std::size_t c = 0; c < n; ++c) b0_[c] = -b0_[c];
}

void GasSolver::factorize(SipSolver& sip, const StencilMatrix& A) {
  sip.factorize(A);
  ++factorizations_;
}

SolveStats GasSolver::solve_guarded(SipSolver& sip, const StencilMatrix& A, std::span<const double> b,
                                    std::span<double> x, const std::vector<double>* restart, const SolveControl& ctl,
                                    bool& fresh) {
  if (fresh) return sip.solve(b, x, ctl);
  SolveStats st = sip.solve(b, x, guarded(ctl));
  if (st.converged) return st;
  // The kept factors no longer fit A: fresh ones, from the solve's start.
  const int wasted = st.iterations;
  if (restart != nullptr)
    std::copy(restart->begin(), restart->end(), x.begin());
  else
    std::fill(x.begin(), x.end(), 0.0);
  factorize(sip, A);
  ++refactorizations_;
  fresh = true;
  st = sip.solve(b, x, ctl);
  st.iterations += wasted;
  return st;
}

double GasSolver::solve_pressure_correction(bool refactorize) {
  const bool singular = !bc_.has_outlet();
  const std::size_t n = g_.cells();
  // A pure Neumann / periodic correction equation has the constants as its null
  // space; its right-hand side sums to zero in exact arithmetic (the fluxes
  // telescope). Remove the round-off mean so the system is compatible.
  if (singular) {
    const double m0 = std::accumulate(b0_.begin(), b0_.end(), 0.0) / static_cast<double>(n);
    const double m1 = std::accumulate(b1_.begin(), b1_.end(), 0.0) / static_cast<double>(n);
    for (std::size_t c = 0; c < n; ++c) {
      b0_[c] -= m0;
      b1_[c] -= m1;
    }
  }
  bool fresh = refactorize;
  if (fresh) factorize(sip_p_, pc_);
  std::fill(pp0_.begin(), pp0_.end(), 0.0);
  SolveControl ctl = prm_.pressure_solve;
  const SolveStats st = solve_guarded(sip_p_, pc_, b0_, pp0_, nullptr, ctl, fresh);
  last_pstats_ = st;
  plin_ += st.iterations;
  if (!bc_.periodic_x()) return 0.0;
  // Periodic: p' = p'0 + G' p'1 (the same factorisation serves both), then G'
  // from the flowrate through the x = 0 plane (faces between i = nx−1 and 0):
  //   Σ [F* + c (p'_L − p'_H) + c h G'] = ṁ.
  // p'1, the response to a unit G', depends on the face coefficients only,
  // which change little from one SIMPLE iteration (and step) to the next: start
  // from the previous p'1 (kept in checkpoints) and stop at the tolerance the
  // cold start from 0 had, ‖r‖ ≤ rel_tol ‖b1‖. Measured on bench_gas
  // BM_SimpleStep: ~7 → ~1 iterations per solve.
  const double b1n = norm2(b1_);
  if (b1n > 0.0) {
    const SolveControl warm{0.0, std::max(ctl.abs_tol, ctl.rel_tol * b1n), ctl.max_iterations};
    // (a restart with fresh factors starts from 0: the same stopping rule as the cold start)
    const SolveStats st1 = solve_guarded(sip_p_, pc_, b1_, pp1_, nullptr, warm, fresh);
    plin_ += st1.iterations;
  } else {  // x-uniform coefficients: p'1 is a constant (s1 = 0), not an older step's solution
    std::fill(pp1_.begin(), pp1_.end(), 0.0);
  }
  const double hx = g_.dx();
  double Qs = 0.0, s0 = 0.0, s1 = 0.0, sc = 0.0;
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) {
      const std::size_t fi = face_index(0, 0, j, k);
      const std::size_t L = g_.index(g_.nx - 1, j, k), H = g_.index(0, j, k);
      const double cf = pcoef_[0][fi];
      Qs += s_.flux[0][fi];
      s0 += cf * (pp0_[L] - pp0_[H]);
      s1 += cf * (pp1_[L] - pp1_[H]);
      sc += cf * hx;
    }
  const double Gp = (prm_.mass_flow - Qs - s0) / (s1 + sc);
  for (std::size_t c = 0; c < n; ++c) pp0_[c] += Gp * pp1_[c];
  return Gp;
}

// SIMPLE correction: fluxes get the full correction (so continuity and the
// flowrate hold to the linear-solver tolerance), cell velocities
// u_P −= d_P (∂p'/∂x)_P (− d_P G' for x), pressure and G are under-relaxed.
void GasSolver::correct(double Gp) {
  const bool per = bc_.periodic_x();
  const std::size_t n = g_.cells();
  const double hx = g_.dx();
  if (!bc_.has_outlet()) {  // fix the free constant of p': zero mean
    const double m = std::accumulate(pp0_.begin(), pp0_.end(), 0.0) / static_cast<double>(n);
    for (auto& v : pp0_) v -= m;
  }
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    // the face between c and its interior neighbour nb across its high side
    auto interior = [&](std::size_t c, std::size_t nb, std::size_t fi) {
      double dF = pcoef_[d][fi] * (pp0_[c] - pp0_[nb]);
      if (d == 0 && per) dF += pcoef_[d][fi] * hx * Gp;
      s_.flux[d][fi] += dF;
    };
    const std::size_t st = g_.stride(d);
    auto run = [&](std::size_t c0, std::size_t c1, std::size_t lo0) {
      runs::correct_run(c1 - c0, st, d == 0 && per, hx, Gp, pp0_.data() + c0, pcoef_[d].data() + lo0 + st,
                        s_.flux[d].data() + lo0 + st);
    };
    auto edge = [&](std::size_t c, int i, int j, int k) {
      const int q[3] = {i, j, k};
      const Side hi = side_of(g_, per, d, 1, q, c);
      const std::size_t fi = side_face(d, 1, q);
      if (hi.interior) {
        interior(c, hi.nb, fi);
        if (d == 0 && per && i == g_.nx - 1) s_.flux[0][face_index(0, 0, j, k)] = s_.flux[d][fi];
      } else if (bc_.faces[d][1].type == BcType::Outlet) {
        s_.flux[d][fi] += pcoef_[d][fi] * pp0_[c];
      }
      if (q[d] == 0 && bc_.faces[d][0].type == BcType::Outlet) {
        const std::size_t f0 = face_index(d, i, j, k);
        s_.flux[d][f0] -= pcoef_[d][f0] * pp0_[c];
      }
    };
    along_runs(d, run, edge);
  }
  // Cell velocities.
  cell_gradient(pp0_, true, gradp_);  // gradp_ reused as scratch: recomputed next iteration
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    std::vector<double>& vel = d == 0 ? s_.u : d == 1 ? s_.v : s_.w;
    for (std::size_t c = 0; c < n; ++c) {
      vel[c] -= dcoef_[d][c] * gradp_[d][c];
      if (d == 0 && per) vel[c] += dcoef_[d][c] * Gp;
    }
  }
  for (std::size_t c = 0; c < n; ++c) s_.p[c] += prm_.alpha_p * pp0_[c];
  if (per) s_.mean_pressure_gradient += prm_.alpha_p * Gp;
}

SimpleStats GasSolver::step(double dt, std::span<const double> eps, const ForceField& fpf) {
  if (!(dt > 0) || !std::isfinite(dt)) fail("gas.dt", dt, "(0, inf) s");
  // The SIP solvers point at their matrix; in a copy of this solver they
  // still point at the source's (review finding: a copy stepped on kept
  // factors computed its residuals from the other object's matrices).
  for (SipSolver& sip : sip_mom_) sip.point_at(mom_);
  sip_p_.point_at(pc_);
  const std::size_t n = g_.cells();
  if (eps.size() != n) fail("gas.eps.size", static_cast<double>(eps.size()), "{nx*ny*nz}");
  for (const auto& [name, f] : {std::pair{"gas.fpf.x.size", fpf.x}, std::pair{"gas.fpf.y.size", fpf.y},
                                std::pair{"gas.fpf.z.size", fpf.z}, std::pair{"gas.fpf.drag_coefficient.size", fpf.drag_coefficient}})
    if (!f.empty() && f.size() != n) fail(name, static_cast<double>(f.size()), "{0, nx*ny*nz}");
  for (std::size_t c = 0; c < n; ++c)
    if (!(eps[c] > 0.0 && eps[c] <= 1.0)) fail("gas.eps[" + std::to_string(c) + "]", eps[c], "(0, 1]");
  // A non-finite particle–fluid force (a particle's state gone bad between the
  // DEM checks) would otherwise run SIMPLE to max_iterations and stop with "did
  // not converge, residual nan", blaming the gas.
  for (const auto& [name, f] :
       {std::pair{"gas.fpf.x", fpf.x}, std::pair{"gas.fpf.y", fpf.y}, std::pair{"gas.fpf.z", fpf.z},
        std::pair{"gas.fpf.drag_coefficient", fpf.drag_coefficient}})
    for (std::size_t c = 0; c < f.size(); ++c)
      if (!std::isfinite(f[c]))
        fail(std::string(name) + "[" + std::to_string(c) + "]", f[c],
             "finite (the particle-fluid force on the cell is not: a particle's velocity or position is)");
  dt_ = dt;
  s_.u_old = s_.u;
  s_.v_old = s_.v;
  s_.w_old = s_.w;
  s_.eps_old = s_.eps;
  for (int d = 0; d < 3; ++d) flux_n_[d] = s_.flux[d];  // same sizes: no allocation
  std::copy(eps.begin(), eps.end(), s_.eps.begin());
  if (prm_.extrapolate_start) extrapolate_start_guess(dt);
  SimpleStats st;
  plin_ = 0;
  factorizations_ = refactorizations_ = 0;
  int mlin = 0;
  for (int it = 0; it < prm_.max_iterations; ++it) {
    // SIP factors: of this iteration's matrices, or (Factorization::PerStep) of
    // the step's first iteration, whose matrices differ from the later ones by
    // the flux and a_P updates of one SIMPLE iteration. The residuals always
    // use the current matrix, so the solves converge to the same solutions;
    // only the preconditioner is older. With refactor_interval > 1 they also
    // serve later steps (checkpoints hold them and their age).
    const bool refactorize = (it == 0 && steps_on_factors_ == 0) || prm_.factorization == Factorization::PerIteration;
    cell_gradient(s_.p, false, gradp_);
    start_[0] = s_.u;  // the iteration's starting velocities (same size: no allocation)
    start_[1] = s_.v;
    start_[2] = s_.w;
    // Each momentum component: assemble, QUICK correction, SIP solve.
    for (int a = 0; a < nactive_; ++a) {
      const int m = active_[a];
      std::vector<double>& vel = m == 0 ? s_.u : m == 1 ? s_.v : s_.w;
      assemble_momentum(m, dt, fpf);
      if (prm_.quick) deferred_quick(m);
      bool fresh = refactorize;
      if (fresh) factorize(sip_mom_[m], mom_);
      const SolveStats ms = solve_guarded(sip_mom_[m], mom_, mom_.b, vel, &start_[m], prm_.momentum_solve, fresh);
      mlin += ms.iterations;
      if (m == 0 && bc_.periodic_x()) mlin += flowrate_predictor(fresh);
    }
    rhie_chow_fluxes();
    assemble_pressure_correction(dt);
    double mres = 0.0;
    for (std::size_t c = 0; c < n; ++c) mres += std::abs(b0_[c]);
    const double ref = prm_.rho * prm_.velocity_scale * g_.ly * g_.lz;
    const double Gp = solve_pressure_correction(refactorize);
    correct(Gp);
    // The velocity change over the whole iteration, correction included; a
    // NaN sticks (std::max would drop it: a state gone NaN in the correction,
    // after a predictor that met the tolerance, was reported converged).
    double dmax = std::isfinite(Gp) ? 0.0 : std::numeric_limits<double>::quiet_NaN();
    for (int a = 0; a < nactive_; ++a) {
      const int m = active_[a];
      const std::vector<double>& vel = m == 0 ? s_.u : m == 1 ? s_.v : s_.w;
      for (std::size_t c = 0; c < n; ++c) {
        const double d = std::abs(vel[c] - start_[m][c]);
        dmax = d > dmax || d != d ? d : dmax;
      }
    }
    st.iterations = it + 1;
    st.mass_residual = mres / ref;
    st.momentum_residual = dmax / prm_.velocity_scale;
    if (!std::isfinite(st.momentum_residual)) break;  // (not converged; the caller names it)
    if (st.mass_residual < prm_.tolerance && st.momentum_residual < prm_.tolerance) {
      st.converged = true;
      break;
    }
  }
  if (++steps_on_factors_ >= prm_.refactor_interval || prm_.factorization == Factorization::PerIteration)
    steps_on_factors_ = 0;
  st.pressure_drop = s_.mean_pressure_gradient * g_.lx;
  st.mass_flow = flow_through_x_plane(0);
  st.momentum_linear_iterations = mlin;
  st.pressure_linear_iterations = plin_;
  st.factorizations = factorizations_;
  st.refactorizations = refactorizations_;
  st.last_pressure_solve = last_pstats_;
  return st;
}

// φ ← φⁿ + r (φⁿ − φⁿ⁻¹), r = Δt/Δt_prev, and φⁿ⁻¹ ← φⁿ for the next step.
// Measured on the slug scene (gas every step, Δt = 2.5e-6 s): consecutive
// changes of u are parallel (correlation 1.000 over the field), so the
// extrapolation removes most of the first iteration's correction.
void GasSolver::extrapolate_start_guess(double dt) {
  const double r = have_history_ ? dt / dt_prev_ : 0.0;  // r = 0: start from φⁿ
  auto extrapolate = [r](std::vector<double>& phi, std::vector<double>& prev) {
    for (std::size_t c = 0; c < phi.size(); ++c) {
      const double now = phi[c];
      phi[c] = now + r * (now - prev[c]);
      prev[c] = now;
    }
  };
  extrapolate(s_.u, hist_u_);
  extrapolate(s_.v, hist_v_);
  extrapolate(s_.w, hist_w_);
  extrapolate(s_.p, hist_p_);
  for (int d = 0; d < 3; ++d) extrapolate(s_.flux[d], hist_flux_[d]);
  const double g_now = s_.mean_pressure_gradient;
  s_.mean_pressure_gradient = g_now + r * (g_now - hist_g_);
  hist_g_ = g_now;
  dt_prev_ = dt;
  have_history_ = true;
}

// Flowrate through the x = 0 plane (the faces between i = nx−1 and i = 0) of
// the cell velocities vel: Σ ρ A ½(ε_L u_L + ε_H u_H), plus, with rhie_chow,
// the velocity-independent part of the Rhie–Chow flux (face_flux_offset), i.e.
// exactly the flux rhie_chow_fluxes() will put on those faces.
double GasSolver::predict_flowrate(std::span<const double> vel, bool rhie_chow) const {
  double q = 0.0;
  const double A = g_.area(0);
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) {
      const std::size_t L = g_.index(g_.nx - 1, j, k), H = g_.index(0, j, k);
      q += prm_.rho * A * 0.5 * (s_.eps[L] * vel[L] + s_.eps[H] * vel[H]);
      if (rhie_chow) q += face_flux_offset(0, L, H, face_index(0, g_.nx, j, k));
    }
  return q;
}

// Periodic flowrate predictor. The x-momentum matrix is linear in G: the
// solution for G + δG is u* + δG u_G with A u_G = V κ (unit mean gradient), a
// second solve with the same factorisation. Choosing δG so that u* + δG u_G
// carries the target flowrate gives SIMPLE a mean gradient that is already
// consistent with the viscous response of the whole section; without it, G is
// corrected only through the local d = Vκ/a_P of the pressure correction, which
// underestimates the response of a diffusion-dominated profile by a large
// factor and makes G converge over hundreds of iterations.
//
// The flowrate targeted here must be the one the pressure correction holds at
// ṁ: the Rhie–Chow flux through the x = 0 faces, not the plain interpolation
// of ε u. The two differ by the pressure bracket and the history terms
// c0 (F^n − F̄^n) + (1 − α_u)(F^{k−1} − F̄^{k−1}) of those faces; with a time
// term that dominates (c0 ≈ 1 at the paper's dt) and a porosity that changes
// every step, F^n − F̄^n accumulates from step to step. Targeting the
// interpolation left a fixed point in which the predictor moved G by δG every
// iteration and the correction moved it back by G' ≈ −δG (velocities unchanged,
// momentum residual ~1e-15) while the different shapes of u_G and d G' left a
// mass imbalance that never decreased and grew with the step count (coupled
// slug run: the x = 0 flux after the predictor off by 2.7e-4 ρ U A after 15
// steps, growing by 1.7e-5 per step; mass residual stuck at 1.05e-6).
// Q(u* + δG u_G) = Q(u*) + δG Q_interp(u_G), since the offset does not depend
// on the current velocities.
int GasSolver::flowrate_predictor(bool& fresh) {
  const std::size_t n = g_.cells();
  const double V = g_.volume();
  for (std::size_t c = 0; c < n; ++c) {
    b0_[c] = V * kappa(c);
    ug_[c] = 0.0;
  }
  // u's matrix and factors (mom_ still holds u's coefficients)
  const SolveStats st = solve_guarded(sip_mom_[0], mom_, b0_, ug_, nullptr, prm_.momentum_solve, fresh);
  const double qg = predict_flowrate(ug_, false);
  if (!(std::abs(qg) > 0.0)) return st.iterations;
  const double dG = (prm_.mass_flow - predict_flowrate(s_.u, true)) / qg;
  for (std::size_t c = 0; c < n; ++c) s_.u[c] += dG * ug_[c];
  s_.mean_pressure_gradient += dG;
  return st.iterations;
}

std::size_t GasSolver::memory_bytes() const {
  std::size_t b = capacity_bytes(s_.u, s_.v, s_.w, s_.p, s_.eps, s_.u_old, s_.v_old, s_.w_old, s_.eps_old);
  for (const StencilMatrix* m : {&mom_, &pc_}) b += capacity_bytes(m->aP, m->aW, m->aE, m->aS, m->aN, m->aB, m->aT, m->b);
  for (const auto* set : {&s_.flux, &dcoef_, &gradp_, &pcoef_, &wgt_, &ratio0_, &flux_n_, &start_, &hist_flux_})
    b += capacity_bytes((*set)[0], (*set)[1], (*set)[2]);
  b += capacity_bytes(b0_, b1_, pp0_, pp1_, ug_, sum_aP_, sum_b_, zeros_, quick_c_, hist_u_, hist_v_, hist_w_, hist_p_);
  for (const SipSolver& sip : sip_mom_) b += sip.memory_bytes();
  return b + sip_p_.memory_bytes();
}

double GasSolver::continuity_imbalance(std::size_t c) const {
  const int i = static_cast<int>(c % static_cast<std::size_t>(g_.nx));
  const int j = static_cast<int>((c / static_cast<std::size_t>(g_.nx)) % static_cast<std::size_t>(g_.ny));
  const int k = static_cast<int>(c / (static_cast<std::size_t>(g_.nx) * g_.ny));
  double imb = prm_.rho * (s_.eps[c] - s_.eps_old[c]) * g_.volume() / dt_;
  for (int a = 0; a < nactive_; ++a) {
    const int d = active_[a];
    int f[3] = {i, j, k};
    imb -= s_.flux[d][face_index(d, f[0], f[1], f[2])];
    f[d] += 1;
    imb += s_.flux[d][face_index(d, f[0], f[1], f[2])];
  }
  return imb;
}

double GasSolver::flow_through_x_plane(int i) const {
  double q = 0.0;
  for (int k = 0; k < g_.nz; ++k)
    for (int j = 0; j < g_.ny; ++j) q += s_.flux[0][face_index(0, i, j, k)];
  return q;
}

double GasSolver::full_pressure(int i, int j, int k) const {
  const int m = (i >= 0) ? i / g_.nx : -((-i + g_.nx - 1) / g_.nx);
  const int ii = i - m * g_.nx;
  const double x = g_.xc(ii) + m * g_.lx;
  const auto& gv = prm_.gravity;
  return s_.p[g_.index(ii, j, k)] + prm_.rho * (gv[0] * x + gv[1] * g_.yc(j) + gv[2] * g_.zc(k)) -
         s_.mean_pressure_gradient * x;
}

}  // namespace slugflow::gas
