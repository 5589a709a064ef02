#include "engine/near_list.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>

#include "kernels/neighbor_simd.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow {

namespace {
constexpr std::size_t grain = 512;  // particles per task
using NearArch = NativeArch;  // the distance test's instruction set (kernels/simd_arch.hpp), as the Verlet build's

template <class F>
void for_particles(std::size_t n, F&& f) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                    [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
}
}  // namespace

void NearList::store_history(NeighborList& verlet) const {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, entries(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t e = r.begin(); e != r.end(); ++e) {
      const auto k = static_cast<std::size_t>(entry[e]);
      verlet.hist_x[k] = hist_x[e], verlet.hist_y[k] = hist_y[e], verlet.hist_z[k] = hist_z[e];
    }
  });
}

void NearList::build(const ParticleStore& p, const Box& box, double near_skin, NeighborList& verlet, bool simd) {
  if (valid) store_history(verlet);
  const std::size_t n = p.size();
  const std::size_t verlet_entries = verlet.neighbor.size();
  reserve_with_slack(kept_, verlet_entries);
  kept_.resize(verlet_entries);
  offsets.resize(n + 1);
  offsets[0] = 0;

  // 1. Which entries are near: the Verlet build's own distance test (kernels/
  // neighbor_simd.hpp) over each particle's entries as candidates, with the
  // near skin, writing the positions k of the near ones to the front of the
  // particle's own range of kept_ (so the threads never share a range). Per 8
  // entries 4 gathers, ~14 flops and a compress, where the scalar test took
  // three branchy minimum images and a branch on its result per entry: the
  // whole build 2.6x faster (BM_NearListBuild, PERFORMANCE.md).
  const CandidateFields fields{p.x.data(), p.y.data(), p.z.data(), p.radius.data()};
  for_particles(n, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i != e; ++i) {
      // self = −1: a Verlet entry is never i itself
      const NeighborQuery q{p.x[i], p.y[i], p.z[i], p.radius[i], -1, near_skin, false};
      const auto kb = static_cast<std::size_t>(verlet.offsets[i]), ke = static_cast<std::size_t>(verlet.offsets[i + 1]);
      std::int32_t* at = kept_.data() + kb;
      offsets[i + 1] = simd ? accept_candidates_simd<NearArch>(fields, box, q, verlet.neighbor.data(), kb, ke, at, true)
                            : accept_candidates(fields, box, q, verlet.neighbor.data(), kb, ke, at, true);
    }
  });
  for (std::size_t i = 0; i < n; ++i) offsets[i + 1] += offsets[i];  // (~n adds: serial)

  // 2. The near entries in list order, with their histories and crossing
  // lines; then every entry's history in the Verlet list set to zero: the
  // others are apart, and their histories end here, as the Verlet list's
  // kernel would end them at this evaluation (the near ones' live in this
  // list until store_history writes them back).
  const auto m = static_cast<std::size_t>(offsets[n]);
  for (auto* v : {&neighbor, &owner, &entry, &slot}) {
    reserve_with_slack(*v, m);
    v->resize(m);
  }
  for (auto* h : {&hist_x, &hist_y, &hist_z}) {
    reserve_with_slack(*h, m);
    h->resize(m);
  }
  for (auto* r : {&x_ref, &y_ref, &z_ref}) r->resize(n);
  assert(!verlet.half || verlet.crossing_slot.size() == verlet_entries);  // (NeighborList::index_partners)
  for_particles(n, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i != e; ++i) {
      const std::int32_t first = offsets[i], count = offsets[i + 1] - first;
      const auto kb = static_cast<std::size_t>(verlet.offsets[i]);
      for (std::int32_t c = 0; c < count; ++c) {
        const auto k = static_cast<std::size_t>(kept_[kb + static_cast<std::size_t>(c)]);
        const auto at = static_cast<std::size_t>(first + c);
        neighbor[at] = verlet.neighbor[k];
        owner[at] = static_cast<std::int32_t>(i);
        entry[at] = static_cast<std::int32_t>(k);
        slot[at] = verlet.half ? verlet.crossing_slot[k] : -1;
        hist_x[at] = verlet.hist_x[k], hist_y[at] = verlet.hist_y[k], hist_z[at] = verlet.hist_z[k];
      }
      x_ref[i] = p.x[i], y_ref[i] = p.y[i], z_ref[i] = p.z[i];
    }
    // (the task's particles' entries are one contiguous range: one fill per array)
    const auto kb = static_cast<std::size_t>(verlet.offsets[b]), ke = static_cast<std::size_t>(verlet.offsets[e]);
    for (auto* h : {&verlet.hist_x, &verlet.hist_y, &verlet.hist_z}) std::fill(h->begin() + kb, h->begin() + ke, 0.0);
  });
  valid = true;
  ++builds;
}

void NearList::build_wall_runs(const ParticleStore& p, const Wall* walls, std::size_t wall_count, double near_skin,
                               std::size_t block, double* const* wall_history, ContactDiagnosticsView wall_diag) {
  assert(block % kWallGroup == 0);
  const std::size_t n = p.size(), blocks = (n + block - 1) / block, slots = block / kWallGroup;
  wall_block = block;
  wall_run_count.assign(blocks, 0);
  reserve_with_slack(wall_runs, 2 * slots * blocks);
  wall_runs.resize(2 * slots * blocks);
  const double* pos[3] = {p.x.data(), p.y.data(), p.z.data()};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t b = r.begin(); b != r.end(); ++b) {
      const std::size_t b0 = b * block, b1 = std::min(n, b0 + block);
      std::int32_t* run = wall_runs.data() + 2 * slots * b;
      std::int32_t runs = 0;
      bool open = false;
      for (std::size_t g0 = b0; g0 < b1; g0 += kWallGroup) {
        const std::size_t g1 = std::min(b1, g0 + kWallGroup);
        bool near = false;  // a member within the near skin of a wall: δn = R − gap > −s
        for (std::size_t i = g0; i != g1 && !near; ++i)
          for (std::size_t k = 0; k != wall_count && !near; ++k) {
            const Wall& w = walls[k];
            near = p.radius[i] - (pos[w.axis][i] - w.position) * w.normal > -near_skin;
          }
        if (near) {
          if (!open) run[2 * runs] = static_cast<std::int32_t>(g0), ++runs, open = true;
          run[2 * runs - 1] = static_cast<std::int32_t>(g1);
          continue;
        }
        open = false;
        for (std::size_t i = g0; i != g1; ++i) {  // apart from every wall: what the kernel would leave
          for (std::size_t c = 0; c < 3 * wall_count; ++c) wall_history[c][i] = 0.0;
          wall_diag.contacts[i] = 0;
          wall_diag.max_overlap[i] = 0.0;
          if (wall_diag.force_x) wall_diag.force_x[i] = 0.0;
        }
      }
      wall_run_count[b] = runs;
    }
  });
}

NeighborView NearList::view(NeighborList& verlet) {
  NeighborView v = verlet.view();
  v.offsets = offsets.data();
  v.neighbor = neighbor.data();
  v.owner = owner.data();
  v.hist_x = hist_x.data(), v.hist_y = hist_y.data(), v.hist_z = hist_z.data();
  if (verlet.half) v.reactions.slot = slot.data();
  return v;
}

}  // namespace slugflow
