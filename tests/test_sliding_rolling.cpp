// A sphere launched without spin along the floor: it slides with deceleration
// µs g while friction spins it up, starts to roll at t* and v*, then rolling
// friction slows it (issue 2 item 10). Rigid-body theory, with I = (2/5) m r²:
//   sliding:  v' = −µs g,   ω' = (µs m g r − µr d m g) / I = (5 g / 2r)(µs − 2µr)
//   rolling starts when v = r ω:  t* = v0 / (g (7/2 µs − 5 µr)),  v* = v0 − µs g t*
//   (µr = 0: t* = 2 v0 / (7 µs g), v* = 5/7 v0)
//   rolling:  m v' = F, I ω' = −r F − µr d m g, v = r ω  ⇒  v' = −(10/7) µr g
// The engine's lever arm is r − δn with δn ≈ 1 µm under the weight (5e-4 r),
// so the tolerances below (0.5 % in t*, 0.2 % of v0 in v*, 1 % in the rolling
// deceleration; measured 0.06 %, 0.02 %, 0.02 %) cover it with margin.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "engine/contact_model.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

struct Launch {
  double t_roll = -1;  // first time the contact point's slip falls below 1e-4 v0
  double v_roll = 0;
  double decel_rolling = 0;  // fitted over the 0.2 s after t_roll + 0.02 s
};

Launch launch(double mu_r, double v0) {
  const Scene scene = test::test_scene(
      {"domain.periodic=[true, true, false]", "physics.gravity=true", "time.dt=2.5e-6",
       "material.rolling_friction=" + std::to_string(mu_r), "physics.rolling_friction=" + std::string(mu_r > 0 ? "true" : "false")},
      test::z_walls);
  const double r = 0.002, m = particle_mass(scene.material);
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  // start at the static overlap under the weight, so the sphere does not bounce
  const double overlap = std::pow(m * 9.81 / (4.0 / 3.0 * cp.e_star * std::sqrt(r)), 2.0 / 3.0);
  ParticleStore p;
  p.add(0.01, 0.05, r - overlap, r, scene.material.density);
  p.vx[0] = v0;
  DemSystem dem(scene, std::move(p));
  const ParticleStore& q = dem.particles();
  Launch out;
  double t_fit0 = -1, v_fit0 = 0;
  for (std::int64_t s = 0; s < 400'000; ++s) {
    dem.step();
    const double slip = q.vx[0] - (r - overlap) * q.wy[0];  // x-velocity of the contact point
    if (out.t_roll < 0 && std::abs(slip) < 1e-4 * v0) {
      out.t_roll = dem.time();
      out.v_roll = q.vx[0];
    }
    if (out.t_roll > 0 && t_fit0 < 0 && dem.time() > out.t_roll + 0.02) {
      t_fit0 = dem.time();
      v_fit0 = q.vx[0];
    }
    if (t_fit0 > 0 && dem.time() > t_fit0 + 0.2) {
      out.decel_rolling = (v_fit0 - q.vx[0]) / (dem.time() - t_fit0);
      break;
    }
  }
  return out;
}

TEST(SlidingRolling, StartsToRollAtFiveSeventhsWithoutRollingFriction) {
  const double v0 = 0.5, mu_s = 0.3, g = 9.81;
  const Launch l = launch(0.0, v0);
  ASSERT_GT(l.t_roll, 0);
  std::printf("  t_roll = %.6f s (theory %.6f), v_roll = %.6f m/s (theory %.6f)\n", l.t_roll,
              2 * v0 / (7 * mu_s * g), l.v_roll, 5.0 / 7.0 * v0);
  EXPECT_NEAR(l.t_roll, 2 * v0 / (7 * mu_s * g), 0.005 * 2 * v0 / (7 * mu_s * g));
  EXPECT_NEAR(l.v_roll, 5.0 / 7.0 * v0, 0.002 * v0);
  EXPECT_NEAR(l.decel_rolling, 0.0, 1e-3) << "without rolling friction a rolling sphere keeps its speed";
}

TEST(SlidingRolling, RollingFrictionShiftsTheTransitionAndSlowsTheRoll) {
  const double v0 = 0.5, mu_s = 0.3, mu_r = 0.01, g = 9.81;
  const Launch l = launch(mu_r, v0);
  ASSERT_GT(l.t_roll, 0);
  const double t_star = v0 / (g * (3.5 * mu_s - 5 * mu_r));
  EXPECT_NEAR(l.t_roll, t_star, 0.005 * t_star);
  EXPECT_NEAR(l.v_roll, v0 - mu_s * g * t_star, 0.002 * v0);
  const double a = 10.0 / 7.0 * mu_r * g;
  std::printf("  t_roll = %.6f s (theory %.6f), v_roll = %.6f (theory %.6f), rolling deceleration %.5f m/s^2 (theory %.5f)\n",
              l.t_roll, t_star, l.v_roll, v0 - mu_s * g * t_star, l.decel_rolling, a);
  EXPECT_NEAR(l.decel_rolling, a, 0.01 * a);
}

}  // namespace
}  // namespace slugflow
