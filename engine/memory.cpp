#include "engine/memory.hpp"

#include <sys/resource.h>

#include <nlohmann/json.hpp>

#include "engine/aligned.hpp"
#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"

namespace slugflow {

namespace {
}  // namespace

std::int64_t peak_rss_bytes() {
  rusage u{};
  if (getrusage(RUSAGE_SELF, &u) != 0) return 0;
  return static_cast<std::int64_t>(u.ru_maxrss) * 1024;  // Linux reports KiB
}

nlohmann::json memory_json(const MemoryReport& m) {
  return {{"particles", m.particles},
          {"particle_store_bytes", m.particle_store_bytes},
          {"neighbor_list_bytes", m.neighbor_list_bytes},
          {"history_bytes", m.history_bytes},
          {"coupling_bytes", m.coupling_bytes},
          {"gas_bytes", m.gas_bytes},
          {"counted_bytes", m.counted_bytes()},
          {"bytes_per_particle", m.bytes_per_particle()},
          {"peak_rss_bytes", m.peak_rss_bytes},
          {"not_counted", "neighbour-builder scratch, contact diagnostics, coupling reaction arrays (in peak RSS)"}};
}

MemoryReport measure_memory(DemSystem& dem, const CoupledSystem* coupled) {
  MemoryReport m;
  ParticleStore& p = dem.particles();
  m.particles = p.size();
  p.for_each_field([&](const auto& field) { m.particle_store_bytes += capacity_bytes(field); });
  m.particle_store_bytes += capacity_bytes(p.index_of_id);
  m.particle_store_bytes += capacity_bytes(dem.kinematics_f32());  // the float laws' copies (kernels.pair_precision)
  const NeighborList& nl = dem.neighbor_list();
  m.neighbor_list_bytes = capacity_bytes(nl.offsets, nl.neighbor, nl.owner, nl.crossing_offsets, nl.crossing_entry,
                                         nl.crossing_partner, nl.crossing_slot, nl.reactions);
  m.history_bytes = capacity_bytes(nl.hist_x, nl.hist_y, nl.hist_z);
  const NearList& near = dem.near_list();  // (neighbor.near_skin; empty when off)
  m.neighbor_list_bytes += capacity_bytes(near.offsets, near.neighbor, near.owner, near.entry, near.slot, near.x_ref,
                                          near.y_ref, near.z_ref, near.wall_run_count, near.wall_runs);
  m.history_bytes += capacity_bytes(near.hist_x, near.hist_y, near.hist_z);
  if (coupled) {
    for (const PorosityField* f : {&coupled->porosity(), &coupled->porosity_ahead()})
      m.coupling_bytes +=
          capacity_bytes(f->porosity, f->solid_volume, f->measuring_volume, f->offsets, f->cell, f->weight, f->lens,
                         f->slot_cell, f->slot_lens, f->slot_weight, f->block_entries, f->solid_partial);
    m.coupling_bytes += capacity_bytes(coupled->gas_rows());
    for (const auto& copy : coupled->sampled_kinematics()) m.coupling_bytes += capacity_bytes(copy);
    for (const auto& copy : coupled->drifted_positions()) m.coupling_bytes += capacity_bytes(copy);
    m.gas_bytes = coupled->gas().memory_bytes();
  }
  m.peak_rss_bytes = peak_rss_bytes();
  return m;
}

}  // namespace slugflow
