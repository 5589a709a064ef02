#include "engine/dem.hpp"

// The SIMD kernels first: they read <immintrin.h> under a pragma that silences
// GCC 12's false uninitialised warnings from its AVX-512 intrinsics; TBB would
// otherwise read it first, outside that pragma (clang-format would sort them
// after it).
// clang-format off
#include "kernels/contact_forces_simd.hpp"
#include "kernels/integrate_simd.hpp"
#include "kernels/simd_arch.hpp"
#include "kernels/walls_simd.hpp"
// clang-format on

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <array>
#include <cmath>
#include <stdexcept>

#include "engine/insertion.hpp"

namespace slugflow {

namespace {

constexpr std::size_t grain = 256;  // particles per task: ~10 µs of contact work
// neighbor.near_policy = "adaptive": the fewest steps between near-list builds for which the near list
// pays. On the developed slug (11 000 particles, 2 threads, the gas solve on one core) a build took
// ~0.53 ms (0.76 ms with its wall runs beside the gas solve) and the near list saved ~50 us per step end to
// end: builds every 24 steps made the coupled step 1.5 % faster than the whole list, every 6 steps 5 %
// slower (PERFORMANCE.md, "The near list's build on the SIMD distance test"). Before that build was
// vectorised (1.2 ms) the break-even was ~47 steps.
constexpr double kNearBuildBreakEven = 20;
static_assert(grain <= simd_detail::RowSums::capacity, "the pair kernel's row sums take the engine's chunks whole");

// ---- the registry: every combination of policies, generated -----------------
template <class... Ts>
struct Policies {};
// Index 0 is "on" for each switch.
using TangentialPolicies = Policies<MindlinTangential, NoHistoryTangential>;
using RollingPolicies = Policies<ConstantTorqueRolling, NoRolling>;

template <class T, class L, class... R>
constexpr auto pair_row(Policies<R...>) {
  return std::array<PairKernelFn, sizeof...(R)>{&pair_contact_forces<T, R, L>...};
}
template <class T, class... R>
constexpr auto wall_row(Policies<R...>) {
  return std::array<WallKernelFn, sizeof...(R)>{&wall_contact_forces<T, R>...};
}
template <class L, class... T>
constexpr auto pair_table(Policies<T...>) {
  return std::array{pair_row<T, L>(RollingPolicies{})...};
}
template <class... T>
constexpr auto wall_table(Policies<T...>) {
  return std::array{wall_row<T>(RollingPolicies{})...};
}
// [half/full list][tangential][rolling]
constexpr std::array pair_kernels = {pair_table<HalfList>(TangentialPolicies{}),
                                     pair_table<FullList>(TangentialPolicies{})};

// The vectorised pair kernel for the widest instruction set this build has
// (AVX-512 on the reference machine, AVX2 otherwise), same semantics as the
// scalar reference and tested against it lane by lane (tests/test_contact_simd.cpp).
using PairArch = NativeArch;  // kernels/simd_arch.hpp
// Laws: the law pass's scalar (float: kernels.pair_precision = "float"); Sizes:
// PerParticleSizes, or OneSize for particles of one size (the same bits, fewer
// loads and divisions; DemSystem::classify_sizes).
template <class Laws, class Sizes, class T, class L, class... R>
constexpr auto simd_pair_row(Policies<R...>) {
  return std::array<PairKernelFn, sizeof...(R)>{
      &pair_contact_forces_simd<PairArch, T, R, L, Laws, simd_detail::kLawBatches, Sizes>...};
}
template <class Laws, class Sizes, class L, class... T>
constexpr auto simd_pair_table(Policies<T...>) {
  return std::array{simd_pair_row<Laws, Sizes, T, L>(RollingPolicies{})...};
}
// [half/full list][tangential][rolling]
template <class Laws, class Sizes>
constexpr auto simd_pair_kernels = std::array{simd_pair_table<Laws, Sizes, HalfList>(TangentialPolicies{}),
                                              simd_pair_table<Laws, Sizes, FullList>(TangentialPolicies{})};
constexpr auto wall_kernels = wall_table(TangentialPolicies{});
// The wall kernel and the integrator over batches of particles, same
// instruction set (kernels/walls_simd.hpp, kernels/integrate_simd.hpp; tested
// lane by lane in tests/test_kernels_simd.cpp).
template <class T, class... R>
constexpr auto simd_wall_row(Policies<R...>) {
  return std::array<WallKernelFn, sizeof...(R)>{&wall_contact_forces_simd<PairArch, T, R>...};
}
template <class... T>
constexpr auto simd_wall_table(Policies<T...>) {
  return std::array{simd_wall_row<T>(RollingPolicies{})...};
}
constexpr auto simd_wall_kernels = simd_wall_table(TangentialPolicies{});

template <bool Simd, class G, class F>
void kick_entry(ParticleView p, double h, const Gravity& g, const FluidForce& f, std::size_t b, std::size_t e) {
  using Gp = std::conditional_t<std::is_same_v<G, Gravity>, Gravity, NoGravity>;
  using Fp = std::conditional_t<std::is_same_v<F, FluidForce>, FluidForce, NoFluidForce>;
  Gp gp{};
  if constexpr (std::is_same_v<Gp, Gravity>) gp = g;
  Fp fp{};
  if constexpr (std::is_same_v<Fp, FluidForce>) fp = f;
  if constexpr (Simd) half_kick_simd<PairArch>(p, h, gp, b, e, fp);
  else half_kick(p, h, gp, b, e, fp);
}
// [scalar/SIMD][gravity on/off][fluid force on/off]
template <bool Simd>
constexpr std::array<std::array<KickFn, 2>, 2> kick_table = {
    {{&kick_entry<Simd, Gravity, FluidForce>, &kick_entry<Simd, Gravity, NoFluidForce>},
     {&kick_entry<Simd, NoGravity, FluidForce>, &kick_entry<Simd, NoGravity, NoFluidForce>}}};

// Over the fixed blocks [c grain, (c + 1) grain): the same pieces for any
// thread count (blocked_range's own pieces depend on the partitioner's run-time
// choices), which the half list needs: its sums run in an order set by the
// blocks. One block runs inline: a task round trip costs more than a small
// system's step. `runs` (DemSystem::step, plan_thread_runs): under TBB's static
// partitioner, so that each thread takes the same blocks in every such loop of
// a step, either its equal share of the blocks or the blocks [bounds[t],
// bounds[t + 1]) of thread slot t; by default TBB's auto partitioner, which
// balances dynamically.
template <class F>
void for_blocks(std::size_t n, F&& f, const BlockRuns& runs = {}) {
  const std::size_t chunks = (n + grain - 1) / grain;
  auto run = [&](std::size_t c) { f(c * grain, std::min(n, (c + 1) * grain)); };
  if (chunks <= 1) {
    if (n > 0) run(0);
    return;
  }
  auto blocks = [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t c = r.begin(); c != r.end(); ++c) run(c);
  };
  const std::vector<std::size_t>& bounds = runs.bounds;
  if (runs.mode == BlockRuns::weighted) {
    if (bounds.size() < 2 || bounds.front() != 0 || bounds.back() != chunks)  // (n is fixed within a step)
      throw std::logic_error(
          fmt::format("for_blocks: runs planned for other blocks ({} bounds, {} blocks)", bounds.size(), chunks));
    ++runs.loops;
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, bounds.size() - 1, 1),
        [&](const tbb::blocked_range<std::size_t>& r) {
          for (std::size_t t = r.begin(); t != r.end(); ++t) blocks({bounds[t], bounds[t + 1]});
        },
        tbb::static_partitioner());
  } else if (runs.mode != BlockRuns::dynamic)
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks, 1), blocks, tbb::static_partitioner());
  else
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks, 1), blocks);
}

Box box_of(const Scene& s) {
  const double lo[3] = {s.domain_lo[0], s.domain_lo[1], s.domain_lo[2]};
  const double len[3] = {s.domain_length[0], s.domain_length[1], s.domain_length[2]};
  const bool per[3] = {s.periodic[0], s.periodic[1], s.periodic[2]};
  return make_box(lo, len, per);
}

}  // namespace

DemKernels select_kernels(const KernelChoice& k) {
  const std::size_t t = k.tangential_history ? 0 : 1, r = k.rolling_friction ? 0 : 1;
  const std::size_t g = k.gravity ? 0 : 1, f = k.fluid_force ? 0 : 1, l = k.half_list ? 0 : 1;
  if (k.simd) {
    PairKernelFn pairs = simd_pair_kernels<double, PerParticleSizes>[l][t][r],
                 one_size = simd_pair_kernels<double, OneSize>[l][t][r];
#if SLUGFLOW_FLOAT_PAIR_LAWS  // (AVX-512 builds only, the scene loader refuses it elsewhere)
    if (k.float_laws)
      pairs = simd_pair_kernels<float, PerParticleSizes>[l][t][r],
      one_size = simd_pair_kernels<float, OneSize>[l][t][r];
#else
    if (k.float_laws) throw std::invalid_argument("select_kernels: this build has no float pair laws");
#endif
    const DriftFn drift = k.rebuild_test == RebuildTest::spread ? &drift_simd<PairArch, RebuildTest::spread>
                                                                : &drift_simd<PairArch, RebuildTest::displacement>;
    return {pairs, one_size, simd_wall_kernels[t][r], kick_table<true>[g][f], drift};
  }
  const DriftFn drift = k.rebuild_test == RebuildTest::spread ? &slugflow::drift<RebuildTest::spread>
                                                              : &slugflow::drift<RebuildTest::displacement>;
  return {pair_kernels[l][t][r], nullptr, wall_kernels[t][r], kick_table<false>[g][f], drift};
}

const char* simd_architecture() { return PairArch::name(); }

KernelChoice DemSystem::kernel_choice(bool fluid_force) const {
  return {scene_.tangential_history, scene_.rolling_friction, scene_.gravity,     fluid_force, scene_.simd,
          scene_.half_list,          scene_.float_laws,       scene_.rebuild_test};
}

void DemSystem::enable_fluid_force(bool on) { kernels_ = select_kernels(kernel_choice(on)); }

DemSystem::DemSystem(const Scene& scene) : DemSystem(scene, insert_particles(scene)) {}

DemSystem::DemSystem(const Scene& scene, ParticleStore particles) : scene_(scene), particles_(std::move(particles)) {
  init();
}

void DemSystem::init() {
  box_ = box_of(scene_);
  walls_ = scene_.walls;
  if (particles_.wall_count() != walls_.size()) particles_.set_wall_count(walls_.size());
  params_ = derive_contact_params(scene_.material, scene_.dt);
  gravity_ = {scene_.gravity_vector[0], scene_.gravity_vector[1], scene_.gravity_vector[2]};
  kernels_ = select_kernels(kernel_choice(false));
  // (plan_thread_runs: the time loop does not allocate when the runs first become weighted)
  thread_runs_.bounds.reserve(static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()) + 1);
  double rmax = 0;
  for (double r : particles_.radius) rmax = std::max(rmax, r);
  if (rmax == 0) rmax = 0.5 * scene_.material.diameter;
  builder_ = NeighborBuilder(box_, rmax, scene_.skin, scene_.sort_interval, scene_.rebuild_test);
  builder_.set_simd(scene_.simd);
  list_.half = scene_.half_list;
  list_.chunk = grain;  // the pair kernel's ranges (for_blocks)
  const std::size_t n = particles_.size();
  pair_contacts_.assign(n, 0);
  wall_contacts_.assign(n, 0);
  pair_overlap_.assign(n, 0.0);
  wall_overlap_.assign(n, 0.0);
  wall_force_x_.assign(n, 0.0);
  rebuild_neighbors();
  refresh_forces();
}

FluidForce DemSystem::fluid_view() const {
  return {particles_.fluid_fx.data(), particles_.fluid_fy.data(), particles_.fluid_fz.data()};
}

void DemSystem::release_near_list() {
  if (near_.valid) near_.store_history(list_);
  near_.valid = false;
}

NeighborList& DemSystem::neighbor_list() {
  release_near_list();
  return list_;
}

void DemSystem::rebuild_neighbors() {
  ScopedPhase t(phases_.neighbor);
  release_near_list();  // the build carries the Verlet list's histories over
  steps_at_build_ = steps_;
  builder_.build(particles_, list_);
  wall_history_ptrs_.clear();
  for (auto& h : particles_.wall_history) wall_history_ptrs_.push_back(h.data());
  classify_sizes();
}

void DemSystem::refresh_forces() {
  release_near_list();  // the particles may have been moved
  classify_sizes();     // or edited
  compute_forces();
}

// Bitwise equality: OneSize evaluates the per-contact expressions on particle
// 0's values, which gives the same bits only for the same inputs. A fixed
// particle (1/m = 0) needs the per-contact m_ij fallback. One pass over three
// arrays at each build (not timed on its own; the build makes several such
// passes over the store).
void DemSystem::classify_sizes() {
  const ParticleStore& p = particles_;
  const std::size_t n = p.size();
  bool one = n > 0 && p.inv_mass[0] > 0.0;
  for (std::size_t i = 1; one && i < n; ++i)
    one = p.radius[i] == p.radius[0] && p.inv_mass[i] == p.inv_mass[0] && p.inv_inertia[i] == p.inv_inertia[0];
  one_size_ = one;
}

void DemSystem::compute_forces() {
  ParticleView v = particles_.view();
  const std::size_t n = particles_.size();
  const bool near = near_list_active();
  if (near && !near_.valid) {
    ScopedPhase t(phases_.neighbor);
    near_.build(particles_, box_, scene_.near_skin, list_, scene_.simd);
    if (!walls_.empty())
      near_.build_wall_runs(particles_, walls_.data(), walls_.size(), scene_.near_skin, grain,
                            wall_history_ptrs_.data(),
                            {wall_contacts_.data(), wall_overlap_.data(), wall_force_x_.data()});
  }
  {
    ScopedPhase t(phases_.contacts);
    if (scene_.float_laws) {  // the float laws' copies of the kinematics, this evaluation's
      if (kinematics_f32_.size() != 8 * n) kinematics_f32_.assign(8 * n, 0.0f);  // (only when n changes)
      float* f32 = kinematics_f32_.data();
      const double* from[8] = {v.vx, v.vy, v.vz, v.wx, v.wy, v.wz, v.inv_mass, v.inv_inertia};
      for_blocks(
          n,
          [&](std::size_t b, std::size_t e) {
            for (int f = 0; f < 8; ++f)
              for (std::size_t i = b; i < e; ++i) f32[f * n + i] = static_cast<float>(from[f][i]);
          },
          thread_runs_);
      v.f32 = f32;
      v.f32_stride = n;
    }
    NeighborView nl = near ? near_.view(list_) : list_.view();
    nl.reactions.stamp = static_cast<double>(++force_evaluations_);  // a stamp no reaction line holds yet
    const ContactDiagnosticsView diag{pair_contacts_.data(), pair_overlap_.data()};
    // Per fixed block: the pairs of its owners. With the half list they add
    // the reactions inside the block at once and store those that leave it;
    // after every block, each particle adds the stored ones from owners in
    // other blocks. The order of every sum is fixed by the list and the
    // blocks, so any thread count gives the same bits.
    const bool one_size = one_size_pairs();
    one_size_evaluations_ += one_size ? 1 : 0;
    for_blocks(
        n,
        [&, pairs = one_size ? kernels_.pairs_one_size : kernels_.pairs](std::size_t b, std::size_t e) {
          pairs(v, nl, box_, params_, b, e, diag);
        },
        thread_runs_);
    if (list_.half)
      for_blocks(
          n, [&](std::size_t b, std::size_t e) { add_external_reactions(v, nl, b, e, diag); }, thread_runs_);
  }
  if (!walls_.empty()) {
    ScopedPhase t(phases_.walls);
    const ContactDiagnosticsView diag{wall_contacts_.data(), wall_overlap_.data(), wall_force_x_.data()};
    auto walls = [&](std::size_t b, std::size_t e) {
      kernels_.walls(v, walls_.data(), walls_.size(), wall_history_ptrs_.data(), params_, b, e, diag);
    };
    // with the near list, only the groups of particles near a wall (NearList::build_wall_runs)
    for_blocks(
        n,
        [&](std::size_t b, std::size_t e) {
          if (near)
            near_.for_wall_runs(b, walls);
          else
            walls(b, e);
        },
        thread_runs_);
  }
}

Displacements DemSystem::kick_drift(std::size_t begin, std::size_t end) {
  ParticleView v = particles_.view();
  const double dt = scene_.dt;
  kernels_.kick(v, 0.5 * dt, gravity_, fluid_view(), begin, end);
  DriftReference ref{particles_.x_build.data(), particles_.y_build.data(), particles_.z_build.data()};
  if (near_.valid) ref.x_near = near_.x_ref.data(), ref.y_near = near_.y_ref.data(), ref.z_near = near_.z_ref.data();
  return kernels_.drift(v, ref, dt, begin, end);
}

// Each thread's run of blocks for this step. A block's work is taken as its
// particles plus twice the entries of the list the pair kernel walks (the near
// list when it is built, else the Verlet list): on the settled pile, 1 thread,
// an entry costs ~15 ns (contacts 497 us over 33 170 near entries) and a
// particle ~7 ns outside the contacts (kicks, drift, walls ~80 us over 11 000).
// On the uneven pile below, entries weighted 2, 3 and 4 measured 148-153 us,
// weighted 1 160-161 us (2 threads, medians of 5, alternating).
// The threads get runs of equal work when these lower the busiest thread's work
// by more than 5 % against equal particle counts; otherwise one thread would
// take the dense part of a scene whose contacts are uneven along the Morton
// order (bench_dem BM_DemStep_HalfDensePile, 2 threads, medians of 5, one
// binary: 204-207 us with equal counts against 160-161 with equal work and
// 180-181 with the auto partitioner; 214-220 on 1 thread). Else the equal
// counts stay (TBB's own static split): on the uniform settled pile the runs of
// equal work measured 1-3 % slower than it even with the same boundary
// (331-337 against 321-331 us, alternating; not understood).
// (TBB's static split has as many pieces as the arena has slots, so "equal"
// means equal counts per thread only when every slot may run, as on the
// reference machine; under a lower max_allowed_parallelism the runs here
// still are per thread.)
void DemSystem::plan_thread_runs() {
  const std::size_t n = particles_.size(), chunks = (n + grain - 1) / grain;
  const std::size_t threads =
      std::min<std::size_t>(static_cast<std::size_t>(std::max(1, tbb::this_task_arena::max_concurrency())),
                            tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
  const std::vector<std::int32_t>& offsets = near_.valid ? near_.offsets : list_.offsets;
  thread_runs_.mode = BlockRuns::equal;
  if (threads < 2 || chunks < 2 || offsets.size() != n + 1) return;  // (no list yet: equal counts)
  // the work of the blocks [0, c)
  auto work_before = [&](std::size_t c) {
    const std::size_t end = std::min(n, c * grain);
    return static_cast<double>(end) + 2.0 * static_cast<double>(offsets[end] - offsets[0]);
  };
  const double mean = work_before(chunks) / static_cast<double>(threads);
  std::vector<std::size_t>& bounds = thread_runs_.bounds;
  bounds.assign(threads + 1, chunks);  // (reserved in init: no allocation in the time loop)
  bounds[0] = 0;
  std::size_t c = 0;
  for (std::size_t t = 1; t < threads; ++t) {
    const double share = mean * static_cast<double>(t);
    while (c < chunks && work_before(c + 1) <= share) ++c;
    if (c < chunks && share - work_before(c) > work_before(c + 1) - share) ++c;  // the nearer boundary
    bounds[t] = c;
  }
  double heaviest_equal = 0, heaviest_weighted = 0;
  for (std::size_t t = 0; t < threads; ++t) {
    heaviest_equal =
        std::max(heaviest_equal, work_before(chunks * (t + 1) / threads) - work_before(chunks * t / threads));
    heaviest_weighted = std::max(heaviest_weighted, work_before(bounds[t + 1]) - work_before(bounds[t]));
  }
  if (heaviest_weighted > 0.95 * heaviest_equal) return;  // (equal counts: TBB's own static split)
  thread_runs_.mode = BlockRuns::weighted;
}

// A whole step has every thread to itself, so its loops keep each thread on the
// same blocks (for_blocks' runs, plan_thread_runs): a particle kicked and drifted on one
// core has its contacts, walls and second half-kick on that core, instead of
// where the auto partitioner's stealing happens to send its block. Settled
// pile, 2 threads, one binary alternating (bench_dem, medians of 5): 351 / 355
// / 360 -> 324 / 325 / 325 us. Not in the coupled step's DEM part
// (CoupledSystem), whose other thread holds the gas task: there the static
// halves waited for it (developed slug, 834 / 839 against 794 / 825 us).
void DemSystem::step() {
  const std::size_t n = particles_.size();
  Displacements moved;
  struct Reset {
    BlockRuns& runs;
    std::int64_t& weighted_steps;
    ~Reset() {
      weighted_steps += runs.loops > 0 ? 1 : 0;
      runs.mode = BlockRuns::dynamic;
      runs.loops = 0;
    }
  } reset{thread_runs_, weighted_run_steps_};
  plan_thread_runs();
  {
    ScopedPhase t(phases_.integration);
    // min and max are exact and associative: the merge is thread-count independent
    block_moved_.assign((n + grain - 1) / grain, Displacements{});
    for_blocks(
        n, [&](std::size_t b, std::size_t e) { block_moved_[b / grain] = kick_drift(b, e); }, thread_runs_);
    for (const Displacements& d : block_moved_) moved = merge(moved, d);
  }
  step_after_drift(moved);
}

void DemSystem::step_after_drift(const Displacements& moved) {
  const std::size_t n = particles_.size();
  const double dt = scene_.dt, half = 0.5 * dt;
  if (rebuild_due(moved)) {
    if (scene_.near_skin > 0 && scene_.near_adaptive) {
      // The particles' displacements reached the rebuild test's limit in `interval` steps; at that pace
      // the near list, rebuilt by the same test scaled to the near skin, would be rebuilt every
      // interval · near_skin / skin steps. Below kNearBuildBreakEven steps between its builds it does not pay (measured
      // on the developed slug: see its comment), so the next interval walks the whole Verlet list: the same
      // contacts in the same order, so the same bits.
      const double interval = static_cast<double>(steps_ - steps_at_build_);
      near_pays_ = interval * scene_.near_skin >= kNearBuildBreakEven * scene_.skin;
      near_skipped_intervals_ += near_pays_ ? 0 : 1;
    }
    rebuild_neighbors();  // (the near list too, at the evaluation)
  } else if (near_.valid && NearList::stale(builder_.rebuild_test(), moved.since_near, scene_.near_skin))
    release_near_list();
  compute_forces();
  {
    ScopedPhase t(phases_.integration);
    ParticleView v2 = particles_.view();  // the rebuild may have permuted the store
    if (overlap_excess_.size() != (n + grain - 1) / grain)  // (n changes only at insertion)
      overlap_excess_.assign((n + grain - 1) / grain, OverlapExcess{});
    for_blocks(
        n,
        [&](std::size_t b, std::size_t e) {
          kernels_.kick(v2, half, gravity_, fluid_view(), b, e);
          watch_overlaps(b, e);
        },
        thread_runs_);
  }
  ++steps_;
  time_ = static_cast<double>(steps_) * dt;
  if (steps_ % scene_.check_interval == 0) {
    ScopedPhase t(phases_.other);
    check_stability();
  }
}

// Every step's overlaps against stability.max_overlap, not only the checked
// steps': an impact near the critical time step can pass through a heavy overlap
// and out again within the check interval (a particle dropped 55 m on the floor
// at dt = 18.9 % of the Rayleigh step peaked at ~0.76 r in a contact of ~8
// steps, and a run checking every 50 steps completed without a word). The test is a
// vectorisable OR over the block, just written by the force kernels (~15 ns per
// block of 256); the rare block that has one is scanned for its worst.
void DemSystem::watch_overlaps(std::size_t begin, std::size_t end) {
  const double limit = scene_.max_overlap_over_radius;
  const double* radius = particles_.radius.data();
  const double *pair = pair_overlap_.data(), *wall = wall_overlap_.data();
  int any = 0;
  for (std::size_t i = begin; i < end; ++i) any |= std::max(pair[i], wall[i]) > limit * radius[i];
  if (any == 0) return;
  OverlapExcess& worst = overlap_excess_[begin / grain];
  for (std::size_t i = begin; i < end; ++i) {
    const double ratio = std::max(pair[i], wall[i]) / radius[i];
    if (ratio > limit && ratio > worst.ratio) worst = {ratio, steps_ + 1, particles_.id[i]};
  }
}

void DemSystem::check_stability() const {
  const ParticleStore& p = particles_;
  for (const OverlapExcess& e : overlap_excess_)
    if (e.ratio > 0)
      throw StabilityError(
          fmt::format("overlap {:.4g} r at step {} (t = {:.6g} s), particle id {}, exceeded "
                      "stability.max_overlap = {:g} r{} (time step too large for the impact speeds, or a "
                      "heavy initial overlap)",
                      e.ratio, e.step, static_cast<double>(e.step) * scene_.dt, e.id, scene_.max_overlap_over_radius,
                      e.step == steps_ ? "" : " between the checks"));
  const double vmax2 = scene_.max_speed * scene_.max_speed;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double pos[3] = {p.x[i], p.y[i], p.z[i]};
    const double vel2 = p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i];
    const double w2 = p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i];
    auto where = [&] { return fmt::format("at step {} (t = {:.6g} s), particle id {}", steps_, time_, p.id[i]); };
    if (!std::isfinite(pos[0] + pos[1] + pos[2] + vel2 + w2))
      throw StabilityError(fmt::format("non-finite position or velocity {}", where()));
    if (vel2 > vmax2)
      throw StabilityError(fmt::format("speed {:.4g} m/s {} exceeds stability.max_speed = {:g} m/s", std::sqrt(vel2),
                                       where(), scene_.max_speed));
    const double ov = std::max(pair_overlap_[i], wall_overlap_[i]) / p.radius[i];
    if (ov > scene_.max_overlap_over_radius)
      throw StabilityError(fmt::format("overlap {:.4g} r {} exceeds stability.max_overlap = {:g} r (time step too "
                                       "large for the impact speeds, or a heavy initial overlap)",
                                       ov, where(), scene_.max_overlap_over_radius));
    for (int a = 0; a < 3; ++a) {
      if (box_.periodic[a]) continue;
      const double d = p.radius[i] * 2.0;
      if (pos[a] < box_.lo[a] - d || pos[a] > box_.lo[a] + box_.len[a] + d)
        throw StabilityError(fmt::format("{} left the domain along {} ({} = {:.6g} m, domain [{:g}, {:g}])", where(),
                                         "xyz"[a], "xyz"[a], pos[a], box_.lo[a], box_.lo[a] + box_.len[a]));
    }
  }
}

DemSnapshot DemSystem::snapshot() const {
  const ParticleStore& p = particles_;
  DemSnapshot s;
  double max_ov = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    // contacts and overlaps at every particle (a fixed one's pairs are counted at both ends too)
    s.pair_contacts += pair_contacts_[i];
    s.wall_contacts += wall_contacts_[i];
    max_ov = std::max({max_ov, pair_overlap_[i], wall_overlap_[i]});
    if (p.inv_mass[i] == 0.0) continue;  // fixed particles carry no energy
    const double v2 = p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i];
    const double w2 = p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i];
    s.kinetic_energy += 0.5 * p.mass[i] * v2;
    s.rotational_energy += 0.5 * w2 / p.inv_inertia[i];
    if (scene_.gravity)
      s.potential_energy -= p.mass[i] * (gravity_.gx * p.x[i] + gravity_.gy * p.y[i] + gravity_.gz * p.z[i]);
    s.momentum[0] += p.mass[i] * p.vx[i];
    s.momentum[1] += p.mass[i] * p.vy[i];
    s.momentum[2] += p.mass[i] * p.vz[i];
    s.max_speed = std::max(s.max_speed, std::sqrt(v2));
  }
  s.pair_contacts /= 2;  // each pair is counted at both of its particles
  s.max_overlap_over_d = max_ov / scene_.material.diameter;
  return s;
}

}  // namespace slugflow
