// The near list (engine/near_list.hpp): which entries it holds, and that the
// pair kernel walking it gives the same bits as walking the whole Verlet list.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "engine/dem.hpp"
#include "engine/near_list.hpp"
#include "tests/test_support.hpp"

namespace slugflow {
namespace {

// A heap of 1200 particles landing on a floor in a 0.2 m periodic channel
// (gravity, Δt = 1e-5 s): fast relative motion in flight, then many lasting
// contacts, Verlet rebuilds and re-sorts (the scene of
// DemInvariants.BitwiseIdenticalForOneAndTwoThreads). The near list in every
// Verlet interval (near_policy = "always"): the tests below compare it with the
// whole list, which the adaptive policy would walk instead in the fast ones.
Scene heap_scene(const std::vector<std::string>& extra) {
  std::vector<std::string> o = {"domain.length=[0.2, 0.013, 0.06]",
                                "domain.periodic=[true, true, false]",
                                "walls[1].position=0.06",
                                "physics.gravity=true",
                                "time.dt=1e-5",
                                "neighbor.near_policy=\"always\""};
  o.insert(o.end(), extra.begin(), extra.end());
  return test::test_scene(o, test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 1200\n");
}

// The near list against its definition, entry by entry, on the heap after
// 10 000 steps (landed, still settling: entries at every gap), built with the
// SIMD distance test and with its scalar reference: it holds exactly the
// Verlet entries with |d| < R_i + R_j + s, in list order, each with its
// partner, owner, crossing line and history; the Verlet list's histories are
// zero after the build, and store_history gives the near ones back (each entry
// is given a distinct non-zero history first, so that the far ones' zeroing
// and the near ones' copy both show).
TEST(NearList, HoldsExactlyTheEntriesWithinTheNearSkin) {
  for (const char* list : {"\"half\"", "\"full\""}) {
    SCOPED_TRACE(list);
    const Scene scene = heap_scene({std::string("neighbor.list=") + list});
    DemSystem dem(scene);
    dem.run_steps(10000);
    NeighborList& engine_list = dem.neighbor_list();  // (the engine's near list written back)
    for (std::size_t k = 0; k < engine_list.pairs(); ++k) {
      engine_list.hist_x[k] = 1e-9 * static_cast<double>(k + 1);
      engine_list.hist_y[k] = -2e-9 * static_cast<double>(k + 1);
      engine_list.hist_z[k] = 3e-9 * static_cast<double>(k + 1);
    }
    const NeighborList before = engine_list;
    const ParticleStore& p = dem.particles();
    const Box& box = dem.box();
    const double s = scene.near_skin;
    ASSERT_GT(s, 0.0);
    for (const bool simd : {true, false}) {
      SCOPED_TRACE(simd ? "simd" : "scalar");
      NeighborList verlet = before;
      NearList near;
      near.build(p, box, s, verlet, simd);
      std::size_t at = 0, near_apart = 0, far = 0;
      for (std::size_t i = 0; i < p.size(); ++i) {
        ASSERT_EQ(near.offsets[i], static_cast<std::int32_t>(at)) << "particle " << i;
        for (std::int32_t k = before.offsets[i]; k < before.offsets[i + 1]; ++k) {
          const auto j = static_cast<std::size_t>(before.neighbor[k]);
          const Vec3d d = box.min_image(Vec3d{p.x[j] - p.x[i], p.y[j] - p.y[i], p.z[j] - p.z[i]});
          const double gap = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z) - p.radius[i] - p.radius[j];
          EXPECT_EQ(verlet.hist_x[k], 0.0);
          EXPECT_EQ(verlet.hist_y[k], 0.0);
          EXPECT_EQ(verlet.hist_z[k], 0.0);
          if (gap < s) {
            ASSERT_LT(at, near.entries());
            EXPECT_EQ(near.entry[at], k);
            EXPECT_EQ(near.neighbor[at], before.neighbor[k]);
            EXPECT_EQ(near.owner[at], static_cast<std::int32_t>(i));
            EXPECT_EQ(near.slot[at], before.half ? before.crossing_slot[k] : -1);
            EXPECT_EQ(near.hist_x[at], before.hist_x[k]);
            EXPECT_EQ(near.hist_y[at], before.hist_y[k]);
            EXPECT_EQ(near.hist_z[at], before.hist_z[k]);
            near_apart += gap > 0;
            ++at;
          } else {
            ++far;
          }
        }
      }
      EXPECT_EQ(at, near.entries());
      EXPECT_EQ(near.offsets[p.size()], static_cast<std::int32_t>(at));
      // the test saw both kinds of entries, and entries near but apart
      EXPECT_GT(near.entries(), p.size());
      EXPECT_LT(near.entries(), before.pairs() / 2);
      EXPECT_GT(near_apart, 50u);
      EXPECT_EQ(far + near.entries(), before.pairs());
      // written back: the near entries' histories as they were, the far ones' zero
      near.store_history(verlet);
      std::size_t restored = 0;
      for (std::size_t k = 0; k < before.pairs(); ++k)
        if (verlet.hist_x[k] != 0.0) {
          ++restored;
          EXPECT_EQ(verlet.hist_x[k], before.hist_x[k]);
          EXPECT_EQ(verlet.hist_y[k], before.hist_y[k]);
          EXPECT_EQ(verlet.hist_z[k], before.hist_z[k]);
        }
      EXPECT_EQ(restored, near.entries());
    }
  }
}

// Two runs' states, bitwise: every particle field and history entry, the wall
// forces, and the snapshot's diagnostics (contact counts, the largest overlap:
// the wall kernel's per-particle diagnostics, which the near list's wall runs
// leave to its build for the particles away from the walls).
void expect_same_state(DemSystem& a, DemSystem& b) {
  const auto sa = test::state_bytes(a), sb = test::state_bytes(b);
  ASSERT_EQ(sa.size(), sb.size());
  for (std::size_t f = 0; f < sa.size(); ++f) EXPECT_TRUE(sa[f] == sb[f]) << "field " << f;
  EXPECT_TRUE(a.wall_force_x() == b.wall_force_x()) << "wall forces";
  const DemSnapshot na = a.snapshot(), nb = b.snapshot();
  EXPECT_EQ(na.pair_contacts, nb.pair_contacts);
  EXPECT_EQ(na.wall_contacts, nb.wall_contacts);
  EXPECT_EQ(na.max_overlap_over_d, nb.max_overlap_over_d);
  EXPECT_EQ(na.kinetic_energy, nb.kinetic_energy);
}

// The heap on the near list (the default neighbor.near_skin) and on the whole
// Verlet list (near_skin = 0): every field of every particle and every history
// entry, the wall forces and diagnostics bitwise equal after 10 000 steps
// (0.1 s: the heap falls, lands and settles on its floor wall), for both
// lists, the scalar kernels, a smaller near skin and the float laws; the near
// list was rebuilt often meanwhile (the particles fall up to ~0.01 mm per step).
TEST(NearList, StepsBitwiseEqualToTheWholeVerletList) {
  std::vector<std::vector<std::string>> variants = {
      {}, {"neighbor.list=\"full\""}, {"kernels.simd=false"}, {"neighbor.near_skin=0.00005"}};
  if (test::float_pair_laws_run()) variants.push_back({"kernels.pair_precision=\"float\""});
  for (const auto& v : variants) {
    SCOPED_TRACE(v.empty() ? std::string("defaults") : v[0]);
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
    std::vector<std::string> off = v;
    off.push_back("neighbor.near_skin=0");
    DemSystem near(heap_scene(v)), whole(heap_scene(off));
    near.run_steps(10000);
    whole.run_steps(10000);
    EXPECT_GT(near.near_list().builds, 10 * near.neighbor_builds());  // far more often than the Verlet list
    EXPECT_GT(near.neighbor_builds(), 5);
    EXPECT_EQ(near.neighbor_builds(), whole.neighbor_builds());
    EXPECT_EQ(whole.near_list().builds, 0);
    EXPECT_GT(near.snapshot().pair_contacts, 1000);
    EXPECT_GT(near.snapshot().wall_contacts, 50);  // the heap rests on its floor
    expect_same_state(near, whole);
  }
}

// A granular gas: 600 particles inserted in a 4 cm periodic box (solid
// fraction 0.31, no gravity) and given random velocities of up to 2 m/s in
// each component, Δt = 1e-5 s: head-on approaches of up to ~0.07 mm per step,
// so an entry's gap closes within a few steps of the near list's rebuild test.
// `policy`: neighbor.near_policy; `speed`: the velocity components' bound [m/s];
// `drift`: a velocity along x added to every particle, `stream`: one added to
// the even particles and taken from the odd ones (two counter-flowing streams) [m/s].
DemSystem granular_gas(const std::vector<std::string>& extra, const char* policy = "always", double speed = 2.0,
                       double drift = 0.0, double stream = 0.0) {
  std::vector<std::string> o = {"domain.length=[0.04, 0.04, 0.04]", "time.dt=1e-5",
                                std::string("neighbor.near_policy=\"") + policy + "\""};
  o.insert(o.end(), extra.begin(), extra.end());
  DemSystem dem(test::test_scene(o, "[[insert]]\nregion = \"layer\"\nheight = 0.04\ncount = 600\n"));
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-speed, speed);
  ParticleStore& p = dem.particles();
  for (std::size_t i = 0; i < p.size(); ++i)
    p.vx[i] = drift + (i % 2 ? -stream : stream) + u(rng), p.vy[i] = u(rng), p.vz[i] = u(rng);
  dem.refresh_forces();
  return dem;
}

// The granular gas on the near list and on the whole list: bitwise equal after
// 2000 steps (each particle crosses the box about once), with many collisions
// and the near list rebuilt every few steps. (A rebuild test 10x too lax fails
// here; the heap above, whose particles move together, does not show it.)
TEST(NearList, GranularGasBitwiseEqualToTheWholeVerletList) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  DemSystem near = granular_gas({}), whole = granular_gas({"neighbor.near_skin=0"});
  const double e0 = near.snapshot().kinetic_energy;
  near.run_steps(2000);
  whole.run_steps(2000);
  EXPECT_GT(near.near_list().builds, 300);
  EXPECT_LT(near.snapshot().kinetic_energy, 0.9 * e0);  // collisions dissipated energy
  expect_same_state(near, whole);
}

// neighbor.rebuild_test = "spread" (the default) against "displacement" on a
// granular gas drifting at 2 m/s along x in two streams at ±3 m/s about that
// (so +5 and −1 m/s; random components of up to 0.3 m/s; Δt = 1e-5 s, 2000
// steps). Head-on pairs of the two streams close in at the full width of the
// displacements' box, so the spread test is tight here: its 2 mm limit, or
// the list, must hold. At every step a brute-force search finds no touching
// pair missing from the spread test's Verlet list (the near list off, so that
// the Verlet list is what the kernel walks); with a limit of twice the skin a
// pair goes missing at step 35. The displacement test rebuilds when the +5 m/s
// stream has moved 1 mm, the spread test when the box is 2 mm wide (6 m/s
// across it): measured 66 against 46 builds.
TEST(RebuildTest, SpreadTestMissesNoContactOfADriftingGasWithFewerBuilds) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  DemSystem spread = granular_gas({"neighbor.near_skin=0"}, "always", 0.3, 2.0, 3.0);
  DemSystem displacement =
      granular_gas({"neighbor.near_skin=0", "neighbor.rebuild_test=\"displacement\""}, "always", 0.3, 2.0, 3.0);
  std::size_t touching = 0;
  for (int s = 0; s < 2000; ++s) {
    spread.step();
    displacement.step();
    const ParticleStore& p = spread.particles();
    const NeighborList& l = spread.neighbor_list();
    std::vector<std::int32_t> partners;
    for (std::size_t i = 0; i < p.size(); ++i) {
      partners.assign(l.neighbor.begin() + l.offsets[i], l.neighbor.begin() + l.offsets[i + 1]);
      std::sort(partners.begin(), partners.end());
      for (std::size_t j = i + 1; j < p.size(); ++j) {
        const Vec3d d = spread.box().min_image(Vec3d{p.x[j] - p.x[i], p.y[j] - p.y[i], p.z[j] - p.z[i]});
        const double rs = p.radius[i] + p.radius[j];
        if (norm2(d) >= rs * rs) continue;
        ++touching;
        ASSERT_TRUE(std::binary_search(partners.begin(), partners.end(), static_cast<std::int32_t>(j)))
            << "step " << s << ": touching pair " << p.id[i] << "-" << p.id[j] << " missing from the Verlet list";
      }
    }
  }
  EXPECT_GT(touching, 2000u * 40u);  // (~89 pairs touch at a time)
  EXPECT_GE(spread.neighbor_builds(), 20);
  EXPECT_GT(10 * displacement.neighbor_builds(), 13 * spread.neighbor_builds());  // at least 1.3x fewer
}

// The near list under the spread test (the default) on the drifting streams:
// bitwise equal to the whole Verlet list after 2000 steps, with the near list
// rebuilt every few steps (432 builds; a limit of twice the near skin fails).
TEST(RebuildTest, DriftingGasOnTheNearListBitwiseEqualToTheWholeVerletList) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  DemSystem near = granular_gas({}, "always", 0.3, 2.0, 3.0),
            whole = granular_gas({"neighbor.near_skin=0"}, "always", 0.3, 2.0, 3.0);
  near.run_steps(2000);
  whole.run_steps(2000);
  EXPECT_GT(near.near_list().builds, 200);
  expect_same_state(near, whole);
}

// neighbor.near_policy = "adaptive" (the default): at each Verlet build the near
// list is kept for the next interval iff, at the pace of the last one, its own
// builds would come at least kNearBuildBreakEven = 20 steps apart (interval ·
// near_skin / skin, engine/dem.cpp). The granular gas at up to 2 m/s per
// component rebuilds its Verlet list every ~54 steps (37 builds in 2000) and,
// with "always", its near list every ~5.6 (354 builds): after the first
// interval the whole Verlet list is walked, and the state is the same bits as
// on the near list throughout. At 0.05 m/s the Verlet intervals are ~800
// steps and the near builds ~87 apart (5 and 46 in 4000 steps): it stays on.
TEST(NearList, AdaptivePolicyWalksTheWholeListWhereTheNearListWouldNotPay) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  DemSystem adaptive = granular_gas({}, "adaptive"), always = granular_gas({}, "always");
  adaptive.run_steps(2000);
  always.run_steps(2000);
  EXPECT_GE(adaptive.neighbor_builds(), 5);
  EXPECT_EQ(adaptive.neighbor_builds(), always.neighbor_builds());
  EXPECT_GE(adaptive.near_list_skipped_intervals(), adaptive.neighbor_builds() - 2);
  EXPECT_FALSE(adaptive.near_list_active());
  EXPECT_EQ(always.near_list_skipped_intervals(), 0);
  EXPECT_LT(5 * adaptive.near_list().builds, always.near_list().builds);  // (only the first interval's)
  expect_same_state(adaptive, always);

  DemSystem slow = granular_gas({}, "adaptive", 0.05);
  slow.run_steps(4000);
  EXPECT_GE(slow.neighbor_builds(), 3);
  EXPECT_EQ(slow.near_list_skipped_intervals(), 0);
  EXPECT_TRUE(slow.near_list_active());
  EXPECT_GT(slow.near_list().builds, 2 * slow.neighbor_builds());
}

// A rebuild is due past rebuild_fraction (0.49) of the near skin, and not at
// it: the exact bound is half the skin (two surfaces approach by at most the
// sum of their displacements). The displacement test reads one particle's
// |Δ|²; the spread test the box of all of them, whose diagonal bounds the sum:
// a uniform shift of 0.98 s (twice the displacement test's limit) is not
// stale, two particles each 0.49 s the other way are at the limit.
TEST(NearList, StaleJustPastTheRebuildFraction) {
  const double s = 2e-4, limit = NearList::rebuild_fraction * s;
  EXPECT_LT(NearList::rebuild_fraction, 0.5);
  DisplacementBox at, past, none;
  at.max_norm2 = limit * limit, past.max_norm2 = std::nextafter(limit * limit, 1.0);
  EXPECT_FALSE(NearList::stale(RebuildTest::displacement, at, s));
  EXPECT_TRUE(NearList::stale(RebuildTest::displacement, past, s));
  EXPECT_FALSE(NearList::stale(RebuildTest::displacement, none, s));
  DisplacementBox shift, apart;
  shift.hi[0] = 2 * limit, shift.max_norm2 = shift.hi[0] * shift.hi[0];
  EXPECT_TRUE(NearList::stale(RebuildTest::displacement, shift, s));
  EXPECT_FALSE(NearList::stale(RebuildTest::spread, shift, s));
  shift.hi[0] = std::nextafter(2 * limit, 1.0);
  EXPECT_TRUE(NearList::stale(RebuildTest::spread, shift, s));
  apart.lo[1] = -limit, apart.hi[1] = limit, apart.max_norm2 = limit * limit;
  EXPECT_FALSE(NearList::stale(RebuildTest::spread, apart, s));
  apart.hi[1] = limit * (1 + 1e-12);  // (limit + its next double would round back to 2 limit)
  EXPECT_TRUE(NearList::stale(RebuildTest::spread, apart, s));
  EXPECT_FALSE(NearList::stale(RebuildTest::spread, none, s));
}

}  // namespace
}  // namespace slugflow
