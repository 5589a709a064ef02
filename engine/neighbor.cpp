#include "engine/neighbor.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "kernels/neighbor_simd.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow {

namespace {
constexpr std::size_t grain = 512;

using BuildArch = NativeArch;  // the SIMD distance test's instruction set (kernels/simd_arch.hpp)

std::uint32_t spread_bits(std::uint32_t v) {  // 10 bits -> every third bit of 30
  v &= 0x3ffu;
  v = (v | (v << 16)) & 0x030000ffu;
  v = (v | (v << 8)) & 0x0300f00fu;
  v = (v | (v << 4)) & 0x030c30c3u;
  v = (v | (v << 2)) & 0x09249249u;
  return v;
}
}  // namespace

std::uint32_t morton3(std::uint32_t ix, std::uint32_t iy, std::uint32_t iz) {
  return spread_bits(ix) | (spread_bits(iy) << 1) | (spread_bits(iz) << 2);
}

CellGrid::CellGrid(const Box& box, double min_cell_size) : box_(box) {
  for (int a = 0; a < 3; ++a) {
    n_[a] = std::max(1, static_cast<int>(std::floor(box.len[a] / min_cell_size)));
    if (n_[a] > 1024) n_[a] = 1024;  // Morton code holds 10 bits per axis
    size_[a] = box.len[a] / n_[a];
  }
  const std::size_t total = static_cast<std::size_t>(n_[0]) * n_[1] * n_[2];
  // Rank cells by Morton code (ties impossible: codes are distinct).
  std::vector<std::pair<std::uint32_t, std::int32_t>> code(total);
  for (int iz = 0; iz < n_[2]; ++iz)
    for (int iy = 0; iy < n_[1]; ++iy)
      for (int ix = 0; ix < n_[0]; ++ix) {
        const std::size_t c = ix + static_cast<std::size_t>(n_[0]) * (iy + static_cast<std::size_t>(n_[1]) * iz);
        code[c] = {morton3(ix, iy, iz), static_cast<std::int32_t>(c)};
      }
  std::sort(code.begin(), code.end());
  rank_of_coord_.resize(total);
  std::vector<std::int32_t> coord_of_rank(total);
  for (std::size_t r = 0; r < total; ++r) {
    rank_of_coord_[code[r].second] = static_cast<std::int32_t>(r);
    coord_of_rank[r] = code[r].second;
  }
  // Distinct neighbour coordinates per axis: with fewer than 3 periodic cells,
  // −1 and +1 name the same cell, which must be visited once.
  auto axis_neighbours = [&](int a, int c) {
    std::vector<int> out;
    for (int d = -1; d <= 1; ++d) {
      int v = c + d;
      if (box.periodic[a]) v = (v % n_[a] + n_[a]) % n_[a];
      else if (v < 0 || v >= n_[a]) continue;
      if (std::find(out.begin(), out.end(), v) == out.end()) out.push_back(v);
    }
    return out;
  };
  stencil_offset_.assign(total + 1, 0);
  for (std::size_t r = 0; r < total; ++r) {
    const std::int32_t c = coord_of_rank[r];
    const int ix = c % n_[0], iy = (c / n_[0]) % n_[1], iz = c / (n_[0] * n_[1]);
    std::vector<std::int32_t> cells;
    for (int zz : axis_neighbours(2, iz))
      for (int yy : axis_neighbours(1, iy))
        for (int xx : axis_neighbours(0, ix))
          cells.push_back(rank_of_coord_[xx + static_cast<std::size_t>(n_[0]) * (yy + static_cast<std::size_t>(n_[1]) * zz)]);
    std::sort(cells.begin(), cells.end());  // walk memory forwards
    stencil_.insert(stencil_.end(), cells.begin(), cells.end());
    stencil_offset_[r + 1] = static_cast<std::int32_t>(stencil_.size());
  }
}

int CellGrid::coord(double v, int a) const {
  int c = static_cast<int>(std::floor((v - box_.lo[a]) / size_[a]));
  return std::clamp(c, 0, n_[a] - 1);  // bounded axes: a particle pressed into a wall stays in the edge cell
}

std::int32_t CellGrid::rank_of(double x, double y, double z) const {
  const int ix = coord(x, 0), iy = coord(y, 1), iz = coord(z, 2);
  return rank_of_coord_[ix + static_cast<std::size_t>(n_[0]) * (iy + static_cast<std::size_t>(n_[1]) * iz)];
}

NeighborBuilder::NeighborBuilder(const Box& box, double max_radius, double skin, int sort_interval, RebuildTest test)
    : box_(box), grid_(box, 2.0 * max_radius + skin), skin_(skin), sort_interval_(sort_interval), test_(test) {}

void NeighborBuilder::build(ParticleStore& p, NeighborList& list) {
  const std::size_t n = p.size();
  const std::size_t cells = grid_.cell_count();

  // 1. Wrap into the periodic box (counting crossings) and bin by Morton rank.
  rank_.resize(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain), [&](const auto& r) {
    double* pos[3] = {p.x.data(), p.y.data(), p.z.data()};
    std::int32_t* img[3] = {p.image_x.data(), p.image_y.data(), p.image_z.data()};
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      for (int a = 0; a < 3; ++a) {
        if (!box_.periodic[a]) continue;
        const double k = std::floor((pos[a][i] - box_.lo[a]) * box_.inv_len[a]);
        if (k != 0.0) {
          pos[a][i] -= k * box_.len[a];
          img[a][i] += static_cast<std::int32_t>(k);
        }
      }
      rank_[i] = grid_.rank_of(p.x[i], p.y[i], p.z[i]);
    }
  });

  // 2. Stable counting sort by cell rank.
  cell_start_.assign(cells + 1, 0);
  for (std::size_t i = 0; i < n; ++i) ++cell_start_[rank_[i] + 1];
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  order_.resize(n);
  {
    std::vector<std::int32_t>& fill = cell_fill_;
    fill.assign(cell_start_.begin(), cell_start_.end() - 1);
    for (std::size_t i = 0; i < n; ++i) order_[fill[rank_[i]]++] = static_cast<std::int32_t>(i);
  }

  // 3. Keep the old list in terms of global ids so history survives the permutation.
  old_offsets_.swap(list.offsets);
  old_hx_.swap(list.hist_x);
  old_hy_.swap(list.hist_y);
  old_hz_.swap(list.hist_z);
  const bool have_old = old_offsets_.size() == n + 1;
  old_partner_id_.resize(have_old ? list.neighbor.size() : 0);
  if (have_old) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, list.neighbor.size(), 4 * grain), [&](const auto& r) {
      for (std::size_t k = r.begin(); k != r.end(); ++k) old_partner_id_[k] = p.id[list.neighbor[k]];
    });
  }

  // 4. Re-sort (every sort_interval-th build) or just index through `order_`.
  const bool sort_now = sort_interval_ > 0 && stats_.builds % sort_interval_ == 0;
  old_index_.resize(n);
  cell_particles_.resize(n);
  if (sort_now) {
    p.permute(order_);
    std::copy(order_.begin(), order_.end(), old_index_.begin());
    std::iota(cell_particles_.begin(), cell_particles_.end(), 0);
    for (std::size_t c = 0; c < cells; ++c)  // rank_ follows the permutation
      for (std::int32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) rank_[k] = static_cast<std::int32_t>(c);
    ++stats_.sorts;
  } else {
    std::iota(old_index_.begin(), old_index_.end(), 0);
    std::copy(order_.begin(), order_.end(), cell_particles_.begin());
  }

  // 5. Two passes over the stencil (count, then fill) keep the build parallel and
  //    the order of each list independent of the thread count.
  //    The distance test is kernels/neighbor_simd.hpp: the scalar reference cell
  //    by cell, or the SIMD kernel over runs of cells whose particles are adjacent
  //    in cell_particles_ (the stencil is sorted by rank, so neighbouring ranks
  //    merge into longer runs and fewer lanes idle). Same candidates, same order:
  //    the same list. After a re-sort cell_particles_ is the identity, and the SIMD
  //    kernel loads the candidates' fields contiguously instead of gathering them.
  const CandidateFields fields{p.x.data(), p.y.data(), p.z.data(), p.radius.data()};
  const std::int32_t* simd_index = sort_now ? nullptr : cell_particles_.data();
  const bool half = list.half;
  auto visit = [&](std::size_t i, std::int32_t* out) {  // out == nullptr: count only
    const NeighborQuery q{p.x[i], p.y[i], p.z[i], p.radius[i], static_cast<std::int32_t>(i), skin_, half};
    // A half list after a re-sort: the candidates are the indices themselves, so
    // those up to i are cut from each run instead of tested (half the tests).
    const std::size_t first = half && sort_now ? i + 1 : 0;
    const std::int32_t* s = grid_.stencil_begin(rank_[i]);
    const std::int32_t* const s_end = grid_.stencil_end(rank_[i]);
    std::int32_t found = 0;
    if (simd_) {
      while (s != s_end) {
        std::size_t kb = static_cast<std::size_t>(cell_start_[*s]);
        std::int32_t ke = cell_start_[*s + 1];
        for (++s; s != s_end && cell_start_[*s] == ke; ++s) ke = cell_start_[*s + 1];
        kb = std::max(kb, first);
        if (kb >= static_cast<std::size_t>(ke)) continue;
        found += accept_candidates_simd<BuildArch>(fields, box_, q, simd_index, kb, static_cast<std::size_t>(ke),
                                                   out ? out + found : nullptr);
      }
    } else {
      for (; s != s_end; ++s)
        found += accept_candidates(fields, box_, q, cell_particles_.data(), static_cast<std::size_t>(cell_start_[*s]),
                                   static_cast<std::size_t>(cell_start_[*s + 1]), out ? out + found : nullptr);
    }
    return found;
  };
  list.offsets.resize(n + 1);
  list.offsets[0] = 0;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) list.offsets[i + 1] = visit(i, nullptr);
  });
  std::partial_sum(list.offsets.begin(), list.offsets.end(), list.offsets.begin());
  const std::size_t pairs = static_cast<std::size_t>(list.offsets[n]);
  // The hist_* buffers swap with old_h* at every build, so both of them get the slack.
  for (auto* h : {&list.hist_x, &list.hist_y, &list.hist_z}) reserve_with_slack(*h, pairs);
  reserve_with_slack(list.neighbor, pairs);
  list.neighbor.resize(pairs);
  list.hist_x.assign(pairs, 0.0);
  list.hist_y.assign(pairs, 0.0);
  list.hist_z.assign(pairs, 0.0);

  // The old entry of particle (old index) oi whose partner has global id `partner`, or −1.
  auto find_entry = [&](std::int32_t oi, std::int64_t partner) {
    for (std::int32_t o = old_offsets_[oi], oe = old_offsets_[oi + 1]; o < oe; ++o)
      if (old_partner_id_[o] == partner) return o;
    return std::int32_t{-1};
  };
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain), [&](const auto& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      visit(i, list.neighbor.data() + list.offsets[i]);
      if (!have_old) continue;
      // 6. Carry history over: partners are few (~15, ~7 in a half list), a
      //    linear scan is cheapest. In a half list a re-sort may have made the
      //    pair's old owner its partner: then it is in j's old entries, from
      //    j's side, and its history changes sign.
      for (std::int32_t e = list.offsets[i]; e < list.offsets[i + 1]; ++e) {
        const std::int32_t j = list.neighbor[e];
        std::int32_t o = find_entry(old_index_[i], p.id[j]);
        double sign = 1.0;
        if (o < 0 && half) {
          o = find_entry(old_index_[j], p.id[i]);
          sign = -1.0;
        }
        if (o < 0) continue;
        list.hist_x[e] = sign * old_hx_[o];
        list.hist_y[e] = sign * old_hy_[o];
        list.hist_z[e] = sign * old_hz_[o];
      }
    }
  });
  list.index_owners();
  if (half) list.index_partners(n);

  // 7. Reference positions for the rebuild test (rebuild_due).
  std::copy(p.x.begin(), p.x.end(), p.x_build.begin());
  std::copy(p.y.begin(), p.y.end(), p.y_build.begin());
  std::copy(p.z.begin(), p.z.end(), p.z_build.begin());
  ++stats_.builds;
}

void NeighborList::index_owners() {
  reserve_with_slack(owner, neighbor.size());
  owner.resize(neighbor.size());
  if (!offsets.empty()) fill_owners(offsets.data(), offsets.size() - 1, owner.data());
}

std::string NeighborList::inconsistency(std::size_t n) const {
  if (offsets.size() != n + 1) return fmt::format("{} offsets for {} particles", offsets.size(), n);
  if (offsets[0] != 0) return fmt::format("the first offset is {}, not 0", offsets[0]);
  for (std::size_t i = 0; i < n; ++i)
    if (offsets[i + 1] < offsets[i])
      return fmt::format("offsets[{}] = {} < offsets[{}] = {}", i + 1, offsets[i + 1], i, offsets[i]);
  if (static_cast<std::size_t>(offsets[n]) != neighbor.size())
    return fmt::format("the offsets end at {}, the list has {} entries", offsets[n], neighbor.size());
  for (std::size_t k = 0; k < neighbor.size(); ++k)
    if (neighbor[k] < 0 || static_cast<std::size_t>(neighbor[k]) >= n)
      return fmt::format("entry {} names particle {}, outside [0, {})", k, neighbor[k], n);
  for (const auto* h : {&hist_x, &hist_y, &hist_z})
    if (h->size() != neighbor.size())
      return fmt::format("{} history values for {} entries", h->size(), neighbor.size());
  return {};
}

void NeighborList::index_partners(std::size_t n) {
  if (owner.size() != neighbor.size()) throw std::logic_error("NeighborList::index_partners: owners not indexed");
  // Counting sort of the crossing entries by partner, walking the entries in
  // order: each partner's come out in the order of their owners (deterministic).
  const std::size_t pairs = neighbor.size();
  // i and j in different chunks. For the engine's chunk (a power of two) by
  // the bits above the chunk's: two integer divisions per entry and pass were
  // ~1/5 of a Verlet build (BM_NeighborBuild, perf, 1 thread).
  const bool power_of_two = std::has_single_bit(chunk);
  const int shift = std::countr_zero(chunk);
  auto crosses = [&](std::size_t k) {
    const auto i = static_cast<std::size_t>(owner[k]), j = static_cast<std::size_t>(neighbor[k]);
    return power_of_two ? ((i ^ j) >> shift) != 0 : i / chunk != j / chunk;
  };
  crossing_offsets.assign(n + 1, 0);
  for (std::size_t k = 0; k < pairs; ++k)
    if (crosses(k)) ++crossing_offsets[static_cast<std::size_t>(neighbor[k]) + 1];
  std::partial_sum(crossing_offsets.begin(), crossing_offsets.end(), crossing_offsets.begin());
  const std::size_t crossing = static_cast<std::size_t>(crossing_offsets[n]);
  reserve_with_slack(crossing_entry, crossing);
  reserve_with_slack(crossing_partner, crossing);
  crossing_entry.resize(crossing);
  crossing_partner.resize(crossing);
  reserve_with_slack(crossing_slot, pairs);
  crossing_slot.assign(pairs, -1);
  for (std::size_t k = 0; k < pairs; ++k) {
    if (!crosses(k)) continue;
    const std::int32_t j = neighbor[k];
    const std::size_t at = static_cast<std::size_t>(crossing_offsets[static_cast<std::size_t>(j)]++);
    crossing_entry[at] = static_cast<std::int32_t>(k);
    crossing_partner[at] = j;
    crossing_slot[k] = static_cast<std::int32_t>(at);
  }
  // the cursors ran each partner's start to its end, i.e. to the next start
  for (std::size_t j = n; j > 0; --j) crossing_offsets[j] = crossing_offsets[j - 1];
  crossing_offsets[0] = 0;
  // stale lines keep older stamps, new ones 0: no evaluation's (they count from 1)
  reserve_with_slack(reactions, crossing);
  reactions.resize(crossing);
}

}  // namespace slugflow
