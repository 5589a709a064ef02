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
// Run: bench_kernels --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "engine/dem.hpp"
#include "engine/scene.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/contact_forces_simd.hpp"

namespace {

using namespace slugflow;

Scene pile_scene(int particles, double dt) {
  const double length = 1.8 * particles / 11000.0;
  return load_scene("builtin:pile", {"domain.length=[" + std::to_string(length) + ", 0.013, 0.05]",
                         "insert[0].count=" + std::to_string(particles), "time.dt=" + std::to_string(dt)});
}

// The kernel's inputs and outputs, owned here (copies of the engine's state).
struct PileData {
  std::size_t n = 0;
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, radius, mass, inv_mass, inv_inertia;
  std::vector<std::int32_t> offsets, neighbor, contacts;
  std::vector<double> hist_x, hist_y, hist_z, hist0_x, hist0_y, hist0_z, max_overlap;
  std::vector<double> ref_fx, ref_fy, ref_fz;  // scalar reference on the initial history
  Box box;
  ContactParams cp;
  std::int64_t touching = 0;

  ParticleView view() {
    return {n,         x.data(),  y.data(),  z.data(),  vx.data(),     vy.data(),   vz.data(),
            wx.data(), wy.data(), wz.data(), fx.data(), fy.data(),     fz.data(),   tx.data(),
            ty.data(), tz.data(), radius.data(), mass.data(), inv_mass.data(), inv_inertia.data()};
  }
  NeighborView list() { return {offsets.data(), neighbor.data(), hist_x.data(), hist_y.data(), hist_z.data()}; }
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
  const NeighborList& nl = dem.neighbor_list();
  d->offsets = nl.offsets, d->neighbor = nl.neighbor;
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

using PairKernel = void (*)(ParticleView, NeighborView, const Box&, const ContactParams&, std::size_t, std::size_t,
                            ContactDiagnosticsView);

void run_pair_kernel(benchmark::State& state, PairKernel kernel, bool check) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
  PileData& d = settled_pile(1222);
  d.reset_history();
  const ParticleView pv = d.view();
  const NeighborView nl = d.list();
  const ContactDiagnosticsView diag = d.diag();
  std::int64_t calls = 0;
  for (auto _ : state) {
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
  kernel(pv, nl, d.box, d.cp, 0, d.n, diag);
  if (check) {
    double worst = 0, scale = 0;
    for (std::size_t i = 0; i < d.n; ++i) {
      scale = std::max(scale, std::hypot(d.ref_fx[i], d.ref_fy[i], d.ref_fz[i]));
      worst = std::max({worst, std::abs(d.fx[i] - d.ref_fx[i]), std::abs(d.fy[i] - d.ref_fy[i]),
                        std::abs(d.fz[i] - d.ref_fz[i])});
    }
    if (!(worst <= 1e-12 * scale)) state.SkipWithError("the kernel disagrees with the scalar reference");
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

#define SLUGFLOW_PAIR_BENCH(T, R)                                                                         \
  BENCHMARK_TEMPLATE(BM_PairScalar, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();                  \
  SLUGFLOW_PAIR_BENCH_AVX2(T, R)                                                                          \
  SLUGFLOW_PAIR_BENCH_AVX512(T, R)

#if XSIMD_WITH_AVX2
#define SLUGFLOW_PAIR_BENCH_AVX2(T, R) \
  BENCHMARK_TEMPLATE(BM_PairSimd, xsimd::avx2, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();
#else
#define SLUGFLOW_PAIR_BENCH_AVX2(T, R)
#endif
#if XSIMD_WITH_AVX512F
#define SLUGFLOW_PAIR_BENCH_AVX512(T, R) \
  BENCHMARK_TEMPLATE(BM_PairSimd, xsimd::avx512f, T, R)->Unit(benchmark::kMicrosecond)->UseRealTime();
#else
#define SLUGFLOW_PAIR_BENCH_AVX512(T, R)
#endif

// The paper's combination first, then the other three.
SLUGFLOW_PAIR_BENCH(MindlinTangential, ConstantTorqueRolling)
SLUGFLOW_PAIR_BENCH(MindlinTangential, NoRolling)
SLUGFLOW_PAIR_BENCH(NoHistoryTangential, ConstantTorqueRolling)
SLUGFLOW_PAIR_BENCH(NoHistoryTangential, NoRolling)

}  // namespace

BENCHMARK_MAIN();
