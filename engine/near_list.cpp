#include "engine/near_list.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cassert>

namespace slugflow {

namespace {
constexpr std::size_t grain = 512;  // particles per task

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

void NearList::build(const ParticleStore& p, const Box& box, double near_skin, NeighborList& verlet) {
  if (valid) store_history(verlet);
  const std::size_t n = p.size();
  const std::size_t verlet_entries = verlet.neighbor.size();
  reserve_with_slack(keep_, verlet_entries);
  keep_.resize(verlet_entries);
  offsets.resize(n + 1);
  offsets[0] = 0;

  // 1. Which entries are near (per entry, into keep_), counted per particle;
  // the others are apart: their histories end here, as the Verlet list's
  // kernel would end them at this evaluation.
  for_particles(n, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i != e; ++i) {
      std::int32_t count = 0;
      for (std::int32_t k = verlet.offsets[i]; k < verlet.offsets[i + 1]; ++k) {
        const auto j = static_cast<std::size_t>(verlet.neighbor[k]);
        const double dx = box.min_image(p.x[j] - p.x[i], 0);
        const double dy = box.min_image(p.y[j] - p.y[i], 1);
        const double dz = box.min_image(p.z[j] - p.z[i], 2);
        const double reach = p.radius[i] + p.radius[j] + near_skin;
        const bool near = dx * dx + dy * dy + dz * dz < reach * reach;
        keep_[k] = near;
        count += near;
        if (!near) verlet.hist_x[k] = verlet.hist_y[k] = verlet.hist_z[k] = 0.0;
      }
      offsets[i + 1] = count;
    }
  });
  for (std::size_t i = 0; i < n; ++i) offsets[i + 1] += offsets[i];  // (~n adds: serial)

  // 2. The near entries in list order, with their histories and crossing lines.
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
      std::int32_t at = offsets[i];
      for (std::int32_t k = verlet.offsets[i]; k < verlet.offsets[i + 1]; ++k) {
        if (!keep_[k]) continue;
        neighbor[at] = verlet.neighbor[k];
        owner[at] = static_cast<std::int32_t>(i);
        entry[at] = k;
        slot[at] = verlet.half ? verlet.crossing_slot[k] : -1;
        hist_x[at] = verlet.hist_x[k], hist_y[at] = verlet.hist_y[k], hist_z[at] = verlet.hist_z[k];
        ++at;
      }
      assert(at == offsets[i + 1]);
      x_ref[i] = p.x[i], y_ref[i] = p.y[i], z_ref[i] = p.z[i];
    }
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
