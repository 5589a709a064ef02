// The wall kernel, the integrator and the neighbour-build distance test: scalar
// reference vs xsimd kernel for each instruction set built, on the same data.
//
// Data: the paper's settled pile (SPEC §1). A 0.18 m section of the channel
// (1100 particles) is settled once per process as bench/bench_kernels.cpp does
// (Δt = 1e-5 s for 0.4 s), then tiled along the periodic x axis: 10 copies are
// the paper's 1.8 m channel with 11 000 particles, 91 copies a 16.4 m channel
// with 100 100 (the copies meet as the section met its own periodic image, so
// the tiled pile is as settled as the section). 100 steps at the paper's
// Δt = 2.5e-6 s load the contact history, and a final rebuild leaves the store
// Morton-sorted, as the engine keeps it. Everything is built outside the timed
// loops; one thread; real time. After each loop the kernel's result on fresh
// copies is checked against the scalar reference.
//
// Counters: particles_per_s (walls, kick, drift), candidates_per_s (distance
// test: candidate pairs examined), ns_per_particle.
// Run: bench_kernels_simd --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

#include "engine/dem.hpp"
#include "engine/neighbor.hpp"
#include "engine/scene.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/integrate.hpp"
#include "kernels/integrate_simd.hpp"
#include "kernels/neighbor_simd.hpp"
#include "kernels/walls_simd.hpp"

namespace {

using namespace slugflow;

constexpr int section_particles = 1100;
constexpr double section_length = 0.18;

// The full list: the candidate sweep below tests every pair from both sides and
// compares with the engine's list entry for entry.
Scene pile_scene(int particles, double length, double dt) {
  return load_scene("builtin:pile", {"domain.length=[" + std::to_string(length) + ", 0.013, 0.05]",
                                     "insert[0].count=" + std::to_string(particles), "time.dt=" + std::to_string(dt),
                                     "neighbor.list=\"full\""});
}

const ParticleStore& settled_section() {
  static std::unique_ptr<ParticleStore> cache;
  if (!cache) {
    DemSystem dem(pile_scene(section_particles, section_length, 1e-5));
    dem.run_steps(40000);
    cache = std::make_unique<ParticleStore>(dem.particles());
  }
  return *cache;
}

// The tiled pile of `copies` sections, at the paper's Δt, history loaded, sorted.
DemSystem& pile(int copies) {
  static std::map<int, std::unique_ptr<DemSystem>> cache;
  auto& slot = cache[copies];
  if (slot) return *slot;
  const ParticleStore& s = settled_section();
  ParticleStore p;
  for (int c = 0; c < copies; ++c)
    for (std::size_t i = 0; i < s.size(); ++i) {
      // wrapped into the section (positions may lie up to skin/2 outside it between builds), then shifted
      const double x = s.x[i] - std::floor(s.x[i] / section_length) * section_length;
      const std::size_t k = p.add(x + c * section_length, s.y[i], s.z[i], s.radius[i], 922.0);
      p.vx[k] = s.vx[i], p.vy[k] = s.vy[i], p.vz[k] = s.vz[i];
      p.wx[k] = s.wx[i], p.wy[k] = s.wy[i], p.wz[k] = s.wz[i];
      p.mass[k] = s.mass[i], p.inv_mass[k] = s.inv_mass[i], p.inv_inertia[k] = s.inv_inertia[i];
    }
  p.set_wall_count(2);
  slot = std::make_unique<DemSystem>(pile_scene(static_cast<int>(p.size()), copies * section_length, 2.5e-6),
                                     std::move(p));
  slot->run_steps(100);  // the contact history of the paper's Δt
  slot->rebuild_neighbors();
  slot->refresh_forces();
  return *slot;
}

int copies_for(std::int64_t particles) { return particles <= 11000 ? 10 : 91; }

// Owning copies of the fields a kernel touches, so a benchmark can run the
// scalar reference and the SIMD kernel on identical inputs.
struct Fields {
  std::vector<std::vector<double>> f;  // x y z vx vy vz wx wy wz fx fy fz tx ty tz radius mass inv_mass inv_inertia
  std::vector<std::vector<double>> wall_history;
  std::vector<double> x_build, y_build, z_build, force_x, max_overlap;
  std::vector<std::int32_t> contacts;
  std::size_t n = 0;

  explicit Fields(const ParticleStore& p) : n(p.size()) {
    for (const auto* v : {&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz, &p.wx, &p.wy, &p.wz, &p.fx, &p.fy, &p.fz, &p.tx,
                          &p.ty, &p.tz, &p.radius, &p.mass, &p.inv_mass, &p.inv_inertia})
      f.emplace_back(v->begin(), v->end());
    for (const auto& h : p.wall_history) wall_history.emplace_back(h.begin(), h.end());
    x_build.assign(p.x_build.begin(), p.x_build.end());
    y_build.assign(p.y_build.begin(), p.y_build.end());
    z_build.assign(p.z_build.begin(), p.z_build.end());
    force_x.assign(n, 0.0), max_overlap.assign(n, 0.0), contacts.assign(n, 0);
  }
  ParticleView view() {
    auto d = [&](int k) { return f[static_cast<std::size_t>(k)].data(); };
    return {n,    d(0),  d(1),  d(2),  d(3),  d(4),  d(5),  d(6),  d(7),  d(8),
            d(9), d(10), d(11), d(12), d(13), d(14), d(15), d(16), d(17), d(18)};
  }
  std::vector<double*> history() {
    std::vector<double*> h;
    for (auto& v : wall_history) h.push_back(v.data());
    return h;
  }
  ContactDiagnosticsView diag() { return {contacts.data(), max_overlap.data(), force_x.data()}; }
};

void rate_counters(benchmark::State& state, std::size_t n) {
  const double it = static_cast<double>(state.iterations());
  state.counters["particles_per_s"] = benchmark::Counter(it * static_cast<double>(n), benchmark::Counter::kIsRate);
  state.counters["ns_per_particle"] = benchmark::Counter(it * static_cast<double>(n) * 1e-9,
                                                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// ---- walls -------------------------------------------------------------------------
using WallKernel = void (*)(ParticleView, const Wall*, std::size_t, double* const*, const ContactParams&, std::size_t,
                            std::size_t, ContactDiagnosticsView);

void run_walls(benchmark::State& state, WallKernel kernel) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  DemSystem& dem = pile(copies_for(state.range(0)));
  const Fields initial(dem.particles());
  Fields d = initial;
  std::vector<double*> h = d.history();
  const std::vector<Wall>& walls = dem.walls();
  std::int64_t calls = 0;
  for (auto _ : state) {
    kernel(d.view(), walls.data(), walls.size(), h.data(), dem.contact_params(), 0, d.n, d.diag());
    benchmark::ClobberMemory();
    if (++calls % 64 == 0) {  // f accumulates and the history advances: back to the pile's values
      state.PauseTiming();
      d = initial;
      h = d.history();
      state.ResumeTiming();
    }
  }
  rate_counters(state, d.n);
  // one call on the pile's values against the scalar reference (1e-12 of the largest |f|)
  Fields a = initial, b = initial;
  std::vector<double*> ha = a.history(), hb = b.history();
  wall_contact_forces<MindlinTangential, ConstantTorqueRolling>(a.view(), walls.data(), walls.size(), ha.data(),
                                                                dem.contact_params(), 0, a.n, a.diag());
  kernel(b.view(), walls.data(), walls.size(), hb.data(), dem.contact_params(), 0, b.n, b.diag());
  std::int64_t touching = 0;
  for (std::int32_t c : b.contacts) touching += c;
  state.counters["wall_contacts_per_particle"] = static_cast<double>(touching) / static_cast<double>(b.n);
  // how the touching particles fall into batches of 8 (the AVX-512 width)
  std::int64_t busy = 0, busy_lanes = 0;
  for (std::size_t i = 0; i < b.n; i += 8) {
    std::int64_t lanes = 0;
    for (std::size_t l = i; l < std::min(b.n, i + 8); ++l) lanes += b.contacts[l] > 0;
    busy += lanes > 0;
    busy_lanes += lanes;
  }
  state.counters["batches8_with_contact"] = static_cast<double>(busy) / std::ceil(static_cast<double>(b.n) / 8.0);
  state.counters["lanes_touching_in_those"] = static_cast<double>(busy_lanes) / (8.0 * static_cast<double>(busy));
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < a.n; ++i) {
    scale = std::max(scale, std::abs(a.force_x[i]) + std::abs(a.f[11][i] - initial.f[11][i]));
    for (int k : {9, 10, 11}) worst = std::max(worst, std::abs(a.f[k][i] - b.f[k][i]));
  }
  if (!(worst <= 1e-12 * scale) || a.contacts != b.contacts)
    state.SkipWithError("the kernel disagrees with the scalar reference");
}

void BM_WallsScalar(benchmark::State& state) {
  run_walls(state, &wall_contact_forces<MindlinTangential, ConstantTorqueRolling>);
}
template <class Arch>
void BM_WallsSimd(benchmark::State& state) {
  run_walls(state, &wall_contact_forces_simd<Arch, MindlinTangential, ConstantTorqueRolling>);
}

// ---- integrator ------------------------------------------------------------------------
// The pile's kick: gravity, no fluid force (the coupled scene adds it).
using KickKernel = void (*)(ParticleView, double, const Gravity&, std::size_t, std::size_t, const NoFluidForce&);
using DriftKernel = Displacements (*)(ParticleView, const DriftReference&, double, std::size_t, std::size_t);

void run_kick(benchmark::State& state, KickKernel kernel) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  DemSystem& dem = pile(copies_for(state.range(0)));
  const Fields initial(dem.particles());
  Fields d = initial;
  const Gravity g{0.0, 0.0, -9.81};
  // v changes by ½Δt a per call; the loop's cost does not depend on the values
  for (auto _ : state) {
    kernel(d.view(), 1.25e-6, g, 0, d.n, NoFluidForce{});
    benchmark::ClobberMemory();
  }
  rate_counters(state, d.n);
  Fields a = initial, b = initial;
  half_kick(a.view(), 1.25e-6, g, 0, a.n, NoFluidForce{});
  kernel(b.view(), 1.25e-6, g, 0, b.n, NoFluidForce{});
  if (a.f != b.f) state.SkipWithError("the kick is not bitwise equal to the scalar reference");
}

// The drift of the default spread test (the displacements' box, BM_Drift*)
// and of the displacement test (the largest |Δ|², BM_DriftLargest*).
template <RebuildTest T>
void run_drift(benchmark::State& state, DriftKernel kernel) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  DemSystem& dem = pile(copies_for(state.range(0)));
  const Fields initial(dem.particles());
  Fields d = initial;
  double sink = 0;
  for (auto _ : state) {
    sink +=
        kernel(d.view(), {d.x_build.data(), d.y_build.data(), d.z_build.data()}, 2.5e-6, 0, d.n).since_build.spread2();
    benchmark::ClobberMemory();
  }
  benchmark::DoNotOptimize(sink);
  rate_counters(state, d.n);
  Fields a = initial, b = initial;
  const DisplacementBox ma =
      drift<T>(a.view(), {a.x_build.data(), a.y_build.data(), a.z_build.data()}, 2.5e-6, 0, a.n).since_build;
  const DisplacementBox mb =
      kernel(b.view(), {b.x_build.data(), b.y_build.data(), b.z_build.data()}, 2.5e-6, 0, b.n).since_build;
  if (a.f != b.f || std::memcmp(&ma, &mb, sizeof ma) != 0)
    state.SkipWithError("the drift is not bitwise equal to the scalar reference");
}

void BM_KickScalar(benchmark::State& state) { run_kick(state, &half_kick<Gravity, NoFluidForce>); }
template <class Arch>
void BM_KickSimd(benchmark::State& state) {
  run_kick(state, &half_kick_simd<Arch, Gravity, NoFluidForce>);
}
void BM_DriftScalar(benchmark::State& state) { run_drift<RebuildTest::spread>(state, &drift<RebuildTest::spread>); }
template <class Arch>
void BM_DriftSimd(benchmark::State& state) {
  run_drift<RebuildTest::spread>(state, &drift_simd<Arch, RebuildTest::spread>);
}
void BM_DriftLargestScalar(benchmark::State& state) {
  run_drift<RebuildTest::displacement>(state, &drift<RebuildTest::displacement>);
}
template <class Arch>
void BM_DriftLargestSimd(benchmark::State& state) {
  run_drift<RebuildTest::displacement>(state, &drift_simd<Arch, RebuildTest::displacement>);
}

// ---- neighbour-build distance test ------------------------------------------------------
// The candidate runs of every particle, as engine/neighbor.cpp forms them from
// the builder's cell grid: per stencil cell for the scalar reference, merged
// runs of adjacent cells for the SIMD kernel. The store is sorted by cell, so
// the candidates are the identity (contiguous loads); Arg 1 = 1 passes them
// through an index array instead (the gather path of an unsorted store, here
// on sorted data, so the gathers hit cache as they would after a recent sort).
struct Runs {
  std::vector<std::int32_t> cell_start, identity;
  std::vector<std::int32_t> out;
  std::int64_t candidates = 0, accepted = 0;
};

Runs make_runs(DemSystem& dem) {
  const ParticleStore& p = dem.particles();
  const CellGrid& grid = dem.neighbor_builder().grid();
  Runs r;
  r.cell_start.assign(grid.cell_count() + 1, 0);
  std::int32_t last = -1;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const std::int32_t c = grid.rank_of(p.x[i], p.y[i], p.z[i]);
    if (c < last) throw std::runtime_error("bench: the store is not sorted by cell");
    last = c;
    ++r.cell_start[static_cast<std::size_t>(c) + 1];
  }
  std::partial_sum(r.cell_start.begin(), r.cell_start.end(), r.cell_start.begin());
  r.identity.resize(p.size());
  std::iota(r.identity.begin(), r.identity.end(), 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const std::int32_t c = grid.rank_of(p.x[i], p.y[i], p.z[i]);
    for (const std::int32_t* s = grid.stencil_begin(c); s != grid.stencil_end(c); ++s)
      r.candidates += r.cell_start[*s + 1] - r.cell_start[*s];
  }
  r.out.resize(static_cast<std::size_t>(r.candidates));
  return r;
}

template <bool Simd, class Arch>
std::int64_t sweep(const ParticleStore& p, const CellGrid& grid, const Box& box, double skin, Runs& r,
                   const std::int32_t* index) {
  const CandidateFields c{p.x.data(), p.y.data(), p.z.data(), p.radius.data()};
  std::int32_t* out = r.out.data();
  std::int64_t found = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const NeighborQuery q{p.x[i], p.y[i], p.z[i], p.radius[i], static_cast<std::int32_t>(i), skin};
    const std::int32_t cell = grid.rank_of(p.x[i], p.y[i], p.z[i]);
    const std::int32_t* s = grid.stencil_begin(cell);
    const std::int32_t* const s_end = grid.stencil_end(cell);
    if constexpr (Simd) {
      while (s != s_end) {
        const std::size_t kb = static_cast<std::size_t>(r.cell_start[*s]);
        std::int32_t ke = r.cell_start[*s + 1];
        for (++s; s != s_end && r.cell_start[*s] == ke; ++s) ke = r.cell_start[*s + 1];
        found += accept_candidates_simd<Arch>(c, box, q, index, kb, static_cast<std::size_t>(ke), out + found);
      }
    } else {
      for (; s != s_end; ++s)
        found += accept_candidates(c, box, q, index ? index : r.identity.data(),
                                   static_cast<std::size_t>(r.cell_start[*s]),
                                   static_cast<std::size_t>(r.cell_start[*s + 1]), out + found);
    }
  }
  return found;
}

template <bool Simd, class Arch>
void run_candidates(benchmark::State& state) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  DemSystem& dem = pile(copies_for(state.range(0)));
  const bool indexed = state.range(1) != 0;
  const ParticleStore& p = dem.particles();
  const CellGrid& grid = dem.neighbor_builder().grid();
  Runs r = make_runs(dem);
  const std::int32_t* index = indexed ? r.identity.data() : nullptr;
  const double skin = dem.neighbor_builder().skin();
  std::int64_t found = 0;
  for (auto _ : state) {
    found = sweep<Simd, Arch>(p, grid, dem.box(), skin, r, index);
    benchmark::ClobberMemory();
  }
  const double it = static_cast<double>(state.iterations());
  state.counters["candidates_per_s"] =
      benchmark::Counter(it * static_cast<double>(r.candidates), benchmark::Counter::kIsRate);
  rate_counters(state, p.size());
  state.counters["candidates_per_particle"] = static_cast<double>(r.candidates) / static_cast<double>(p.size());
  state.counters["accepted_per_particle"] = static_cast<double>(found) / static_cast<double>(p.size());
  // the list against the scalar reference and the engine's own list, entry for entry
  Runs ref = r;
  const std::int64_t ref_found = sweep<false, Arch>(p, grid, dem.box(), skin, ref, nullptr);
  const std::vector<std::int32_t>& engine = dem.neighbor_list().neighbor;
  if (found != ref_found || !std::equal(ref.out.begin(), ref.out.begin() + found, r.out.begin()) ||
      static_cast<std::size_t>(found) != engine.size() || !std::equal(engine.begin(), engine.end(), r.out.begin()))
    state.SkipWithError("the distance test disagrees with the scalar reference or the engine's list");
}

void BM_NeighborTestScalar(benchmark::State& state) { run_candidates<false, xsimd::default_arch>(state); }
template <class Arch>
void BM_NeighborTestSimd(benchmark::State& state) {
  run_candidates<true, Arch>(state);
}

// The whole Verlet-list build (wrap, bin, sort, permute, both distance passes,
// history carry-over), scalar vs SIMD distance test; Arg 1 = 1: SIMD.
void BM_NeighborBuild(benchmark::State& state) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  DemSystem& dem = pile(copies_for(state.range(0)));
  ParticleStore p = dem.particles();
  NeighborList list = dem.neighbor_list();
  NeighborBuilder builder(dem.box(), 0.002, dem.neighbor_builder().skin(), 1);
  builder.set_simd(state.range(1) != 0);
  for (auto _ : state) {
    builder.build(p, list);
    benchmark::ClobberMemory();
  }
  rate_counters(state, p.size());
  if (list.neighbor != dem.neighbor_list().neighbor) state.SkipWithError("the list differs from the engine's");
}

// ---- registration ------------------------------------------------------------------------
void sizes(benchmark::internal::Benchmark* b) {
  for (std::int64_t n : {11000, 100100}) b->Arg(n);
  b->Unit(benchmark::kMicrosecond)->UseRealTime();
}
void sizes_indexed(benchmark::internal::Benchmark* b) {
  for (std::int64_t n : {11000, 100100})
    for (std::int64_t indexed : {0, 1}) b->Args({n, indexed});
  b->Unit(benchmark::kMicrosecond)->UseRealTime();
}

#define SLUGFLOW_SIMD_BENCH(name, apply)                            \
  BENCHMARK(BM_##name##Scalar)->Apply(apply);                       \
  SLUGFLOW_SIMD_BENCH_AVX2(name, apply)                             \
  SLUGFLOW_SIMD_BENCH_AVX512(name, apply)
#if XSIMD_WITH_AVX2
#define SLUGFLOW_SIMD_BENCH_AVX2(name, apply) BENCHMARK_TEMPLATE(BM_##name##Simd, xsimd::avx2)->Apply(apply);
#else
#define SLUGFLOW_SIMD_BENCH_AVX2(name, apply)
#endif
#if XSIMD_WITH_AVX512F
#define SLUGFLOW_SIMD_BENCH_AVX512(name, apply) BENCHMARK_TEMPLATE(BM_##name##Simd, xsimd::avx512f)->Apply(apply);
#else
#define SLUGFLOW_SIMD_BENCH_AVX512(name, apply)
#endif

SLUGFLOW_SIMD_BENCH(Walls, sizes)
SLUGFLOW_SIMD_BENCH(Kick, sizes)
SLUGFLOW_SIMD_BENCH(Drift, sizes)
SLUGFLOW_SIMD_BENCH(DriftLargest, sizes)
SLUGFLOW_SIMD_BENCH(NeighborTest, sizes_indexed)
BENCHMARK(BM_NeighborBuild)->Apply(sizes_indexed)->ArgNames({"n", "simd"});

}  // namespace

BENCHMARK_MAIN();
