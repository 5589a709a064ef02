// The Di Felice coefficients β over SoA arrays, 11 000 particles: the scalar
// reference di_felice_beta (BM_DragBeta/0) vs the xsimd batch kernel
// (BM_DragBeta/1) on the same data (the paper's radius, a porosity 0.36–1 and
// slip speeds from 0 to 30 m/s), one thread. The whole coupled step and the
// porosity kernel are in bench_coupled and bench_kernels' sweep.
// BM_FluidForces: the force on each particle and its reaction from β, the slip
// and ∇p* of its cell (formulation I, the paper's), scalar fluid_forces vs
// fluid_forces_batch, 11 000 particles over the paper's 1260 cells.
// BM_GasSample: the gas velocity and porosity at the particles, scalar
// sample_gas vs sample_gas_batch, on the paper's grid.
// BM_MeasuringStencil: the porosity's per-particle stencil search with its lenses,
// scalar measuring_lenses vs measuring_lenses_batch, on the paper's grid.
// BM_CompactLenses: the packing of those stencils' hits into the CSR run with
// their weights, scalar compact_lenses vs compact_lenses_batch, same particles.
// BM_SphereLens: the porosity's lens volumes, scalar sphere_intersection_volume
// (/0; /2 with GCC's vectoriser off) vs the xsimd kernel (/1), 88 000 pairs (8 per particle for
// 11 000 particles; the slug scene has 2.08), the paper's 6 mm sphere and 2 mm particle,
// distances uniform over the reach (~10 % inside, the rest lenses).
// BM_LsqGradients: the least-squares gradients of 4 fields (p, u, w, ε: what a
// coupling step takes) on the paper's 180 x 1 x 7 grid, per cell through
// LsqGradient::gradient's neighbour list (/0) vs per axis with
// LsqGradient::gradients (/1), one thread.
// Run: bench_coupling --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/coupling/interpolation.hpp"
#include "kernels/drag.hpp"
#include "kernels/drag_simd.hpp"
#include "kernels/gas_sample_simd.hpp"
#include "kernels/measuring_stencil_simd.hpp"
#include "kernels/simd_arch.hpp"
#include "kernels/sphere_lens_simd.hpp"

namespace {

using namespace slugflow;

void BM_DragBeta(benchmark::State& state) {
  const bool simd = state.range(0) != 0;
  const std::size_t n = 11000;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> e(0.36, 1.0), w(0.0, 30.0);
  std::vector<double> radius(n, 0.002), eps(n), slip(n), beta(n);
  for (std::size_t i = 0; i < n; ++i) {
    eps[i] = e(rng);
    slip[i] = w(rng);
  }
  const DragParams prm{1.205, 1.0e-5};
  for (auto _ : state) {
    if (simd) {
      di_felice_beta_batch<DragArch>(prm, radius.data(), eps.data(), slip.data(), beta.data(), n);
    } else {
      for (std::size_t i = 0; i < n; ++i) beta[i] = di_felice_beta(prm, radius[i], eps[i], slip[i]);
    }
    benchmark::DoNotOptimize(beta.data());
    benchmark::ClobberMemory();
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(simd ? DragArch::name() : "scalar");
}
BENCHMARK(BM_DragBeta)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

void BM_LsqGradients(benchmark::State& state) {
  const bool by_axis = state.range(0) != 0;
  CellLattice g;
  g.n[0] = 180, g.n[1] = 1, g.n[2] = 7;
  g.h[0] = 0.01, g.h[1] = 0.013, g.h[2] = 0.05 / 7;
  g.periodic[0] = g.periodic[1] = true;
  const LsqGradient grad(g);
  const std::size_t nc = g.cells();
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<std::vector<double>> fields(4, std::vector<double>(nc));
  for (auto& f : fields)
    for (double& v : f) v = u(rng);
  std::vector<std::vector<Vec3d>> out(4, std::vector<Vec3d>(nc));
  for (auto _ : state) {
    for (std::size_t q = 0; q < fields.size(); ++q) {
      if (by_axis) {
        grad.gradients(fields[q], out[q].data(), 0, nc);
      } else {
        for (std::size_t c = 0; c < nc; ++c) out[q][c] = grad.gradient(fields[q], c);
      }
      benchmark::DoNotOptimize(out[q].data());
    }
    benchmark::ClobberMemory();
  }
  state.counters["cells_per_s"] =
      benchmark::Counter(static_cast<double>(nc * fields.size()), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(by_axis ? "by axis" : "per cell");
}
BENCHMARK(BM_LsqGradients)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

void BM_FluidForces(benchmark::State& state) {
  const bool simd = state.range(0) != 0;
  const std::size_t n = 11000, cells = 1260;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> radius(n, 0.002), eps(n), beta(n), sx(n), sy(n), sz(n), inv_mass(n, 1.0 / 4.4e-5);
  std::vector<double> grad_p(3 * cells), out[6];
  std::vector<std::int32_t> cell(n);
  for (std::size_t i = 0; i < n; ++i) {
    eps[i] = 0.36 + 0.64 * u(rng), beta[i] = 1e-3 * u(rng);
    sx[i] = 10 * u(rng), sy[i] = 0.0, sz[i] = u(rng) - 0.5;
    cell[i] = static_cast<std::int32_t>(cells * i / n);  // Morton-sorted particles: neighbours share cells
  }
  for (double& g : grad_p) g = 1e3 * (u(rng) - 0.5);
  for (auto& o : out) o.assign(n, 0.0);
  FluidForceParams fp;
  fp.gravity[2] = -9.81;
  fp.mean_gradient = 4.1e3;
  auto forces = simd ? &fluid_forces_batch<DragArch> : &fluid_forces;
  for (auto _ : state) {
    forces(fp, radius.data(), eps.data(), beta.data(), sx.data(), sy.data(), sz.data(), cell.data(), grad_p.data(),
           inv_mass.data(), n, out[0].data(), out[1].data(), out[2].data(), out[3].data(), out[4].data(),
           out[5].data());
    benchmark::DoNotOptimize(out[0].data());
    benchmark::ClobberMemory();
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(simd ? DragArch::name() : "scalar");
}
BENCHMARK(BM_FluidForces)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

// The scalar loop with GCC's vectoriser off: GCC 12 if-converts and
// vectorises the flat reference loop itself (/0 runs as fast as /1).
__attribute__((optimize("no-tree-vectorize"))) void lens_volumes_unvectorised(double ra, const double* rb,
                                                                               double* values, std::size_t n) {
  for (std::size_t e = 0; e < n; ++e) values[e] = sphere_intersection_volume(ra, rb[e], std::sqrt(values[e]));
}

// range(0): 0 = scalar reference as compiled (auto-vectorised), 1 = xsimd, 2 = scalar, vectoriser off.
void BM_SphereLens(benchmark::State& state) {
  const int variant = static_cast<int>(state.range(0));
  const bool simd = variant == 1;
  const std::size_t n = 88000;
  const double ra = 0.006, rb = 0.002;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> d(0.0, ra + rb);
  std::vector<double> dist2(n), values(n), radius(n, rb);
  for (auto& v : dist2) v = std::pow(d(rng), 2);
  for (auto _ : state) {
    std::copy(dist2.begin(), dist2.end(), values.begin());
    if (simd) {
      sphere_intersection_volumes_from_dist2<NativeArch>(ra, radius.data(), values.data(), n);
    } else if (variant == 2) {
      lens_volumes_unvectorised(ra, radius.data(), values.data(), n);
    } else {
      for (std::size_t e = 0; e < n; ++e) values[e] = sphere_intersection_volume(ra, radius[e], std::sqrt(values[e]));
    }
    benchmark::DoNotOptimize(values.data());
    benchmark::ClobberMemory();
  }
  state.counters["pairs_per_s"] = benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(simd ? NativeArch::name() : variant == 2 ? "scalar, no vectoriser" : "scalar");
}
BENCHMARK(BM_SphereLens)->Arg(0)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMicrosecond);

// The porosity's stencil on the paper's gas grid (180 x 1 x 7 cells, 6 slots
// per particle) and 11 000 particles of R = 2 mm at random in the channel.
struct PaperGridParticles {
  static constexpr std::size_t n = 11000;
  MeasuringStencil st;
  std::vector<double> pos[3], radius = std::vector<double>(n, 0.002);
  PaperGridParticles() {
    const int cells[3] = {180, 1, 7};
    const double len[3] = {1.8, 0.013, 0.05};
    for (int a = 0; a < 3; ++a)
      st.axis[a] =
          make_stencil_axis(lattice_axis(0.0, len[a] / cells[a], cells[a], a < 2), st.measuring_radius + 0.002);
    std::mt19937_64 rng(3);
    for (int a = 0; a < 3; ++a) {
      std::uniform_real_distribution<double> u(a == 2 ? 0.002 : 0.0, a == 2 ? len[a] - 0.002 : len[a]);
      for (std::size_t q = 0; q < n; ++q) pos[a].push_back(u(rng));
    }
  }
  std::size_t slots() const { return static_cast<std::size_t>(st.slots()); }
};

// The porosity's stencil search and lenses per particle on the paper's gas grid
// (180 x 1 x 7 cells, 6 slots per particle), 11 000 particles at random in the
// channel, in blocks of 256 as compute_porosity calls it: the scalar reference
// measuring_lenses vs measuring_lenses_batch. range(0): 0 scalar, 1 xsimd.
void BM_MeasuringStencil(benchmark::State& state) {
  const bool simd = state.range(0) != 0;
  const PaperGridParticles d;
  const std::size_t n = d.n, block = 256, slots = d.slots();
  const MeasuringStencil& st = d.st;
  const auto& pos = d.pos;
  const auto& radius = d.radius;
  std::vector<double> cell(slots * block), volume(slots * block);
  for (auto _ : state) {
    for (std::size_t b0 = 0; b0 < n; b0 += block) {
      const std::size_t m = std::min(block, n - b0);
      if (simd) {
        measuring_lenses_batch<NativeArch>(st, pos[0].data() + b0, pos[1].data() + b0, pos[2].data() + b0,
                                           radius.data() + b0, m, cell.data(), volume.data(), block);
      } else {
        for (std::size_t l = 0; l < m; ++l)
          measuring_lenses(st, pos[0][b0 + l], pos[1][b0 + l], pos[2][b0 + l], radius[b0 + l], cell.data() + l,
                           volume.data() + l, block);
      }
      benchmark::DoNotOptimize(volume.data());
      benchmark::ClobberMemory();
    }
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(simd ? NativeArch::name() : "scalar");
}
BENCHMARK(BM_MeasuringStencil)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

// The hits of the stencils above (the lenses of every block evaluated once,
// outside the timed loop) packed per block into its run, as compute_porosity
// does: the scalar reference compact_lenses vs compact_lenses_batch.
// range(0): 0 scalar, 1 xsimd.
void BM_CompactLenses(benchmark::State& state) {
  const bool simd = state.range(0) != 0;
  const PaperGridParticles d;
  const std::size_t n = d.n, block = 256, slots = d.slots(), blocks = (n + block - 1) / block;
  const MeasuringStencil& st = d.st;
  const auto& pos = d.pos;
  const auto& radius = d.radius;
  std::vector<double> cell(blocks * slots * block), volume(blocks * slots * block);
  for (std::size_t b = 0; b < blocks; ++b)
    measuring_lenses_batch<NativeArch>(
        st, pos[0].data() + b * block, pos[1].data() + b * block, pos[2].data() + b * block, radius.data() + b * block,
        std::min(block, n - b * block), cell.data() + b * slots * block, volume.data() + b * slots * block, block);
  std::vector<std::int32_t> out_cell(slots * n), entries(n);
  std::vector<double> out_volume(slots * n), out_weight(slots * n);
  auto centre = [](std::size_t) { return std::int32_t{0}; };
  std::size_t total = 0;
  for (auto _ : state) {
    total = 0;
    for (std::size_t b = 0; b < blocks; ++b) {
      const std::size_t b0 = b * block, m = std::min(block, n - b0), at = b0 * slots;
      const double* c = cell.data() + b0 * slots;
      const double* v = volume.data() + b0 * slots;
      total +=
          simd ? compact_lenses_batch<NativeArch>(c, v, block, slots, m, centre, out_cell.data() + at,
                                                  out_volume.data() + at, out_weight.data() + at, entries.data() + b0)
               : compact_lenses(c, v, block, slots, m, centre, out_cell.data() + at, out_volume.data() + at,
                                out_weight.data() + at, entries.data() + b0);
    }
    benchmark::DoNotOptimize(out_weight.data());
    benchmark::ClobberMemory();
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["entries_per_particle"] = static_cast<double>(total) / static_cast<double>(n);
  state.SetLabel(simd ? NativeArch::name() : "scalar");
}
BENCHMARK(BM_CompactLenses)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

// The gas at the particles (cell, ε and slip from the cell values and
// gradients) on the paper's grid, 11 000 particles at random in the channel,
// in blocks of 256 as the coupling calls it: the scalar reference sample_gas vs
// sample_gas_batch. range(0): 0 scalar, 1 xsimd by gathers, 2 xsimd by the
// cells' rows (GasCellFields::rows; AVX-512, else gathers too); range(1): 0 the
// particles in random order, 1 sorted by x slab and z (as the engine's Morton
// order keeps neighbours in memory in nearby cells).
void BM_GasSample(benchmark::State& state) {
  const int mode = static_cast<int>(state.range(0));  // 0 scalar, 1 gathers, 2 rows
  const bool simd = mode != 0, sorted = state.range(1) != 0;
  const std::size_t n = 11000, block = 256, cells = 180 * 7;
  const int nc[3] = {180, 1, 7};
  const double len[3] = {1.8, 0.013, 0.05};
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> field[3], grad[3];
  for (int q = 0; q < 3; ++q) {
    for (std::size_t c = 0; c < cells; ++c) field[q].push_back(u(rng));
    for (std::size_t c = 0; c < 3 * cells; ++c) grad[q].push_back(u(rng));
  }
  GasCellFields f{field[0].data(), nullptr, field[1].data(), field[2].data(), grad[0].data(), nullptr,
                  grad[1].data(),  grad[2].data(), {}, 0.36};
  for (int a = 0; a < 3; ++a) f.axis[a] = lattice_axis(0.0, len[a] / nc[a], nc[a], a < 2);
  aligned_vector<double> rows(16 * cells);
  for (std::size_t c = 0; c < cells; ++c) pack_gas_row(f, c, rows.data() + 16 * c);
  if (mode == 2) f.rows = rows.data();
  std::vector<double> pos[3], vel[3];
  for (int a = 0; a < 3; ++a)
    for (std::size_t q = 0; q < n; ++q) {
      pos[a].push_back(u(rng) * len[a]);
      vel[a].push_back(u(rng));
    }
  if (sorted) {  // the engine's particles are Morton-sorted: neighbours in memory share cells
    std::vector<std::size_t> order(n);
    for (std::size_t q = 0; q < n; ++q) order[q] = q;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return std::pair{static_cast<int>(pos[0][a] / 0.005), pos[2][a]} <
             std::pair{static_cast<int>(pos[0][b] / 0.005), pos[2][b]};
    });
    for (int a = 0; a < 3; ++a) {
      std::vector<double> p(n);
      for (std::size_t q = 0; q < n; ++q) p[q] = pos[a][order[q]];
      pos[a] = p;
    }
  }
  alignas(64) std::int32_t cell[block];
  alignas(64) double eps[block], sx[block], sy[block], sz[block];
  for (auto _ : state) {
    for (std::size_t b0 = 0; b0 < n; b0 += block) {
      const std::size_t m = std::min(block, n - b0);
      if (simd) {
        sample_gas_batch<NativeArch>(f, pos[0].data() + b0, pos[1].data() + b0, pos[2].data() + b0, vel[0].data() + b0,
                                     vel[1].data() + b0, vel[2].data() + b0, m, cell, eps, sx, sy, sz);
      } else {
        for (std::size_t l = 0; l < m; ++l) {
          const std::size_t q = b0 + l;
          const GasSample g = sample_gas(f, {pos[0][q], pos[1][q], pos[2][q]}, {vel[0][q], vel[1][q], vel[2][q]});
          cell[l] = g.cell, eps[l] = g.eps, sx[l] = g.slip.x, sy[l] = g.slip.y, sz[l] = g.slip.z;
        }
      }
      benchmark::DoNotOptimize(sx);
      benchmark::ClobberMemory();
    }
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(fmt::format("{}{}{}", simd ? NativeArch::name() : "scalar", mode == 2 ? " rows" : "",
                             sorted ? ", sorted" : ", random order"));
}
BENCHMARK(BM_GasSample)->ArgsProduct({{0, 1, 2}, {0, 1}})->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
