#pragma once
// Morton-ordered cell lists and a Verlet list with a skin.
//
// Cells are cubes of side ≥ the largest cutoff 2 r_max + skin, numbered by the
// Morton (Z-order) code of their integer coordinates, so cells close in space
// are close in the ordering. At every `sort_interval`-th build the particles are
// counting-sorted by that cell rank and every field is permuted (ParticleStore::
// permute). Why at builds: the binning is computed for the build anyway, so the
// sort costs one O(N) counting pass plus one sweep over the fields (~250 B per
// particle), small beside the pair search; and between builds particles move
// less than a skin, so the order cannot decay much before the next one. Default 1
// (sort at every build); the measured trade lives in bench/.
//
// The list is stored as CSR, with the tangential history of each entry beside
// it, and is either
//   half (the default): each pair once, as an entry of its lower index i. The
//     pair kernel evaluates the contact once; a reaction on a j outside the
//     kernel's chunk is stored beside the entry, and the crossing entries (per j,
//     its entries as a partner from owners in another chunk, in the order of
//     their owners) let add_external_reactions add those
//     (kernels/contact_forces.hpp). The kernels must run over exactly the
//     chunks of `chunk` particles the crossing entries were sorted for. Measured
//     in PERFORMANCE.md against
//   full: each pair as i→j and j→i, each side evaluating its own contact.
// Either way every particle's sums run in an order fixed by the list (and the
// engine's fixed chunks), so forces are bitwise identical for any thread count. A build carries every history
// entry over by the partners' global ids; in a half list a re-sort can swap
// which particle of a pair is the owner, and the history then changes sign
// (δt of j relative to i is −δt of i relative to j).
#include <array>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/particles.hpp"
#include "kernels/box.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/integrate.hpp"  // DisplacementBox, RebuildTest

namespace slugflow {

class CheckpointReader;  // engine/checkpoint.hpp

// Cell grid over the box, with the Morton rank of each cell and, for each cell,
// the distinct cells of its 27-stencil (fewer where a periodic axis has < 3
// cells or a bounded axis ends).
class CellGrid {
 public:
  CellGrid() = default;
  CellGrid(const Box& box, double min_cell_size);

  int cells(int axis) const { return n_[axis]; }
  std::size_t cell_count() const { return rank_of_coord_.size(); }
  double cell_size(int axis) const { return size_[axis]; }
  // Morton rank of the cell holding the (wrapped) point.
  std::int32_t rank_of(double x, double y, double z) const;
  // Stencil cells (as ranks) of the cell with rank r.
  const std::int32_t* stencil_begin(std::int32_t r) const { return stencil_.data() + stencil_offset_[r]; }
  const std::int32_t* stencil_end(std::int32_t r) const { return stencil_.data() + stencil_offset_[r + 1]; }

 private:
  int coord(double v, int axis) const;
  Box box_;
  int n_[3] = {1, 1, 1};
  double size_[3] = {1, 1, 1};
  std::vector<std::int32_t> rank_of_coord_;  // index ix + nx (iy + ny iz) -> Morton rank
  std::vector<std::int32_t> stencil_offset_, stencil_;
};

std::uint32_t morton3(std::uint32_t ix, std::uint32_t iy, std::uint32_t iz);

struct NeighborList {
  bool half = true;
  std::vector<std::int32_t> offsets;  // size n + 1
  std::vector<std::int32_t> neighbor;
  std::vector<std::int32_t> owner;  // per entry: i, with offsets[i] <= entry < offsets[i + 1]
  aligned_vector<double> hist_x, hist_y, hist_z;
  // half list: the pair kernel's ranges (the engine's fixed chunks,
  // engine/dem.cpp), the crossing entries for them (PairReactionView: per
  // partner, size n + 1; entry and partner per crossing entry), each entry's
  // crossing slot (−1: none) and each crossing entry's reaction line, written
  // with the evaluation's stamp while the pair touches
  std::size_t chunk = 256;
  std::vector<std::int32_t> crossing_offsets, crossing_entry, crossing_partner, crossing_slot;
  aligned_vector<PairReaction> reactions;

  std::size_t pairs() const { return neighbor.size(); }  // list entries (a full list: 2 per pair)
  // Fills `owner` from offsets.
  void index_owners();
  // Builds the crossing entries from offsets, neighbor, owner (index_owners
  // first) and chunk, and sizes the reactions.
  void index_partners(std::size_t particle_count);
  // What makes this list unusable for `particle_count` particles (offsets not
  // n + 1 ascending from 0 to the entry count, a partner outside [0, n), a
  // history of another length), or "" when it is consistent.
  std::string inconsistency(std::size_t particle_count) const;
  // Checkpoints. `half` and `chunk` come from the scene and the engine; the
  // owners and the crossing entries derive from the list, and the reactions
  // are scratch, rewritten before they are read: rebuilt on loading, not stored.
  template <class Ar>
  void serialize(Ar& ar) {
    ar(offsets);
    ar(neighbor);
    ar(hist_x);
    ar(hist_y);
    ar(hist_z);
    if constexpr (std::is_same_v<Ar, CheckpointReader>) {  // the rebuild indexes with what was read
      const std::size_t n = offsets.empty() ? 0 : offsets.size() - 1;
      if (const std::string why = inconsistency(n); !why.empty()) ar.fail("neighbour list: " + why);
      index_owners();
      if (half) index_partners(n);
    }
  }
  NeighborView view() {
    NeighborView v{offsets.data(), neighbor.data(), owner.data(), hist_x.data(), hist_y.data(), hist_z.data()};
    if (half)
      v.reactions = {reactions.data(),        crossing_offsets.data(), crossing_entry.data(),
                     crossing_partner.data(), crossing_slot.data(),    chunk};
    return v;
  }
};

// Whether a list built with skin s is stale under `test` (kernels/integrate.hpp,
// RebuildTest), f = fraction of the skin a particle may use.
inline bool list_stale(RebuildTest test, const DisplacementBox& moved, double skin, double fraction) {
  const double limit = fraction * skin;
  return test == RebuildTest::spread ? moved.spread2() > 4.0 * limit * limit : moved.max_norm2 > limit * limit;
}

struct NeighborStats {
  std::int64_t builds = 0;
  std::int64_t sorts = 0;
};

class NeighborBuilder {
 public:
  NeighborBuilder() = default;
  NeighborBuilder(const Box& box, double max_radius, double skin, int sort_interval,
                  RebuildTest test = RebuildTest::spread);

  // Wraps positions into the box, optionally re-sorts, rebuilds `list` (half or
  // full, as list.half says) and carries the tangential history of surviving
  // pairs over.
  void build(ParticleStore& p, NeighborList& list);
  // Whether the list is stale after `moved` (the rebuild test with f = 1/2), or a
  // particle has drifted past a quarter of a periodic length, beyond which a
  // minimum image of two wrapped-at-the-build positions needs more than the one
  // shift Box::min_image makes (the spread test allows a skin of drift, and the
  // scene lets a skin reach half a period less d; the displacement test stays
  // below a quarter anyway).
  bool rebuild_due(const DisplacementBox& moved) const {
    if (list_stale(test_, moved, skin_, 0.5)) return true;
    for (int a = 0; a < 3; ++a)
      if (box_.periodic[a] && moved.reach(a) > 0.24 * box_.len[a]) return true;
    return false;
  }
  RebuildTest rebuild_test() const { return test_; }

  double skin() const { return skin_; }
  // The candidate distance test over xsimd batches (kernels/neighbor_simd.hpp)
  // or the scalar reference; both give the same list, entry for entry.
  void set_simd(bool on) { simd_ = on; }
  bool simd() const { return simd_; }
  const CellGrid& grid() const { return grid_; }
  const NeighborStats& stats() const { return stats_; }
  // Checkpoints: the counters decide when the next re-sort is due; the grid
  // comes from the scene, the rest is scratch.
  template <class Ar>
  void serialize(Ar& ar) {
    ar(stats_.builds);
    ar(stats_.sorts);
  }

 private:
  Box box_;
  CellGrid grid_;
  double skin_ = 0;
  int sort_interval_ = 1;
  RebuildTest test_ = RebuildTest::spread;
  bool simd_ = false;
  NeighborStats stats_;
  // scratch, kept between builds so a build allocates only when N or the pair count grows
  std::vector<std::int32_t> rank_, order_, cell_start_, cell_particles_, old_index_;
  std::vector<std::int32_t> old_offsets_;
  std::vector<std::int64_t> old_partner_id_;
  aligned_vector<double> old_hx_, old_hy_, old_hz_;
  std::vector<std::int32_t> cell_fill_;  // counting-sort cursors, one per cell
};

}  // namespace slugflow
