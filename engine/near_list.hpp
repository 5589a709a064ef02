#pragma once
// The near list: the entries of the neighbour (Verlet) list whose surfaces are
// within `near_skin` of touching, which the pair kernel walks between builds
// instead of the whole list (neighbor.near_skin; 0: off).
//
// Why: the Verlet list's skin (0.5 d) must cover the particles' motion for
// hundreds of steps, so in a settled pile it lists ~6.5 partners per particle
// (half list) of which ~2.3 touch, and the pair kernel's distance pass tests
// all of them at every step (~30 % of the DEM step). An entry whose gap is at
// least s = near_skin cannot touch while no particle has moved s/2 since (the
// two surfaces approach by at most the sum of two displacements), so between
// those moves the kernel needs only the entries with gap < s: ~3.1 per
// particle at s = 0.05 d. The engine rebuilds this list from the Verlet list
// (no cell search: one distance test per entry) when the drift reports a
// displacement above `rebuild_fraction` s since its build (with
// neighbor.rebuild_test = "spread", the default: the particles' displacements
// spread over more than 2 `rebuild_fraction` s; engine/neighbor.hpp), and after
// every Verlet build.
//
// Exactness: the near list is a subsequence of the Verlet list in its order,
// and the entries it leaves out are apart at every step it is used, so the
// pair kernel finds the same contacts in the same order and gives the same
// bits as over the whole list (the apart entries' histories are zero either
// way: the Verlet list's kernel zeroes them as it passes them, this list at its
// build). Tested bitwise (tests/test_near_list.cpp).
//
// History: the entries' tangential histories live here while the list is valid
// (contiguous, as the kernel reads them; the Verlet list's are zero meanwhile);
// store_history writes them back to the Verlet list, which the engine does
// before a Verlet build, a checkpoint or any reader of the Verlet list's
// history. The half list's reaction lines stay the Verlet list's; `slot` maps
// each near entry to its crossing line.
//
// Walls: the same argument for a particle and a plane. The build also lists
// the groups of 8 particles with a member within near_skin of a wall
// (build_wall_runs), and the engine runs the wall kernel over those only (in
// the settled pile, the groups of the bottom layer).
#include <cstdint>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/neighbor.hpp"
#include "engine/particles.hpp"
#include "kernels/box.hpp"
#include "kernels/contact_forces.hpp"

namespace slugflow {

struct NearList {
  // A rebuild is due when a particle has moved more than this fraction of the
  // near skin since the build: 0.5 is the exact bound, the rest a margin for
  // the rounding of the distance tests (~1e-16 m against ~1e-4 m).
  static constexpr double rebuild_fraction = 0.49;

  std::vector<std::int32_t> offsets;  // size n + 1, as NeighborList::offsets
  std::vector<std::int32_t> neighbor, owner;
  std::vector<std::int32_t> entry;  // per near entry: its Verlet list entry
  std::vector<std::int32_t> slot;   // per near entry: its crossing line (half list; −1: none)
  aligned_vector<double> hist_x, hist_y, hist_z;
  aligned_vector<double> x_ref, y_ref, z_ref;  // positions at the build (the drift's near reference)
  bool valid = false;
  std::int64_t builds = 0;

  // The walls' share, built with the list (build_wall_runs): the particles in
  // groups of kWallGroup, from each block's start, that have a member within
  // the near skin of a wall, as runs [begin, end) per block of `block`
  // particles. The wall kernel needs to run over these only: a group left out
  // touches no wall before the next build, and its histories and diagnostics
  // were zeroed at this one, as the kernel would leave them.
  static constexpr std::size_t kWallGroup = 8;  // one AVX-512 batch (two AVX2 ones)
  std::size_t wall_block = 0;                   // the block size the runs were built for
  std::vector<std::int32_t> wall_run_count;     // per block
  std::vector<std::int32_t> wall_runs;          // per block, wall_block / kWallGroup slots of (begin, end)
  void build_wall_runs(const ParticleStore& p, const Wall* walls, std::size_t wall_count, double near_skin,
                       std::size_t block, double* const* wall_history, ContactDiagnosticsView wall_diag);
  // How many particles the wall runs hold (for the benchmarks' counters).
  std::size_t wall_run_particles() const {
    std::size_t total = 0;
    for (std::size_t b = 0; b < wall_run_count.size(); ++b)
      for_wall_runs(b * wall_block, [&](std::size_t begin, std::size_t end) { total += end - begin; });
    return total;
  }
  // Runs the wall kernel `f(begin, end)` over the runs of the block [begin, ...).
  template <class F>
  void for_wall_runs(std::size_t block_begin, F&& f) const {
    const std::size_t b = block_begin / wall_block, slots = wall_block / kWallGroup;
    const std::int32_t* run = wall_runs.data() + 2 * slots * b;
    for (std::int32_t r = 0; r < wall_run_count[b]; ++r)
      f(static_cast<std::size_t>(run[2 * r]), static_cast<std::size_t>(run[2 * r + 1]));
  }

  std::size_t entries() const { return neighbor.size(); }
  // The entries of `verlet` with |d| < R_i + R_j + near_skin at the current
  // positions, in list order, with their histories; every history in `verlet`
  // is set to zero (the others are apart; the near ones live here until
  // store_history). Writes this list's histories back first if it is valid.
  // Parallel over particles; `simd`: the xsimd distance test, else its scalar
  // reference (the same entries).
  void build(const ParticleStore& p, const Box& box, double near_skin, NeighborList& verlet, bool simd);
  // This list's histories into their Verlet entries.
  void store_history(NeighborList& verlet) const;
  // The pair kernel's view: this list's entries and histories, the Verlet
  // list's reaction lines and crossing entries.
  NeighborView view(NeighborList& verlet);
  // Whether a drift's displacements since the build make it stale (the
  // rebuild test with f = rebuild_fraction: with either test no entry left out
  // can have closed its gap, nor a particle left out of the wall runs reached a wall).
  static bool stale(RebuildTest test, const DisplacementBox& since_near, double near_skin) {
    return list_stale(test, since_near, near_skin, rebuild_fraction);
  }

 private:
  std::vector<std::int32_t> kept_;  // per Verlet entry, scratch of build: the near entries' positions
};

}  // namespace slugflow
