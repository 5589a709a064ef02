// Slug detection, tracking and solid flowrate on configurations whose answer is
// known by construction (SPEC §5: a cross-section belongs to a slug where its
// mean solid concentration exceeds 0.4).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>

#include "engine/slug_diagnostics.hpp"

namespace slugflow {
namespace {

constexpr double lx = 1.8, ly = 0.013, lz = 0.05, r = 0.002;

// A simple-cubic block of spheres (spacing 4.02 mm in x and z, 3 layers in y,
// 12 rows: concentration 0.46, slab averages within ±0.03 of it)
// covering x ∈ [x0, x0 + length) (wrapped), filling the height.
ParticleStore block(double x0, double length) {
  ParticleStore p;
  const double a = 0.00402;
  const int nx = static_cast<int>(std::round(length / a));
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 12; ++k) {
        double x = x0 + (i + 0.5) * a;
        x -= lx * std::floor(x / lx);
        p.add(x, (j + 0.5) * ly / 3, r + k * a, r, 922.0);
      }
  return p;
}

double block_concentration() { return 3 * 12 * 4.0 / 3.0 * std::numbers::pi * r * r * r / (0.00402 * ly * lz); }

TEST(SlugDiagnostics, FindsABlockAsOneSlugWithItsEndsAndConcentration) {
  SlugTracker tracker(lx, ly * lz, 180);
  const ParticleStore p = block(0.5, 0.42);
  const SlugSample s = tracker.sample(p, 0.0);
  ASSERT_EQ(s.slugs.size(), 1u);
  // ends within one 1 cm slab of the block's ends
  const double end = 0.5 + std::round(0.42 / 0.00402) * 0.00402;  // 0.918 m
  EXPECT_NEAR(s.slugs[0].tail, 0.5, 0.01);
  EXPECT_NEAR(s.slugs[0].front, end, 0.01);
  EXPECT_NEAR(s.slugs[0].length, end - 0.5, 0.02);
  // the slabs' mean is the block's concentration (10 mm slabs over a 4.02 mm
  // lattice: each slab within ±7 %, their mean within 5 % with the end slabs)
  EXPECT_NEAR(s.slugs[0].concentration, block_concentration(), 0.05 * block_concentration());
  // all particles but those of a partly filled end slab lie inside it
  EXPECT_GT(s.slugs[0].particles, static_cast<std::int64_t>(0.95 * p.size()));
  EXPECT_LE(s.slugs[0].particles, static_cast<std::int64_t>(p.size()));
  EXPECT_GT(block_concentration(), 0.4);
}

// Eq. 16's mean particle velocity in a slug is the mean of the particles'
// speeds |v| (the paper: "the magnitude of particle velocity"): here every
// particle of the block moves at (3, 0, 4) or (3, 0, -4) m/s, speed 5, mean
// axial velocity 3.
TEST(SlugDiagnostics, MeanParticleVelocityIsTheMeanSpeed) {
  SlugTracker tracker(lx, ly * lz, 180);
  ParticleStore p = block(0.5, 0.42);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.vx[i] = 3.0;
    p.vz[i] = i % 2 ? 4.0 : -4.0;
  }
  const SlugSample s = tracker.sample(p, 0.0);
  ASSERT_EQ(s.slugs.size(), 1u);
  EXPECT_NEAR(s.slugs[0].mean_particle_velocity, 5.0, 1e-12);
}

TEST(SlugDiagnostics, ASlugAcrossThePeriodicSeamIsNotSplit) {
  SlugTracker tracker(lx, ly * lz, 180);
  const SlugSample s = tracker.sample(block(1.6, 0.42), 0.0);
  ASSERT_EQ(s.slugs.size(), 1u);
  EXPECT_NEAR(s.slugs[0].tail, 1.6, 0.01);
  EXPECT_NEAR(s.slugs[0].front, 1.6 + std::round(0.42 / 0.00402) * 0.00402 - lx, 0.01);
  EXPECT_NEAR(s.slugs[0].length, 0.42, 0.02);
}

// The block moves 0.05 m per sample (0.01 s apart) for 60 samples, crossing the
// seam twice: the front moves at 5 m/s, unwrapped, and the solid flowrate
// through x = 1.0 averages the block's mass times its crossings per time.
TEST(SlugDiagnostics, TracksTheFrontAcrossThePeriodAndCountsTheSolidFlow) {
  SlugTracker tracker(lx, ly * lz, 180, 0.4, 1.0);
  ParticleStore p = block(0.2, 0.42);
  const double step = 0.05, dt = 0.01;
  double first_front = 0, mass_flow_sum = 0;
  SlugSample s;
  for (int k = 0; k <= 60; ++k) {
    s = tracker.sample(p, k * dt);
    if (k == 0) first_front = s.front_unwrapped;
    if (k > 0) {
      EXPECT_NEAR(s.slug_velocity, step / dt, 1e-6) << k;
      mass_flow_sum += s.solid_flowrate * dt;
    }
    for (std::size_t i = 0; i < p.size(); ++i) {  // advance and wrap as the neighbour build does
      p.x[i] += step;
      if (p.x[i] >= lx) {
        p.x[i] -= lx;
        p.image_x[i] += 1;
      }
    }
  }
  EXPECT_NEAR(s.front_unwrapped - first_front, 60 * step, 1e-9);
  // 3 m of travel: every particle crossed x = 1.0 once or twice; count it directly
  double expected = 0;
  const double m = p.mass[0];
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double x_end = p.x[i] - step + lx * p.image_x[i];
    const double x_start = x_end - 60 * step;
    expected += m * (std::floor((x_end - 1.0) / lx) - std::floor((x_start - 1.0) / lx));
  }
  EXPECT_GT(expected, 0);
  EXPECT_NEAR(mass_flow_sum, expected, 1e-12 * expected);
}


// Eqs. 17–19: the means over the slug's particles of the axial particle–fluid,
// particle–wall and particle–particle forces over the weight, from the store's
// fluid force, the wall-contact force and the rest of the contact force. The
// block's particles all carry the same forces (1 w fluid, −0.25 w wall, 0.1 w
// between particles), so the means are those numbers exactly, whichever of the
// block's end particles the slug's ends take in. A sparse floor row outside
// the slug (one sphere per 1 cm slab: concentration 0.005, no slug) carries
// forces 50 times larger: counting any of them, or dividing by the count of
// all particles, moves every mean far beyond the 1e-12 allowed. Once with the
// slug inside the period, once across the periodic seam (the membership's wrap).
TEST(SlugDiagnostics, AxialForcesOverWeightAreMeansOverTheSlugParticles) {
  for (const auto& [x0, row_from, row_to] : {std::array{0.5, 1.1, 1.7}, std::array{1.6, 0.4, 1.3}}) {
    ParticleStore p = block(x0, 0.42);
    const std::size_t in_block = p.size();
    for (double x = row_from; x < row_to; x += 0.01) p.add(x + 0.005, 0.5 * ly, r, r, 922.0);
    SlugTracker tracker(lx, ly * lz, 180);
    const SlugSample s = tracker.sample(p, 0.0);
    ASSERT_EQ(s.slugs.size(), 1u) << "block at " << x0;
    ASSERT_LE(s.slugs[0].particles, static_cast<std::int64_t>(in_block));
    const double g = 9.81, w = p.mass[0] * g;
    std::vector<double> wall(p.size());
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double scale = i < in_block ? 1.0 : 50.0;
      p.fluid_fx[i] = scale * w;
      wall[i] = -0.25 * scale * w;
      p.fx[i] = wall[i] + 0.1 * scale * w;  // contacts: the wall part plus a particle part
    }
    const SlugForces f = slug_axial_forces(p, s.slugs[0], lx, wall, g);
    EXPECT_NEAR(f.fluid, 1.0, 1e-12) << "block at " << x0;
    EXPECT_NEAR(f.wall, -0.25, 1e-12) << "block at " << x0;
    EXPECT_NEAR(f.particle, 0.1, 1e-12) << "block at " << x0;
    EXPECT_NEAR(f.total, 0.85, 1e-12) << "block at " << x0;
  }
}

}  // namespace
}  // namespace slugflow
