// The paper's particles poured into the paper's channel settle to rest with a
// plausible solid fraction (issue 2 item 10).
//
// Plausible means: between random loose packing of frictional spheres (~0.55,
// Onoda & Liniger 1990; Silbert 2010 for µ → ∞) and random close packing
// (~0.64, Scott & Kilgour 1969). With µs = 0.3 and rolling friction the heap
// should land in the middle of that band. The fraction is measured exactly
// (sphere–slab volumes) in a slab that stays 2 d clear of the floor (wall
// layering) and 2 d below the rough free surface (97th percentile of the
// centre heights).
#include <gtest/gtest.h>

#include <cstdio>

#include "engine/analysis.hpp"
#include "engine/dem.hpp"
#include "engine/scene.hpp"

namespace slugflow {
namespace {

struct PileResult {
  double solid_fraction;
  double kinetic_energy_per_particle;
  double max_speed;
  double surface;
};

PileResult settle(const std::vector<std::string>& overrides) {
  const Scene scene = load_scene("builtin:pile", overrides);  // the built-in default: the paper's pile
  DemSystem dem(scene);
  dem.run_steps(std::llround(scene.end_time / scene.dt));
  const ParticleStore& p = dem.particles();
  const double d = scene.material.diameter;
  const double surface = centre_height_quantile(p, 2, 0.97);
  const double area = scene.domain_length[0] * scene.domain_length[1];
  const DemSnapshot s = dem.snapshot();
  PileResult r{slab_solid_fraction(p, 2, 2 * d, surface - 2 * d, area),
               (s.kinetic_energy + s.rotational_energy) / static_cast<double>(p.size()), s.max_speed, surface};
  std::printf("  %zu particles: solid fraction %.4f in z = [%.4f, %.4f] m, surface %.4f m, KE/particle %.3g J, max speed %.3g m/s\n",
              p.size(), r.solid_fraction, 2 * d, surface - 2 * d, surface, r.kinetic_energy_per_particle, r.max_speed);
  return r;
}

void expect_settled_and_plausible(const PileResult& r) {
  // at rest: mean kinetic energy below that of a 1 mm/s particle (1.5e-11 J)
  EXPECT_LT(r.kinetic_energy_per_particle, 0.5 * 3.09e-5 * 1e-6);
  EXPECT_GT(r.solid_fraction, 0.55);
  EXPECT_LT(r.solid_fraction, 0.64);
}

#ifndef SLUGFLOW_LONG
// A 0.2 m section of the channel (same fill, 1222 particles) at Δt = 1e-5 s
// (9.5 % of the Rayleigh step) for 0.4 s.
TEST(Pile, ShortSectionSettlesToPlausibleSolidFraction) {
  expect_settled_and_plausible(settle({"domain.length=[0.2, 0.013, 0.05]", "insert[0].count=1222", "time.dt=1e-5",
                                       "time.end=0.4"}));
}

#else
// The full default scene: 11 000 particles, the paper's Δt, to 0.6 s (long).
TEST(PileLong, FullChannelSettlesToPlausibleSolidFraction) { expect_settled_and_plausible(settle({})); }
#endif

}  // namespace
}  // namespace slugflow
