#pragma once
// Memory per particle, from the capacities of the containers that grow with N
// (what a run holds, not what it touches), and the peak resident set size.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>

namespace slugflow {

class DemSystem;
class CoupledSystem;

struct MemoryReport {
  std::size_t particles = 0;  // count the per-particle figure divides by
  std::size_t particle_store_bytes = 0;  // every SLUGFLOW_PARTICLE_FIELDS field, wall history, id map
  std::size_t neighbor_list_bytes = 0;   // CSR offsets, partners, owners (half: + crossing entries, reactions)
  std::size_t history_bytes = 0;         // tangential history beside each list entry (3 doubles)
  std::size_t coupling_bytes = 0;        // porosity field: per-particle weights, cells, lenses, per-cell ε
  std::size_t gas_bytes = 0;             // the gas solver: state, matrices, SIP factors, SIMPLE arrays
  std::int64_t peak_rss_bytes = 0;       // getrusage ru_maxrss of the whole process, set-up included
  std::size_t counted_bytes() const {
    return particle_store_bytes + neighbor_list_bytes + history_bytes + coupling_bytes + gas_bytes;
  }
  double bytes_per_particle() const {
    return particles > 0 ? static_cast<double>(counted_bytes()) / static_cast<double>(particles) : 0.0;
  }
};

// Not counted (private to their classes): the neighbour builder's scratch (rank,
// order, old-history copies kept between builds), the DemSystem's per-particle
// contact diagnostics and the coupling's reaction arrays. Peak RSS includes them.
MemoryReport measure_memory(DemSystem& dem, const CoupledSystem* coupled);

// summary.json's "memory" object: the byte counts, bytes_per_particle, peak_rss_bytes.
nlohmann::json memory_json(const MemoryReport& m);

// Peak resident set size of this process so far [bytes] (getrusage; 0 if unavailable).
std::int64_t peak_rss_bytes();

}  // namespace slugflow
