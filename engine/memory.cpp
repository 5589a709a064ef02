#include "engine/memory.hpp"

#include <sys/resource.h>

#include <nlohmann/json.hpp>

#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"

namespace slugflow {

namespace {
template <class V>
std::size_t bytes(const V& v) {
  return v.capacity() * sizeof(typename V::value_type);
}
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
  p.for_each_field([&](const auto& field) { m.particle_store_bytes += bytes(field); });
  m.particle_store_bytes += bytes(p.index_of_id);
  const NeighborList& nl = dem.neighbor_list();
  m.neighbor_list_bytes = bytes(nl.offsets) + bytes(nl.neighbor) + bytes(nl.partner_offsets) + bytes(nl.partner_entry);
  m.neighbor_list_bytes += bytes(nl.reactions);
  m.history_bytes = bytes(nl.hist_x) + bytes(nl.hist_y) + bytes(nl.hist_z);
  if (coupled) {
    const PorosityField& f = coupled->porosity();
    m.coupling_bytes = bytes(f.porosity) + bytes(f.solid_volume) + bytes(f.measuring_volume) + bytes(f.offsets) +
                       bytes(f.cell) + bytes(f.weight) + bytes(f.lens) + bytes(f.slot_cell) + bytes(f.slot_lens) +
                       bytes(f.slot_weight);
    m.gas_bytes = coupled->gas().memory_bytes();
  }
  m.peak_rss_bytes = peak_rss_bytes();
  return m;
}

}  // namespace slugflow
