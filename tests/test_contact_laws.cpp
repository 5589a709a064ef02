// The contact laws of kernels/contact_laws.hpp checked one by one against
// their definitions (SPEC §2, Kuang et al. 2008 Table 1) and against
// thermodynamics: elastic parts derive from a potential, dissipative parts
// never add energy, Newton's third law holds for the mirrored evaluation.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engine/contact_model.hpp"
#include "kernels/contact_laws.hpp"

namespace slugflow {
namespace {

Material paper_material() { return Material{}; }  // SPEC §1 values are the defaults

ContactParams paper_params(double dt = 2.5e-6) { return derive_contact_params(paper_material(), dt); }

TEST(ContactLaws, DerivedParametersMatchSpec) {
  const ContactParams p = paper_params();
  // E* = E / (2 (1 − ν²)) with E = 1e7, ν = 0.33 (SPEC §2)
  EXPECT_NEAR(p.e_star, 1e7 / (2.0 * (1.0 - 0.33 * 0.33)), 1e-6);
  // δt,max / δn = µs (2 − ν) / (2 (1 − ν))
  EXPECT_NEAR(p.slip_ratio, 0.3 * 1.67 / 1.34, 1e-12);
  // SPEC §1 derived numbers, as printed there to 3 figures
  EXPECT_NEAR(particle_mass(paper_material()), 3.09e-5, 0.005 * 3.09e-5);
  EXPECT_NEAR(rayleigh_time_step(paper_material()), 1.06e-4, 0.01 * 1.06e-4);
}

// |f_cn| = dU/dδ with U = (8/15) E* √R δ^{5/2}: central difference, relative 1e-7.
TEST(ContactLaws, HertzForceIsTheDerivativeOfItsPotential) {
  const double e_star = 5.6e6, r = 1e-3;
  auto energy = [&](double d) { return 8.0 / 15.0 * e_star * std::sqrt(r) * std::pow(d, 2.5); };
  for (double d : {1e-7, 1e-6, 1e-5, 1e-4}) {
    const double h = 1e-4 * d;
    const double numeric = (energy(d + h) - energy(d - h)) / (2 * h);
    EXPECT_NEAR(hertz_normal_force(e_star, std::sqrt(r * d), d), numeric, 1e-7 * numeric) << "delta " << d;
  }
}

struct RandomContact {
  ContactGeometry g;
  ContactKinematics k;
};

RandomContact random_contact(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec3d n{u(rng), u(rng), u(rng)};
  n = (1.0 / std::sqrt(norm2(n))) * n;
  const double r = 2e-3, m = 3.09e-5, inertia = 0.4 * m * r * r;
  const double overlap = 1e-5 * (1.5 + u(rng));
  RandomContact c;
  c.g = {n, overlap, 0.5 * r, 0.5 * m, r - 0.5 * overlap, r - 0.5 * overlap, 2 * r, 2.0 / inertia};
  c.k = {{u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}, {200 * u(rng), 200 * u(rng), 200 * u(rng)},
         {200 * u(rng), 200 * u(rng), 200 * u(rng)}};
  return c;
}

// The view from j: normal reversed, roles swapped.
RandomContact mirrored(const RandomContact& c) {
  RandomContact m = c;
  m.g.n = -c.g.n;
  std::swap(m.g.arm_i, m.g.arm_j);
  m.k = {c.k.v_j, c.k.v_i, c.k.w_j, c.k.w_i};
  return m;
}

// The mirrored evaluation (j's own list entry) gives exactly −F (Newton III),
// and the pair's total power, less the rate of elastic normal energy, is never
// positive: damping, the tangential spring's loading and sliding all take
// energy out (SPEC §2: "every dissipative term must remove energy").
template <class Tangential, class Rolling>
void check_pair_thermodynamics() {
  std::mt19937_64 rng(7);
  const ContactParams p = paper_params();
  for (int trial = 0; trial < 2000; ++trial) {
    const RandomContact c = random_contact(rng);
    const RandomContact m = mirrored(c);
    Vec3d hi{0, 0, 0}, hj{0, 0, 0};
    const ContactResult ri = contact_on_i<Tangential, Rolling>(p, c.g, c.k, hi);
    const ContactResult rj = contact_on_i<Tangential, Rolling>(p, m.g, m.k, hj);
    const double scale = std::sqrt(norm2(ri.force_on_i));
    EXPECT_NEAR(ri.force_on_i.x, -rj.force_on_i.x, 1e-14 * scale);
    EXPECT_NEAR(ri.force_on_i.y, -rj.force_on_i.y, 1e-14 * scale);
    EXPECT_NEAR(ri.force_on_i.z, -rj.force_on_i.z, 1e-14 * scale);
    EXPECT_NEAR(hi.x, -hj.x, 1e-20);

    const double power = dot(ri.force_on_i, c.k.v_i) + dot(rj.force_on_i, c.k.v_j) + dot(ri.torque_on_i, c.k.w_i) +
                         dot(rj.torque_on_i, c.k.w_j);
    const double sqrt_rd = std::sqrt(c.g.r_eff * c.g.overlap);
    const double f_cn = hertz_normal_force(p.e_star, sqrt_rd, c.g.overlap);
    const double v_n = dot(c.k.v_j - c.k.v_i, c.g.n);
    const double elastic_power = f_cn * v_n;  // = −dU/dt, U the Hertz energy
    EXPECT_LE(power - elastic_power, 1e-12 * std::abs(elastic_power) + 1e-15) << "trial " << trial;
  }
}

TEST(ContactLaws, MindlinWithRollingObeysNewtonThreeAndDissipates) {
  check_pair_thermodynamics<MindlinTangential, ConstantTorqueRolling>();
}
TEST(ContactLaws, NoHistoryWithoutRollingObeysNewtonThreeAndDissipates) {
  check_pair_thermodynamics<NoHistoryTangential, NoRolling>();
}

// Below δt,max: f_ct = µs f_cn (1 − (1 − δt/δt,max)^{3/2}) along δt; at and
// beyond it the force is µs f_cn and δt is held at δt,max (SPEC §2).
TEST(ContactLaws, MindlinElasticForceAndSlidingLimit) {
  ContactParams p = paper_params();
  p.gamma_t = 0.0;  // isolate the elastic part
  const double overlap = 1e-5, r_eff = 1e-3;
  const double f_cn = hertz_normal_force(p.e_star, std::sqrt(r_eff * overlap), overlap);
  const double dt_max = p.slip_ratio * overlap;
  const Vec3d n{0, 0, 1}, no_motion{0, 0, 0};
  for (double xi : {0.01, 0.3, 0.7, 0.999}) {
    Vec3d h{xi * dt_max, 0, 0};
    const Vec3d f = MindlinTangential::force(p, f_cn, 1e-5, overlap, n, no_motion, h);
    EXPECT_NEAR(f.x, p.mu_s * f_cn * (1 - std::pow(1 - xi, 1.5)), 1e-12 * f_cn) << xi;
    EXPECT_EQ(h.x, xi * dt_max);
  }
  Vec3d h{0, 3.0 * dt_max, 0};
  const Vec3d f = MindlinTangential::force(p, f_cn, 1e-5, overlap, n, no_motion, h);
  EXPECT_NEAR(f.y, p.mu_s * f_cn, 1e-12 * f_cn);
  EXPECT_NEAR(h.y, dt_max, 1e-18);
  // The history is rotated into the tangent plane keeping its length.
  Vec3d tilted{0.6 * 0.5 * dt_max, 0, 0.8 * 0.5 * dt_max};
  MindlinTangential::force(p, f_cn, 1e-5, overlap, n, no_motion, tilted);
  EXPECT_NEAR(tilted.x, 0.5 * dt_max, 1e-18);
  EXPECT_EQ(tilted.z, 0.0);
}

// A history along n̂ has no tangential part: its projection onto the tangent
// plane is rounding (~1e-16 of it, in a direction set by the rounding), which
// the rotation must not stretch back to full length. Over 2000 random normals,
// with and without sliding: the history comes out below 1e-10 of its length
// (measured: at most 5.4e-16) and the tangential force below 1e-10 of the
// Coulomb limit (measured: 2.7e-15). Before the rescale's threshold, every
// one whose projection did not round to exactly 0 (here all 2000, counted
// with the same flags) came out at full length, at the Coulomb limit.
TEST(ContactLaws, MindlinHistoryAlongTheNormalIsNotStretchedFromRounding) {
  ContactParams p = paper_params();
  p.gamma_t = 0.0;  // no motion anyway: isolate the history's spring
  const double overlap = 1e-5, r_eff = 1e-3;
  const double f_cn = hertz_normal_force(p.e_star, std::sqrt(r_eff * overlap), overlap);
  const double dt_max = p.slip_ratio * overlap;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int rounded_to_zero = 0;
  double worst_h = 0, worst_f = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    Vec3d n{u(rng), u(rng), u(rng)};
    n = (1.0 / std::sqrt(norm2(n))) * n;
    const double length = (trial % 2 ? 0.5 : 3.0) * dt_max;  // sticking, sliding
    Vec3d h = length * n;
    Vec3d projected = h;
    projected -= dot(projected, n) * n;
    rounded_to_zero += norm2(projected) == 0.0;
    const Vec3d f = MindlinTangential::force(p, f_cn, 1e-5, overlap, n, {0, 0, 0}, h);
    worst_h = std::max(worst_h, std::sqrt(norm2(h)) / length);
    worst_f = std::max(worst_f, std::sqrt(norm2(f)) / (p.mu_s * f_cn));
  }
  EXPECT_LT(rounded_to_zero, 1900);  // the case arises: most projections are rounding, not 0
  EXPECT_LT(worst_h, 1e-10);
  EXPECT_LT(worst_f, 1e-10);
}

// A contact ends (δn → 0) without NaN even though δt,max → 0.
TEST(ContactLaws, VanishingOverlapStaysFinite) {
  const ContactParams p = paper_params();
  for (double overlap : {1e-300, 1e-20, 0.0}) {
    Vec3d h{1e-9, 0, 0};
    const Vec3d f = MindlinTangential::force(p, 0.0, 1e-5, overlap, {0, 0, 1}, {1, 0, 0}, h);
    EXPECT_TRUE(std::isfinite(f.x) && std::isfinite(h.x)) << overlap;
    Vec3d h2{0, 0, 0};
    const Vec3d g = NoHistoryTangential::force(p, 0.0, 1e-5, overlap, {0, 0, 1}, {1, 0, 0}, h2);
    EXPECT_TRUE(std::isfinite(g.x)) << overlap;
  }
}

// The rolling torque is µr d |f_n| against ω_ij, but never more than what
// stops the relative spin in one step: |M| Δt (1/I_i + 1/I_j) ≤ |ω_ij|.
TEST(ContactLaws, RollingTorqueNeverReversesSpinInOneStep) {
  const ContactParams p = paper_params();
  ContactGeometry g{{0, 0, -1}, 1e-6, 2e-3, 3.09e-5, 2e-3, 0.0, 4e-3, 1.0 / (0.4 * 3.09e-5 * 4e-6)};
  const double f_n = 3.03e-4;  // m g
  const double law = p.mu_r * g.diameter_i * f_n;
  // fast spin: the law applies
  Vec3d w{0, 50.0, 0};
  Vec3d m = ConstantTorqueRolling::torques(p, f_n, g, w).on_i;
  EXPECT_NEAR(m.y, -law, 1e-15 * law);
  // slow spin: capped so that ω reaches exactly zero, not −ω
  for (double spin : {1e-3, 1e-6, 1e-9}) {
    w = {0, spin, 0};
    m = ConstantTorqueRolling::torques(p, f_n, g, w).on_i;
    const double w_after = spin + m.y * p.dt * g.inv_inertia_sum;
    EXPECT_GE(w_after, -1e-12 * spin) << spin;
    EXPECT_LE(std::abs(m.y), law * (1 + 1e-12));
  }
  EXPECT_EQ(ConstantTorqueRolling::torques(p, f_n, g, {0, 0, 0}).on_i.y, 0.0);
}

}  // namespace
}  // namespace slugflow
