// The full coupled CFD-DEM step on the paper's slug scene (builtin:slug, SPEC §1:
// 11 000 particles, the 180 x 1 x 7 gas grid, gas solved every DEM step at
// Δt = 2.5e-6 s), and the DEM-only step on the same particles, for the issue-5
// target "coupled step ≤ 2x the DEM-only step".
//
// The scene is loaded as the command loads it, with the gas on from t = 0 (the
// scene itself settles 0.4 s without gas first: 160 000 steps, too long to set up
// a benchmark). After the set-up, 50 coupled steps warm up the gas solution,
// the caches and the contact history; then each iteration is one step. The
// DEM-only benchmark copies the particles of that warmed-up state into a
// DemSystem without gas. Both report ns per particle-step; the coupled one also
// the share of its time in porosity, drag (+ spreading) and the gas solve, and
// the mean SIMPLE iterations per gas step.
//   Arg 0: threads; BM_CoupledStep_Slug Arg 1: gas.concurrent (1, the default:
//   the gas solve overlaps the DEM step; 0: one phase after another). The two
//   settings run separate copies of the state, which evolve bitwise alike.
// The shares are of the summed phase times: with gas.concurrent they add up to
// more than the wall time.
// Run: bench_coupled --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <memory>
#include <string>
#include <vector>

#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"
#include "engine/scene.hpp"
#include "kernels/simd_arch.hpp"

namespace {

using namespace slugflow;

// The slug scene with the gas from t = 0, its solve alongside the DEM step or
// in turn, with the half (default) or the full neighbour list, with the pair
// kernel's float laws (kernels.pair_precision = "float"; AVX-512 builds), or
// without the near list (neighbor.near_skin = 0).
enum class Slug { concurrent, in_turn, full_list, float_laws, no_near_list };
constexpr int kSlugVariants = 5;
const Scene& slug_scene(Slug v = Slug::concurrent) {
  static std::unique_ptr<Scene> scenes[kSlugVariants];
  std::unique_ptr<Scene>& scene = scenes[static_cast<int>(v)];
  if (!scene) {
    std::vector<std::string> o = {"gas.start_time=0.0",
                                  v == Slug::in_turn ? "gas.concurrent=false" : "gas.concurrent=true"};
    if (v == Slug::full_list) o.push_back("neighbor.list=\"full\"");
    if (v == Slug::float_laws) o.push_back("kernels.pair_precision=\"float\"");
    if (v == Slug::no_near_list) o.push_back("neighbor.near_skin=0");
    scene = std::make_unique<Scene>(load_scene("builtin:slug", o));
  }
  return *scene;
}

// The warmed-up coupled state, made once per process and variant (the
// DEM-only benchmark starts from its particles).
struct Coupled {
  std::unique_ptr<DemSystem> dem;
  std::unique_ptr<CoupledSystem> coupled;
};
Coupled& warmed_up(Slug v = Slug::concurrent) {
  static Coupled systems[kSlugVariants];
  Coupled& c = systems[static_cast<int>(v)];
  if (!c.dem) {
    c.dem = std::make_unique<DemSystem>(slug_scene(v));
    c.coupled = std::make_unique<CoupledSystem>(*c.dem, slug_scene(v));
    c.coupled->run_steps(50);
  }
  return c;
}

void set_counters(benchmark::State& state, std::size_t particles) {
  const double ps = static_cast<double>(state.iterations()) * static_cast<double>(particles);
  state.counters["particle_steps_per_s"] = benchmark::Counter(ps, benchmark::Counter::kIsRate);
  state.counters["ns_per_particle_step"] =
      benchmark::Counter(ps * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void run_coupled_step(benchmark::State& state, Slug variant) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  Coupled& c = warmed_up(variant);
  const CouplingStats s0 = c.coupled->stats();
  const PhaseTimes t0 = c.dem->phase_times();
  std::int64_t simple_iterations = 0, momentum_sweeps = 0, pressure_sweeps = 0;
  for (auto _ : state) {
    c.coupled->step();
    const gas::SimpleStats& last = c.coupled->stats().last;
    simple_iterations += last.iterations;
    momentum_sweeps += last.momentum_linear_iterations;
    pressure_sweeps += last.pressure_linear_iterations;
  }
  const CouplingStats& s1 = c.coupled->stats();
  const PhaseTimes& t1 = c.dem->phase_times();
  set_counters(state, c.dem->particles().size());
  const double it = static_cast<double>(state.iterations());
  // shares of the wall time (the rest is the DEM step)
  auto share = [](double a, double b) { return benchmark::Counter(b - a, benchmark::Counter::kIsRate); };
  state.counters["porosity_share"] = share(t0.porosity, t1.porosity);
  state.counters["drag_share"] = share(t0.drag, t1.drag);
  state.counters["gas_share"] = share(t0.gas, t1.gas);
  state.counters["simple_iterations"] = static_cast<double>(simple_iterations) / it;
  // linear-solver iterations per step, summed over the SIMPLE iterations (and the momentum components)
  state.counters["momentum_sweeps"] = static_cast<double>(momentum_sweeps) / it;
  state.counters["pressure_sweeps"] = static_cast<double>(pressure_sweeps) / it;
  if (s1.gas_steps - s0.gas_steps != state.iterations()) state.SkipWithError("not one gas step per DEM step");
  if (!s1.last.converged) state.SkipWithError("the gas solve did not converge");
}
// Arg 0: threads; Arg 1: 1 = the gas solve alongside the DEM step, 0 = in turn.
void BM_CoupledStep_Slug(benchmark::State& state) {
  run_coupled_step(state, state.range(1) != 0 ? Slug::concurrent : Slug::in_turn);
}
BENCHMARK(BM_CoupledStep_Slug)->ArgsProduct({{1, 2}, {1, 0}})->Unit(benchmark::kMicrosecond)->UseRealTime();
// The same with the full neighbour list (the solve alongside). Arg: threads.
void BM_CoupledStep_SlugFullList(benchmark::State& state) { run_coupled_step(state, Slug::full_list); }
BENCHMARK(BM_CoupledStep_SlugFullList)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
#if SLUGFLOW_FLOAT_PAIR_LAWS
// The same with the pair kernel's float laws (the solve alongside). Arg: threads.
void BM_CoupledStep_SlugFloatLaws(benchmark::State& state) { run_coupled_step(state, Slug::float_laws); }
BENCHMARK(BM_CoupledStep_SlugFloatLaws)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
#endif
// The same without the near list (neighbor.near_skin = 0: the pair kernel
// walks the whole Verlet list; the solve alongside). Arg: threads.
void BM_CoupledStep_SlugNoNearList(benchmark::State& state) { run_coupled_step(state, Slug::no_near_list); }
BENCHMARK(BM_CoupledStep_SlugNoNearList)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

void run_dem_step(benchmark::State& state, bool half_list) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  Scene scene = slug_scene();
  scene.half_list = half_list;
  DemSystem dem(scene, warmed_up().dem->particles());  // same particles, no gas
  dem.run_steps(10);
  for (auto _ : state) dem.step();
  set_counters(state, dem.particles().size());
}
// Arg: threads.
void BM_DemStep_Slug(benchmark::State& state) { run_dem_step(state, true); }
BENCHMARK(BM_DemStep_Slug)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();
void BM_DemStep_SlugFullList(benchmark::State& state) { run_dem_step(state, false); }
BENCHMARK(BM_DemStep_SlugFullList)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

// The spherical-cell porosity alone (the cell search, the lens volumes, the
// weights and ε) on the warmed-up slug particles: the coupling's largest share
// after the DEM step. Arg: threads.
void BM_Porosity_Slug(benchmark::State& state) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(state.range(0)));
  Coupled& c = warmed_up();
  const Scene& scene = slug_scene();
  const PorosityOptions opt{PorosityModel::spherical_cell, scene.gas.measuring_diameter, scene.simd};
  PorosityField field = c.coupled->porosity();
  for (auto _ : state) compute_porosity(c.dem->particles(), c.coupled->lattice(), opt, field);
  set_counters(state, c.dem->particles().size());
  state.counters["weights_per_particle"] =
      static_cast<double>(field.cell.size()) / static_cast<double>(c.dem->particles().size());
}
BENCHMARK(BM_Porosity_Slug)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
