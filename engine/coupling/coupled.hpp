#pragma once
// Four-way CFD-DEM coupling (SPEC §4). Every K DEM steps (K = gas.coupling_interval):
//   1. porosity ε and particle→cell weights from the particles (eq. 6);
//   2. gas velocity, ε and ∇P at each particle from the last gas solution
//      (eq. 5), and the particle–fluid force on each particle (Di Felice drag
//      plus the pressure-gradient force of the scene's formulation), held
//      fixed in the DEM until the next coupling step;
//   3. the reaction of those forces spread onto the cells with the weights of
//      step 1 (exactly conservative), and one implicit gas step of K Δt.
// Per coupling step the gas receives exactly −(impulse the particles receive).
//
// Formulations (SPEC §3 table), the gas pressure term / particle force / what the gas gets:
//   I   −∇P    f_d − V_p ∇P          Σ (f_d − V_p ∇P)/ΔV   (the paper's eq. 4)
//   II  −ε∇P   f_d − V_p ∇P          Σ f_d / ΔV            ("model A")
//   III −∇P    f_d/ε − ρf V_p g      Σ (f_d/ε) / ΔV         ("model B")
#include <algorithm>
#include <chrono>
#include <memory>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/coupling/copy_tuner.hpp"
#include "engine/coupling/interpolation.hpp"
#include "engine/coupling/porosity.hpp"
#include "engine/dem.hpp"
#include "engine/gas/gas_solver.hpp"
#include "kernels/drag.hpp"
#include "kernels/drag_simd.hpp"
#include "kernels/gas_sample_simd.hpp"

namespace slugflow {
class CheckpointReader;  // engine/checkpoint.hpp

struct CouplingStats {
  std::int64_t gas_steps = 0;
  gas::SimpleStats last{};
  double min_porosity = 1.0;
  double porosity_shift = 0;  // uniform ε correction that keeps the gas volume (see couple())
  // Over all coupling steps (saved with a checkpoint): the particles' samples
  // of the interpolated porosity held at gas.min_porosity (a least-squares
  // extrapolation below it, in cells above it; the drag then uses the bound),
  // and the largest |porosity_shift|.
  std::int64_t porosity_clamped_samples = 0;
  double max_porosity_shift = 0;
};

class CoupledSystem {
 public:
  // `dem` must outlive this object; the scene's gas section must be enabled.
  CoupledSystem(DemSystem& dem, const Scene& scene);

  // One DEM step, preceded by a coupling step when one is due: the porosity,
  // the drag with the DEM step's first half-kick and drift fused into its
  // loop, the gas solve, then the rest of the DEM step. With gas.concurrent
  // the gas solve runs on a TBB task alongside the rest of the DEM step, and
  // the kick-drift is fused only on this thread (see coupled.cpp); the result
  // is bitwise the same. A gas error is thrown after
  // the DEM step, so the state is then that of a whole step.
  void step();
  void run_steps(std::int64_t n) {
    for (std::int64_t i = 0; i < n; ++i) step();
  }
  // The coupling step itself, all phases in turn (public for tests).
  void couple();

  const gas::GasSolver& gas() const { return *gas_; }
  gas::GasSolver& gas() { return *gas_; }
  const PorosityField& porosity() const { return porosity_; }
  // The field the gas task fills for the next coupling step (see coupled.cpp; memory report).
  const PorosityField& porosity_ahead() const { return porosity_ahead_; }
  // The gas fields as the drag phase reads them with AVX-512 (empty otherwise; memory report).
  const aligned_vector<double>& gas_rows() const { return gas_rows_; }
  // The overlapped step's streamed copies of particle fields (memory report).
  std::span<const aligned_vector<double>, 6> sampled_kinematics() const { return sampled_kinematics_; }
  std::span<const aligned_vector<double>, 3> drifted_positions() const { return drifted_positions_; }
  const CellLattice& lattice() const { return lattice_; }
  const CouplingStats& stats() const { return stats_; }
  // Blocks of particles whose first half-kick and drift this thread ran after
  // an overlapped step's drag phase, because the other thread had computed
  // their fluid forces (see step()); counted since construction, not saved.
  std::int64_t blocks_kicked_after_drag() const { return blocks_kicked_after_drag_; }
  // Tests: the overlapped step's drag phase fuses the kick-drift into this
  // thread's blocks b with b % every == 0 only (1, the default: all of them;
  // 0: none), so that the path after it is taken whichever thread computed a
  // block (0), or both paths in one step (2).
  void fuse_kick_drift_in_drag(int every) { fuse_every_ = every; }
  // Tests: the overlapped step with the streamed copies always (1) or never
  // (0) instead of as the tuner chooses (-1, the default; engine/coupling/copy_tuner.hpp).
  void force_streamed_copies(int mode) {
    if (mode < -1 || mode > 1) throw std::invalid_argument("force_streamed_copies: mode must be -1, 0 or 1");
    forced_copies_ = mode;
  }
  // Overlapped steps taken with the streamed copies, and the tuner's trials
  // and switches, over the whole run (checkpointed). A step's sampling may read
  // copies of x and v made during the step before (see particle_forces): edit
  // the particles between coupled steps only through a new CoupledSystem.
  std::int64_t streamed_copy_steps() const { return streamed_copy_steps_; }
  const CopyTuner& copy_tuner() const { return copy_tuner_; }
  // Of those steps, the ones whose sampling read the last step's copies of the
  // drifted positions and of v instead of copying them again (not saved).
  struct ReusedCopies {
    std::int64_t positions = 0, velocities = 0;
  };
  ReusedCopies reused_copies() const { return reused_copies_; }
  bool gas_on() const { return gas_on_; }

  // Pressure drop over one period, G Lx [Pa], of the last gas step.
  double pressure_drop() const;
  // Full pressure P at a cell centre (eq. 8: includes −G x).
  double pressure_at(int i, int j, int k) const;

  // Checkpoints: the coupling's held state and the gas solver's (the DEM is
  // serialised on its own). Reading turns the fluid force back on if it was.
  template <class Ar>
  void serialize(Ar& ar) {
    ar(gas_on_);
    ar(reference_porosity_sum_);
    ar(stats_);
    ar(eps_);
    ar(Fx_);
    ar(Fy_);
    if constexpr (std::is_same_v<Ar, CheckpointReader>)  // (one y cell: never spread; older checkpoints held y sums)
      if (!gas_has_y()) std::fill(Fy_.begin(), Fy_.end(), 0.0);
    ar(Fz_);
    ar(reaction_x_);
    ar(reaction_y_);
    ar(reaction_z_);
    ar(porosity_.porosity);
    ar(porosity_.solid_volume);
    ar(porosity_.measuring_volume);
    ar(porosity_.offsets);
    ar(porosity_.cell);
    ar(porosity_.weight);
    ar(porosity_.lens);
    ar(*gas_);
    // the copies' tuner and its count, so that a resumed run's summary covers the whole run
    // (the choice changes timing only: both ways give the same bits)
    ar(copy_tuner_);
    ar(streamed_copy_steps_);
    // The gas gradients are a function of the gas state: recomputed after a
    // read (not after a write, which changes nothing).
    if constexpr (std::is_same_v<Ar, CheckpointReader>) {
      gas_gradients_current_ = false;
      ahead_step_ = -1;  // (a porosity computed ahead is not saved: the next coupling step computes it)
      drifted_copy_step_ = velocity_copy_step_ = -1;  // (nor are the streamed copies)
    }
    dem_.enable_fluid_force(gas_on_);
  }

 private:
  // ∇u, ∇v, ∇w and ∇p* of the cells from the gas state; at the end of every gas
  // step (on the solve's task, alongside the DEM step) and before the drag of
  // a coupling step whose gas state changed otherwise (the initial gas, a resume).
  void gas_gradients();
  // The porosity of the particles' current positions into `field` and `eps`
  // (ε with the gas-volume correction); returns the correction's shift and
  // the smallest ε. Sets the reference volume at the first gas step.
  struct PorosityUpdate {
    double shift = 0, min_porosity = 1;
  };
  PorosityUpdate porosity_into(PorosityField& field, std::vector<double>& eps, const double* const* positions = nullptr,
                               PorosityThreads threads = PorosityThreads::all);
  // porosity_ and eps_ for this coupling step (taken from porosity_ahead_ when
  // it holds these positions), the ε bound's check and, at the first
  // coupling, the initial gas.
  void update_porosity();
  // On the gas task, after the solve: the next coupling step's porosity into
  // porosity_ahead_ (see step()).
  void porosity_ahead(std::int64_t step, std::int64_t builds);
  // The fluid forces on the particles and their reactions. With the kick-drift
  // a block of particles then takes the DEM step's first half-kick and drift
  // (DemSystem::kick_drift) while it is in cache: every block (`all`), or only
  // the blocks that the calling thread computes (`on_this_thread`; the others
  // are marked in unkicked_, for kick_unkicked_blocks). Returns the
  // displacements since the builds of the blocks kicked here (else zeros).
  enum class KickDrift { none, all, on_this_thread };
  Displacements particle_forces(KickDrift kick_drift);
  // The first half-kick and drift of the blocks particle_forces left unkicked, on this thread.
  Displacements kick_unkicked_blocks();
  // The kick-drift of [begin, end) on the overlapped path, followed by the
  // streamed copy of the drifted positions for the porosity ahead.
  Displacements kick_drift_and_copy(std::size_t begin, std::size_t end);
  // The coupling step up to the spreading and the gas solve (see particle_forces).
  Displacements porosity_and_forces(KickDrift kick_drift);
  bool solves_gas() const { return scene_.gas.solve; }  // two-way coupling (false: the gas is held)
  // The gas solve of a coupling step, timed by its own clock (it may run on
  // another thread, where ScopedPhase must not record); finish_gas() adds the
  // time and the trace event (on its own track when it ran concurrently) on
  // the time loop's thread.
  void solve_gas();
  void finish_gas(bool concurrent, bool after_dem_step);
  std::chrono::steady_clock::time_point spread_begin_, gas_begin_, gas_end_, ahead_begin_, ahead_end_;

  DemSystem& dem_;
  Scene scene_;
  CellLattice lattice_;
  LsqGradient gradient_;
  PorosityOptions porosity_options_;
  InterpolationModel interpolation_;
  DragParams drag_;
  int formulation_ = 1;
  std::unique_ptr<gas::GasSolver> gas_;
  PorosityField porosity_;
  std::vector<double> eps_, Fx_, Fy_, Fz_, reaction_x_, reaction_y_, reaction_z_;
  // The porosity computed ahead on the gas task for DEM step ahead_step_ (-1:
  // none), valid while the neighbour builds still number ahead_builds_.
  PorosityField porosity_ahead_;
  std::vector<double> eps_ahead_;
  PorosityUpdate ahead_update_;
  std::int64_t ahead_step_ = -1, ahead_builds_ = -1;
  // particle_forces: per block, the kick-drift's displacements since the builds,
  // and whether the block still waits for its kick-drift (KickDrift::on_this_thread)
  std::vector<Displacements> block_moved_;
  std::vector<std::int64_t> block_clamped_;  // per block of the drag phase: its samples at gas.min_porosity
  // The overlapped step's streamed copies (kernels/stream_copy.hpp) of what
  // the gas task's thread reads of the particles, so that its core never holds
  // the lines this thread writes: x, y, z, vx, vy, vz for the drag phase's
  // sampling (copied at its start, or x, y, z taken from the last step's
  // drifted copies and v copied at the end of the last step), and x, y, z after
  // the drift (the porosity ahead reads them).
  aligned_vector<double> sampled_kinematics_[6], drifted_positions_[3];
  // whether this overlapped step makes and reads them (copy_tuner_ chooses)
  bool copies_this_step_ = false;
  // Whether this step copies its drifted x and its v for the next step's
  // readers (the porosity ahead and the sampling): only when the next step
  // couples too, which is every step only with the gas every step.
  bool copies_for_next_step() const { return copies_this_step_ && scene_.gas.coupling_interval == 1; }
  // Whether the gas has a y velocity (more than one y cell; else it solves no y momentum, Grid::has_y).
  bool gas_has_y() const { return lattice_.n[1] > 1; }
  // the step whose drift the drifted positions' copies hold (all blocks), and
  // the neighbour builds before that step's rebuild test (-1: none current)
  std::int64_t drifted_copy_step_ = -1, drifted_copy_builds_ = -1;
  std::int64_t velocity_copy_step_ = -1;  // the step after whose second half-kick v was copied
  ReusedCopies reused_copies_;
  bool porosity_taken_ahead_ = false;  // this step's porosity came from the gas task (update_porosity)
  int forced_copies_ = -1;
  CopyTuner copy_tuner_;
  std::int64_t streamed_copy_steps_ = 0;
  std::vector<char> unkicked_;
  std::int64_t blocks_kicked_after_drag_ = 0;
  int fuse_every_ = 1;
  // Per cell: the gas fields' gradients of the last gas step and ∇ε of the
  // current coupling step (zero for what the interpolation model or the grid
  // leaves out: the nearest cell, a one-cell y).
  std::vector<Vec3d> grad_u_, grad_v_, grad_w_, grad_eps_, grad_p_;
  // The same values as 16 doubles per cell (pack_gas_row), repacked at every
  // coupling step when the drag phase samples by rows (AVX-512), else empty.
  aligned_vector<double> gas_rows_;
  bool gas_gradients_current_ = false;
  bool gas_on_ = false;
  double reference_porosity_sum_ = 0;
  CouplingStats stats_;
};

}  // namespace slugflow
