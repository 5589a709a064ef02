// Morton cells, the Verlet list and the life of tangential history across
// rebuilds, re-sorts and periodic boundaries (issue 2 items 2–4).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include "engine/neighbor.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

using test::test_scene;

TEST(Morton, InterleavesBitsXThenYThenZ) {
  EXPECT_EQ(morton3(1, 0, 0), 1u);
  EXPECT_EQ(morton3(0, 1, 0), 2u);
  EXPECT_EQ(morton3(0, 0, 1), 4u);
  EXPECT_EQ(morton3(3, 3, 3), 63u);
  EXPECT_EQ(morton3(1023, 0, 0), 0x09249249u);
}

Box channel_box() {
  const double lo[3] = {0, 0, 0}, len[3] = {0.2, 0.013, 0.05};
  const bool per[3] = {true, true, false};
  return make_box(lo, len, per);
}

// The paper's channel has 2 cells across its periodic thickness: the −1 and +1
// neighbours are the same cell and must be visited once.
TEST(CellGrid, StencilVisitsEachCellOnceWithTwoPeriodicCells) {
  const CellGrid grid(channel_box(), 0.006);
  EXPECT_EQ(grid.cells(1), 2);
  EXPECT_EQ(grid.cells(2), 8);
  for (std::int32_t r = 0; r < static_cast<std::int32_t>(grid.cell_count()); ++r) {
    std::set<std::int32_t> unique(grid.stencil_begin(r), grid.stencil_end(r));
    const auto n = grid.stencil_end(r) - grid.stencil_begin(r);
    EXPECT_EQ(static_cast<std::size_t>(n), unique.size());
    EXPECT_TRUE(n == 18 || n == 12) << n;  // 3 x 2 x 3 inside, 3 x 2 x 2 at a wall
  }
}

using test::random_particles;

// Every pair within r_i + r_j + skin (minimum image) is listed, and no other:
// compared with an O(N²) search, with and without the Morton re-sort, for the
// full list (each pair at both particles) and the half list (each pair once, at
// its lower index; its crossing entries, those whose owner lies in another
// chunk than the partner, listed per partner in owner order), and every
// entry's owner.
TEST(VerletList, EqualsBruteForceSearch) {
  const Box box = channel_box();
  const double skin = 0.002;
  for (bool half : {false, true})
    for (int sort_interval : {0, 1}) {
      SCOPED_TRACE(::testing::Message() << (half ? "half" : "full") << " list, sort_interval " << sort_interval);
      ParticleStore p = random_particles(3000, box, 11);
      NeighborBuilder builder(box, 0.0025, skin, sort_interval);
      NeighborList list;
      list.half = half;
      list.chunk = 64;  // several chunks, so that pairs cross them
      builder.build(p, list);
      std::size_t listed = 0;
      for (std::size_t i = 0; i < p.size(); ++i) {
        std::set<std::int64_t> expect, got;
        for (std::size_t j = half ? i + 1 : 0; j < p.size(); ++j) {
          if (i == j) continue;
          const Vec3d d = box.min_image(Vec3d{p.x[j] - p.x[i], p.y[j] - p.y[i], p.z[j] - p.z[i]});
          const double cut = p.radius[i] + p.radius[j] + skin;
          if (norm2(d) < cut * cut) expect.insert(p.id[j]);
        }
        for (std::int32_t k = list.offsets[i]; k < list.offsets[i + 1]; ++k) got.insert(p.id[list.neighbor[k]]);
        EXPECT_EQ(got, expect) << "particle id " << p.id[i];
        EXPECT_EQ(static_cast<std::size_t>(list.offsets[i + 1] - list.offsets[i]), got.size()) << "duplicate entries";
        listed += got.size();
      }
      EXPECT_GT(listed, half ? 1500u : 3000u);  // the test must have pairs to check
      ASSERT_EQ(list.owner.size(), list.neighbor.size());
      for (std::size_t i = 0; i < p.size(); ++i)
        for (std::int32_t k = list.offsets[i]; k < list.offsets[i + 1]; ++k)
          ASSERT_EQ(list.owner[k], static_cast<std::int32_t>(i)) << "entry " << k;
      if (half) {  // the crossing entries: exactly the entries naming j from an owner in
                   // another chunk, in increasing entry (owner) order
        ASSERT_EQ(list.crossing_offsets.size(), p.size() + 1);
        std::vector<std::vector<std::int32_t>> expect(p.size());
        std::size_t crossing = 0;
        for (std::size_t i = 0; i < p.size(); ++i)
          for (std::int32_t k = list.offsets[i]; k < list.offsets[i + 1]; ++k) {
            const std::size_t j = static_cast<std::size_t>(list.neighbor[k]);
            if (i / 64 == j / 64) continue;
            expect[j].push_back(k);
            ++crossing;
          }
        EXPECT_GT(crossing, 50u);
        for (std::size_t j = 0; j < p.size(); ++j) {
          const auto b = list.crossing_offsets[j], e = list.crossing_offsets[j + 1];
          const std::vector<std::int32_t> got(list.crossing_entry.begin() + b, list.crossing_entry.begin() + e);
          EXPECT_EQ(got, expect[j]) << "particle " << j;
          for (auto c = b; c < e; ++c) {
            EXPECT_EQ(list.crossing_partner[c], static_cast<std::int32_t>(j));
            EXPECT_EQ(list.crossing_slot[static_cast<std::size_t>(list.crossing_entry[c])], c);  // slot and entry agree
          }
        }
        ASSERT_EQ(list.crossing_slot.size(), list.neighbor.size());
        EXPECT_EQ(std::count(list.crossing_slot.begin(), list.crossing_slot.end(), -1),
                  static_cast<std::ptrdiff_t>(list.neighbor.size() - crossing));  // the others have none
        EXPECT_EQ(list.reactions.size(), crossing);                               // one line per crossing entry
      } else {
        EXPECT_TRUE(list.crossing_entry.empty());
      }
      if (sort_interval == 1) {  // sorted: cell ranks are non-decreasing along the store
        const CellGrid& g = builder.grid();
        for (std::size_t i = 1; i < p.size(); ++i)
          EXPECT_LE(g.rank_of(p.x[i - 1], p.y[i - 1], p.z[i - 1]), g.rank_of(p.x[i], p.y[i], p.z[i]));
      }
    }
}

// Every non-zero history by (owner id, partner id). A half list's entry is
// stored under the lower id first, its history seen from that side (negated
// when the owner has the higher id): a re-sort may swap the owner.
std::map<std::pair<std::int64_t, std::int64_t>, Vec3d> history_by_id(DemSystem& dem) {
  std::map<std::pair<std::int64_t, std::int64_t>, Vec3d> out;
  const ParticleStore& p = dem.particles();
  const NeighborList& l = dem.neighbor_list();
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::int32_t k = l.offsets[i]; k < l.offsets[i + 1]; ++k) {
      if (l.hist_x[k] == 0 && l.hist_y[k] == 0 && l.hist_z[k] == 0) continue;
      const std::int64_t a = p.id[i], b = p.id[l.neighbor[k]];
      const Vec3d h{l.hist_x[k], l.hist_y[k], l.hist_z[k]};
      if (l.half && a > b)
        out[{b, a}] = -1.0 * h;
      else
        out[{a, b}] = h;
    }
  return out;
}

// A settling heap (never re-sorted, so the store is still in insertion order),
// then one Morton re-sort: every pair's and every wall contact's history is
// found unchanged, bit for bit, under the partners' ids (for a half list,
// negated where the re-sort swapped the pair's owner; negation is exact).
class HistoryResort : public ::testing::TestWithParam<const char*> {};
INSTANTIATE_TEST_SUITE_P(VerletList, HistoryResort, ::testing::Values("half", "full"));
TEST_P(HistoryResort, HistorySurvivesMortonResort) {
  const Scene scene = test_scene({"domain.length=[0.04, 0.013, 0.06]", "domain.periodic=[true, true, false]",
                                  "walls[1].position=0.06", "physics.gravity=true", "time.dt=5e-6",
                                  "neighbor.sort_interval=0", std::string("neighbor.list=\"") + GetParam() + "\""},
                                 test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 250\n");
  DemSystem dem(scene);
  dem.run_steps(40000);  // 0.2 s: the heap has landed and holds many sticking contacts
  const auto before = history_by_id(dem);
  ASSERT_GT(before.size(), 200u);
  std::map<std::int64_t, std::array<double, 6>> wall_before;
  ParticleStore& p = dem.particles();
  for (std::size_t i = 0; i < p.size(); ++i)
    wall_before[p.id[i]] = {p.wall_history[0][i], p.wall_history[1][i], p.wall_history[2][i],
                            p.wall_history[3][i], p.wall_history[4][i], p.wall_history[5][i]};
  std::vector<std::int64_t> ids_before(p.id.begin(), p.id.end());

  NeighborBuilder sorter(dem.box(), 0.002, scene.skin, 1);
  sorter.build(p, dem.neighbor_list());
  std::vector<std::int64_t> ids_after(p.id.begin(), p.id.end());
  ASSERT_NE(ids_before, ids_after) << "the re-sort must really have permuted the store";

  const auto after = history_by_id(dem);
  EXPECT_EQ(before.size(), after.size());
  if (dem.neighbor_list().half) {  // the sign flip must have been exercised: owners swapped by the sort
    const NeighborList& l = dem.neighbor_list();
    int swapped = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::int32_t k = l.offsets[i]; k < l.offsets[i + 1]; ++k)
        if (p.id[i] > p.id[l.neighbor[k]] && (l.hist_x[k] != 0 || l.hist_y[k] != 0 || l.hist_z[k] != 0)) ++swapped;
    EXPECT_GT(swapped, 20);
  }
  for (const auto& [key, h] : before) {
    auto it = after.find(key);
    ASSERT_NE(it, after.end()) << key.first << "-" << key.second;
    EXPECT_EQ(h.x, it->second.x);
    EXPECT_EQ(h.y, it->second.y);
    EXPECT_EQ(h.z, it->second.z);
  }
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto& w = wall_before[p.id[i]];
    for (int c = 0; c < 6; ++c) EXPECT_EQ(w[c], p.wall_history[c][i]);
    EXPECT_EQ(p.index_of_id[p.id[i]], static_cast<std::int32_t>(i));
  }
}

// An oblique collision of a pair drifting fast across the x and y periodic
// boundaries (several rebuilds and wraps during the contact) ends exactly as the
// same collision in the middle of the box: same velocities, spins and history.
TEST(VerletList, ContactsAndHistoryCrossPeriodicBoundaries) {
  auto collide = [](double cx, double cy, std::vector<double>& trace) {
    const Scene scene = test_scene({"time.dt=1e-7", "neighbor.skin=0.0005"});
    const double r = 0.002;
    // B touches A along n̂ ∝ (1, 0.4, 0.15) and approaches along −x: normal and tangential motion
    const double nx = 1.0, ny = 0.4, nz = 0.15, nn = std::sqrt(nx * nx + ny * ny + nz * nz);
    const double sep = 2 * r + 1e-7;
    ParticleStore p;
    p.add(cx - 0.5 * sep * nx / nn, cy - 0.5 * sep * ny / nn, 0.05 - 0.5 * sep * nz / nn, r, 922.0);
    p.add(cx + 0.5 * sep * nx / nn, cy + 0.5 * sep * ny / nn, 0.05 + 0.5 * sep * nz / nn, r, 922.0);
    for (int i = 0; i < 2; ++i) {
      p.vx[i] = 8.0;
      p.vy[i] = 8.0;
    }
    p.vx[1] -= 1.0;  // approach at 1 m/s, oblique: large tangential motion
    DemSystem dem(scene, std::move(p));
    int contact_steps = 0;
    for (int s = 0; s < 4000; ++s) {
      dem.step();
      const DemSnapshot snap = dem.snapshot();
      contact_steps += static_cast<int>(snap.pair_contacts);
    }
    const ParticleStore& q = dem.particles();
    for (int id = 0; id < 2; ++id) {
      const std::size_t i = q.index_of_id[id];
      trace.insert(trace.end(), {q.vx[i], q.vy[i], q.vz[i], q.wx[i], q.wy[i], q.wz[i]});
    }
    return std::pair{contact_steps, dem.neighbor_builds()};
  };
  std::vector<double> across, inside;
  // the contact starts 1 mm before the corner x = y = 0.1 and drifts 3 mm past it
  const auto [steps_a, builds_a] = collide(0.1 - 0.001, 0.1 - 0.001, across);
  const auto [steps_b, builds_b] = collide(0.05, 0.05, inside);
  ASSERT_GT(steps_a, 2000) << "the particles must have been in contact";
  EXPECT_EQ(steps_a, steps_b);
  EXPECT_GT(builds_a, 2);
  for (std::size_t k = 0; k < across.size(); ++k) EXPECT_NEAR(across[k], inside[k], 1e-9 * (1 + std::abs(inside[k]))) << k;
  // and the collision changed the spins: the tangential force acted
  EXPECT_GT(std::abs(inside[4]) + std::abs(inside[3]) + std::abs(inside[5]), 1.0);
}

// Just before a rebuild falls due, every pair that touches (brute-force search)
// is in the Verlet list: no contact is missed while displacements stay below
// half the skin.
TEST(VerletList, NoTouchingPairIsMissingBeforeTheNextRebuild) {
  const Scene scene = test_scene({"domain.length=[0.04, 0.013, 0.06]", "domain.periodic=[true, true, false]", "walls[1].position=0.06",
                                  "physics.gravity=true", "time.dt=5e-6"},
                                 test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 250\n");
  DemSystem dem(scene);
  dem.run_steps(40000);  // 0.2 s: the heap has landed
  int checked_states = 0;
  std::size_t touching_pairs = 0;
  for (int s = 0; s < 2000; ++s) {
    dem.step();
    if (s % 50 != 0) continue;
    const ParticleStore& p = dem.particles();
    const NeighborList& l = dem.neighbor_list();
    ASSERT_TRUE(l.half);  // the default: each pair at its lower index
    for (std::size_t i = 0; i < p.size(); ++i) {
      std::set<std::int32_t> listed(l.neighbor.begin() + l.offsets[i], l.neighbor.begin() + l.offsets[i + 1]);
      for (std::size_t j = i + 1; j < p.size(); ++j) {
        const Vec3d d = dem.box().min_image(Vec3d{p.x[j] - p.x[i], p.y[j] - p.y[i], p.z[j] - p.z[i]});
        const double rs = p.radius[i] + p.radius[j];
        if (norm2(d) >= rs * rs) continue;
        ++touching_pairs;
        EXPECT_TRUE(listed.count(static_cast<std::int32_t>(j))) << "touching pair " << p.id[i] << "-" << p.id[j]
                                                                << " missing from the Verlet list";
      }
    }
    ++checked_states;
  }
  EXPECT_EQ(checked_states, 40);
  EXPECT_GT(touching_pairs, 40u * 250u / 2);  // a settled heap: several contacts per particle
  EXPECT_GT(dem.neighbor_builds(), 3);
}

// The quarter-period guard of NeighborBuilder::rebuild_due: with a skin of 0.4
// of a periodic length (the scene allows up to half a period less d), a
// uniform shift of 0.3 L leaves the spread test's box diagonal at 0.3 L < skin,
// so only the guard makes the list due: past 0.24 L along a periodic axis it
// is, at 0.235 L it is not, and the same 0.3 L along the non-periodic z is not
// (no wrap to protect). The displacement test trips at skin / 2 = 0.2 L on its
// own.
TEST(VerletList, RebuildDueOnceAParticleDriftsPastAQuarterOfAPeriod) {
  const double lo[3] = {0, 0, 0}, len[3] = {0.01, 0.01, 0.01};
  const bool per[3] = {true, true, false};
  const Box box = make_box(lo, len, per);
  const double L = 0.01, skin = 0.4 * L;
  const NeighborBuilder spread(box, 0.0005, skin, 1, RebuildTest::spread);
  const NeighborBuilder displacement(box, 0.0005, skin, 1, RebuildTest::displacement);
  auto shifted = [&](int axis, double d) {  // every particle moved by d along axis
    DisplacementBox b;
    b.hi[axis] = d;
    b.max_norm2 = d * d;
    return b;
  };
  for (int axis : {0, 1}) {
    SCOPED_TRACE(axis);
    EXPECT_FALSE(list_stale(RebuildTest::spread, shifted(axis, 0.3 * L), skin, 0.5));  // the box alone: not stale
    EXPECT_TRUE(spread.rebuild_due(shifted(axis, 0.3 * L)));                           // the guard
    EXPECT_TRUE(spread.rebuild_due(shifted(axis, 0.245 * L)));
    EXPECT_FALSE(spread.rebuild_due(shifted(axis, 0.235 * L)));
    EXPECT_TRUE(displacement.rebuild_due(shifted(axis, 0.21 * L)));
    EXPECT_FALSE(displacement.rebuild_due(shifted(axis, 0.19 * L)));
  }
  EXPECT_FALSE(spread.rebuild_due(shifted(2, 0.3 * L)));  // z is not periodic
  EXPECT_TRUE(spread.rebuild_due(shifted(2, 0.41 * L)));  // the spread test itself
}

}  // namespace
}  // namespace slugflow
