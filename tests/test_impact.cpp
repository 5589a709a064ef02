// Normal impacts against Hertz theory and the restitution coefficient of the
// paper's damping law (SPEC §2), measured with the full engine (neighbour list,
// kernels, velocity Verlet) and compared with an independent adaptive
// Dormand–Prince integration of the two-body ODE written here.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "engine/contact_model.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

using test::test_scene;

struct ImpactResult {
  double contact_time;
  double max_overlap;
  double restitution;
};

// Two equal spheres approaching head-on along x at relative speed v, or one
// sphere falling onto the wall z = 0.
ImpactResult measure_impact(const Scene& scene, double speed, bool wall) {
  ParticleStore p;
  const double r = 0.5 * scene.material.diameter, gap = 1e-9;
  if (wall) {
    p.add(0.05, 0.05, r + gap, r, scene.material.density);
    p.vz[0] = -speed;
  } else {
    p.add(0.05 - r - gap, 0.05, 0.05, r, scene.material.density);
    p.add(0.05 + r + gap, 0.05, 0.05, r, scene.material.density);
    p.vx[0] = 0.5 * speed;
    p.vx[1] = -0.5 * speed;
  }
  DemSystem dem(scene, std::move(p));
  auto overlap = [&] {
    const ParticleStore& q = dem.particles();
    if (wall) return r - q.z[0];
    const std::size_t a = q.index_of_id[0], b = q.index_of_id[1];
    return 2 * r - std::abs(q.x[b] - q.x[a]);
  };
  auto rel_speed = [&] {
    const ParticleStore& q = dem.particles();
    if (wall) return q.vz[0];
    return q.vx[q.index_of_id[1]] - q.vx[q.index_of_id[0]];  // > 0: separating
  };
  std::int64_t in_contact = 0;
  double max_ov = 0;
  bool touched = false;
  for (std::int64_t s = 0; s < 20'000'000; ++s) {
    dem.step();
    const double ov = overlap();
    if (ov > 0) {
      touched = true;
      ++in_contact;
      max_ov = std::max(max_ov, ov);
    } else if (touched) {
      break;
    }
  }
  return {static_cast<double>(in_contact) * scene.dt, max_ov, rel_speed() / speed};
}

// Independent reference: m δ'' = −(4/3) E* √R δ^{3/2} − γ √(6 m E* √(R δ)) δ',
// δ(0) = 0, δ'(0) = v, integrated by adaptive Dormand–Prince 5(4) to the
// return δ = 0 (located by halving the last step). Returns −δ'/v there.
// The ODE is autonomous, so the Butcher nodes c_i are not needed.
double reference_restitution(double e_star, double r_eff, double m_eff, double gamma, double v) {
  const double k = 4.0 / 3.0 * e_star * std::sqrt(r_eff);
  auto f = [&](double d, double dv, double& a) {
    const double dp = std::max(d, 0.0);
    a = (-k * dp * std::sqrt(dp) - gamma * std::sqrt(6.0 * m_eff * e_star * std::sqrt(r_eff * dp)) * dv) / m_eff;
  };
  static constexpr double a[7][6] = {{},
                                     {1.0 / 5},
                                     {3.0 / 40, 9.0 / 40},
                                     {44.0 / 45, -56.0 / 15, 32.0 / 9},
                                     {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
                                     {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
                                     {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
  static constexpr double b5[7] = {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84, 0};
  static constexpr double b4[7] = {5179.0 / 57600, 0, 7571.0 / 16695, 393.0 / 640, -92097.0 / 339200, 187.0 / 2100, 1.0 / 40};
  const HertzImpact hz = hertz_impact(e_star, r_eff, m_eff, v);
  const double x_scale = hz.max_overlap, v_scale = v;
  auto step = [&](double d, double dv, double h, double& d5, double& v5, double& err) {
    double kd[7], kv[7];
    for (int s = 0; s < 7; ++s) {
      double dd = d, vv = dv;
      for (int j = 0; j < s; ++j) {
        dd += h * a[s][j] * kd[j];
        vv += h * a[s][j] * kv[j];
      }
      kd[s] = vv;
      f(dd, vv, kv[s]);
    }
    d5 = d;
    v5 = dv;
    double d4 = d, v4 = dv;
    for (int s = 0; s < 7; ++s) {
      d5 += h * b5[s] * kd[s];
      v5 += h * b5[s] * kv[s];
      d4 += h * b4[s] * kd[s];
      v4 += h * b4[s] * kv[s];
    }
    err = std::max(std::abs(d5 - d4) / x_scale, std::abs(v5 - v4) / v_scale);
  };
  double d = 0, dv = v, h = hz.contact_time * 1e-6;
  const double tol = 1e-12;
  for (int it = 0; it < 10'000'000; ++it) {
    double d5, v5, err;
    step(d, dv, h, d5, v5, err);
    if (err > tol) {
      h *= std::max(0.1, 0.9 * std::pow(tol / err, 0.2));
      continue;
    }
    if (d5 < 0 && dv < 0) {  // crossed δ = 0: shrink the step onto the crossing
      double lo = 0, hi = h;
      for (int b = 0; b < 200; ++b) {
        const double mid = 0.5 * (lo + hi);
        step(d, dv, mid, d5, v5, err);
        (d5 < 0 ? hi : lo) = mid;
        if (hi - lo < 1e-15 * hz.contact_time) break;
      }
      step(d, dv, hi, d5, v5, err);
      return -v5 / v;
    }
    d = d5;
    dv = v5;
    h *= std::min(5.0, 0.9 * std::pow(tol / std::max(err, 1e-30), 0.2));
  }
  ADD_FAILURE() << "reference integration did not finish";
  return 0;
}

constexpr double speeds[] = {0.1, 0.5, 1.0, 2.0, 5.0};

// Contact time and largest overlap of an undamped impact within 1 % of Hertz
// theory (issue 2 item 10; Johnson, Contact Mechanics, §11.4).
TEST(Impact, UndampedSphereSphereMatchesHertz) {
  const Scene scene = test_scene({"material.damping=0.0"});
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  const double r = 0.002, m = particle_mass(scene.material);
  for (double v : speeds) {
    const ImpactResult res = measure_impact(scene, v, false);
    const HertzImpact hz = hertz_impact(cp.e_star, 0.5 * r, 0.5 * m, v);
    std::printf("  %.1f m/s: contact time %+.2e, max overlap %+.2e relative to Hertz\n", v,
                res.contact_time / hz.contact_time - 1, res.max_overlap / hz.max_overlap - 1);
    EXPECT_NEAR(res.contact_time, hz.contact_time, 0.01 * hz.contact_time) << v << " m/s";
    EXPECT_NEAR(res.max_overlap, hz.max_overlap, 0.01 * hz.max_overlap) << v << " m/s";
    EXPECT_NEAR(res.restitution, 1.0, 1e-3) << "undamped impact must be elastic, " << v << " m/s";
  }
}

TEST(Impact, UndampedSphereWallMatchesHertz) {
  const Scene scene = test_scene({"material.damping=0.0", "domain.periodic=[true, true, false]"}, test::z_walls);
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  const double r = 0.002, m = particle_mass(scene.material);
  for (double v : speeds) {
    const ImpactResult res = measure_impact(scene, v, true);
    const HertzImpact hz = hertz_impact(cp.e_star, r, m, v);  // wall: R* = R, m* = m
    EXPECT_NEAR(res.contact_time, hz.contact_time, 0.01 * hz.contact_time) << v << " m/s";
    EXPECT_NEAR(res.max_overlap, hz.max_overlap, 0.01 * hz.max_overlap) << v << " m/s";
  }
}

// γ = 0.1: the engine's restitution against the independent ODE solution at every
// speed (0.1 %; measured agreement 1e-5 at Δt/t_c = 5e-4), independent of speed, and equal to the mapping
// restitution_from_damping that `slugflow check` prints (1e-4). The paper says
// γ = 0.1 "corresponds to" e = 0.8; this records what the law actually gives.
TEST(Impact, RestitutionOfPaperDampingIsSpeedIndependentAndMatchesReference) {
  const Scene scene = test_scene();
  const ContactParams cp = derive_contact_params(scene.material, scene.dt);
  const double r = 0.002, m = particle_mass(scene.material);
  const double mapped = restitution_from_damping(0.1);
  double lo = 1, hi = 0;
  for (double v : speeds) {
    const double e_dem = measure_impact(scene, v, false).restitution;
    const double e_ref = reference_restitution(cp.e_star, 0.5 * r, 0.5 * m, 0.1, v);
    EXPECT_NEAR(e_dem, e_ref, 1e-3 * e_ref) << v << " m/s";
    EXPECT_NEAR(e_ref, mapped, 1e-4) << v << " m/s";
    lo = std::min(lo, e_dem);
    hi = std::max(hi, e_dem);
    std::printf("  v = %.1f m/s: e(engine) = %.5f, e(reference ODE) = %.5f\n", v, e_dem, e_ref);
  }
  EXPECT_LT(hi - lo, 1e-3) << "restitution must not depend on impact speed";
  std::printf("  gamma = 0.1 gives e = %.4f (paper states 0.8)\n", mapped);
  RecordProperty("restitution_gamma_0_1", std::to_string(mapped));
  // the wall sees the same law with m* = m, R* = R: same dimensionless ODE
  const Scene ws = test_scene({"domain.periodic=[true, true, false]"}, test::z_walls);
  EXPECT_NEAR(measure_impact(ws, 1.0, true).restitution, mapped, 1e-3);
}

// The same impacts with the pair kernel's laws in single precision
// (kernels.pair_precision = "float", AVX-512 builds): the restitution against
// the same reference ODE (0.1 %, as for double) and against the double
// kernel's (1e-6: float rounds the force to ~1e-7 of itself at each of the
// ~2000 steps of a contact, errors that the impact averages; measured ≤ 3.6e-8
// absolute, ~4e-8 relative), the undamped contact time and largest overlap
// within 1 % of Hertz. Measured: printed.
TEST(Impact, FloatLawsRestitutionAndHertzMatch) {
  if (!test::float_pair_laws_run()) GTEST_SKIP() << "no float pair laws here";
  const Scene damped = test_scene({"kernels.pair_precision=\"float\""});
  const Scene damped_double = test_scene();
  const Scene elastic = test_scene({"material.damping=0.0", "kernels.pair_precision=\"float\""});
  const ContactParams cp = derive_contact_params(damped.material, damped.dt);
  const double r = 0.002, m = particle_mass(damped.material);
  for (double v : speeds) {
    const double e_float = measure_impact(damped, v, false).restitution;
    const double e_double = measure_impact(damped_double, v, false).restitution;
    const double e_ref = reference_restitution(cp.e_star, 0.5 * r, 0.5 * m, 0.1, v);
    EXPECT_NEAR(e_float, e_ref, 1e-3 * e_ref) << v << " m/s";
    EXPECT_NEAR(e_float, e_double, 1e-6 * e_double) << v << " m/s";
    const ImpactResult res = measure_impact(elastic, v, false);
    const HertzImpact hz = hertz_impact(cp.e_star, 0.5 * r, 0.5 * m, v);
    EXPECT_NEAR(res.contact_time, hz.contact_time, 0.01 * hz.contact_time) << v << " m/s";
    EXPECT_NEAR(res.max_overlap, hz.max_overlap, 0.01 * hz.max_overlap) << v << " m/s";
    EXPECT_NEAR(res.restitution, 1.0, 1e-3) << v << " m/s";
    std::printf("  v = %.1f m/s: e(float) - e(double) = %+.2e, e(float) / e(ODE) - 1 = %+.2e, undamped e - 1 = %+.2e\n",
                v, e_float - e_double, e_float / e_ref - 1, res.restitution - 1);
  }
}

// A scene may give the restitution instead of γ; the engine derives γ and the
// engine's impact then has that restitution (round trip, 0.3 %).
TEST(Impact, RestitutionRoundTrip) {
  for (double e : {0.5, 0.8, 0.95}) {
    const double gamma = damping_from_restitution(e);
    EXPECT_NEAR(restitution_from_damping(gamma), e, 1e-7);
    const Scene scene = test_scene({"material.restitution=" + std::to_string(e)});
    EXPECT_NEAR(scene.material.damping, gamma, 1e-12);
    EXPECT_NEAR(measure_impact(scene, 1.0, false).restitution, e, 3e-3 * e) << e;
  }
}

}  // namespace
}  // namespace slugflow
