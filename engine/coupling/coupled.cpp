#include "engine/coupling/coupled.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <utility>

#include "kernels/stream_copy.hpp"

namespace slugflow {

namespace {
// The drag phase's blocks of particles (particle_forces, kick_unkicked_blocks).
constexpr std::size_t kBlock = 256;

// `to` = the first n values of `from`, streamed (kernels/stream_copy.hpp).
void stream_copy_into(aligned_vector<double>& to, const double* from, std::size_t n) {
  to.resize(n);
  stream_copy(from, to.data(), n);
}

// f(begin, end) over the cells in ranges, in parallel: each call writes only
// its cells' values, so the result is the same for any thread count.
template <class F>
void for_cell_ranges(std::size_t cells, F&& f) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256),
                    [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
}
}  // namespace

CoupledSystem::CoupledSystem(DemSystem& dem, const Scene& scene) : dem_(dem), scene_(scene) {
  const GasSpec& g = scene.gas;
  for (int a = 0; a < 3; ++a) {
    lattice_.n[a] = g.cells[a];
    lattice_.lo[a] = scene.domain_lo[a];
    lattice_.h[a] = scene.domain_length[a] / g.cells[a];
    // the particles' periodicity decides the images: y is periodic for the
    // particles even when the gas has one cell between symmetry planes
    lattice_.periodic[a] = scene.periodic[a];
  }
  gradient_ = LsqGradient(lattice_);
  porosity_options_ = {g.porosity == "centroid" ? PorosityModel::centroid : PorosityModel::spherical_cell,
                       g.measuring_diameter, scene.simd};
  interpolation_ =
      g.interpolation == "nearest_cell" ? InterpolationModel::nearest_cell : InterpolationModel::least_squares;
  drag_ = {g.density, g.viscosity};
  formulation_ = g.formulation == "I" ? 1 : g.formulation == "II" ? 2 : 3;

  gas::Grid grid;
  grid.nx = g.cells[0];
  grid.ny = g.cells[1];
  grid.nz = g.cells[2];
  grid.lx = scene.domain_length[0];
  grid.ly = scene.domain_length[1];
  grid.lz = scene.domain_length[2];
  gas::Boundaries bc = gas::Boundaries::periodic_channel();
  if (g.cells[1] > 1 && !scene.periodic[1]) bc.faces[1][0].type = bc.faces[1][1].type = gas::BcType::Wall;
  if (g.z_boundaries == "symmetry") bc.faces[2][0].type = bc.faces[2][1].type = gas::BcType::Symmetry;
  gas::GasParams prm;
  prm.rho = g.density;
  prm.mu = g.viscosity;
  prm.gravity = scene.gravity ? scene.gravity_vector : std::array<double, 3>{0, 0, 0};
  prm.pressure_form = formulation_ == 2 ? gas::PressureForm::EpsGradP : gas::PressureForm::GradP;
  prm.mass_flow = g.density * g.superficial_velocity * grid.ly * grid.lz;
  prm.max_iterations = g.max_iterations;
  prm.tolerance = g.tolerance;
  prm.alpha_u = g.alpha_u;
  prm.alpha_p = g.alpha_p;
  prm.pressure_solve.rel_tol = g.pressure_tolerance;
  prm.momentum_solve.rel_tol = g.momentum_tolerance;
  prm.extrapolate_start = g.extrapolate_start;
  prm.factorization = g.factorization == "iteration" ? gas::Factorization::PerIteration : gas::Factorization::PerStep;
  prm.refactor_interval = g.refactor_interval;
  prm.velocity_scale = std::max(g.superficial_velocity, 0.1);
  gas_ = std::make_unique<gas::GasSolver>(grid, bc, prm);

  const std::size_t nc = lattice_.cells();
  eps_.assign(nc, 1.0);
  Fx_.assign(nc, 0.0);
  Fy_.assign(nc, 0.0);
  Fz_.assign(nc, 0.0);
  for (auto* g : {&grad_u_, &grad_v_, &grad_w_, &grad_eps_, &grad_p_}) g->assign(nc, Vec3d{0, 0, 0});
  if (scene.simd && samples_gas_by_rows<DragArch>) gas_rows_.assign(16 * nc, 0.0);
}

void CoupledSystem::step() {
  const std::int64_t k = dem_.step_count();
  if (!gas_on_ && dem_.time() + 0.5 * scene_.dt >= scene_.gas.start_time) {
    gas_on_ = true;
    dem_.enable_fluid_force(true);
  }
  if (!(gas_on_ && k % scene_.gas.coupling_interval == 0)) {
    dem_.step();
    return;
  }
  // One thread has nothing to overlap: TBB would only run the task inside the
  // DEM step's loops or at wait() (one bench_coupled run: 340 vs 303 ns per
  // particle-step overlapped vs in turn, within the machine's ~10 % noise).
  // One-way coupling has no gas solve to overlap.
  const bool overlap = solves_gas() && scene_.gas.concurrent &&
                       tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism) > 1;
  // In turn, the DEM step's first half-kick and drift run inside the drag
  // phase's loop (particle_forces), each block while it is in cache; overlapped,
  // only in this thread's blocks, the rest after the loop (below). Both ways per
  // particle the same operations on the same values as in DemSystem::step, so
  // the same bits.
  // A gas error surfaces after the DEM step either way, so the particles are
  // never left between the kick-drift and the rest of their step.
  if (!overlap) {
    const Displacements moved = porosity_and_forces(KickDrift::all);
    std::exception_ptr gas_error;
    if (solves_gas()) try {
        solve_gas();
      } catch (...) {
        gas_error = std::current_exception();
      }
    dem_.step_after_drift(moved);
    if (gas_error) std::rethrow_exception(gas_error);
    if (solves_gas()) finish_gas(false, true);
    return;
  }
  // The drag phase on every thread, but the kick-drift only on this one (the
  // thread of the DEM step's contacts): the other thread computes the fluid
  // forces of its blocks and leaves their particles' v, ω and x unwritten; once
  // the gas task has started on it, this thread kicks and drifts those blocks
  // too. A block kicked and drifted on the other thread would leave its v, ω and
  // x modified in that core's cache, where this thread's contacts then fetch
  // them: on the developed slug at the paper's settings (2 threads) the
  // contacts took 543 us after the drag phase with the kick-drift on both
  // threads, 433 us after one on this thread alone (PERFORMANCE.md, "The
  // kick-drift on the contacts' thread"). The operations per particle are those
  // of the phases in turn, so the same bits.
  // Nor does the other thread read this thread's x and v: it samples the gas
  // from a streamed copy of them (particle_forces), and the porosity ahead
  // reads a streamed copy of the drifted positions (kick_drift_and_copy); the
  // reactions of this thread's blocks and the fluid forces of the other's are
  // handed over the same way (particle_forces). Had
  // it read x and v themselves, its core would hold their lines, and every
  // store of this thread's kick-drift would first have to invalidate them:
  // bench_coupled's slug on 2 threads, 3 rounds alternating, 721-730 us per
  // step reading them, 693-703 with the copies (PERFORMANCE.md). When lines
  // move cheaply between the cores, the copies cost more than they save (5 %
  // slower, measured 20 minutes later on the same machine), so a tuner times both
  // ways as the run goes and keeps the faster (copy_tuner.hpp): the same bits
  // either way.
  const auto step_begin = std::chrono::steady_clock::now();
  const std::int64_t builds_at_start = dem_.neighbor_builds();
  copies_this_step_ = forced_copies_ >= 0 ? forced_copies_ == 1 : copy_tuner_.copies();
  if (copies_this_step_) ++streamed_copy_steps_;
  update_porosity();
  Displacements moved;
  {
    ScopedPhase t(dem_.phase_times().drag);
    moved = particle_forces(KickDrift::on_this_thread);
  }
  // The next coupling step's porosity reads only the positions, and the rest
  // of this DEM step does not move them (the second half-kick changes only
  // the velocities) unless it rebuilds the neighbour list, whose Morton
  // re-sort permutes the store. So when the next step couples too and no
  // rebuild is due, the gas task computes it after the solve, into a second
  // field that the next step takes in place of its porosity phase: the same
  // function of the same positions, so the same bits. The porosity phase
  // (91 us on two threads of a quiet minute, 140-150 us in a slow one) then
  // leaves the critical path, for ~140 us on the gas task's core, which the
  // DEM step's contacts had shared before: measured on the slug, 2 threads,
  // in one process, alternate 50-step blocks with and without: 0.961 of the
  // step time (median of 20 block pairs, 707 vs 737 us per step); in a slow
  // minute, 911 vs 1003 us (PERFORMANCE.md). The positions it reads are the
  // drifted ones: the task waits for this thread's decision (`ahead`), which
  // comes after the drift (in practice long before the solve ends).
  const std::int64_t next_step = k + 1, builds = dem_.neighbor_builds();
  std::atomic<int> ahead{-1};  // -1: the drift is not done; then 1 (compute ahead) or 0
  auto decide = [&ahead](int value) {
    ahead.store(value);
    ahead.notify_one();
  };
  // The DEM step reads the fluid forces just computed from the gas of the
  // previous coupling step; the gas solve reads only ε and the spread forces
  // (eps_, Fx_…, the coupling's own arrays, which the DEM step does not touch)
  // and writes only its own state and the gas gradients (grad_u_…, read by the
  // next coupling step's drag, never by the DEM step). So the
  // two are independent: the solve (serial, ~1/3 of a coupled step) runs on a
  // task while the DEM step's parallel loops take the other threads, and each
  // computes exactly what it computes in turn.
  tbb::task_group solving;
  solving.run([this, &ahead, next_step, builds] {
    solve_gas();
    ahead.wait(-1);
    if (ahead.load() == 1) porosity_ahead(next_step, builds);
  });
  try {
    {
      ScopedPhase t(dem_.phase_times().integration);
      moved = merge(moved, kick_unkicked_blocks());
    }
    if (copies_this_step_)
      stream_fence();  // the drifted positions' copy before the decision that lets the task read it
    // every block's drifted positions are copied now (kick_drift_and_copy),
    // and stay current until the next drift unless this step rebuilds
    drifted_copy_step_ = copies_for_next_step() ? k : -1;
    drifted_copy_builds_ = dem_.neighbor_builds();
    decide(scene_.gas.coupling_interval == 1 && !dem_.rebuild_due(moved) ? 1 : 0);
    dem_.step_after_drift(moved);
    // v for the next step's sampling, copied now rather than at that step's
    // start: now this thread would otherwise wait for the gas task, then the
    // other thread would wait
    velocity_copy_step_ = -1;
    if (copies_for_next_step()) {
      const ParticleStore& p = dem_.particles();
      const double* v[3] = {p.vx.data(), p.vy.data(), p.vz.data()};
      for (int a = 0; a < 3; ++a) stream_copy_into(sampled_kinematics_[3 + a], v[a], p.size());
      velocity_copy_step_ = k;
    }
  } catch (...) {
    if (ahead.load() == -1) decide(0);  // (the task must not wait for a drift that never comes)
    try {
      solving.wait();  // the task uses this object: finish it before unwinding
    } catch (...) {
    }
    throw;  // the DEM step's error comes first
  }
  solving.wait();  // rethrows a gas-solver exception
  finish_gas(true, true);
  // the tuner times only steps alike: no rebuild, the porosity from the step before
  if (forced_copies_ < 0 && porosity_taken_ahead_ && dem_.neighbor_builds() == builds_at_start)
    copy_tuner_.record(std::chrono::duration<double>(std::chrono::steady_clock::now() - step_begin).count());
}

void CoupledSystem::gas_gradients() {
  // Eq. 5 needs ∇φ_c of the cell holding each particle: evaluate the
  // least-squares gradients once per cell and gas step (a few thousand cells)
  // instead of once per particle and field.
  const gas::GasState& s = gas_->state();
  const bool has_v = gas_has_y();
  const bool lsq = interpolation_ == InterpolationModel::least_squares;
  for_cell_ranges(lattice_.cells(), [&](std::size_t b, std::size_t e) {
    gradient_.gradients(s.p, grad_p_.data(), b, e);  // the pressure-gradient force needs it in either model
    if (!lsq) return;                                // nearest cell: φ_p = φ_c (zero gradient)
    gradient_.gradients(s.u, grad_u_.data(), b, e);
    if (has_v) gradient_.gradients(s.v, grad_v_.data(), b, e);
    gradient_.gradients(s.w, grad_w_.data(), b, e);
  });
  gas_gradients_current_ = true;
}

Displacements CoupledSystem::particle_forces(KickDrift kick_drift) {
  ParticleStore& p = dem_.particles();
  const std::size_t n = p.size();
  reaction_x_.resize(n);
  reaction_y_.resize(n);
  reaction_z_.resize(n);
  if (!gas_gradients_current_) gas_gradients();
  const gas::GasState& s = gas_->state();
  FluidForceParams fluid;
  fluid.formulation = formulation_;
  fluid.gas_density = scene_.gas.density;
  for (int a = 0; a < 3; ++a) fluid.gravity[a] = scene_.gravity ? scene_.gravity_vector[a] : 0.0;
  fluid.mean_gradient = s.mean_pressure_gradient;  // P = p* + ρ g·r − G x
  const bool has_v = gas_has_y();
  const double eps_min = scene_.gas.min_porosity;
  const CellLattice& g = lattice_;
  // Each particle reads the gas fields and writes only its own entries: parallel
  // over blocks, identical for any thread count. Per sub-block of kBlock
  // particles: (1) interpolate u, ε and take ∇P of the particle's cell into
  // SoA scratch; (2) the drag coefficients β over the scratch, SIMD;
  // (3) f_d = β (u − v) and the formulation's force and reaction
  // (kernels/drag.hpp, over batches with kernels.simd); (4) with the
  // kick-drift, the DEM step's first integration of the block.
  GasCellFields fields{s.u.data(),
                       has_v ? s.v.data() : nullptr,
                       s.w.data(),
                       eps_.data(),
                       &grad_u_[0].x,
                       has_v ? &grad_v_[0].x : nullptr,
                       &grad_w_[0].x,
                       &grad_eps_[0].x,
                       {},
                       eps_min};
  for (int a = 0; a < 3; ++a) fields.axis[a] = g.axis(a);
  static_assert(sizeof(Vec3d) == 3 * sizeof(double), "the gradients are read as 3 doubles per cell");
  const bool simd = scene_.simd;
  // ∇ε of this step's porosity and, for the AVX-512 sampling, each cell's
  // values as two rows of 8: per batch of 8 particles 16 row loads and two
  // 8 x 8 transpositions instead of 12 gathers (16 with a y velocity).
  // BM_GasSample, 11 000 particles on the paper's grid, medians of 5
  // interleaved: 35.7 us by rows vs 69.1 us by gathers (sorted particles);
  // the slug's drag phase, alternate 50-step blocks of one run, 0.897 of the
  // time on 1 thread (219 vs 243 us), 0.865 on 2. Packing: 1260 cells x 16.
  const bool lsq = interpolation_ == InterpolationModel::least_squares, by_rows = !gas_rows_.empty();
  if (lsq || by_rows)
    for_cell_ranges(lattice_.cells(), [&](std::size_t b, std::size_t e) {
      if (lsq) gradient_.gradients(eps_, grad_eps_.data(), b, e);
      if (by_rows)
        for (std::size_t c = b; c < e; ++c) pack_gas_row(fields, c, gas_rows_.data() + 16 * c);
    });
  if (by_rows) fields.rows = gas_rows_.data();
  const std::size_t blocks = (n + kBlock - 1) / kBlock;
  block_moved_.assign(blocks, Displacements{});
  block_clamped_.assign(blocks, 0);
  unkicked_.assign(blocks, 0);
  const int this_thread = tbb::this_task_arena::current_thread_index();
  // Overlapped: every block samples from streamed copies of x and v (see
  // step() and sampled_kinematics_), made by this thread: here, or after the
  // last step's drift (x) and second half-kick (v).
  const double* kinematics[6] = {p.x.data(), p.y.data(), p.z.data(), p.vx.data(), p.vy.data(), p.vz.data()};
  if (kick_drift == KickDrift::on_this_thread && copies_this_step_) {
    // x, y, z have not changed since the last step's drift when that step
    // copied them after it and rebuilt no neighbour list (its re-sort and wrap
    // are the only writes to positions in between): sample from that copy.
    // The fused kick-drift below overwrites a block's copy only after the
    // block's sampling, on the same thread; the other thread's blocks after the loop.
    // Likewise v, copied after the last step's second half-kick (step()).
    const std::int64_t last_step = dem_.step_count() - 1;
    const bool drifted_copy_current = drifted_copy_step_ == last_step &&
                                      drifted_copy_builds_ == dem_.neighbor_builds() &&
                                      drifted_positions_[0].size() == n;
    const bool velocity_copy_current = velocity_copy_step_ == last_step && sampled_kinematics_[3].size() == n;
    reused_copies_.positions += drifted_copy_current;
    reused_copies_.velocities += velocity_copy_current;
    // each copy serves one step: step() marks them again once this one is whole
    drifted_copy_step_ = velocity_copy_step_ = -1;
    for (int a = 0; a < 6; ++a) {
      if (a < 3 && drifted_copy_current) {
        kinematics[a] = drifted_positions_[a].data();
        continue;
      }
      if (a >= 3 && velocity_copy_current) {
        kinematics[a] = sampled_kinematics_[a].data();
        continue;
      }
      stream_copy_into(sampled_kinematics_[a], kinematics[a], n);
      kinematics[a] = sampled_kinematics_[a].data();
    }
    for (auto& a : drifted_positions_) a.resize(n);
    stream_fence();  // (before the loop's tasks reach the other thread)
  }
  const bool overlapped = kick_drift == KickDrift::on_this_thread, hands_over = overlapped && copies_this_step_;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const tbb::blocked_range<std::size_t>& range) {
    const bool here = tbb::this_task_arena::current_thread_index() == this_thread;
    alignas(64) double eps[kBlock], slip_speed[kBlock], beta[kBlock];
    alignas(64) double sx[kBlock], sy[kBlock], sz[kBlock];
    alignas(64) std::int32_t cell[kBlock];
    alignas(64) double handed_over[3][kBlock];
    for (std::size_t b = range.begin(); b != range.end(); ++b) {
      const std::size_t b0 = b * kBlock, m = std::min(kBlock, n - b0);
      // (1) the gas at the particles: cell, ε and the slip u − v
      if (simd) {
        sample_gas_batch<DragArch>(fields, kinematics[0] + b0, kinematics[1] + b0, kinematics[2] + b0,
                                   kinematics[3] + b0, kinematics[4] + b0, kinematics[5] + b0, m, cell, eps, sx, sy,
                                   sz);
      } else {
        for (std::size_t l = 0; l < m; ++l) {
          const std::size_t i = b0 + l;
          const GasSample gs = sample_gas(fields, {kinematics[0][i], kinematics[1][i], kinematics[2][i]},
                                          {kinematics[3][i], kinematics[4][i], kinematics[5][i]});
          cell[l] = gs.cell, eps[l] = gs.eps, sx[l] = gs.slip.x, sy[l] = gs.slip.y, sz[l] = gs.slip.z;
        }
      }
      // the samples the clamp held at the bound (counted, so that the run reports them)
      std::int64_t at_bound = 0;
      for (std::size_t l = 0; l < m; ++l) at_bound += eps[l] <= eps_min;
      block_clamped_[b] = at_bound;
      // (2) |u − v| in a loop of its own, so that GCC vectorises the square roots, and β
      for (std::size_t l = 0; l < m; ++l) slip_speed[l] = std::sqrt(sx[l] * sx[l] + sy[l] * sy[l] + sz[l] * sz[l]);
      const double* radius = p.radius.data() + b0;
      if (simd)
        di_felice_beta_batch<DragArch>(drag_, radius, eps, slip_speed, beta, m);
      else  // kernels.simd = false: every scalar reference, the drag's too
        for (std::size_t l = 0; l < m; ++l) beta[l] = di_felice_beta(drag_, radius[l], eps[l], slip_speed[l]);
      // (3) the forces and their reactions. Overlapped, what the other thread
      // reads next goes through streamed copies (see step()): from this
      // thread the reactions (the gas task spreads them), from the other the
      // fluid forces (this thread kicks with them).
      double* force_out[3] = {p.fluid_fx.data() + b0, p.fluid_fy.data() + b0, p.fluid_fz.data() + b0};
      double* reaction_out[3] = {reaction_x_.data() + b0, reaction_y_.data() + b0, reaction_z_.data() + b0};
      double** streamed = !hands_over ? nullptr : here ? reaction_out : force_out;
      double* final_out[3] = {};
      if (streamed != nullptr)
        for (int a = 0; a < 3; ++a) final_out[a] = std::exchange(streamed[a], handed_over[a]);
      auto forces = simd ? &fluid_forces_batch<DragArch> : &fluid_forces;
      forces(fluid, radius, eps, beta, sx, sy, sz, cell, &grad_p_[0].x, p.inv_mass.data() + b0, m, force_out[0],
             force_out[1], force_out[2], reaction_out[0], reaction_out[1], reaction_out[2]);
      if (streamed != nullptr) {
        for (int a = 0; a < 3; ++a) stream_copy(handed_over[a], final_out[a], m);
        stream_fence();  // (before the loop's join or the gas task's spawn hands them over)
      }
      // (4) the DEM step's first half-kick and drift, with these forces
      if (kick_drift == KickDrift::all)
        block_moved_[b] = dem_.kick_drift(b0, b0 + m);
      else if (overlapped && here && fuse_every_ > 0 && b % static_cast<std::size_t>(fuse_every_) == 0)
        block_moved_[b] = kick_drift_and_copy(b0, b0 + m);
      else if (overlapped)
        unkicked_[b] = 1;
    }
  });
  for (const std::int64_t c : block_clamped_) stats_.porosity_clamped_samples += c;
  Displacements moved;
  if (kick_drift != KickDrift::none)
    for (const Displacements& d : block_moved_) moved = merge(moved, d);  // exact: any order (unkicked: zeros)
  return moved;
}

Displacements CoupledSystem::kick_unkicked_blocks() {
  const std::size_t n = dem_.particles().size();
  Displacements moved;
  for (std::size_t b = 0; b < unkicked_.size(); ++b)
    if (unkicked_[b]) {
      moved = merge(moved, kick_drift_and_copy(b * kBlock, std::min(n, (b + 1) * kBlock)));
      unkicked_[b] = 0;
      ++blocks_kicked_after_drag_;
    }
  return moved;
}

Displacements CoupledSystem::kick_drift_and_copy(std::size_t begin, std::size_t end) {
  const Displacements moved = dem_.kick_drift(begin, end);
  if (!copies_for_next_step()) return moved;
  const ParticleStore& p = dem_.particles();
  stream_copy(p.x.data() + begin, drifted_positions_[0].data() + begin, end - begin);
  stream_copy(p.y.data() + begin, drifted_positions_[1].data() + begin, end - begin);
  stream_copy(p.z.data() + begin, drifted_positions_[2].data() + begin, end - begin);
  return moved;
}

// Each phase is timed into the DEM system's PhaseTimes (so the phase table, the
// checkpointed totals and the --trace events come from the same clock readings).
void CoupledSystem::couple() {
  porosity_and_forces(KickDrift::none);
  if (!solves_gas()) return;
  solve_gas();
  finish_gas(false, false);
}

Displacements CoupledSystem::porosity_and_forces(KickDrift kick_drift) {
  update_porosity();
  Displacements moved;
  {
    ScopedPhase t(dem_.phase_times().drag);  // (with the kick-drift: the first integration is timed as drag)
    moved = particle_forces(kick_drift);
  }
  if (!solves_gas()) ++stats_.gas_steps;  // one-way: the particles feel the held gas, the gas feels nothing
  return moved;
}

// The reaction forces spread onto the cells (serial, ~23 000 weights on the
// slug scene: 2.08 per particle), the gas step and the gas gradients. All read
// and write only the coupling's and the gas solver's own arrays, so all belong
// to the part that can run alongside the DEM step.
void CoupledSystem::solve_gas() {
  spread_begin_ = std::chrono::steady_clock::now();
  // (one y cell: the gas has no y momentum, and Fy_ stays zero)
  const std::span<double> Fy = gas_has_y() ? std::span<double>(Fy_) : std::span<double>();
  spread_particle_forces(porosity_, lattice_, reaction_x_, reaction_y_, reaction_z_, Fx_, Fy, Fz_);
  gas_begin_ = std::chrono::steady_clock::now();
  gas::ForceField F{Fx_, Fy_, Fz_, {}};
  try {
    stats_.last = gas_->step(scene_.dt * scene_.gas.coupling_interval, eps_, F);
  } catch (const std::invalid_argument& e) {  // inputs gone bad mid-run: the run stops on it, as on any check
    // (on the gas task's thread: the DEM step's counters are not this thread's to read)
    throw StabilityError(fmt::format("the gas step refused its input: {}", e.what()));
  }
  ++stats_.gas_steps;
  gas_gradients();  // for the next coupling step's drag (here, they overlap the DEM step too)
  gas_end_ = std::chrono::steady_clock::now();
}

void CoupledSystem::finish_gas(bool concurrent, bool after_dem_step) {
  // the spreading counts as drag (the particle–fluid forces), the rest as gas
  double& drag = dem_.phase_times().drag;
  double& gas = dem_.phase_times().gas;
  drag += std::chrono::duration<double>(gas_begin_ - spread_begin_).count();
  gas += std::chrono::duration<double>(gas_end_ - gas_begin_).count();
  // this step's gas task computed the next step's porosity (update_porosity
  // clears ahead_step_ at every coupling step)
  const bool ahead = concurrent && ahead_step_ == dem_.step_count();
  double& porosity = dem_.phase_times().porosity;
  if (ahead) porosity += std::chrono::duration<double>(ahead_end_ - ahead_begin_).count();
  if (PhaseTrace* trace = active_phase_trace) {
    auto record = concurrent ? record_concurrent_phase : record_phase;
    record(*trace, &drag, spread_begin_, gas_begin_);
    record(*trace, &gas, gas_begin_, gas_end_);
    if (ahead) record(*trace, &porosity, ahead_begin_, ahead_end_);
  }
  // the coupling step's own step and time (checked after the DEM step, but for couple())
  const std::int64_t step = dem_.step_count() - (after_dem_step ? 1 : 0);
  if (!stats_.last.converged && !std::isfinite(stats_.last.momentum_residual))
    throw StabilityError(
        fmt::format("gas solve produced non-finite velocities at step {} (t = {:.6g} s), SIMPLE iteration {}: check "
                    "the gas keys (gas.*) and time.dt",
                    step, static_cast<double>(step) * scene_.dt, stats_.last.iterations));
  if (!stats_.last.converged)
    throw StabilityError(
        fmt::format("gas solve did not converge at step {} (t = {:.6g} s): {} SIMPLE iterations, "
                    "mass residual {:.3g}, momentum residual {:.3g} (gas.tolerance = {:g})",
                    step, static_cast<double>(step) * scene_.dt, stats_.last.iterations, stats_.last.mass_residual,
                    stats_.last.momentum_residual, scene_.gas.tolerance));
}

void CoupledSystem::porosity_ahead(std::int64_t step, std::int64_t builds) {
  ahead_begin_ = std::chrono::steady_clock::now();  // (after the task's wait for the drift)
  // porosity_'s scratch (no part of its result) is lent for the computation,
  // so that neither field allocates scratch of its own
  struct Lend {
    PorosityField &from, &to;
    Lend(PorosityField& a, PorosityField& b) : from(a), to(b) { swap_scratch(from, to); }
    ~Lend() { swap_scratch(from, to); }
  } lent(porosity_, porosity_ahead_);
  const double* positions[3] = {drifted_positions_[0].data(), drifted_positions_[1].data(),
                                drifted_positions_[2].data()};
  // On this thread alone. The other (the DEM step's) used to join the blocks
  // once its step was done, at solving.wait(); but then it writes part of the
  // slot arrays and the CSR that this core reads next (the CSR copy, the solid
  // sums, the next step's spreading), and every such line crosses the cores.
  // Developed slug (the base case's 1.0 s checkpoint, continued 2000 steps,
  // 2 threads), median step, 4 rounds alternating: 598 / 614 / 591 / 596 µs
  // alone against 632 / 630 / 645 / 623 µs joined; the porosity ahead itself
  // 133 µs alone against 161 µs joined (PERFORMANCE.md).
  ahead_update_ =
      porosity_into(porosity_ahead_, eps_ahead_, copies_this_step_ ? positions : nullptr, PorosityThreads::this_one);
  ahead_step_ = step;
  ahead_builds_ = builds;
  ahead_end_ = std::chrono::steady_clock::now();
}

// The porosity of the cells, the particle→cell weights and the gas volume
// correction; at the first coupling also the initial gas.
void CoupledSystem::update_porosity() {
  PorosityUpdate u;
  const ParticleStore& p = dem_.particles();
  if (ahead_step_ == dem_.step_count() && ahead_builds_ == dem_.neighbor_builds() &&
      porosity_ahead_.offsets.size() == p.size() + 1) {
    std::swap(porosity_, porosity_ahead_);  // the result, then the scratch back
    swap_scratch(porosity_, porosity_ahead_);
    eps_.swap(eps_ahead_);
    u = ahead_update_;
    porosity_taken_ahead_ = true;
  } else {
    porosity_taken_ahead_ = false;
    ScopedPhase t(dem_.phase_times().porosity);
    // one thread: the serial path, which packs straight into the CSR (no slot region, no copy)
    const bool one_thread = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism) == 1;
    u = porosity_into(porosity_, eps_, nullptr, one_thread ? PorosityThreads::this_one : PorosityThreads::all);
  }
  ahead_step_ = -1;
  stats_.porosity_shift = u.shift;
  stats_.max_porosity_shift = std::max(stats_.max_porosity_shift, std::abs(u.shift));
  stats_.min_porosity = u.min_porosity;
  if (!(u.min_porosity >= scene_.gas.min_porosity))
    throw StabilityError(
        fmt::format("porosity {:.4g} at step {} (t = {:.6g} s) is below gas.min_porosity = {:g}: the "
                    "gas cells are finer than the packing allows (coarsen gas.cells or enlarge "
                    "gas.measuring_diameter)",
                    u.min_porosity, dem_.step_count(), dem_.time(), scene_.gas.min_porosity));
  if (stats_.gas_steps == 0) {
    // The gas starts from the particles' porosity (not from ε = 1, which would
    // ask the incompressible gas to vacate the solid volume in one step) and
    // at the imposed superficial velocity along x; the first forces on the
    // particles are those of this initial gas.
    gas::GasState& s = gas_->state();
    const double u0 = scene_.gas.superficial_velocity;
    for (std::size_t c = 0; c < eps_.size(); ++c) {
      s.eps[c] = s.eps_old[c] = eps_[c];
      s.u[c] = s.u_old[c] = u0 / eps_[c];
    }
    gas_->reset_fluxes();
    gas_gradients_current_ = false;
  }
}

CoupledSystem::PorosityUpdate CoupledSystem::porosity_into(PorosityField& field, std::vector<double>& eps,
                                                           const double* const* positions, PorosityThreads threads) {
  compute_porosity(dem_.particles(), lattice_, porosity_options_, field, positions, threads);
  // The gas is incompressible and the periodic channel is closed, so its
  // volume Σ ε_c V_c must not change. The particles' solid volume does not, but
  // the spherical-cell estimate of it drifts a little as particles move (the
  // measuring spheres overlap and leave gaps), which no pressure field could
  // absorb. Hand the drift back to the cells in proportion to their solid
  // fraction (empty cells stay at ε = 1), so that Σ ε V keeps its value from
  // the first gas step exactly; stats().porosity_shift reports its size.
  const std::size_t nc = field.porosity.size();
  double total = 0, solid = 0;
  for (std::size_t c = 0; c < nc; ++c) {
    total += field.porosity[c];
    solid += 1.0 - field.porosity[c];
  }
  if (stats_.gas_steps == 0) reference_porosity_sum_ = total;
  const double drift = reference_porosity_sum_ - total;
  PorosityUpdate u;
  u.shift = drift / static_cast<double>(nc);
  eps.resize(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    const double e = field.porosity[c];
    eps[c] = solid > 0 ? e + drift * (1.0 - e) / solid : e;
    u.min_porosity = std::min(u.min_porosity, eps[c]);
  }
  return u;
}

double CoupledSystem::pressure_drop() const { return gas_->state().mean_pressure_gradient * scene_.domain_length[0]; }

double CoupledSystem::pressure_at(int i, int j, int k) const { return gas_->full_pressure(i, j, k); }

}  // namespace slugflow
