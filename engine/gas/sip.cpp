#include "engine/gas/sip.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <stdexcept>
#include <type_traits>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "engine/aligned.hpp"

namespace slugflow::gas {

namespace {

// Skewed line groups (a wavefront over x-lines). Cell i of x-line L depends,
// in both the factorisation and the forward sweep, only on cell i − 1 of the
// same line and on cell i of earlier lines (S: line L − 1, B: line L − ny).
// So a group of G consecutive lines can advance together if line L0 + g runs
// g cells behind line L0: at step t, line g visits i = t − g. The G cells of
// one step are independent, which gives the core G dependency chains to
// overlap instead of one (each cell's chain is a few dependent flops, or a
// division in the factorisation). Every cell still computes the same
// expression from the same inputs, so results are bitwise those of the
// natural order. Lines stay contiguous streams.
constexpr std::size_t kLineGroup = 8;

// The lane sweeps (below): lines per group, one per lane of an AVX-512
// register of doubles, and the factors per wavefront step.
constexpr std::size_t kLanes = 8;
constexpr std::size_t kLaneFactors = 5;  // lb, lw, bp, ue, ut

// visit(line, i) for every cell, each after its W, S and B neighbours.
template <class Visit>
inline void skewed_forward(std::size_t nx, std::size_t lines, Visit&& visit) {
  for (std::size_t L0 = 0; L0 < lines; L0 += kLineGroup) {
    const std::size_t gl = std::min(kLineGroup, lines - L0);
    for (std::size_t t = 0; t < nx + gl - 1; ++t) {
      if (t >= gl - 1 && t < nx) {  // all lines of the group active
        for (std::size_t g = 0; g < gl; ++g) visit(L0 + g, t - g);
      } else {
        for (std::size_t g = 0; g < gl; ++g)
          if (t >= g && t - g < nx) visit(L0 + g, t - g);
      }
    }
  }
}

// visit(line, i) for every cell, each after its E, N and T neighbours: groups
// from the last line down, line Ltop − g running g cells behind.
template <class Visit>
inline void skewed_backward(std::size_t nx, std::size_t lines, Visit&& visit) {
  for (std::size_t done = 0; done < lines; done += kLineGroup) {
    const std::size_t gl = std::min(kLineGroup, lines - done);
    const std::size_t top = lines - 1 - done;  // highest line of the group
    for (std::size_t t = 0; t < nx + gl - 1; ++t) {
      if (t >= gl - 1 && t < nx) {
        for (std::size_t g = 0; g < gl; ++g) visit(top - g, nx - 1 - (t - g));
      } else {
        for (std::size_t g = 0; g < gl; ++g)
          if (t >= g && t - g < nx) visit(top - g, nx - 1 - (t - g));
      }
    }
  }
}

}  // namespace

// Factorisation, written with Ferziger & Perić's signed coefficients
// (A_nb = −a_nb, so A_P φ_P + Σ A_nb φ_nb = b). For cell P with lower
// neighbours W (i−1), S (j−1), B (k−1):
//   L_B = A_B / (1 + α(U_E,B + U_N,B))
//   L_S = A_S / (1 + α(U_E,S + U_T,S))
//   L_W = A_W / (1 + α(U_N,W + U_T,W))
//   P1 = α(L_B U_E,B + L_S U_E,S)      (fill-in cancelled into E)
//   P2 = α(L_B U_N,B + L_W U_N,W)      (into N)
//   P3 = α(L_S U_T,S + L_W U_T,W)      (into T)
//   D  = A_P + P1 + P2 + P3 − (L_B U_T,B + L_S U_N,S + L_W U_E,W),  bp = 1/D
//   U_E = (A_E − P1) bp,  U_N = (A_N − P2) bp,  U_T = (A_T − P3) bp
// (F&P's 3D SIP with their stride-1 "S" renamed to our stride-1 "W".)
// A neighbour outside the domain has no factors; factors that would point
// outside the domain are set to zero, which is SIP applied to the matrix of the
// interior unknowns alone. The periodic wrap couplings are left out here.
// The cells are visited in skewed line groups (see skewed_forward): the
// natural order is one chain of ~4 dependent flops and a division per cell.
template <bool HasY>
void SipSolver::factorize_impl() {
  const StencilMatrix& A = *A_;
  const Grid& g = A.grid;
  const double al = opt_.alpha;
  const std::size_t nx = static_cast<std::size_t>(g.nx), ny = static_cast<std::size_t>(g.ny);
  const std::size_t nz = static_cast<std::size_t>(g.nz);
  const std::size_t sy = g.stride(1), sz = g.stride(2);
  bool zero_pivot = false;
  double* lanes = lane_factors_.empty() ? nullptr : lane_factors_.data();
  const std::size_t lane_steps = nx + kLanes - 1;
  skewed_forward(nx, ny * nz, [&](std::size_t line, std::size_t i) {
    const std::size_t c = line * nx + i;
    const std::size_t j = HasY ? line % ny : 0, k = HasY ? line / ny : line;
    double ueW = 0, unW = 0, utW = 0, ueS = 0, unS = 0, utS = 0, ueB = 0, unB = 0, utB = 0;
    double AW = 0, AS = 0, AB = 0;
    if (i > 0) {
      ueW = ue_[c - 1];
      utW = ut_[c - 1];
      if constexpr (HasY) unW = un_[c - 1];
      AW = -A.aW[c];
    }
    if constexpr (HasY) {
      if (j > 0) {
        ueS = ue_[c - sy];
        unS = un_[c - sy];
        utS = ut_[c - sy];
        AS = -A.aS[c];
      }
    }
    if (k > 0) {
      ueB = ue_[c - sz];
      utB = ut_[c - sz];
      if constexpr (HasY) unB = un_[c - sz];
      AB = -A.aB[c];
    }
    const double LB = AB / (1.0 + al * (ueB + unB));
    const double LS = AS / (1.0 + al * (ueS + utS));
    const double LW = AW / (1.0 + al * (unW + utW));
    const double P1 = al * (LB * ueB + LS * ueS);
    const double P2 = al * (LB * unB + LW * unW);
    const double P3 = al * (LS * utS + LW * utW);
    const double D = A.aP[c] + P1 + P2 + P3 - (LB * utB + LS * unS + LW * ueW);
    zero_pivot |= !(std::abs(D) > 0.0);
    const double bp = 1.0 / D;
    lw_[c] = LW;
    lb_[c] = LB;
    bp_[c] = bp;
    ue_[c] = (i < nx - 1) ? (-A.aE[c] - P1) * bp : 0.0;
    ut_[c] = (k < nz - 1) ? (-A.aT[c] - P3) * bp : 0.0;
    if constexpr (HasY) {
      ls_[c] = LS;
      un_[c] = (j < ny - 1) ? (-A.aN[c] - P2) * bp : 0.0;
    } else if (lanes != nullptr) {  // the same factors in the lane sweeps' layout (the pads stay 0)
      double* slot = lanes + ((line / kLanes * lane_steps + i + line % kLanes) * kLaneFactors) * kLanes + line % kLanes;
      slot[0 * kLanes] = LB;
      slot[1 * kLanes] = LW;
      slot[2 * kLanes] = bp;
      slot[3 * kLanes] = ue_[c];
      slot[4 * kLanes] = ut_[c];
    }
  });
  if (zero_pivot) throw std::runtime_error("SipSolver::factorize: zero pivot");
}

void SipSolver::factorize(const StencilMatrix& A) {
  A_ = &A;
  const Grid& g = A.grid;
  n_ = A.size();
  pad_ = g.stride(2);  // ≥ any backward/forward neighbour offset
  const bool hy = g.has_y();
  // factorize_impl writes every factor of every cell and solve() every entry
  // of r_, so only a new size needs storage (and the zero pads of work_).
  for (auto* v : {&lw_, &lb_, &ue_, &ut_, &bp_, &r_}) v->resize(n_);
  ls_.resize(hy ? n_ : 0);
  un_.resize(hy ? n_ : 0);
  if (work_.size() != n_ + 2 * pad_) work_.assign(n_ + 2 * pad_, 0.0);
  prepare_lane_layout();  // factorize_impl<false> fills its factors
  if (hy)
    factorize_impl<true>();
  else
    factorize_impl<false>();

  // Auto: pressure-type matrices (row sums nearly zero: Σ(aP − Σ a_nb) <
  // 1e-2 Σ aP), whose smooth modes along a long x decay slowly under SIP
  // alone, and periodic matrices (lagged wrap couplings) unless they are
  // strongly dominant (Σ(aP − Σ a_nb) > ½ Σ aP: the diagonal alone then damps
  // the lagged couplings by more than half per sweep). Momentum matrices with
  // the paper's time term (ρεV/Δt ~ 500 Σ a_nb at Δt = 2.5e-6 s) skip it: its
  // setup and one application per sweep were ~40 % of a momentum solve.
  double excess = 0.0, diag = 0.0;
  for (std::size_t c = 0; c < n_; ++c) {
    double off = A.aW[c] + A.aE[c] + A.aB[c] + A.aT[c];
    if (hy) off += A.aS[c] + A.aN[c];
    excess += A.aP[c] - off;
    diag += A.aP[c];
  }
  const bool pressure_like = excess < 1e-2 * diag, dominant = excess > 0.5 * diag;
  use_block_ = opt_.block_correction == SipOptions::BlockCorrection::On ||
               (opt_.block_correction == SipOptions::BlockCorrection::Auto &&
                (pressure_like || (A.periodic_x && !dominant)));
  if (use_block_) block_.setup(A);
}

// Forward sweep  R_P ← (R_P − L_B R_B − L_S R_S − L_W R_W) bp_P   (natural order)
// Backward sweep R_P ← R_P − U_E R_E − U_N R_N − U_T R_T           (reverse order)
//
// Traffic per cell and sweep pair (2D): 5 factor loads + 1 load/store of R,
// 8 flops; 3D: 7 factors, 12 flops. A plain loop c = 0 … n−1 is latency-bound,
// not bandwidth-bound: R_P needs R_W of the previous cell, a chain of
// ~3 dependent floating-point operations (≈ 12 cycles) per cell.
//
// So the cells are visited in skewed line groups (skewed_forward/backward
// above); a group of 8 lines keeps 8 × 6 (2D) or 8 × 8 (3D) streams.
template <bool HasY>
void SipSolver::sweep_impl(double* R) {
  const std::size_t n = n_;
  const std::size_t nx = static_cast<std::size_t>(A_->grid.nx);
  const std::size_t nl = n / nx;
  const std::size_t sy = A_->grid.stride(1), sz = A_->grid.stride(2);
  const double* __restrict lw = lw_.data();
  const double* __restrict lb = lb_.data();
  const double* __restrict bp = bp_.data();
  const double* __restrict ue = ue_.data();
  const double* __restrict ut = ut_.data();
  const double* ls = ls_.data();
  const double* un = un_.data();
  auto fwd = [&](std::size_t c) {
    double v = R[c] - lb[c] * R[c - sz] - lw[c] * R[c - 1];
    if constexpr (HasY) v -= ls[c] * R[c - sy];
    R[c] = v * bp[c];
  };
  auto bwd = [&](std::size_t c) {
    double v = R[c] - ue[c] * R[c + 1] - ut[c] * R[c + sz];
    if constexpr (HasY) v -= un[c] * R[c + sy];
    R[c] = v;
  };
  if (!opt_.skewed_sweeps) {  // natural order: one latency chain through all cells
    for (std::size_t c = 0; c < n; ++c) fwd(c);
    for (std::size_t c = n; c-- > 0;) bwd(c);
    return;
  }
  skewed_forward(nx, nl, [&](std::size_t line, std::size_t i) { fwd(line * nx + i); });
  skewed_backward(nx, nl, [&](std::size_t line, std::size_t i) { bwd(line * nx + i); });
}

// ---- Lane sweeps ------------------------------------------------------------
//
// On a grid of one y cell the lines are the z-rows k, and cell (k, i) depends
// in the forward sweep on (k, i − 1) and (k − 1, i). In the skewed order a
// group of 8 lines, line k0 + g running g cells behind, visits at step t the
// cells (k0 + g, t − g), g = 0…7: eight independent cells, one per lane. Stored
// by step, lane g of step t holding cell (k0 + g, t − g) (t = 0 … nx + 6; the
// steps' other lanes are pads of zero factors), W of lane g is lane g of step
// t − 1 and B is lane g − 1 of step t − 1 (lane 0: line k0 − 1, the group
// before, whose lane 7 held it at step t + 7). So a step is
//   δ_t = (r_t − lb_t · up(δ_{t−1}) − lw_t · δ_{t−1}) · bp_t,
// up() shifting the lanes by one (valignq) with line k0 − 1 coming in: the
// scalar sweep's expression, fused in its order (fnmadd for B, then for W),
// lane by lane, so the same bits (Sip.SweepOrdersAreBitwiseEqual) for finite
// values, up to the sign of a zero: at i = 0 the scalar sweep multiplies lw = 0
// by the previous line's last δ, the lanes by a zero pad, and 0 − (+0) and
// 0 − (−0) differ in sign (likewise ue at i = nx − 1); a non-finite δ spreads
// differently too (0 · inf). The chain per step is the
// shift, two fused operations and a multiply for 8 cells, against a chain of
// two fused operations and a multiply through memory per cell that the scalar
// skewed sweep overlaps 7 ways on the paper's 7 rows. The backward sweep runs
// the steps down: E is lane g of step t + 1, T lane g + 1 (lane 7: line k0 + 8,
// the next group's lane 0 at step t − 7).
// Sizes the lane layout (zero: the pads' factors and δ) when the lane sweeps
// apply to the matrix's grid, frees it otherwise; returns whether they apply.
bool SipSolver::prepare_lane_layout() {
  const Grid& g = A_->grid;
#if defined(__AVX512F__)
  const bool on = opt_.skewed_sweeps && opt_.lane_sweeps && !g.has_y();
#else
  const bool on = false;
#endif
  if (!on) {
    aligned_vector<double>().swap(lane_factors_);
    aligned_vector<double>().swap(lane_delta_);
    lane_shape_[0] = lane_shape_[1] = 0;
    return false;
  }
  const std::size_t nx = static_cast<std::size_t>(g.nx), lines = n_ / nx;
  if (lane_shape_[0] != nx || lane_shape_[1] != lines) {  // (the same nx and lines: the same pads)
    const std::size_t slots = (lines + kLanes - 1) / kLanes * (nx + kLanes - 1) * kLanes;
    lane_factors_.assign(slots * kLaneFactors, 0.0);
    lane_delta_.assign(slots, 0.0);
    lane_shape_[0] = nx;
    lane_shape_[1] = lines;
  }
  return true;
}

void SipSolver::lane_factors_from_arrays() {
  const std::size_t nx = static_cast<std::size_t>(A_->grid.nx), lines = n_ / nx, steps = nx + kLanes - 1;
  const std::vector<double>* from[kLaneFactors] = {&lb_, &lw_, &bp_, &ue_, &ut_};
  for (std::size_t line = 0; line < lines; ++line)
    for (std::size_t i = 0; i < nx; ++i)
      for (std::size_t f = 0; f < kLaneFactors; ++f)
        lane_factors_[((line / kLanes * steps + i + line % kLanes) * kLaneFactors + f) * kLanes + line % kLanes] =
            (*from[f])[line * nx + i];
}

// δ into the lane layout: every slot written, the pads with 0 (so that no
// earlier solve's values, finite or not, reach a real cell through a pad).
void SipSolver::lanes_from(const double* r) {
  const std::size_t nx = static_cast<std::size_t>(A_->grid.nx), lines = n_ / nx;
  const std::size_t groups = (lines + kLanes - 1) / kLanes, steps = nx + kLanes - 1;
  double* D = lane_delta_.data();
  for (std::size_t q = 0; q < groups; ++q)
    for (std::size_t t = 0; t < steps; ++t)
      for (std::size_t l = 0; l < kLanes; ++l) {
        const std::size_t line = q * kLanes + l;
        const bool cell = line < lines && t >= l && t - l < nx;
        D[(q * steps + t) * kLanes + l] = cell ? r[line * nx + (t - l)] : 0.0;
      }
}

// δ back to the cells: out[c] = δ_c, or out[c] += δ_c (x ← x + δ, as the scalar sweeps' loop adds).
void SipSolver::lanes_to(double* out, bool add) const {
  const std::size_t nx = static_cast<std::size_t>(A_->grid.nx), lines = n_ / nx;
  const std::size_t steps = nx + kLanes - 1;
  const double* D = lane_delta_.data();
  for (std::size_t line = 0; line < lines; ++line) {
    const std::size_t q = line / kLanes, l = line % kLanes;
    const double* from = D + (q * steps + l) * kLanes + l;  // cell i at step i + l
    double* to = out + line * nx;
    if (add)
      for (std::size_t i = 0; i < nx; ++i) to[i] += from[i * kLanes];
    else
      for (std::size_t i = 0; i < nx; ++i) to[i] = from[i * kLanes];
  }
}

void SipSolver::lane_sweeps() {
#if defined(__AVX512F__)
  const std::size_t nx = static_cast<std::size_t>(A_->grid.nx), lines = n_ / nx;
  const std::size_t groups = (lines + kLanes - 1) / kLanes, steps = nx + kLanes - 1;
  const double* F = lane_factors_.data();
  double* D = lane_delta_.data();
  auto factor = [&](std::size_t q, std::size_t t, std::size_t f) {
    return _mm512_load_pd(F + ((q * steps + t) * kLaneFactors + f) * kLanes);
  };
  auto delta = [&](std::size_t q, std::size_t t) { return D + (q * steps + t) * kLanes; };
  const __m512d zero = _mm512_setzero_pd();
  // valignq on doubles: the lanes of (hi : lo) from lane `shift` of lo on (the
  // masked form: GCC 12 warns of the unmasked one's undefined pass-through)
  auto align = [](__m512d hi, __m512d lo, auto shift) {
    return _mm512_castsi512_pd(
        _mm512_maskz_alignr_epi64(0xFF, _mm512_castpd_si512(hi), _mm512_castpd_si512(lo), shift()));
  };
  for (std::size_t q = 0; q < groups; ++q) {
    __m512d d = zero;  // δ of step t − 1 (none before step 0: W of i = 0 has lw = 0)
    for (std::size_t t = 0; t < steps; ++t) {
      // line k0 − 1 at cell i = t: the group before, lane 7 at step t + 7
      const __m512d before = q > 0 && t < nx ? _mm512_load_pd(delta(q - 1, t + kLanes - 1)) : zero;
      const __m512d b =
          align(d, before, std::integral_constant<int, 7>{});  // lane 0: before's lane 7; lane g: d's lane g − 1
      const __m512d v =
          _mm512_fnmadd_pd(factor(q, t, 1), d, _mm512_fnmadd_pd(factor(q, t, 0), b, _mm512_load_pd(delta(q, t))));
      d = _mm512_mul_pd(v, factor(q, t, 2));
      _mm512_store_pd(delta(q, t), d);
    }
  }
  for (std::size_t q = groups; q-- > 0;) {
    __m512d d = zero;  // δ of step t + 1
    for (std::size_t t = steps; t-- > 0;) {
      // line k0 + 8 at cell i = t − 7: the next group, lane 0 at step t − 7
      const __m512d after = q + 1 < groups && t >= kLanes - 1 && t - (kLanes - 1) < nx
                                ? _mm512_load_pd(delta(q + 1, t - (kLanes - 1)))
                                : zero;
      const __m512d top =
          align(after, d, std::integral_constant<int, 1>{});  // lane g: d's lane g + 1; lane 7: after's lane 0
      d = _mm512_fnmadd_pd(factor(q, t, 4), top, _mm512_fnmadd_pd(factor(q, t, 3), d, _mm512_load_pd(delta(q, t))));
      _mm512_store_pd(delta(q, t), d);
    }
  }
#endif
}

void SipSolver::apply_preconditioner(std::span<double> r) {
  if (lane_sweeps_active()) {
    lanes_from(r.data());
    lane_sweeps();
    lanes_to(r.data(), false);
    return;
  }
  double* R = work_.data() + pad_;
  std::copy(r.begin(), r.end(), R);
  if (A_->has_y())
    sweep_impl<true>(R);
  else
    sweep_impl<false>(R);
  std::copy(R, R + n_, r.begin());
}

bool SipSolver::fits(const StencilMatrix& A) const {
  if (n_ == 0) return true;  // never factorised
  const std::size_t with_y = A.has_y() ? n_ : 0;
  return n_ == A.size() && pad_ == A.grid.stride(2) && lw_.size() == n_ && lb_.size() == n_ && ue_.size() == n_ &&
         ut_.size() == n_ && bp_.size() == n_ && ls_.size() == with_y && un_.size() == with_y &&
         (!use_block_ || block_.fits(A));
}

void SipSolver::relink(const StencilMatrix& A) {
  if (n_ == 0) return;  // never factorised: solve() refuses until factorize()
  assert(fits(A));      // (a read checkpoint's factors are checked before; GasSolver::serialize)
  A_ = &A;
  if (r_.size() != n_) r_.resize(n_);
  if (work_.size() != n_ + 2 * pad_) work_.assign(n_ + 2 * pad_, 0.0);
  if (use_block_) block_.relink(A);
  // the lane layout's factors are derived, not in checkpoints: copied from the arrays
  if (prepare_lane_layout()) lane_factors_from_arrays();
}

std::size_t SipSolver::memory_bytes() const {
  return block_.memory_bytes() +
         capacity_bytes(lw_, ls_, lb_, ue_, un_, ut_, bp_, work_, r_, lane_factors_, lane_delta_);
}

SolveStats SipSolver::solve(std::span<const double> b, std::span<double> x, const SolveControl& ctl) {
  if (A_ == nullptr) throw std::logic_error("SipSolver::solve called before factorize()");
  if (b.size() != n_ || x.size() != n_) throw std::invalid_argument("SipSolver::solve: size mismatch");
  // residual() reads the right-hand side from the matrix; use a view with b.
  const StencilMatrix& A = *A_;
  auto resid = [&](std::span<double> r) {
    multiply(A, x, r);
    return subtract_from(b, r);
  };
  SolveStats st;
  double* R = work_.data() + pad_;
  double res = resid(r_);
  st.initial_residual = res;
  const double target = std::max(ctl.rel_tol * res, ctl.abs_tol);
  const bool hy = A.has_y();
  while (true) {
    if (res <= target || res == 0.0) {
      st.converged = true;
      break;
    }
    if (st.iterations >= ctl.max_iterations) break;
    if (use_block_) block_.apply(r_, x);  // also updates r_ = b − A x
    if (lane_sweeps_active()) {
      lanes_from(r_.data());
      lane_sweeps();
      lanes_to(x.data(), true);
    } else {
      std::copy(r_.begin(), r_.end(), R);
      if (hy)
        sweep_impl<true>(R);
      else
        sweep_impl<false>(R);
      for (std::size_t c = 0; c < n_; ++c) x[c] += R[c];
    }
    ++st.iterations;
    res = resid(r_);
    if (ctl.max_growth > 0 && !(res <= ctl.max_growth * st.initial_residual)) break;  // (NaN too)
  }
  st.final_residual = res;
  return st;
}

}  // namespace slugflow::gas
