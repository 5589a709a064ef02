// Linear solvers of the gas solver on a pressure-correction (Poisson-type)
// matrix: SIP vs line-by-line TDMA (ADI) vs Eigen BiCGSTAB (diagonal
// preconditioner), on the paper's grid 180×1×7 (domain 1.8 × 0.013 × 0.05 m)
// and on a 3D grid of 128×32×32.
//
// Matrix: a_nb = A_f / h_f (uniform-d pressure correction), Neumann on every
// boundary except a Dirichlet (outlet) face at x = Lx, so it is non-singular and
// every solver sees the same problem. A periodic variant (paper grid, singular,
// SIP with the x-block correction) is timed as well. Right-hand side: a fixed
// smooth + random field. Stopping rule for all solvers: ‖r‖₂ ≤ 1e-8 ‖r0‖₂ from x0 = 0.
//
// Everything is allocated outside the timed loop; the result is checked after it
// (the benchmark aborts if a solver did not converge). Counters:
//   iters         iterations to 1e-8
//   ns_cell_iter  time per solve / (iterations × cells), in ns
// BM_SipSweep times one forward+backward SIP sweep alone, BM_Stream a
// 7-array streaming kernel of the same size, to tell memory- from latency-bound.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "engine/gas/gas_solver.hpp"
#include "engine/gas/reference_solvers.hpp"
#include "engine/gas/sip.hpp"

using namespace slugflow::gas;

namespace {

Grid grid_for(int which) {
  if (which == 0) return Grid{180, 1, 7, 1.8, 0.013, 0.05};
  return Grid{128, 32, 32, 1.28, 0.32, 0.32};
}

StencilMatrix poisson(const Grid& g, bool periodic) {
  StencilMatrix A(g, periodic);
  const auto h = g.h();
  const double cx = g.area(0) / h[0], cy = g.area(1) / h[1], cz = g.area(2) / h[2];
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i) {
        const std::size_t c = g.index(i, j, k);
        double ap = 0;
        if (i > 0 || periodic) ap += A.aW[c] = cx;
        if (i < g.nx - 1 || periodic) ap += A.aE[c] = cx;
        if (!periodic && i == g.nx - 1) ap += 2 * cx;  // outlet, p' = 0 on the face
        if (g.has_y()) {
          if (j > 0) ap += A.aS[c] = cy;
          if (j < g.ny - 1) ap += A.aN[c] = cy;
        }
        if (k > 0) ap += A.aB[c] = cz;
        if (k < g.nz - 1) ap += A.aT[c] = cz;
        A.aP[c] = ap;
        A.b[c] = std::sin(6.283 * g.xc(i) / g.lx) * std::cos(3.14 * g.zc(k) / g.lz) + 0.1 * U(rng);
      }
  if (periodic) {  // compatible right-hand side for the singular matrix
    double m = 0;
    for (double v : A.b) m += v;
    m /= static_cast<double>(A.size());
    for (auto& v : A.b) v -= m;
  }
  return A;
}

constexpr SolveControl kCtl{1e-8, 0.0, 100000};
// The variants without block correction are capped: they need O(10⁴)
// iterations on these matrices; "converged" and "rel_res" say where they got.
constexpr SolveControl kCapped{1e-8, 0.0, 20000};

void set_counters(benchmark::State& st, const SolveStats& s, std::size_t cells) {
  const int iters = s.iterations;
  st.counters["iters"] = iters;
  st.counters["converged"] = s.converged ? 1 : 0;
  st.counters["rel_res"] = s.final_residual / s.initial_residual;
  st.counters["cells"] = static_cast<double>(cells);
  st.counters["ns_cell_iter"] = benchmark::Counter(1e-9 * iters * static_cast<double>(cells),
                                                   benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// range(2): 1 = x-block correction (the default for this matrix), 0 = plain SIP.
void BM_Sip(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const bool periodic = st.range(1) != 0;
  const bool block = st.range(2) != 0;
  const StencilMatrix A = poisson(g, periodic);
  SipOptions opt;
  opt.block_correction = block ? SipOptions::BlockCorrection::On : SipOptions::BlockCorrection::Off;
  SipSolver sip(opt);
  sip.factorize(A);
  std::vector<double> x(A.size());
  SolveStats s;
  for (auto _ : st) {
    std::fill(x.begin(), x.end(), 0.0);
    s = sip.solve(A.b, x, block ? kCtl : kCapped);
    benchmark::DoNotOptimize(x.data());
  }
  if (block && !s.converged) throw std::runtime_error("SIP did not converge");
  set_counters(st, s, A.size());
}

void BM_SipFactorize(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const StencilMatrix A = poisson(g, false);
  SipSolver sip;
  for (auto _ : st) {
    sip.factorize(A);
    benchmark::ClobberMemory();
  }
  st.counters["ns_cell"] = benchmark::Counter(1e-9 * static_cast<double>(A.size()),
                                              benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// range(1): 1 = skewed line groups (default), 0 = natural order.
void BM_SipSweep(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const StencilMatrix A = poisson(g, false);
  SipOptions opt;
  opt.skewed_sweeps = st.range(1) != 0;
  SipSolver sip(opt);
  sip.factorize(A);
  std::vector<double> r(A.b);
  for (auto _ : st) {
    sip.apply_preconditioner(r);
    benchmark::DoNotOptimize(r.data());
    for (std::size_t c = 0; c < r.size(); c += 97) r[c] = A.b[c];  // keep values bounded
  }
  st.counters["ns_cell"] = benchmark::Counter(1e-9 * static_cast<double>(A.size()),
                                              benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

void BM_Adi(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const StencilMatrix A = poisson(g, false);
  const bool block = st.range(1) != 0;
  AdiSolver adi;
  adi.setup(A, block);
  std::vector<double> x(A.size());
  SolveStats s;
  for (auto _ : st) {
    std::fill(x.begin(), x.end(), 0.0);
    s = adi.solve(A.b, x, block ? kCtl : kCapped);
    benchmark::DoNotOptimize(x.data());
  }
  if (block && !s.converged) throw std::runtime_error("ADI did not converge");
  set_counters(st, s, A.size());
}

void BM_BiCGSTAB(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const StencilMatrix A = poisson(g, false);
  const EigenMatrix M = to_eigen(A);
  std::vector<double> x(A.size());
  SolveStats s;
  for (auto _ : st) {
    std::fill(x.begin(), x.end(), 0.0);
    s = solve_bicgstab(M, A.b, x, kCtl);
    benchmark::DoNotOptimize(x.data());
  }
  if (!s.converged) throw std::runtime_error("BiCGSTAB did not converge");
  set_counters(st, s, A.size());
}

// Streaming reference: y = Σ_7 a_q x_q-style traffic, 7 arrays read + 1 written
// per cell (the SIP 3D sweep pair streams 7 factor arrays + R).
void BM_Stream(benchmark::State& st) {
  const Grid g = grid_for(static_cast<int>(st.range(0)));
  const std::size_t n = g.cells();
  std::vector<std::vector<double>> a(7, std::vector<double>(n, 1.0001));
  std::vector<double> y(n, 0.0);
  for (auto _ : st) {
    for (std::size_t c = 0; c < n; ++c)
      y[c] = a[0][c] + a[1][c] * a[2][c] + a[3][c] * a[4][c] + a[5][c] * a[6][c];
    benchmark::DoNotOptimize(y.data());
  }
  st.counters["ns_cell"] = benchmark::Counter(1e-9 * static_cast<double>(n),
                                              benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  st.counters["GB_s"] = benchmark::Counter(8.0 * 8.0 * static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
}

// One SIMPLE time step of the slug scene's gas (what the coupled step calls
// every DEM step at the paper's settings): the paper grid 180×1×7, periodic x,
// walls in z, the paper's gas and superficial velocity 2.09 m/s, Δt = 2.5e-6 s,
// gas.tolerance 1e-6, gas.pressure_tolerance 5e-2, gas.momentum_tolerance 1e-2
// and α_u = α_p = 1 as the slug scene's defaults (engine/scene.hpp, GasSpec); range(0): 1 = gas.extrapolate_start (the
// default), 0 = off; range(1): 1 = gas.factorization "step" (the scene default), 0 = "iteration". The particles are a
// slug of ε = 0.445 over x ∈ [0.5, 1.15] (cell-averaged) on a settled layer (ε = 0.45 in the bottom cell), moving
// at 1.76 m/s (the base case's slug velocity): ε changes every step as in the coupled run. Their drag on the gas is a
// volumetric force 8e3 (1 − ε)/0.555 N/m³ along x, the size of the base case's slug pressure gradient. 400 steps of
// warm-up from the uniform flow, then 20 timed steps per iteration from that state; counters: SIMPLE and linear
// iterations per step, µs per step, ns per cell and SIMPLE iteration.
void BM_SimpleStep(benchmark::State& st) {
  const Grid g{180, 1, 7, 1.8, 0.013, 0.05};
  GasParams prm;
  prm.mass_flow = prm.rho * 2.09 * g.ly * g.lz;
  prm.tolerance = 1e-6;
  prm.pressure_solve.rel_tol = 5e-2;
  prm.momentum_solve.rel_tol = 1e-2;
  prm.alpha_u = prm.alpha_p = 1.0;  // the scene's (engine/scene.hpp): no relaxation at the paper's Δt
  prm.extrapolate_start = st.range(0) != 0;
  prm.factorization = st.range(1) != 0 ? Factorization::PerStep : Factorization::PerIteration;
  prm.velocity_scale = 2.09;
  GasSolver gas(g, Boundaries::periodic_channel(), prm);
  const std::size_t n = g.cells();
  const double dt = 2.5e-6, slug_velocity = 1.76;
  std::vector<double> eps(n), fx(n);
  double t = 0.0;
  auto particles_at = [&](double time) {
    for (int k = 0; k < g.nz; ++k)
      for (int i = 0; i < g.nx; ++i) {
        // the fraction of the cell the slug covers: Σ ε stays constant, as the
        // coupling's porosity-drift correction holds it (engine/coupling/coupled.cpp)
        const double lo = std::fmod(g.xc(i) - 0.5 * g.dx() - slug_velocity * time + 10 * g.lx, g.lx);
        double inside = 0.0;
        for (double shift : {-g.lx, 0.0, g.lx})
          inside += std::max(0.0, std::min(lo + g.dx(), 1.15 + shift) - std::max(lo, 0.5 + shift)) / g.dx();
        const double solid = k == 0 ? 0.55 : inside * 0.555;
        const std::size_t c = g.index(i, 0, k);
        eps[c] = 1.0 - solid;
        fx[c] = 8e3 * solid / 0.555;
      }
  };
  particles_at(0.0);
  GasState& s = gas.state();
  for (std::size_t c = 0; c < n; ++c) {
    s.eps[c] = s.eps_old[c] = eps[c];
    s.u[c] = s.u_old[c] = 2.09 / eps[c];
  }
  gas.reset_fluxes();
  const ForceField F{fx, {}, {}, {}};
  SimpleStats last;
  auto one_step = [&] {
    t += dt;
    particles_at(t);
    last = gas.step(dt, eps, F);
    if (!last.converged)
      throw std::runtime_error("BM_SimpleStep: SIMPLE did not converge: mass residual " +
                               std::to_string(last.mass_residual) + ", momentum " + std::to_string(last.momentum_residual));
  };
  for (int w = 0; w < 400; ++w) one_step();
  // Every repetition restarts from this state: SIMPLE's iteration count drifts
  // upward on this synthetic slug over thousands of steps (9 at step 400, 21 at
  // step 3500; the coupled slug run takes 4–7), so a fixed window of steps
  // keeps the timed work the same whatever the iteration count of the run.
  const GasSolver warm = gas;
  const double t_warm = t;
  constexpr int kSteps = 20;
  double simple = 0, mlin = 0, plin = 0, steps = 0;
  for (auto _ : st) {
    st.PauseTiming();
    gas = warm;
    t = t_warm;
    st.ResumeTiming();
    for (int r = 0; r < kSteps; ++r) {
      one_step();
      simple += last.iterations;
      mlin += last.momentum_linear_iterations;
      plin += last.pressure_linear_iterations;
      ++steps;
    }
  }
  st.counters["simple_iters"] = simple / steps;
  st.counters["momentum_lin"] = mlin / steps;
  st.counters["pressure_lin"] = plin / steps;
  st.counters["pressure_drop"] = last.pressure_drop;
  st.counters["us_step"] = benchmark::Counter(1e-6 * kSteps, benchmark::Counter::kIsIterationInvariantRate |
                                                                  benchmark::Counter::kInvert);
  st.counters["ns_cell_simple_iter"] =
      benchmark::Counter(1e-9 * static_cast<double>(n) * simple / st.iterations(),
                         benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

}  // namespace

// range(0): 0 = paper grid 180×1×7, 1 = 128×32×32.
// BM_Sip: range(1) periodic, range(2) block correction. BM_Adi: range(1) block correction.
BENCHMARK(BM_Sip)->Args({0, 0, 1})->Args({0, 1, 1})->Args({1, 0, 1})->Args({0, 0, 0})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Adi)->Args({0, 1})->Args({1, 1})->Args({0, 0})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BiCGSTAB)->Args({0})->Args({1})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SipFactorize)->Args({0})->Args({1})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SipSweep)->Args({0, 1})->Args({0, 0})->Args({1, 1})->Args({1, 0})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SimpleStep)->Args({1, 1})->Args({1, 0})->Args({0, 1})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Stream)->Args({0})->Args({1})->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
