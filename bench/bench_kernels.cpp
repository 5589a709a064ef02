// Kernel benchmarks: the particle–particle contact kernel, scalar reference
// (kernels/contact_forces.hpp) vs the xsimd kernel (kernels/contact_forces_simd.hpp)
// for each instruction set built, on the same data: the paper's settled pile
// (SPEC §1; a 0.2 m section of the default channel, 1222 particles, settled at
// Δt = 1e-5 s for 0.4 s as bench/bench_dem.cpp does, then 100 steps at the
// paper's Δt = 2.5e-6 s to load the contact history). Everything is built once,
// outside the timed loops; one thread; real time.
//
// Each iteration is one kernel call over all particles. The call advances the
// tangential history by v_t Δt, so every 64 calls the history is reset to its
// initial value with the timer paused (64 calls move it by < 1e-8 m, against
// δt,max ~ 4e-7 m: the stick/slide mix stays that of the pile). After the loop
// the result of one call on the initial history is checked against the scalar
// reference (1e-12 of the largest |F|).
//
// Counters: list_pairs_per_s (listed neighbour pairs, touching or not),
// contacts_per_s (touching pairs), ns_per_particle.
//
// Second part, the sweep (BM_Sweep_*): every kernel of the step as a rate over
// particle count (1k, 10k, 100k, 1M) and packing, on a jittered simple-cubic
// lattice of the paper's particles (d = 4 mm) between two z walls, periodic in x, y:
//   dense:  spacing 0.995 d, jitter ±0.01 d: solid fraction 0.53, ~4 contacts and
//           18 list entries per particle (the settled pile has 4.7 and 13);
//   dilute: spacing 1.6 d, jitter ±0.32 d: solid fraction 0.13, contacts rare.
// Small random velocities and spins (±0.01 m/s, ±1 rad/s) so that the tangential
// and rolling paths run. Particles Morton-sorted (the engine's order after a build).
// One configuration is built at a time (the sweep is registered configuration by
// configuration), outside the timed loops; one thread, timed in CPU time (rates too).
// Run: bench_kernels --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//      bench_kernels --benchmark_filter=BM_Sweep    (the sweep alone)
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "engine/coupling/porosity.hpp"
#include "engine/dem.hpp"
#include "engine/scene.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/contact_forces_simd.hpp"
#include "kernels/drag.hpp"
#include "kernels/integrate.hpp"

namespace {

using namespace slugflow;

// The full list (each pair from both sides): the kernels below are timed on it,
// and on the half list derived from it (half_pile).
Scene pile_scene(int particles, double dt) {
  const double length = 1.8 * particles / 11000.0;
  return load_scene("builtin:pile", {"domain.length=[" + std::to_string(length) + ", 0.013, 0.05]",
                                     "insert[0].count=" + std::to_string(particles), "time.dt=" + std::to_string(dt),
                                     "neighbor.list=\"full\""});
}

// The kernel's inputs and outputs, owned here (copies of the engine's state).
struct PileData {
  std::size_t n = 0;
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, radius, mass, inv_mass, inv_inertia;
  std::vector<std::int32_t> offsets, neighbor, owner, contacts;
  std::vector<double> hist_x, hist_y, hist_z, hist0_x, hist0_y, hist0_z, max_overlap;
  std::vector<double> ref_fx, ref_fy, ref_fz;  // scalar reference on the initial history
  Box box;
  ContactParams cp;
  std::int64_t touching = 0;
  // float copies of v, ω, 1/m, 1/I (ParticleView::f32), for the float laws
  std::vector<float> f32;
  // half list: the crossing entries and the reactions
  bool half = false;
  NeighborList partners;

  ParticleView view() {
    return {n,         x.data(),  y.data(),      z.data(),    vx.data(),       vy.data(),          vz.data(),
            wx.data(), wy.data(), wz.data(),     fx.data(),   fy.data(),       fz.data(),          tx.data(),
            ty.data(), tz.data(), radius.data(), mass.data(), inv_mass.data(), inv_inertia.data(), f32.data(),
            n};
  }
  NeighborView list() {
    NeighborView v{offsets.data(), neighbor.data(), owner.data(), hist_x.data(), hist_y.data(), hist_z.data()};
    if (half) v.reactions = partners.view().reactions;
    return v;
  }
  ContactDiagnosticsView diag() { return {contacts.data(), max_overlap.data()}; }
  void reset_history() {
    std::copy(hist0_x.begin(), hist0_x.end(), hist_x.begin());
    std::copy(hist0_y.begin(), hist0_y.end(), hist_y.begin());
    std::copy(hist0_z.begin(), hist0_z.end(), hist_z.begin());
  }
};

// The settled pile, made once per process.
PileData& settled_pile(int particles) {
  static std::unique_ptr<PileData> cache;
  if (cache) return *cache;
  DemSystem settle(pile_scene(particles, 1e-5));
  settle.run_steps(40000);
  DemSystem dem(pile_scene(particles, 2.5e-6), settle.particles());
  dem.run_steps(100);  // the contact history of the paper's Δt
  auto d = std::make_unique<PileData>();
  const ParticleStore& p = dem.particles();
  auto copy = [](std::vector<double>& to, const auto& from) { to.assign(from.begin(), from.end()); };
  d->n = p.size();
  copy(d->x, p.x), copy(d->y, p.y), copy(d->z, p.z), copy(d->vx, p.vx), copy(d->vy, p.vy), copy(d->vz, p.vz);
  copy(d->wx, p.wx), copy(d->wy, p.wy), copy(d->wz, p.wz);
  copy(d->radius, p.radius), copy(d->mass, p.mass), copy(d->inv_mass, p.inv_mass), copy(d->inv_inertia, p.inv_inertia);
  for (auto* v : {&d->fx, &d->fy, &d->fz, &d->tx, &d->ty, &d->tz, &d->max_overlap}) v->assign(d->n, 0.0);
  d->contacts.assign(d->n, 0);
  d->f32.resize(8 * d->n);
  {
    const std::vector<double>* from[8] = {&d->vx, &d->vy, &d->vz,       &d->wx,
                                          &d->wy, &d->wz, &d->inv_mass, &d->inv_inertia};
    for (int f = 0; f < 8; ++f)
      for (std::size_t i = 0; i < d->n; ++i) d->f32[f * d->n + i] = static_cast<float>((*from[f])[i]);
  }
  const NeighborList& nl = dem.neighbor_list();
  d->offsets = nl.offsets, d->neighbor = nl.neighbor, d->owner = nl.owner;
  copy(d->hist0_x, nl.hist_x), copy(d->hist0_y, nl.hist_y), copy(d->hist0_z, nl.hist_z);
  d->hist_x = d->hist0_x, d->hist_y = d->hist0_y, d->hist_z = d->hist0_z;
  d->box = dem.box();
  d->cp = dem.contact_params();
  pair_contact_forces<MindlinTangential, ConstantTorqueRolling>(d->view(), d->list(), d->box, d->cp, 0, d->n,
                                                                d->diag());
  d->ref_fx = d->fx, d->ref_fy = d->fy, d->ref_fz = d->fz;
  for (std::int32_t c : d->contacts) d->touching += c;
  d->reset_history();
  cache = std::move(d);
  return *cache;
}

// The engine's fixed chunks (engine/dem.cpp): the half list is evaluated over them.
constexpr std::size_t kChunk = 256;

// The same pile with the half list: the entries j > i of the full one, with
// their history; the scalar full-list forces stay the reference (the two agree
// to rounding, tests/test_contact_simd.cpp).
PileData& half_pile() {
  static std::unique_ptr<PileData> cache;
  if (cache) return *cache;
  const PileData& full = settled_pile(1222);
  auto d = std::make_unique<PileData>(full);
  d->neighbor.clear(), d->hist0_x.clear(), d->hist0_y.clear(), d->hist0_z.clear();
  d->offsets.assign(1, 0);
  for (std::size_t i = 0; i < full.n; ++i) {
    for (std::int32_t k = full.offsets[i]; k < full.offsets[i + 1]; ++k) {
      if (static_cast<std::size_t>(full.neighbor[k]) <= i) continue;
      d->neighbor.push_back(full.neighbor[k]);
      d->hist0_x.push_back(full.hist0_x[k]), d->hist0_y.push_back(full.hist0_y[k]);
      d->hist0_z.push_back(full.hist0_z[k]);
    }
    d->offsets.push_back(static_cast<std::int32_t>(d->neighbor.size()));
  }
  d->hist_x = d->hist0_x, d->hist_y = d->hist0_y, d->hist_z = d->hist0_z;
  d->owner.resize(d->neighbor.size());
  fill_owners(d->offsets.data(), d->n, d->owner.data());
  d->half = true;
  d->partners.offsets = d->offsets, d->partners.neighbor = d->neighbor, d->partners.owner = d->owner;
  d->partners.chunk = kChunk;
  d->partners.index_partners(d->n);
  cache = std::move(d);
  return *cache;
}

using PairKernel = void (*)(ParticleView, NeighborView, const Box&, const ContactParams&, std::size_t, std::size_t,
                            ContactDiagnosticsView);

// One evaluation: the pair kernel; a half list as the engine runs it, over
// chunks of 256 particles, then the reactions that leave the chunks.
void evaluate_pairs(PileData& d, PairKernel kernel) {
  if (!d.half) {
    kernel(d.view(), d.list(), d.box, d.cp, 0, d.n, d.diag());
    return;
  }
  constexpr std::size_t chunk = kChunk;
  for (std::size_t b = 0; b < d.n; b += chunk)
    kernel(d.view(), d.list(), d.box, d.cp, b, std::min(d.n, b + chunk), d.diag());
  for (std::size_t b = 0; b < d.n; b += chunk)
    add_external_reactions(d.view(), d.list(), b, std::min(d.n, b + chunk), d.diag());
}

void run_pair_kernel(benchmark::State& state, PairKernel kernel, bool check, bool half = false,
                     double tolerance = 1e-12) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  PileData& d = half ? half_pile() : settled_pile(1222);
  d.reset_history();
  const ParticleView pv = d.view();
  const NeighborView nl = d.list();
  const ContactDiagnosticsView diag = d.diag();
  std::int64_t calls = 0;
  for (auto _ : state) {
    if (half)
      evaluate_pairs(d, kernel);
    else
      kernel(pv, nl, d.box, d.cp, 0, d.n, diag);
    benchmark::ClobberMemory();
    if (++calls % 64 == 0) {
      state.PauseTiming();
      d.reset_history();
      state.ResumeTiming();
    }
  }
  const double it = static_cast<double>(state.iterations());
  state.counters["list_pairs_per_s"] = benchmark::Counter(it * static_cast<double>(d.neighbor.size()),
                                                          benchmark::Counter::kIsRate);
  state.counters["contacts_per_s"] =
      benchmark::Counter(it * static_cast<double>(d.touching), benchmark::Counter::kIsRate);
  state.counters["ns_per_particle"] = benchmark::Counter(it * static_cast<double>(d.n) * 1e-9,
                                                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["contacts_per_particle"] = static_cast<double>(d.touching) / static_cast<double>(d.n);
  state.counters["list_per_particle"] = static_cast<double>(d.neighbor.size()) / static_cast<double>(d.n);
  // the result, on the initial history, against the scalar reference
  d.reset_history();
  evaluate_pairs(d, kernel);
  if (check) {
    double worst = 0, scale = 0;
    for (std::size_t i = 0; i < d.n; ++i) {
      scale = std::max(scale, std::hypot(d.ref_fx[i], d.ref_fy[i], d.ref_fz[i]));
      worst = std::max({worst, std::abs(d.fx[i] - d.ref_fx[i]), std::abs(d.fy[i] - d.ref_fy[i]),
                        std::abs(d.fz[i] - d.ref_fz[i])});
    }
    // the largest force difference to the scalar reference, relative to the largest net force
    state.counters["max_force_error"] = worst / scale;
    if (!(worst <= tolerance * scale)) state.SkipWithError("the kernel disagrees with the scalar reference");
  }
  d.reset_history();
}

template <class Tangential, class Rolling>
void BM_PairScalar(benchmark::State& state) {
  run_pair_kernel(state, &pair_contact_forces<Tangential, Rolling>,
                  std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>);
}
template <class Arch, class Tangential, class Rolling>
void BM_PairSimd(benchmark::State& state) {
  run_pair_kernel(state, &pair_contact_forces_simd<Arch, Tangential, Rolling>,
                  std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>);
}

// The half list (pairs once, by chunks, then add_external_reactions) on the same pile; the
// time is per particle of the whole evaluation, as above.
template <class Tangential, class Rolling>
void BM_PairHalfScalar(benchmark::State& state) {
  run_pair_kernel(state, &pair_contact_forces<Tangential, Rolling, HalfList>,
                  std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>,
                  true);
}
template <class Arch, class Tangential, class Rolling>
void BM_PairHalfSimd(benchmark::State& state) {
  run_pair_kernel(state, &pair_contact_forces_simd<Arch, Tangential, Rolling, HalfList>,
                  std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>,
                  true);
}
// The same for particles of one size (OneSize, the engine's kernel on the paper's beds; the
// pile is of one size: the kernel refuses nothing, the check compares with the scalar reference).
template <class Arch, class Tangential, class Rolling>
void BM_PairHalfSimdOneSize(benchmark::State& state) {
  run_pair_kernel(
      state, &pair_contact_forces_simd<Arch, Tangential, Rolling, HalfList, double, simd_detail::kLawBatches, OneSize>,
      std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>, true);
}
// The same with the laws in single precision (kernels.pair_precision = "float").
template <class Arch, class Tangential, class Rolling>
void BM_PairHalfSimdFloat(benchmark::State& state) {
  run_pair_kernel(state, &pair_contact_forces_simd<Arch, Tangential, Rolling, HalfList, float>,
                  std::is_same_v<Tangential, MindlinTangential> && std::is_same_v<Rolling, ConstantTorqueRolling>, true,
                  1e-5);
}

#define SLUGFLOW_PAIR_BENCH(T, R)                                                            \
  BENCHMARK_TEMPLATE(BM_PairScalar, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();     \
  BENCHMARK_TEMPLATE(BM_PairHalfScalar, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime(); \
  SLUGFLOW_PAIR_BENCH_AVX2(T, R)                                                             \
  SLUGFLOW_PAIR_BENCH_AVX512(T, R)

#if XSIMD_WITH_AVX2
#define SLUGFLOW_PAIR_BENCH_AVX2(T, R)                                                              \
  BENCHMARK_TEMPLATE(BM_PairSimd, xsimd::avx2, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime(); \
  BENCHMARK_TEMPLATE(BM_PairHalfSimd, xsimd::avx2, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();
#else
#define SLUGFLOW_PAIR_BENCH_AVX2(T, R)
#endif
#if XSIMD_WITH_AVX512F
#define SLUGFLOW_PAIR_BENCH_AVX512(T, R)                                                                   \
  BENCHMARK_TEMPLATE(BM_PairSimd, xsimd::avx512f, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();     \
  BENCHMARK_TEMPLATE(BM_PairHalfSimd, xsimd::avx512f, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime(); \
  BENCHMARK_TEMPLATE(BM_PairHalfSimdFloat, xsimd::avx512f, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();
#else
#define SLUGFLOW_PAIR_BENCH_AVX512(T, R)
#endif

// The paper's combination first, then the other three.
SLUGFLOW_PAIR_BENCH(MindlinTangential, ConstantTorqueRolling)
#if XSIMD_WITH_AVX2
BENCHMARK_TEMPLATE(BM_PairHalfSimdOneSize, xsimd::avx2, MindlinTangential, ConstantTorqueRolling)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();
#endif
#if XSIMD_WITH_AVX512F
BENCHMARK_TEMPLATE(BM_PairHalfSimdOneSize, xsimd::avx512f, MindlinTangential, ConstantTorqueRolling)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();
#endif
SLUGFLOW_PAIR_BENCH(MindlinTangential, NoRolling)
SLUGFLOW_PAIR_BENCH(NoHistoryTangential, ConstantTorqueRolling)
SLUGFLOW_PAIR_BENCH(NoHistoryTangential, NoRolling)

// ---- the sweep -------------------------------------------------------------

struct SweepConfig {
  std::size_t n;
  bool dense;
  std::string label() const { return std::to_string(n) + (dense ? "/dense" : "/dilute"); }
};

// A DemSystem on the jittered lattice (its neighbour list, walls and contact
// parameters), a copy of the initial history, and the coupling inputs.
struct SweepData {
  SweepConfig config{};
  std::unique_ptr<DemSystem> dem;
  std::vector<double> hist0_x, hist0_y, hist0_z;
  std::vector<std::int32_t> contacts;
  std::vector<double> overlap;
  std::int64_t touching = 0;
  CellLattice lattice;
  PorosityField porosity;
  std::vector<double> eps, ux;  // per particle: porosity and gas velocity at the particle (drag inputs)
  std::vector<double> dfx, dfy, dfz, Fx, Fy, Fz;

  void reset_history() {
    NeighborList& nl = dem->neighbor_list();
    std::copy(hist0_x.begin(), hist0_x.end(), nl.hist_x.begin());
    std::copy(hist0_y.begin(), hist0_y.end(), nl.hist_y.begin());
    std::copy(hist0_z.begin(), hist0_z.end(), nl.hist_z.begin());
  }
};

SweepData& sweep_data(const SweepConfig& c) {
  static std::unique_ptr<SweepData> cache;
  if (cache && cache->config.n == c.n && cache->config.dense == c.dense) return *cache;
  cache.reset();  // one configuration in memory at a time (1M dense is ~1.5 GB)
  const double d = 0.004, s = (c.dense ? 0.995 : 1.6) * d, jitter = (c.dense ? 0.01 : 0.32) * d;
  const auto side = static_cast<std::size_t>(std::ceil(std::cbrt(static_cast<double>(c.n))));
  const std::size_t nz = (c.n + side * side - 1) / (side * side);
  const double lx = side * s, lz = nz * s;
  const Scene scene =
      load_scene("builtin:pile",
                 {"domain.length=[" + std::to_string(lx) + ", " + std::to_string(lx) + ", " + std::to_string(lz) + "]",
                  "walls[1].position=" + std::to_string(lz), "insert[0].height=" + std::to_string(lz),
                  "insert[0].count=1",         // the scene's insertion is not used: the lattice replaces it
                  "neighbor.list=\"full\""});  // the full-list kernels are swept
  std::mt19937_64 rng(2008 + c.n + c.dense);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ParticleStore p;
  for (std::size_t q = 0; q < c.n; ++q) {
    const std::size_t i = q % side, j = (q / side) % side, k = q / (side * side);
    const double z = std::clamp((k + 0.5) * s + jitter * u(rng), 0.49 * d, lz - 0.49 * d);
    const std::size_t id = p.add((i + 0.5) * s + jitter * u(rng), (j + 0.5) * s + jitter * u(rng), z, 0.5 * d, 922.0);
    p.vx[id] = 0.01 * u(rng), p.vy[id] = 0.01 * u(rng), p.vz[id] = 0.01 * u(rng);
    p.wx[id] = u(rng), p.wy[id] = u(rng), p.wz[id] = u(rng);
  }
  auto data = std::make_unique<SweepData>();
  data->config = c;
  data->dem = std::make_unique<DemSystem>(scene, std::move(p));  // builds (sorts) the list, evaluates forces
  const NeighborList& nl = data->dem->neighbor_list();
  data->hist0_x.assign(nl.hist_x.begin(), nl.hist_x.end());
  data->hist0_y.assign(nl.hist_y.begin(), nl.hist_y.end());
  data->hist0_z.assign(nl.hist_z.begin(), nl.hist_z.end());
  data->touching = 2 * data->dem->snapshot().pair_contacts;  // list entries that touch (both directions)
  data->contacts.assign(c.n, 0);
  data->overlap.assign(c.n, 0.0);
  // the paper's gas cells (0.01 m; 0.0125 m here so they tile the lattice box evenly enough), 3 d spheres
  CellLattice& g = data->lattice;
  for (int a = 0; a < 3; ++a) {
    const double len = a == 2 ? lz : lx;
    g.n[a] = std::max(1, static_cast<int>(std::lround(len / 0.01)));
    g.h[a] = len / g.n[a];
    g.periodic[a] = a != 2;
  }
  data->eps.assign(c.n, c.dense ? 0.47 : 0.87);
  data->ux.assign(c.n, 2.09 / data->eps[0]);
  for (auto* v : {&data->dfx, &data->dfy, &data->dfz}) v->assign(c.n, 0.0);
  for (auto* v : {&data->Fx, &data->Fy, &data->Fz}) v->assign(g.cells(), 0.0);
  cache = std::move(data);
  return *cache;
}

void set_rates(benchmark::State& state, double particles, double pairs = 0, double contacts = 0) {
  const double it = static_cast<double>(state.iterations());
  state.counters["particles_per_s"] = benchmark::Counter(it * particles, benchmark::Counter::kIsRate);
  state.counters["ns_per_particle"] =
      benchmark::Counter(it * particles * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  if (pairs > 0) {
    state.counters["pairs_per_s"] = benchmark::Counter(it * pairs, benchmark::Counter::kIsRate);
    state.counters["contacts_per_s"] = benchmark::Counter(it * contacts, benchmark::Counter::kIsRate);
    state.counters["list_per_particle"] = pairs / particles;
    state.counters["contacts_per_particle"] = contacts / particles;
  }
}

// Pair contacts (Mindlin + rolling, the paper's), all particles per iteration;
// history reset every 64 calls with the timer paused, as above.
template <PairKernel kernel>
void BM_Sweep_Pair(benchmark::State& state, SweepConfig c) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  SweepData& d = sweep_data(c);
  DemSystem& dem = *d.dem;
  d.reset_history();
  const ParticleView pv = dem.particles().view();
  const NeighborView nl = dem.neighbor_list().view();
  const ContactDiagnosticsView diag{d.contacts.data(), d.overlap.data()};
  std::int64_t calls = 0;
  for (auto _ : state) {
    kernel(pv, nl, dem.box(), dem.contact_params(), 0, c.n, diag);
    benchmark::ClobberMemory();
    if (++calls % 64 == 0) {
      state.PauseTiming();
      d.reset_history();
      state.ResumeTiming();
    }
  }
  d.reset_history();
  // the kernel counts each touching pair from both sides: the same count as the engine's
  std::int64_t touching = 0;
  for (std::int32_t k : d.contacts) touching += k;
  if (touching != d.touching) state.SkipWithError("contact count differs from the engine's");
  set_rates(state, static_cast<double>(c.n), static_cast<double>(dem.neighbor_list().pairs()),
            static_cast<double>(d.touching));
}

// Wall contacts (two z walls, Mindlin + rolling): every particle tests both walls.
void BM_Sweep_Walls(benchmark::State& state, SweepConfig c) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  SweepData& d = sweep_data(c);
  ParticleStore& p = d.dem->particles();
  std::vector<double*> hist;
  for (auto& h : p.wall_history) hist.push_back(h.data());
  const std::vector<Wall>& walls = d.dem->walls();
  const ContactDiagnosticsView diag{d.contacts.data(), d.overlap.data()};
  for (auto _ : state) {
    wall_contact_forces<MindlinTangential, ConstantTorqueRolling>(p.view(), walls.data(), walls.size(), hist.data(),
                                                                  d.dem->contact_params(), 0, c.n, diag);
    benchmark::ClobberMemory();
  }
  set_rates(state, static_cast<double>(c.n));
}

// Velocity Verlet: both half kicks (gravity) and the drift with the displacement
// test, per particle-step (Δt = 0 so the positions, and the other benchmarks' data, stay).
void BM_Sweep_Integration(benchmark::State& state, SweepConfig c) {
  SweepData& d = sweep_data(c);
  ParticleStore& p = d.dem->particles();
  const ParticleView v = p.view();
  double disp = 0;
  for (auto _ : state) {
    half_kick(v, 0.0, Gravity{}, 0, c.n);
    disp += drift<RebuildTest::spread>(v, {p.x_build.data(), p.y_build.data(), p.z_build.data()}, 0.0, 0, c.n)
                .since_build.spread2();
    half_kick(v, 0.0, Gravity{}, 0, c.n);
    benchmark::DoNotOptimize(disp);
  }
  set_rates(state, static_cast<double>(c.n));
}

// Di Felice drag at every particle (ε and u given: the interpolation is not in it).
void BM_Sweep_Drag(benchmark::State& state, SweepConfig c) {
  SweepData& d = sweep_data(c);
  const ParticleStore& p = d.dem->particles();
  const DragParams dp{};
  for (auto _ : state) {
    for (std::size_t i = 0; i < c.n; ++i) {
      const Vec3d f = di_felice_drag(dp, p.radius[i], d.eps[i], {d.ux[i], 0, 0}, {p.vx[i], p.vy[i], p.vz[i]});
      d.dfx[i] = f.x, d.dfy[i] = f.y, d.dfz[i] = f.z;
    }
    benchmark::ClobberMemory();
  }
  set_rates(state, static_cast<double>(c.n));
}

// Porosity (spherical cell, 3 d measuring spheres) and the particle→cell weights.
void BM_Sweep_Porosity(benchmark::State& state, SweepConfig c) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  SweepData& d = sweep_data(c);
  const PorosityOptions opt{PorosityModel::spherical_cell, 0.012};
  for (auto _ : state) compute_porosity(d.dem->particles(), d.lattice, opt, d.porosity);
  set_rates(state, static_cast<double>(c.n));
  state.counters["cells_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(d.lattice.cells()), benchmark::Counter::kIsRate);
  state.counters["weights_per_particle"] = static_cast<double>(d.porosity.cell.size()) / static_cast<double>(c.n);
}

// Spreading the particle forces onto the cells with those weights.
void BM_Sweep_Spread(benchmark::State& state, SweepConfig c) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  SweepData& d = sweep_data(c);
  compute_porosity(d.dem->particles(), d.lattice, {PorosityModel::spherical_cell, 0.012}, d.porosity);
  // as the coupling spreads: without y on a gas of one y cell (CoupledSystem::solve_gas)
  const std::span<double> Fy = d.lattice.n[1] > 1 ? std::span<double>(d.Fy) : std::span<double>();
  for (auto _ : state) {
    spread_particle_forces(d.porosity, d.lattice, d.dfx, d.dfy, d.dfz, d.Fx, Fy, d.Fz);
    benchmark::ClobberMemory();
  }
  set_rates(state, static_cast<double>(c.n));
  state.counters["cells_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(d.lattice.cells()), benchmark::Counter::kIsRate);
}

// The neighbour build (wrap, bin, Morton re-sort, CSR fill, history carry-over).
// Last in each configuration: it re-sorts the store (a no-op order on sorted data).
void BM_Sweep_NeighborBuild(benchmark::State& state, SweepConfig c) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  SweepData& d = sweep_data(c);
  for (auto _ : state) d.dem->rebuild_neighbors();
  set_rates(state, static_cast<double>(c.n));
  d.reset_history();
}

void register_sweep() {
  using Fn = void (*)(benchmark::State&, SweepConfig);
  struct Kernel {
    const char* name;
    Fn fn;
  };
  const std::vector<Kernel> kernels = {
      {"BM_Sweep_PairScalar", &BM_Sweep_Pair<&pair_contact_forces<MindlinTangential, ConstantTorqueRolling>>},
#if XSIMD_WITH_AVX512F
      {"BM_Sweep_PairSimdAvx512",
       &BM_Sweep_Pair<&pair_contact_forces_simd<xsimd::avx512f, MindlinTangential, ConstantTorqueRolling>>},
#elif XSIMD_WITH_AVX2
      {"BM_Sweep_PairSimdAvx2",
       &BM_Sweep_Pair<&pair_contact_forces_simd<xsimd::avx2, MindlinTangential, ConstantTorqueRolling>>},
#endif
      {"BM_Sweep_Walls", &BM_Sweep_Walls},
      {"BM_Sweep_Integration", &BM_Sweep_Integration},
      {"BM_Sweep_Drag", &BM_Sweep_Drag},
      {"BM_Sweep_Porosity", &BM_Sweep_Porosity},
      {"BM_Sweep_Spread", &BM_Sweep_Spread},
      {"BM_Sweep_NeighborBuild", &BM_Sweep_NeighborBuild},
  };
  for (std::size_t n : {1000, 10000, 100000, 1000000})
    for (bool dense : {false, true})
      for (const Kernel& k : kernels) {
        const SweepConfig c{n, dense};
        // CPU time, not real time: one thread, and on this shared machine the thread is
        // often descheduled (load 4-10 on 2 cores), which real time would count
        benchmark::RegisterBenchmark((std::string(k.name) + "/" + c.label()).c_str(), k.fn, c)
            ->Unit(benchmark::kMicrosecond);
      }
}

}  // namespace

int main(int argc, char** argv) {
  register_sweep();  // after the pile benchmarks above (static registration), in configuration order
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
