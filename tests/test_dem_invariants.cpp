// Whole-system invariants of the DEM: energy without dissipation, momentum with
// it, bitwise determinism across thread counts, and the stability guards.
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>
#include <random>

#include "engine/contact_model.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

using test::test_scene;

// A granular gas in a fully periodic box: random positions (non-overlapping)
// and velocities.
DemSystem granular_gas(const Scene& scene, std::size_t n, double speed, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0), s(-1.0, 1.0);
  ParticleStore p;
  const double r = 0.5 * scene.material.diameter, len = scene.domain_length[0];
  while (p.size() < n) {
    const double x = u(rng) * len, y = u(rng) * len, z = u(rng) * len;
    bool free = true;
    for (std::size_t j = 0; j < p.size() && free; ++j) {
      auto mi = [len](double d) { return d - len * std::round(d / len); };
      const double dx = mi(p.x[j] - x), dy = mi(p.y[j] - y), dz = mi(p.z[j] - z);
      free = dx * dx + dy * dy + dz * dz > 4 * r * r * 1.0001;
    }
    if (!free) continue;
    const std::size_t i = p.add(x, y, z, r, scene.material.density);
    p.vx[i] = speed * s(rng);
    p.vy[i] = speed * s(rng);
    p.vz[i] = speed * s(rng);
    p.wx[i] = 100 * s(rng);
  }
  return DemSystem(scene, std::move(p));
}

// Hertz energy Σ (8/15) E* √R* δ^{5/2} over touching pairs, computed here by brute force.
double elastic_energy(const DemSystem& dem) {
  const ParticleStore& p = dem.particles();
  const double e_star = dem.contact_params().e_star;
  double u = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const Vec3d d = dem.box().min_image(Vec3d{p.x[j] - p.x[i], p.y[j] - p.y[i], p.z[j] - p.z[i]});
      const double ov = p.radius[i] + p.radius[j] - std::sqrt(norm2(d));
      if (ov > 0) u += 8.0 / 15.0 * e_star * std::sqrt(p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])) * std::pow(ov, 2.5);
    }
  return u;
}

// Without damping and friction the contact forces are conservative: kinetic +
// Hertz energy stays within 1e-5 of its start (measured 6e-7). Velocity
// Verlet's energy error is bounded (no drift) and O(Δt²); at Δt = t_c/270 the
// fluctuation inside a contact is ~1e-5 of the pair's energy.
TEST(DemInvariants, EnergyIsConservedWithoutDissipation) {
  const Scene scene = test_scene({"domain.length=[0.04, 0.04, 0.04]", "material.damping=0.0",
                                  "material.sliding_friction=0.0", "material.rolling_friction=0.0",
                                  "physics.rolling_friction=false", "time.dt=1e-6"});
  DemSystem dem = granular_gas(scene, 300, 1.0, 3);
  auto total = [&] {
    const DemSnapshot s = dem.snapshot();
    return s.kinetic_energy + s.rotational_energy + elastic_energy(dem);
  };
  const double e0 = total();
  std::int64_t contacts_seen = 0;
  double worst = 0;
  for (int k = 0; k < 40; ++k) {
    dem.run_steps(500);
    contacts_seen += dem.snapshot().pair_contacts;
    worst = std::max(worst, std::abs(total() - e0) / e0);
  }
  EXPECT_GT(contacts_seen, 40);  // collisions did happen at the sampled instants
  EXPECT_LT(worst, 1e-5);
  std::printf("  largest relative energy deviation over 20000 steps: %.3g\n", worst);
}

// With damping, friction and rolling friction on (no gravity, no walls), total
// momentum is conserved to round-off: the full list evaluates each pair twice
// with mirrored expressions, giving exactly opposite forces.
TEST(DemInvariants, MomentumIsConservedWithFullContactModel) {
  const Scene scene = test_scene({"domain.length=[0.04, 0.04, 0.04]", "time.dt=2.5e-6"});
  DemSystem dem = granular_gas(scene, 400, 1.0, 5);
  const DemSnapshot s0 = dem.snapshot();
  double scale = 0;
  for (std::size_t i = 0; i < dem.particles().size(); ++i)
    scale += dem.particles().mass[i] * std::abs(dem.particles().vx[i]);
  dem.run_steps(8000);
  const DemSnapshot s1 = dem.snapshot();
  EXPECT_LT(s1.kinetic_energy, 0.9 * s0.kinetic_energy) << "collisions must have dissipated energy";
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(s1.momentum[a], s0.momentum[a], 1e-12 * scale) << "axis " << a;
}

// The same settling heap on 1 and on 2 threads: every field of every particle
// and every history entry bitwise equal (every force sum runs in an order fixed
// by the half list and the engine's fixed chunks; the only reduction is an
// exact max).
TEST(DemInvariants, BitwiseIdenticalForOneAndTwoThreads) {
  const Scene scene = test_scene({"domain.length=[0.2, 0.013, 0.06]", "domain.periodic=[true, true, false]",
                                  "walls[1].position=0.06", "physics.gravity=true", "time.dt=1e-5"},
                                 test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 1200\n");
  std::vector<std::vector<char>> result[2];
  for (int threads : {1, 2}) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
    DemSystem dem(scene);
    dem.run_steps(10000);  // 0.1 s: the heap lands, many contacts, rebuilds and re-sorts
    EXPECT_GT(dem.snapshot().pair_contacts, 1000);
    EXPECT_GT(dem.neighbor_builds(), 5);
    result[threads - 1] = test::state_bytes(dem);
  }
  ASSERT_EQ(result[0].size(), result[1].size());
  for (std::size_t f = 0; f < result[0].size(); ++f) EXPECT_TRUE(result[0][f] == result[1][f]) << "field " << f;
}

// Contacts uneven along the particle order: a block of particles in touch
// (a simple cubic packing, 10 um overlaps) over the first 0.07 m of a 1.1 m
// channel, about 2 of the engine's 8 blocks, and a loose lattice (8 mm apart in
// x and z, 6.5 mm in y: no contact, no list entry) over the rest. On 2 and 4
// threads the DEM step then splits its blocks by work (engine/dem.cpp,
// plan_thread_runs) instead of by count; the result must still be bitwise that
// of 1 thread, which splits nothing.
TEST(DemInvariants, RunsOfEqualWorkAreBitwiseOneThread) {
  const Scene scene = test_scene({"domain.length=[1.1, 0.013, 0.06]", "domain.periodic=[true, true, false]",
                                  "walls[1].position=0.06", "physics.gravity=true", "time.dt=1e-5"},
                                 test::z_walls);
  const double r = 0.5 * scene.material.diameter, dense = 2 * r - 1e-5;
  ParticleStore start;
  for (int i = 0; (i + 0.5) * dense < 0.07; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 10; ++k)
        start.add((i + 0.5) * dense, (j + 0.5) * dense, r + k * dense, r, scene.material.density);
  for (int i = 0; i < 128; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 6; ++k)
        start.add(0.076 + 0.008 * i, 0.00325 + 0.0065 * j, 0.01 + 0.008 * k, r, scene.material.density);
  ASSERT_GT(start.size(), 7 * 256u);  // more than 7 of the engine's blocks
  // 4 threads (an arena of 4 slots on this 2-core machine): three boundaries to place
  std::vector<std::vector<char>> result[3];
  const int thread_counts[3] = {1, 2, 4};
  for (int run = 0; run < 3; ++run) {
    const int threads = thread_counts[run];
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
    tbb::task_arena arena(threads);
    arena.execute([&] {
      DemSystem dem(scene, start);
      dem.run_steps(2000);
      EXPECT_GT(dem.snapshot().pair_contacts, 300);
      if (threads == 1) {
        EXPECT_EQ(dem.weighted_run_steps(), 0);
      } else {
        EXPECT_GT(dem.weighted_run_steps(), 1000) << threads << " threads";
      }
      result[run] = test::state_bytes(dem);
    });
  }
  for (int run = 1; run < 3; ++run) {
    ASSERT_EQ(result[0].size(), result[run].size());
    for (std::size_t f = 0; f < result[0].size(); ++f)
      EXPECT_TRUE(result[0][f] == result[run][f]) << "field " << f << ", " << thread_counts[run] << " threads";
  }
}

// Heavy initial overlap: the run stops at the first check with a message naming
// the particle and the bound, instead of launching the pair at absurd speed.
TEST(DemInvariants, HeavyOverlapStopsWithAClearError) {
  const Scene scene = test_scene();
  ParticleStore p;
  p.add(0.05, 0.05, 0.05, 0.002, 922.0);
  p.add(0.0512, 0.05, 0.05, 0.002, 922.0);  // δn = 2.8 mm = 1.4 r
  DemSystem dem(scene, std::move(p));
  try {
    dem.check_stability();
    FAIL() << "no StabilityError";
  } catch (const StabilityError& e) {
    EXPECT_NE(std::string(e.what()).find("overlap"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("stability.max_overlap"), std::string::npos) << e.what();
  }
}

// An impact near the critical time step passes through a heavy overlap and out
// again within the check interval: dt = 2e-5 s (18.9 % of the Rayleigh step,
// which the loader accepts), one particle onto the floor at 32.8 m/s (a 55 m
// drop; below stability.max_speed = 50 m/s): δn peaks at ~0.76 r in a contact
// of ~8 steps (review reproduction: the run completed with the default check
// every 50 steps, and stopped at 0.66 r with a check every step). Every step's
// overlap must count, whichever step the checks fall on.
TEST(DemInvariants, OverlapBetweenTheChecksStopsTheRun) {
  const Scene scene = test_scene({"domain.periodic=[true, true, false]", "time.dt=2e-5", "physics.gravity=true"},
                                 "[[walls]]\naxis = \"z\"\nposition = 0.0\nnormal = 1\n");
  ASSERT_EQ(scene.check_interval, 50);
  for (const int offset : {0, 7, 23}) {  // where the contact falls between the checks
    ParticleStore p;
    p.add(0.05, 0.05, 0.0021 + offset * 2e-5 * 32.8, 0.002, 922.0);
    DemSystem dem(scene, std::move(p));
    dem.particles().vz[0] = -32.8;
    try {
      dem.run_steps(100);
      FAIL() << "no StabilityError, offset " << offset;
    } catch (const StabilityError& e) {
      EXPECT_NE(std::string(e.what()).find("exceeded stability.max_overlap = 0.5 r between the checks"),
                std::string::npos)
          << e.what();
    }
  }
}

TEST(DemInvariants, NonFiniteStateStopsTheRun) {
  const Scene scene = test_scene();
  ParticleStore p;
  p.add(0.05, 0.05, 0.05, 0.002, 922.0);
  DemSystem dem(scene, std::move(p));
  dem.particles().vx[0] = std::nan("");
  EXPECT_THROW(dem.check_stability(), StabilityError);
}

// A time step far beyond the stable limit (allowed explicitly) blows the heap
// up, and the engine notices within its check interval instead of running on.
TEST(DemInvariants, UnstableTimeStepIsCaught) {
  const Scene scene = test_scene({"domain.length=[0.04, 0.04, 0.04]", "time.dt=2e-4", "time.allow_unsafe_dt=true",
                                  "stability.check_interval=1"});
  DemSystem dem = granular_gas(scene, 200, 5.0, 9);
  EXPECT_THROW(dem.run_steps(2000), StabilityError);
}


// The particle–fluid force enters the kick only when the coupling enables it:
// a lone sphere under a constant f_pf accelerates at f_pf / m (velocity Verlet
// is exact for a constant force), and the field is ignored when disabled.
TEST(DemInvariants, FluidForceEntersTheKickOnlyWhenEnabled) {
  const Scene scene = test_scene({"time.dt=1e-5"});
  ParticleStore p;
  p.add(0.05, 0.05, 0.05, 0.002, 922.0);
  p.fluid_fx[0] = 1e-4;
  p.fluid_fz[0] = -2e-4;
  DemSystem dem(scene, std::move(p));
  dem.run_steps(100);
  EXPECT_EQ(dem.particles().vx[0], 0.0);
  dem.enable_fluid_force(true);
  dem.run_steps(1000);
  const double m = dem.particles().mass[0], t = 1000 * 1e-5;
  EXPECT_NEAR(dem.particles().vx[0], 1e-4 / m * t, 1e-12);
  EXPECT_NEAR(dem.particles().vz[0], -2e-4 / m * t, 1e-12);
}

// The snapshot's contact counts include fixed particles (review finding: their
// contacts were skipped with their energy, so a fixed–free pair counted ½,
// rounded to 0, and a fixed particle's wall contact not at all): a free sphere
// resting on a fixed one, the fixed one pressed 1 µm into the floor.
TEST(DemInvariants, ContactsOfFixedParticlesAreCounted) {
  const Scene scene = test_scene({"domain.periodic=[true, true, false]", "time.dt=1e-7"}, test::z_walls);
  const double r = 0.002, overlap = 1e-6;
  ParticleStore p;
  p.fix(p.add(0.05, 0.05, r - overlap, r, 922.0));
  p.add(0.05, 0.05, 3 * r - 2 * overlap, r, 922.0);
  DemSystem dem(scene, std::move(p));
  const DemSnapshot s = dem.snapshot();
  EXPECT_EQ(s.pair_contacts, 1);
  EXPECT_EQ(s.wall_contacts, 1);
  EXPECT_NEAR(s.max_overlap_over_d, overlap / (2 * r), 1e-9);
}

// The wall part of the contact force is kept apart for the slug force balance:
// a sphere sliding on the floor (no partners) feels only the wall, whose axial
// force is Coulomb friction −µs |f_n| ≈ −µs m g (SPEC §2), within 1 %.
TEST(DemInvariants, WallForceIsReportedApartFromPairForces) {
  const Scene scene = test_scene({"domain.periodic=[true, true, false]", "physics.gravity=true", "time.dt=2.5e-6"},
                                 test::z_walls);
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  const double r = 0.002, m = particle_mass(scene.material);
  const double overlap = std::pow(m * 9.81 / (4.0 / 3.0 * cp.e_star * std::sqrt(r)), 2.0 / 3.0);
  ParticleStore p;
  p.add(0.05, 0.05, r - overlap, r, 922.0);
  p.vx[0] = 0.5;
  DemSystem dem(scene, std::move(p));
  dem.run_steps(4000);  // 10 ms: still sliding (rolling starts at 49 ms)
  EXPECT_EQ(dem.wall_force_x()[0], dem.particles().fx[0]);
  EXPECT_NEAR(dem.wall_force_x()[0], -0.3 * m * 9.81, 0.01 * 0.3 * m * 9.81);
}

// The same separation with a partner: two spheres side by side on the floor,
// sliding together at 0.5 m/s, pressed into each other along x by δ = 10 µm.
// At the first force evaluation (construction) sphere A's wall force must be
// bitwise the one it has alone (the wall kernel sees the same state of A),
// while its total x force differs by exactly the pair's Hertz force
// −(4/3) E* √(R* δ) δ, R* = r/2 (no relative velocity: no damping, no
// tangential force), to 1e-9 of it (rounding of the two evaluations).
TEST(DemInvariants, WallForceLeavesOutThePairForce) {
  const Scene scene = test_scene({"domain.periodic=[true, true, false]", "physics.gravity=true", "time.dt=2.5e-6"},
                                 test::z_walls);
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  const double r = 0.002, m = particle_mass(scene.material), delta = 1e-5;
  const double floor_overlap = std::pow(m * 9.81 / (4.0 / 3.0 * cp.e_star * std::sqrt(r)), 2.0 / 3.0);
  auto system = [&](bool partner) {
    ParticleStore p;
    p.add(0.05, 0.05, r - floor_overlap, r, 922.0);  // A, id 0
    if (partner) p.add(0.05 + 2 * r - delta, 0.05, r - floor_overlap, r, 922.0);
    for (std::size_t i = 0; i < p.size(); ++i) p.vx[i] = 0.5;
    return DemSystem(scene, std::move(p));
  };
  const DemSystem alone = system(false), pair = system(true);
  const std::size_t a_alone = static_cast<std::size_t>(alone.particles().index_of_id[0]);
  const std::size_t a_pair = static_cast<std::size_t>(pair.particles().index_of_id[0]);
  ASSERT_NE(alone.wall_force_x()[a_alone], 0.0);  // A slides on the floor: friction along −x
  EXPECT_EQ(pair.wall_force_x()[a_pair], alone.wall_force_x()[a_alone]);
  const double hertz = 4.0 / 3.0 * cp.e_star * std::sqrt(0.5 * r * delta) * delta;
  const double pair_x = pair.particles().fx[a_pair] - pair.wall_force_x()[a_pair];
  EXPECT_NEAR(pair_x, -hertz, 1e-9 * hertz);
  EXPECT_EQ(alone.particles().fx[a_alone], alone.wall_force_x()[a_alone]);
}

}  // namespace
}  // namespace slugflow
