#pragma once
// The DEM system: particles, walls, neighbour list and the compiled kernels a
// scene selected, advanced by velocity Verlet (kernels/integrate.hpp).
#include <cstdint>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/near_list.hpp"
#include "engine/neighbor.hpp"
#include "engine/particles.hpp"
#include "engine/phase_timer.hpp"
#include "engine/scene.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/integrate.hpp"

namespace slugflow {

// A blow-up or another state the run must not continue from.
struct StabilityError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

using PairKernelFn = void (*)(ParticleView, NeighborView, const Box&, const ContactParams&, std::size_t, std::size_t,
                              ContactDiagnosticsView);
using WallKernelFn = void (*)(ParticleView, const Wall*, std::size_t, double* const*, const ContactParams&,
                              std::size_t, std::size_t, ContactDiagnosticsView);
using KickFn = void (*)(ParticleView, double, const Gravity&, const FluidForce&, std::size_t, std::size_t);
using DriftFn = Displacements (*)(ParticleView, const DriftReference&, double, std::size_t, std::size_t);

// The kernels one scene runs, chosen once at load from the physics switches.
struct DemKernels {
  PairKernelFn pairs;
  // the same pair kernel for particles of one size (OneSize, kernels/contact_forces.hpp;
  // the same bits), which DemSystem takes while its particles qualify; null if
  // the choice has none (the scalar references)
  PairKernelFn pairs_one_size;
  WallKernelFn walls;
  KickFn kick;
  DriftFn drift;
};
struct KernelChoice {
  bool tangential_history = true;
  bool rolling_friction = true;
  bool gravity = true;
  bool fluid_force = false;
  bool simd = true;  // vectorised pair, wall, integration kernels (false: the scalar references)
  bool half_list = true;  // each pair once, with its reaction (false: from both sides)
  bool float_laws = false;  // the SIMD pair kernel's laws in single precision (kernels.pair_precision)
  RebuildTest rebuild_test = RebuildTest::spread;  // what the drift measures for it (kernels/integrate.hpp)
};
DemKernels select_kernels(const KernelChoice& choice);
// Instruction set of the vectorised pair kernel in this build ("avx512f", "avx2", ...).
const char* simd_architecture();

struct DemSnapshot {  // reductions for series.csv, summed in index order
  double kinetic_energy = 0;     // Σ ½ m v²  [J]
  double rotational_energy = 0;  // Σ ½ I ω²  [J]
  double potential_energy = 0;   // −Σ m g·x  [J] (0 without gravity)
  std::int64_t pair_contacts = 0;
  std::int64_t wall_contacts = 0;
  double max_overlap_over_d = 0;
  double max_speed = 0;
  double momentum[3] = {0, 0, 0};
};

// How a loop over the fixed blocks of particles is shared among the threads
// (dem.cpp, for_blocks): TBB's auto partitioner (dynamic), its static one
// (equal: each thread an equal run of blocks), or runs of equal work, thread
// slot t taking the blocks [bounds[t], bounds[t + 1]) (weighted).
struct BlockRuns {
  enum Mode { dynamic, equal, weighted } mode = dynamic;
  std::vector<std::size_t> bounds;
  mutable std::int64_t loops = 0;  // loops run on the weighted bounds (for weighted_run_steps)
};

class DemSystem {
 public:
  // Builds particles from the scene's insertion regions.
  explicit DemSystem(const Scene& scene);
  // Uses the given particles instead (tests): walls, material and switches from the scene.
  DemSystem(const Scene& scene, ParticleStore particles);

  void step();
  // The same step in two parts, for a caller that runs the first inside its
  // own particle loop (the coupling's drag phase, while the particles are in
  // cache): kick_drift over [begin, end), every particle once (the half-kick
  // with the current forces, the drift; returns the displacements since the
  // neighbour list's and the near list's builds), then step_after_drift with
  // those of all the ranges merged (merge()). step() is exactly
  // these two; only the first is not timed here (the caller's phase holds it).
  Displacements kick_drift(std::size_t begin, std::size_t end);
  void step_after_drift(const Displacements& moved);
  void run_steps(std::int64_t n) {
    for (std::int64_t i = 0; i < n; ++i) step();
  }

  // Throws StabilityError naming the particle, the quantity and the bound.
  void check_stability() const;
  DemSnapshot snapshot() const;

  ParticleStore& particles() { return particles_; }
  const ParticleStore& particles() const { return particles_; }
  // The Verlet list, with every history current (the near list's written
  // back). The caller may edit it: the near list is rebuilt before the next
  // force evaluation.
  NeighborList& neighbor_list();
  // The near list the pair kernel walks (engine/near_list.hpp; empty when
  // neighbor.near_skin = 0, not valid while the adaptive policy skips it) and
  // how many times it was built.
  const NearList& near_list() const { return near_; }
  // Whether the pair kernel walks the near list in this Verlet interval
  // (neighbor.near_skin > 0, and with near_policy = "adaptive" while it pays).
  bool near_list_active() const { return scene_.near_skin > 0 && near_pays_; }
  // Verlet intervals that ran on the whole list because the near list would not have paid.
  std::int64_t near_list_skipped_intervals() const { return near_skipped_intervals_; }
  const NeighborBuilder& neighbor_builder() const { return builder_; }
  std::int64_t neighbor_builds() const { return builder_.stats().builds; }
  // Whether the pair kernel takes the particles' sizes as constants (OneSize):
  // every particle has particle 0's radius, 1/m > 0 and 1/I, as of the last
  // neighbour build, refresh_forces() or checkpoint read, and the kernels have
  // such a variant. (So a caller that edits radii or masses through
  // particles() calls refresh_forces() before stepping, as it must for the
  // neighbour list anyway.)
  bool one_size_pairs() const { return one_size_ && kernels_.pairs_one_size != nullptr; }
  // Force evaluations that ran the OneSize pair kernel, since construction (a diagnostic; not saved).
  std::int64_t one_size_evaluations() const { return one_size_evaluations_; }
  // Steps whose loops ran on runs of blocks of equal work (plan_thread_runs in dem.cpp),
  // counted from the loops that used them.
  std::int64_t weighted_run_steps() const { return weighted_run_steps_; }
  // Whether step_after_drift(moved) rebuilds the neighbour list (and so
  // re-sorts, permuting the particle store) before its forces.
  bool rebuild_due(const Displacements& moved) const { return builder_.rebuild_due(moved.since_build); }
  const ContactParams& contact_params() const { return params_; }
  const Box& box() const { return box_; }
  const std::vector<Wall>& walls() const { return walls_; }
  double time() const { return time_; }
  // x component of each particle's wall-contact force of the last evaluation [N]
  // (the store's fx holds walls + particles; the difference is the particle part).
  const std::vector<double>& wall_force_x() const { return wall_force_x_; }
  // The float laws' copies of the kinematics (empty unless kernels.pair_precision = "float").
  const aligned_vector<float>& kinematics_f32() const { return kinematics_f32_; }
  std::int64_t step_count() const { return steps_; }
  const PhaseTimes& phase_times() const { return phases_; }
  PhaseTimes& phase_times() { return phases_; }
  // Forces a rebuild (and re-sort if due) before the next force evaluation.
  void rebuild_neighbors();
  // Recomputes forces at the current state (after particles were edited).
  void refresh_forces();
  // Adds the store's fluid_f* to every kick from now on (the coupling turns it
  // on; without gas the kick never reads those fields).
  void enable_fluid_force(bool on);

  // Checkpoints: the state between two steps, the last force evaluation's
  // diagnostics included (recomputing forces would advance the contact history).
  // The kernels follow the scene and enable_fluid_force (CoupledSystem restores it).
  // The near list is not stored: rebuilt at the first evaluation (which
  // changes no bit of the result, engine/near_list.hpp).
  template <class Ar>
  void serialize(Ar& ar) {
    release_near_list();  // the writer stores the current histories; the reader replaces them
    ar(particles_);
    ar(list_);  // its kind follows the scene, whose text the checkpoint must match
    if constexpr (std::is_same_v<Ar, CheckpointReader>)
      if (list_.offsets.size() != particles_.size() + 1)
        ar.fail("a neighbour list of " + std::to_string(list_.offsets.size()) + " offsets for " +
                std::to_string(particles_.size()) + " particles");
    ar(builder_);
    ar(pair_contacts_);
    ar(wall_contacts_);
    ar(pair_overlap_);
    ar(wall_overlap_);
    ar(wall_force_x_);
    ar(time_);
    ar(steps_);
    ar(phases_);
    wall_history_ptrs_.clear();  // the store's arrays may have been replaced
    for (auto& h : particles_.wall_history) wall_history_ptrs_.push_back(h.data());
    classify_sizes();
  }

 private:
  void init();
  void compute_forces();
  // Writes the near list's histories back to the Verlet list and marks it for
  // a rebuild before the next evaluation.
  void release_near_list();
  // Sets one_size_ from the particles (the pair kernel's OneSize condition).
  void classify_sizes();
  FluidForce fluid_view() const;
  KernelChoice kernel_choice(bool fluid_force) const;

  Scene scene_;
  ParticleStore particles_;
  Box box_;
  std::vector<Wall> walls_;
  ContactParams params_;
  Gravity gravity_;
  DemKernels kernels_;
  bool one_size_ = false;               // classify_sizes()
  std::int64_t one_size_evaluations_ = 0;
  std::int64_t force_evaluations_ = 0;  // compute_forces calls: the half list's reaction stamps
  // Inside step(): which blocks each thread takes, the same in every loop of the
  // step (dem.cpp, for_blocks and plan_thread_runs); dynamic outside it.
  BlockRuns thread_runs_;
  std::int64_t weighted_run_steps_ = 0;
  void plan_thread_runs();
  std::vector<Displacements> block_moved_;  // step(): each block's displacements since the builds
  NeighborBuilder builder_;
  NeighborList list_;
  NearList near_;                    // used when scene_.near_skin > 0 and near_pays_
  bool near_pays_ = true;            // (near_policy = "adaptive": decided at each Verlet build)
  std::int64_t steps_at_build_ = 0;  // steps_ at the last Verlet build
  std::int64_t near_skipped_intervals_ = 0;
  std::vector<std::int32_t> pair_contacts_, wall_contacts_;
  std::vector<double> pair_overlap_, wall_overlap_, wall_force_x_;
  // Overlaps past stability.max_overlap in the steps between two checks: each
  // step's kick scans its block (watch_overlaps in dem.cpp) and records the
  // block's worst, which the next check_stability reports. Only excesses are
  // recorded, and the first check after one stops the run, so nothing resets them.
  struct OverlapExcess {
    double ratio = 0;       // δn / R, above the limit (0: none recorded)
    std::int64_t step = 0;  // the step whose forces had it
    std::int64_t id = -1;   // the particle's global id
  };
  std::vector<OverlapExcess> overlap_excess_;  // one per block of the step's loops
  void watch_overlaps(std::size_t begin, std::size_t end);
  std::vector<double*> wall_history_ptrs_;
  // float laws: v, ω, 1/m, 1/I in single precision, 8 rows of n (ParticleView::f32),
  // refreshed before each force evaluation; empty otherwise
  aligned_vector<float> kinematics_f32_;
  double time_ = 0;
  std::int64_t steps_ = 0;
  PhaseTimes phases_;
};

}  // namespace slugflow
