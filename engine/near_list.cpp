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
  const bool crossing = verlet.half && verlet.crossing_slot.size() == verlet_entries;
  for_particles(n, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i != e; ++i) {
      std::int32_t at = offsets[i];
      for (std::int32_t k = verlet.offsets[i]; k < verlet.offsets[i + 1]; ++k) {
        if (!keep_[k]) continue;
        neighbor[at] = verlet.neighbor[k];
        owner[at] = static_cast<std::int32_t>(i);
        entry[at] = k;
        slot[at] = crossing ? verlet.crossing_slot[k] : -1;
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
