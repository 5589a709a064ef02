// fill = "packed" (engine/insertion.cpp): a random dense packing by overlap
// relaxation. Checked against its definition: every particle inside its region,
// no two overlapping by more than the stated 1e-4 d (also against particles of
// an earlier region), the count placed, the same packing for the same seed; and
// the scene loader's limit of 0.62 of the region.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "engine/insertion.hpp"
#include "kernels/box.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

std::string packed_block(double x0, double x1, double z1, int count, int seed, const char* fill = "packed") {
  return "[[insert]]\nregion = \"block\"\nmin = [" + std::to_string(x0) + ", 0.0, 0.0]\nmax = [" +
         std::to_string(x1) + ", 0.013, " + std::to_string(z1) + "]\ncount = " + std::to_string(count) +
         "\nfill = \"" + fill + "\"\nseed = " + std::to_string(seed) + "\n";
}

Scene channel_scene(const std::string& inserts) {
  return test::test_scene({"domain.length=[0.3, 0.013, 0.05]", "domain.periodic=[true, true, false]"},
                          test::channel_walls + inserts);
}

// Largest overlap over all pairs (O(N²), independent of the insertion's cell list).
double worst_overlap(const ParticleStore& p, const Box& box) {
  double worst = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const Vec3d d = box.min_image(Vec3d{p.x[i] - p.x[j], p.y[i] - p.y[j], p.z[i] - p.z[j]});
      worst = std::max(worst, p.radius[i] + p.radius[j] - std::sqrt(norm2(d)));
    }
  return worst;
}

TEST(PackedFill, DenseNonOverlappingInsideRegion) {
  // 0.555 of the block (the paper's slug concentration), then a layer packed
  // against it: 1076 + 400 particles.
  const Scene s = channel_scene(packed_block(0.05, 0.15, 0.05, 1076, 3) + packed_block(0.15, 0.3, 0.016, 400, 4));
  const ParticleStore p = insert_particles(s);
  ASSERT_EQ(p.size(), 1476u);
  const double lo[3] = {0, 0, 0}, len[3] = {0.3, 0.013, 0.05};
  const bool per[3] = {true, true, false};
  const Box box = make_box(lo, len, per);
  EXPECT_LT(worst_overlap(p, box), 1e-4 * 0.004);
  const double r = 0.002, slack = 1e-12;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const bool slug = i < 1076;
    EXPECT_GE(p.x[i], (slug ? 0.05 : 0.15) + r - slack) << i;
    EXPECT_LE(p.x[i], (slug ? 0.15 : 0.3) - r + slack) << i;
    EXPECT_GE(p.z[i], r - slack) << i;
    EXPECT_LE(p.z[i], (slug ? 0.05 : 0.016) - r + slack) << i;
    EXPECT_GE(p.y[i], 0.0);
    EXPECT_LT(p.y[i], 0.013);
  }
}

TEST(PackedFill, SameSeedSamePacking) {
  const Scene s = channel_scene(packed_block(0.0, 0.1, 0.05, 600, 11));
  const ParticleStore a = insert_particles(s), b = insert_particles(s);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a.x[i], b.x[i]);
    EXPECT_EQ(a.z[i], b.z[i]);
  }
}

TEST(PackedFill, RefusesMoreThanItCanPack) {
  // 0.1 x 0.013 x 0.05 m holds 0.62 / V_p = 1202 particles at the limit
  try {
    channel_scene(packed_block(0.0, 0.1, 0.05, 1300, 1));
    FAIL() << "a count above 0.62 of the region was accepted";
  } catch (const SceneError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("insert[0].count = 1300"), std::string::npos) << m;
    EXPECT_NE(m.find("at most 0.62"), std::string::npos) << m;
    EXPECT_NE(m.find("allowed count <= 1202"), std::string::npos) << m;
  }
}

// A packed region under two diameters thick holds about one buckled layer,
// whatever its volume fraction: centres within f = t − d of each other across
// it sit √(d² − f²) apart along it, at most 2 / (√3 (d² − f²)) per unit area
// (review finding: 2011 were accepted in a 1.2 d block that holds ~1750, and
// the run failed after its 20 000 sweeps). Here 0.3 x 0.013 m at t = 1.2 d:
// at most 293; 294 is refused (0.53 of the region: the volume bound passes
// it), 200 are packed.
TEST(PackedFill, AThinRegionHoldsOneLayer) {
  try {
    channel_scene(packed_block(0.0, 0.3, 0.0048, 294, 1));
    FAIL() << "a count above one layer was accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("holds one layer of at most 293 particles"), std::string::npos) << e.what();
  }
  const ParticleStore p = insert_particles(channel_scene(packed_block(0.0, 0.3, 0.0048, 200, 1)));
  EXPECT_EQ(p.size(), 200u);
}

// The loader's lattice bound is the number of sites insertion lays out
// (review finding: a bounded x end drops the shifted rows' last sites, which
// the bound counted: 180 against 172 here). A closed 0.09364 x 0.05 x 0.05 m
// box of d = 1 cm: the bound's count is placed whole, one more is refused.
TEST(LatticeFill, TheBoundIsTheSitesLaidOut) {
  auto box = [](int count) {
    return test::test_scene({"domain.length=[0.09364, 0.05, 0.05]", "domain.periodic=[false, false, false]",
                             "material.diameter=0.01", "time.dt=1e-5"},
                            test::z_walls_to("0.05") +
                                "[[insert]]\nregion = \"block\"\nmin = [0.0, 0.0, 0.0]\n"
                                "max = [0.09364, 0.05, 0.05]\nfill = \"lattice\"\ncount = " +
                                std::to_string(count) + "\n");
  };
  EXPECT_EQ(insert_particles(box(172)).size(), 172u);
  try {
    box(173);
    FAIL() << "a count above the lattice's sites was accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("has at most 172 sites"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace slugflow
