// DEM benchmarks on the paper's settled pile (SPEC §1: d = 4 mm, the
// 0.013 m x 0.05 m channel, Hertz–Mindlin with rolling friction, skin 0.5 d,
// Δt = 2.5e-6 s). The pile is settled once per process (at Δt = 1e-5 s for
// 0.4 s), outside every timed loop; each benchmark then times steps at the
// paper's Δt and reports ns per particle-step.
//   Arg 0: particles (1222 = a 0.2 m section, 11000 = the paper's 1.8 m channel)
//   Arg 1: threads
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "engine/dem.hpp"
#include "engine/near_list.hpp"
#include "engine/scene.hpp"
#include "kernels/simd_arch.hpp"

namespace {

using namespace slugflow;

// near_skin < 0: the scene's default near list (neighbor.near_skin).
Scene pile_scene(int particles, double dt, int sort_interval = 1, bool simd = true, bool half_list = true,
                 bool float_laws = false, double near_skin = -1) {
  const double length = 1.8 * particles / 11000.0;
  std::vector<std::string> o = {"domain.length=[" + std::to_string(length) + ", 0.013, 0.05]",
                                "insert[0].count=" + std::to_string(particles),
                                "time.dt=" + std::to_string(dt),
                                "neighbor.sort_interval=" + std::to_string(sort_interval),
                                std::string("kernels.simd=") + (simd ? "true" : "false"),
                                std::string("neighbor.list=") + (half_list ? "\"half\"" : "\"full\""),
                                std::string("kernels.pair_precision=") + (float_laws ? "\"float\"" : "\"double\"")};
  if (near_skin >= 0) o.push_back("neighbor.near_skin=" + std::to_string(near_skin));
  return load_scene("builtin:pile", o);
}

// The largest speed a settled pile may show after the timed steps [m/s].
constexpr double kAtRest = 0.2;

// The settled pile for a particle count, made once.
const ParticleStore& settled_pile(int particles) {
  static std::map<int, std::unique_ptr<ParticleStore>> cache;
  auto& slot = cache[particles];
  if (!slot) {
    DemSystem dem(pile_scene(particles, 1e-5));
    dem.run_steps(40000);
    slot = std::make_unique<ParticleStore>(dem.particles());
  }
  return *slot;
}

void set_counters(benchmark::State& state, std::size_t particles, const DemSystem& dem) {
  const double ps = static_cast<double>(state.iterations()) * static_cast<double>(particles);
  state.counters["particle_steps_per_s"] = benchmark::Counter(ps, benchmark::Counter::kIsRate);
  state.counters["ns_per_particle_step"] =
      benchmark::Counter(ps * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["contacts_per_particle"] =
      2.0 * static_cast<double>(dem.snapshot().pair_contacts) / static_cast<double>(particles);
}

// The timed steps, with the step counters and where they went: µs per step in
// each phase, and the share of steps whose blocks were split by work
// (DemSystem::weighted_run_steps).
void time_steps(benchmark::State& state, DemSystem& dem) {
  const PhaseTimes before = dem.phase_times();
  const std::int64_t weighted_before = dem.weighted_run_steps();
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size(), dem);
  const auto b = before.rows();
  const auto a = dem.phase_times().rows();
  const double steps = static_cast<double>(state.iterations());
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].second > b[i].second)
      state.counters[std::string("us_") + a[i].first] = (a[i].second - b[i].second) * 1e6 / steps;
  state.counters["weighted_step_share"] = static_cast<double>(dem.weighted_run_steps() - weighted_before) / steps;
}

// The full DEM step (kick, drift, displacement test, rebuild when due, pair and
// wall contacts, kick) on the settled pile. Arg 2: 1 = SIMD pair kernel, 0 = scalar.
void BM_DemStep_SettledPile(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(1)));
  DemSystem dem(pile_scene(n, 2.5e-6, 1, state.range(2) != 0), settled_pile(n));
  dem.run_steps(100);  // warm caches and the history
  time_steps(state, dem);
  // the pile must still be at rest: a benchmark of a blown-up state is void. (A
  // few surface particles creep once the history restarts at zero: 0.067 m/s at
  // the most, ~8000 steps in, the same with either list; a blow-up is faster.)
  if (dem.snapshot().max_speed > kAtRest) state.SkipWithError("the pile is not at rest");
}
BENCHMARK(BM_DemStep_SettledPile)->ArgsProduct({{1222, 11000}, {1, 2}, {0, 1}})->Unit(benchmark::kMicrosecond)->UseRealTime();

#if SLUGFLOW_FLOAT_PAIR_LAWS
// The same step (SIMD kernels) with the pair kernel's laws in single precision
// (kernels.pair_precision = "float"). Arg 0: threads.
void BM_DemStep_SettledPileFloatLaws(benchmark::State& state) {
  const int n = 11000;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  DemSystem dem(pile_scene(n, 2.5e-6, 1, true, true, true), settled_pile(n));
  dem.run_steps(100);
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size(), dem);
  if (dem.snapshot().max_speed > kAtRest) state.SkipWithError("the pile is not at rest");
}
BENCHMARK(BM_DemStep_SettledPileFloatLaws)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
#endif

// The same step (SIMD kernels) with the near list's reach set, in µm (0: no
// near list, the pair kernel walks the whole Verlet list; the default is 200 =
// 0.05 d; engine/near_list.hpp). The pile is at rest, so this is the near
// list's gain without its rebuilds. Arg 0: near skin [µm], Arg 1: threads.
void BM_DemStep_SettledPileNearSkin(benchmark::State& state) {
  const int n = 11000;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(1)));
  DemSystem dem(pile_scene(n, 2.5e-6, 1, true, true, false, 1e-6 * static_cast<double>(state.range(0))),
                settled_pile(n));
  dem.run_steps(100);
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size(), dem);
  state.counters["near_entries_per_particle"] =
      static_cast<double>(dem.near_list().entries()) / static_cast<double>(dem.particles().size());
  state.counters["wall_run_fraction"] =  // the particles the wall kernel runs over
      state.range(0) == 0
          ? 1.0
          : static_cast<double>(dem.near_list().wall_run_particles()) / static_cast<double>(dem.particles().size());
  if (dem.snapshot().max_speed > kAtRest) state.SkipWithError("the pile is not at rest");
}
BENCHMARK(BM_DemStep_SettledPileNearSkin)
    ->ArgsProduct({{0, 80, 200, 400}, {1, 2}})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

// The same step with the full neighbour list (neighbor.list = "full": each pair
// evaluated from both sides) instead of the default half list; the ratio to
// BM_DemStep_SettledPile/11000/{threads}/{simd} is the half list's gain.
// Arg 0: threads, Arg 1: 1 = SIMD, 0 = scalar.
void BM_DemStep_SettledPileFullList(benchmark::State& state) {
  constexpr int n = 11000;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  DemSystem dem(pile_scene(n, 2.5e-6, 1, state.range(1) != 0, false), settled_pile(n));
  dem.run_steps(100);
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size(), dem);
  if (dem.snapshot().max_speed > kAtRest) state.SkipWithError("the pile is not at rest");
}
BENCHMARK(BM_DemStep_SettledPileFullList)->ArgsProduct({{1, 2}, {0, 1}})->Unit(benchmark::kMicrosecond)->UseRealTime();

// Locality: the settled pile with its particles stored in a random order, then
// either never re-sorted (neighbor.sort_interval = 0: the list indexes memory at
// random) or Morton-sorted at the first build (sort_interval = 1, the default),
// SIMD kernels. The pile is at rest, so no rebuild falls in the timed steps:
// this is the price of a lost order, not of a re-sort (BM_NeighborBuild has
// that). Arg 0: threads, Arg 1: sort interval.
void BM_DemStep_ShuffledPile(benchmark::State& state) {
  constexpr int n = 11000;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  ParticleStore shuffled = settled_pile(n);
  std::vector<std::int32_t> order(shuffled.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(3));
  shuffled.permute(order);
  DemSystem dem(pile_scene(n, 2.5e-6, static_cast<int>(state.range(1))), shuffled);
  dem.run_steps(100);
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size(), dem);
  if (dem.snapshot().max_speed > kAtRest) state.SkipWithError("the pile is not at rest");
}
BENCHMARK(BM_DemStep_ShuffledPile)->ArgsProduct({{1, 2}, {0, 1}})->Unit(benchmark::kMicrosecond)->UseRealTime();

// Uneven work along the particle order: the settled pile's particles with
// x < 0.6 m (a third of the channel, at rest, ~4.7 contacts each) and, over the
// rest of the channel, particles on a loose lattice (4.5 mm apart in x, 6.5 mm
// in y and z: no contact, no near-list entry) that start to fall. Morton order
// runs along x at the coarse scale, so the dense particles are one contiguous
// run: a split by particle count would give one thread nearly all the
// contacts. Arg 0: threads.
ParticleStore half_dense_pile() {
  const ParticleStore& pile = settled_pile(11000);
  ParticleStore p;
  const double density = pile_scene(11000, 2.5e-6).material.density;
  constexpr double dense_end = 0.6;
  for (std::size_t i = 0; i < pile.size(); ++i)
    if (pile.x[i] < dense_end) p.add(pile.x[i], pile.y[i], pile.z[i], pile.radius[i], density);
  const double r = pile.radius[0];
  for (int i = 0; dense_end + 0.003 + 0.0045 * i < 1.8 - 0.003; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 7; ++k)
        p.add(dense_end + 0.003 + 0.0045 * i, 0.00325 + 0.0065 * j, 0.005 + 0.0065 * k, r, density);
  return p;
}
void BM_DemStep_HalfDensePile(benchmark::State& state) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  static const ParticleStore start = half_dense_pile();
  DemSystem dem(pile_scene(11000, 2.5e-6), start);
  dem.run_steps(100);
  time_steps(state, dem);
}
BENCHMARK(BM_DemStep_HalfDensePile)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

// The pair kernel alone, scalar vs SIMD on the same data: bench/bench_kernels.cpp.

// The neighbour build (wrap, bin, counting sort, permute, two-pass CSR fill,
// history carry-over) with and without the Morton re-sort. Arg 2: sort interval.
void BM_NeighborBuild(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(1)));
  DemSystem dem(pile_scene(n, 2.5e-6, static_cast<int>(state.range(2))), settled_pile(n));
  for (auto _ : state) dem.rebuild_neighbors();
  state.counters["particles_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(n), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_NeighborBuild)->ArgsProduct({{11000}, {1, 2}, {0, 1}})->Unit(benchmark::kMicrosecond)->UseRealTime();

// The near list's build from the settled pile's Verlet list (6.5 entries per
// particle, the developed slug's count too) at the default near skin, with the
// write-back of its histories that precedes every rebuild in the engine
// (engine/near_list.hpp; the wall runs not included). Arg 0: threads.
void BM_NearListBuild(benchmark::State& state) {
  constexpr int n = 11000;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  const Scene scene = pile_scene(n, 2.5e-6);
  DemSystem dem(scene, settled_pile(n));
  NeighborList& verlet = dem.neighbor_list();
  NearList near;
  near.build(dem.particles(), dem.box(), scene.near_skin, verlet, scene.simd);
  for (auto _ : state) near.build(dem.particles(), dem.box(), scene.near_skin, verlet, scene.simd);
  state.counters["verlet_entries_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(verlet.pairs()), benchmark::Counter::kIsRate);
  state.counters["near_entries_per_particle"] = static_cast<double>(near.entries()) / n;
}
BENCHMARK(BM_NearListBuild)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
