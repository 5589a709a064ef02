// The SIMD wall kernel (kernels/walls_simd.hpp), integrator (kernels/
// integrate_simd.hpp) and neighbour-build distance test (kernels/
// neighbor_simd.hpp) against their scalar references, lane by lane (STYLE §9),
// for each instruction set built and available on this CPU, on random data and
// on every masked tail length 1..W−1 (ranges starting off and on a batch
// boundary); then the whole DEM step with kernels.simd on and off.
//
// Tolerances and why:
//   integrator: bitwise. Same expressions in the same order; GCC contracts them
//     into the same FMAs for double and for a batch.
//   neighbour test: identical lists (same pairs, same order). Both round |d|²
//     with explicit FMAs (norm2) and compare with the same cut².
//   wall kernel: contact counts, max overlap and zeroed histories exact; f, τ
//     within 1e-13 of the particle's largest single wall force (τ: times its
//     radius), history within 1e-13 of δt,max: the laws may contract a·b + c
//     differently for double and for a batch (~1e-16 relative).
//   DEM steps: the pair kernel already differs by rounding; see the test.
// Particles outside the range must not be touched at all (masked stores): they
// carry canary values, compared bitwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <vector>

#include "engine/contact_model.hpp"
#include "engine/neighbor.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/integrate.hpp"
#include "kernels/integrate_simd.hpp"
#include "kernels/neighbor_simd.hpp"
#include "kernels/walls_simd.hpp"
#include "simd_test_archs.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

template <class Arch>
class KernelsSimd : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::cpu_runs<Arch>()) GTEST_SKIP() << Arch::name() << " is not available on this CPU";
  }
};

using Archs = test::BuiltArchs;
TYPED_TEST_SUITE(KernelsSimd, Archs);

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// The [begin, end) ranges a kernel is called on: a batch boundary and off it,
// every tail length 1..W−1, several full batches, and a single particle.
std::vector<std::pair<std::size_t, std::size_t>> ranges(std::size_t W, std::size_t n) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  for (std::size_t start : {std::size_t{0}, W, std::size_t{3}, 2 * W + 1})
    for (std::size_t len = 1; len <= 3 * W + 1; ++len)
      if (start + len <= n) out.push_back({start, start + len});
  out.push_back({0, n});
  out.push_back({5, n - 2});
  return out;
}

// ---- particle fields -------------------------------------------------------------
struct Fields {
  std::size_t n = 0;
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, radius, mass, inv_mass, inv_inertia;
  std::vector<double> fluid_x, fluid_y, fluid_z, x_build, y_build, z_build;
  std::vector<std::vector<double>> wall_history;  // [3 w + c]
  std::vector<std::int32_t> contacts;
  std::vector<double> max_overlap, force_x;

  std::vector<std::vector<double>*> doubles() {
    std::vector<std::vector<double>*> v{&x,  &y,  &z,  &vx,     &vy,       &vz,          &wx,      &wy,      &wz,
                                        &fx, &fy, &fz, &tx,     &ty,       &tz,          &radius,  &mass,    &inv_mass,
                                        &inv_inertia, &fluid_x, &fluid_y, &fluid_z, &x_build, &y_build, &z_build,
                                        &max_overlap, &force_x};
    for (auto& h : wall_history) v.push_back(&h);
    return v;
  }
  ParticleView view() {
    return {n,         x.data(),  y.data(),  z.data(),  vx.data(),     vy.data(),   vz.data(),
            wx.data(), wy.data(), wz.data(), fx.data(), fy.data(),     fz.data(),   tx.data(),
            ty.data(), tz.data(), radius.data(), mass.data(), inv_mass.data(), inv_inertia.data()};
  }
  std::vector<double*> history_ptrs() {
    std::vector<double*> p;
    for (auto& h : wall_history) p.push_back(h.data());
    return p;
  }
  ContactDiagnosticsView diag() { return {contacts.data(), max_overlap.data(), force_x.data()}; }
};

// A near list's reference positions for a drift test: the build's, moved by
// 0.1–0.5 mm; owned here, so that the reference outlives the call.
struct NearReference {
  std::vector<double> x, y, z;
  explicit NearReference(const Fields& f) : x(f.x_build), y(f.y_build), z(f.z_build) {
    for (std::size_t i = 0; i < f.n; ++i) {
      x[i] += 1e-4 * static_cast<double>(1 + i % 5);
      z[i] -= 2e-4 * static_cast<double>(i % 3);
    }
  }
  DriftReference of(Fields& f) const {
    return {f.x_build.data(), f.y_build.data(), f.z_build.data(), x.data(), y.data(), z.data()};
  }
};

// Paper particles (radius ± 10 %) in the unit-ish box [0, 0.02]³, random motion;
// every 5th at rest, two held fixed (1/m = 1/I = 0).
Fields random_fields(std::size_t n, std::size_t walls, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  Fields f;
  f.n = n;
  f.wall_history.resize(3 * walls);
  for (auto* v : f.doubles()) {
    v->resize(n);
    for (double& e : *v) e = u(rng);
  }
  f.contacts.assign(n, -7);
  for (std::size_t i = 0; i < n; ++i) {
    f.radius[i] = 2e-3 * (1.0 + 0.1 * u(rng));
    f.mass[i] = 922.0 * 4.0 / 3.0 * M_PI * std::pow(f.radius[i], 3);
    f.inv_mass[i] = 1.0 / f.mass[i];
    f.inv_inertia[i] = 1.0 / (0.4 * f.mass[i] * f.radius[i] * f.radius[i]);
    f.x[i] = 0.02 * u01(rng), f.y[i] = 0.02 * u01(rng), f.z[i] = 0.02 * u01(rng);
    f.x_build[i] = f.x[i] + 1e-4 * u(rng), f.y_build[i] = f.y[i] + 1e-4 * u(rng), f.z_build[i] = f.z[i];
    f.wx[i] *= 200.0, f.wy[i] *= 200.0, f.wz[i] *= 200.0;
    f.fx[i] *= 1e-3, f.fy[i] *= 1e-3, f.fz[i] *= 1e-3, f.tx[i] *= 1e-6, f.ty[i] *= 1e-6, f.tz[i] *= 1e-6;
    f.fluid_x[i] *= 1e-4, f.fluid_y[i] *= 1e-4, f.fluid_z[i] *= 1e-4;
    if (i % 5 == 0) f.vx[i] = f.vy[i] = f.vz[i] = f.wx[i] = f.wy[i] = f.wz[i] = 0.0;
  }
  for (std::size_t i : {std::size_t{7}, std::size_t{12}}) {
    if (i >= n) continue;
    f.inv_mass[i] = f.inv_inertia[i] = 0.0;
    f.vx[i] = f.vy[i] = f.vz[i] = f.wx[i] = f.wy[i] = f.wz[i] = 0.0;
  }
  return f;
}

// ---- integrator --------------------------------------------------------------------
template <class Arch, class G, class F>
void check_integrator(std::uint64_t seed) {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  std::mt19937_64 rng(seed);
  const Fields in = random_fields(4 * W + 5, 0, rng);
  const G g{};
  for (auto [b, e] : ranges(W, in.n)) {
    SCOPED_TRACE(::testing::Message() << "range [" << b << ", " << e << ")");
    Fields ref = in, simd = in;
    F fr{}, fs{};
    if constexpr (std::is_same_v<F, FluidForce>) {
      fr = {ref.fluid_x.data(), ref.fluid_y.data(), ref.fluid_z.data()};
      fs = {simd.fluid_x.data(), simd.fluid_y.data(), simd.fluid_z.data()};
    }
    half_kick(ref.view(), 1.25e-6, g, b, e, fr);
    half_kick_simd<Arch>(simd.view(), 1.25e-6, g, b, e, fs);
    // The drift under each measure, from the build and from the near list's
    // build (the build's positions moved by 0.1–0.5 mm), bitwise against the
    // reference; then once more without the near reference, which must leave
    // since_near empty and since_build alike. Each measure against its
    // definition: the displacements' least and greatest components with 0
    // (the box; max_norm2 left 0), or the largest |Δ|² (the box left 0).
    const NearReference near(in);
    DisplacementBox expect;
    for (std::size_t i = b; i < e; ++i) {
      const double d[3] = {ref.x[i] + 2.5e-6 * ref.vx[i] - ref.x_build[i],
                           ref.y[i] + 2.5e-6 * ref.vy[i] - ref.y_build[i],
                           ref.z[i] + 2.5e-6 * ref.vz[i] - ref.z_build[i]};
      for (int k = 0; k < 3; ++k)
        expect.lo[k] = std::min(expect.lo[k], d[k]), expect.hi[k] = std::max(expect.hi[k], d[k]);
      expect.max_norm2 = std::max(expect.max_norm2, d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    }
    {
      Fields ref2 = ref, simd2 = simd;  // (the displacement test's drift, from the same kicked state)
      const Displacements l_ref = drift<RebuildTest::displacement>(ref2.view(), near.of(ref2), 2.5e-6, b, e);
      const Displacements l_simd = drift_simd<Arch, RebuildTest::displacement>(simd2.view(), near.of(simd2), 2.5e-6, b, e);
      EXPECT_EQ(std::memcmp(&l_ref, &l_simd, sizeof(Displacements)), 0);
      EXPECT_NEAR(l_ref.since_build.max_norm2, expect.max_norm2, 1e-9 * expect.max_norm2);
      EXPECT_GT(l_ref.since_build.max_norm2, 0.0);
      EXPECT_EQ(l_ref.since_build.spread2(), 0.0);
      EXPECT_NE(l_ref.since_near.max_norm2, l_ref.since_build.max_norm2);  // (the near reference lies 0.1–0.5 mm off)
      EXPECT_GT(l_ref.since_near.max_norm2, 0.0);
    }
    const Displacements d_ref = drift<RebuildTest::spread>(ref.view(), near.of(ref), 2.5e-6, b, e);
    const Displacements d_simd = drift_simd<Arch, RebuildTest::spread>(simd.view(), near.of(simd), 2.5e-6, b, e);
    EXPECT_EQ(std::memcmp(&d_ref, &d_simd, sizeof(Displacements)), 0);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(d_ref.since_build.lo[k], expect.lo[k], 1e-15) << "axis " << k;
      EXPECT_NEAR(d_ref.since_build.hi[k], expect.hi[k], 1e-15) << "axis " << k;
    }
    EXPECT_EQ(d_ref.since_build.max_norm2, 0.0);
    EXPECT_GT(d_ref.since_build.spread2(), 0.0);
    EXPECT_NE(d_ref.since_near.spread2(), d_ref.since_build.spread2());
    EXPECT_GT(d_ref.since_near.spread2(), 0.0);
    {
      Fields once = ref;
      const Displacements build_only = drift_simd<Arch, RebuildTest::spread>(
          once.view(), {once.x_build.data(), once.y_build.data(), once.z_build.data()}, 0.0, b, e);
      const DisplacementBox empty;
      EXPECT_EQ(std::memcmp(&build_only.since_near, &empty, sizeof empty), 0);
      EXPECT_EQ(std::memcmp(&build_only.since_build, &d_ref.since_build, sizeof(DisplacementBox)),
                0);  // Δt = 0: same x
    }
    const auto a = ref.doubles(), s = simd.doubles();
    for (std::size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(same_bits(*a[k], *s[k])) << "field " << k;
    // the range was really integrated (the canaries outside it were compared above)
    EXPECT_NE(ref.vx[b] + ref.x[b], in.vx[b] + in.x[b]);
  }
}

TYPED_TEST(KernelsSimd, IntegratorGravityFluidBitwise) { check_integrator<TypeParam, Gravity, FluidForce>(1); }
TYPED_TEST(KernelsSimd, IntegratorGravityBitwise) { check_integrator<TypeParam, Gravity, NoFluidForce>(2); }
TYPED_TEST(KernelsSimd, IntegratorFluidBitwise) { check_integrator<TypeParam, NoGravity, FluidForce>(3); }
TYPED_TEST(KernelsSimd, IntegratorNoForcesBitwise) { check_integrator<TypeParam, NoGravity, NoFluidForce>(4); }

// ---- wall kernel --------------------------------------------------------------------
// Walls on all three axes and both sides of the box [0, 0.02]³; the particles are
// moved so that about half touch one wall, some two (an edge) or three (a corner),
// many none. History: random directions (off the tangent plane) of length 0 to
// 2 δt,max (so some slide), some zero, some along the normal.
std::vector<Wall> box_walls() {
  return {{2, 0.0, 1.0}, {2, 0.02, -1.0}, {0, 0.0, 1.0}, {1, 0.02, -1.0}, {0, 0.02, -1.0}};
}

Fields wall_configuration(std::size_t n, const ContactParams& cp, std::mt19937_64& rng) {
  const std::vector<Wall> walls = box_walls();
  Fields f = random_fields(n, walls.size(), rng);
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  double* pos[3] = {f.x.data(), f.y.data(), f.z.data()};
  for (std::size_t i = 0; i < n; ++i) {
    const int touching = static_cast<int>(u01(rng) * 4.0);  // 0..3 walls: z low, then y high, then x low
    for (int t = 0; t < touching; ++t) {
      const Wall& w = walls[t == 0 ? 0 : t == 1 ? 3 : 2];
      const double gap = f.radius[i] * (1.0 - 0.02 * u01(rng));  // overlap up to 2 % of r
      pos[w.axis][i] = w.position + w.normal * gap;
    }
    if (i % 11 == 3) pos[2][i] = f.radius[i];  // exactly touching: overlap 0 is apart
    for (std::size_t w = 0; w < walls.size(); ++w) {
      const double ov = f.radius[i] - (pos[walls[w].axis][i] - walls[w].position) * walls[w].normal;
      const double dt_max = cp.slip_ratio * std::max(ov, 1e-6);
      double h[3] = {u(rng), u(rng), u(rng)};
      const double kind = u01(rng);
      if (kind < 0.15) h[0] = h[1] = h[2] = 0.0;
      else if (kind < 0.25) h[0] = h[1] = 0.0, h[walls[w].axis] = 1.0;  // along n̂
      const double len = std::sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
      const double target = 2.0 * dt_max * u01(rng);
      for (int c = 0; c < 3; ++c) f.wall_history[3 * w + c][i] = len > 0 ? h[c] * target / len : 0.0;
    }
  }
  return f;
}

template <class Tangential, class Rolling>
std::vector<double> largest_wall_force(const Fields& in, const ContactParams& cp) {
  const std::vector<Wall> walls = box_walls();
  std::vector<double> out(in.n, 0.0);
  for (std::size_t w = 0; w < walls.size(); ++w) {
    Fields f = in;
    std::fill(f.fx.begin(), f.fx.end(), 0.0), std::fill(f.fy.begin(), f.fy.end(), 0.0);
    std::fill(f.fz.begin(), f.fz.end(), 0.0);
    std::vector<double*> h = f.history_ptrs();
    wall_contact_forces<Tangential, Rolling>(f.view(), &walls[w], 1, h.data() + 3 * w, cp, 0, f.n, f.diag());
    for (std::size_t i = 0; i < f.n; ++i) out[i] = std::max(out[i], std::hypot(f.fx[i], f.fy[i], f.fz[i]));
  }
  return out;
}

template <class Arch, class Tangential, class Rolling>
void check_walls(std::uint64_t seed) {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  const ContactParams cp = derive_contact_params(Material{}, 2.5e-6);
  const std::vector<Wall> walls = box_walls();
  std::mt19937_64 rng(seed);
  const Fields in = wall_configuration(6 * W + 3, cp, rng);
  const std::vector<double> scale = largest_wall_force<Tangential, Rolling>(in, cp);
  std::int64_t touching = 0;
  double worst = 0.0;  // largest |f_simd − f_ref| / scale seen
  for (auto [b, e] : ranges(W, in.n)) {
    SCOPED_TRACE(::testing::Message() << "range [" << b << ", " << e << ")");
    Fields ref = in, simd = in;
    std::vector<double*> hr = ref.history_ptrs(), hs = simd.history_ptrs();
    wall_contact_forces<Tangential, Rolling>(ref.view(), walls.data(), walls.size(), hr.data(), cp, b, e, ref.diag());
    wall_contact_forces_simd<Arch, Tangential, Rolling>(simd.view(), walls.data(), walls.size(), hs.data(), cp, b, e,
                                                        simd.diag());
    int failures = 0;
    for (std::size_t i = 0; i < in.n && failures < 10; ++i) {
      const bool before = ::testing::Test::HasFailure();
      if (i < b || i >= e) {  // outside the range: untouched, bit for bit
        for (std::vector<double> Fields::*v : {&Fields::fx, &Fields::fy, &Fields::fz, &Fields::tx, &Fields::ty,
                                                &Fields::tz, &Fields::max_overlap, &Fields::force_x})
          EXPECT_EQ(std::memcmp(&(simd.*v)[i], &(in.*v)[i], sizeof(double)), 0) << "particle " << i;
        for (std::size_t h = 0; h < simd.wall_history.size(); ++h)
          EXPECT_EQ(std::memcmp(&simd.wall_history[h][i], &in.wall_history[h][i], sizeof(double)), 0);
        EXPECT_EQ(simd.contacts[i], in.contacts[i]);
        continue;
      }
      ASSERT_EQ(simd.contacts[i], ref.contacts[i]) << "particle " << i;
      touching += ref.contacts[i];
      EXPECT_EQ(simd.max_overlap[i], ref.max_overlap[i]) << "particle " << i;
      const double tol_f = 1e-13 * scale[i], tol_t = tol_f * in.radius[i];
      EXPECT_NEAR(simd.fx[i], ref.fx[i], tol_f) << "particle " << i;
      EXPECT_NEAR(simd.fy[i], ref.fy[i], tol_f) << "particle " << i;
      EXPECT_NEAR(simd.fz[i], ref.fz[i], tol_f) << "particle " << i;
      EXPECT_NEAR(simd.force_x[i], ref.force_x[i], tol_f) << "particle " << i;
      EXPECT_NEAR(simd.tx[i], ref.tx[i], tol_t) << "particle " << i;
      EXPECT_NEAR(simd.ty[i], ref.ty[i], tol_t) << "particle " << i;
      EXPECT_NEAR(simd.tz[i], ref.tz[i], tol_t) << "particle " << i;
      if (scale[i] > 0)
        worst = std::max({worst, std::abs(simd.fx[i] - ref.fx[i]) / scale[i],
                          std::abs(simd.fz[i] - ref.fz[i]) / scale[i]});
      for (std::size_t w = 0; w < walls.size(); ++w) {
        const double* pos[3] = {in.x.data(), in.y.data(), in.z.data()};
        const double ov = in.radius[i] - (pos[walls[w].axis][i] - walls[w].position) * walls[w].normal;
        for (int c = 0; c < 3; ++c) {
          const double r = ref.wall_history[3 * w + c][i], s = simd.wall_history[3 * w + c][i];
          if (ov <= 0) {  // apart: zeroed by both (Mindlin), untouched by both (no history)
            EXPECT_EQ(std::memcmp(&r, &s, sizeof(double)), 0) << "particle " << i << " wall " << w;
            if (Tangential::uses_history) {
              EXPECT_EQ(r, 0.0);
            }
          } else {
            EXPECT_NEAR(s, r, 1e-13 * cp.slip_ratio * ov) << "particle " << i << " wall " << w;
          }
        }
      }
      if (::testing::Test::HasFailure() && !before) ++failures;
    }
  }
  EXPECT_GT(touching, static_cast<std::int64_t>(in.n));  // the test has contacts to check
  std::ostringstream w;
  w << worst;
  ::testing::Test::RecordProperty("worst_force_difference_over_scale", w.str());
}

TYPED_TEST(KernelsSimd, WallsMindlinRolling) { check_walls<TypeParam, MindlinTangential, ConstantTorqueRolling>(21); }
TYPED_TEST(KernelsSimd, WallsMindlinNoRolling) { check_walls<TypeParam, MindlinTangential, NoRolling>(22); }
TYPED_TEST(KernelsSimd, WallsNoHistoryRolling) { check_walls<TypeParam, NoHistoryTangential, ConstantTorqueRolling>(23); }
TYPED_TEST(KernelsSimd, WallsNoHistoryNoRolling) { check_walls<TypeParam, NoHistoryTangential, NoRolling>(24); }

// ---- neighbour distance test: the kernel alone ------------------------------------
// Candidates around a particle in a small periodic box (so the minimum image
// wraps), half of them within the cut; runs of every length 0..3W+1, with and
// without an index array, the particle itself among them, and with self = −1
// (the near build's query: no candidate excluded, the particle itself then
// accepted at distance 0). Identical output.
TYPED_TEST(KernelsSimd, NeighborCandidatesIdentical) {
  using Arch = TypeParam;
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double lo[3] = {-0.01, 0.0, 0.0}, len[3] = {0.012, 0.012, 0.03};
  const bool per[3] = {true, true, false};
  const Box box = make_box(lo, len, per);
  const std::size_t n = 200;
  std::vector<double> x(n), y(n), z(n), r(n);
  for (std::size_t j = 0; j < n; ++j) {
    x[j] = lo[0] + len[0] * u01(rng), y[j] = lo[1] + len[1] * u01(rng), z[j] = lo[2] + len[2] * u01(rng);
    r[j] = 1.5e-3 * (1.0 + 0.2 * u01(rng));
  }
  const CandidateFields c{x.data(), y.data(), z.data(), r.data()};
  std::vector<std::int32_t> shuffled(n);
  std::iota(shuffled.begin(), shuffled.end(), 0);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  std::int64_t accepted_total = 0, rejected_total = 0, itself_accepted = 0;
  for (std::size_t trial = 0; trial < 80; ++trial) {
    const std::int32_t self = static_cast<std::int32_t>(trial * 3 % n);
    const bool no_self = trial >= 60;
    const NeighborQuery q{x[self], y[self], z[self], r[self], no_self ? -1 : self, 3e-3};
    for (const bool indexed : {false, true}) {
      const std::int32_t* index = indexed ? shuffled.data() : nullptr;
      for (std::size_t count = 0; count <= 3 * W + 1; ++count) {
        // the runs start at, before and after self (contiguous) and anywhere (indexed)
        const std::size_t kb = indexed ? (trial * 7) % (n - count) : std::min<std::size_t>(
                                                                         self >= 2 ? self - 2 : 0, n - count);
        std::vector<std::int32_t> out_ref(count + W, -1), out_simd(count + W, -1);
        const std::int32_t a = accept_candidates(c, box, q, index, kb, kb + count, out_ref.data());
        const std::int32_t b = accept_candidates_simd<Arch>(c, box, q, index, kb, kb + count, out_simd.data());
        const std::int32_t counted = accept_candidates_simd<Arch>(c, box, q, index, kb, kb + count, nullptr);
        ASSERT_EQ(a, b) << "count " << count << " indexed " << indexed;
        ASSERT_EQ(a, counted);
        ASSERT_EQ(out_ref, out_simd) << "count " << count << " indexed " << indexed;  // the canaries after them too
        // the same with the candidates' positions out (the near list's build): k where index[k] was accepted
        std::vector<std::int32_t> at_ref(count + W, -1), at_simd(count + W, -1);
        ASSERT_EQ(accept_candidates(c, box, q, index, kb, kb + count, at_ref.data(), true), a);
        ASSERT_EQ(accept_candidates_simd<Arch>(c, box, q, index, kb, kb + count, at_simd.data(), true), a);
        ASSERT_EQ(at_ref, at_simd) << "positions, count " << count << " indexed " << indexed;
        for (std::int32_t e = 0; e < a; ++e) {
          const auto k = static_cast<std::size_t>(at_ref[e]);
          ASSERT_TRUE(k >= kb && k < kb + count);
          ASSERT_EQ(index ? index[k] : static_cast<std::int32_t>(k), out_ref[e]);
          ASSERT_TRUE(no_self || out_ref[e] != self);
          itself_accepted += out_ref[e] == self;
        }
        accepted_total += a;
        rejected_total += static_cast<std::int64_t>(count) - a;
      }
    }
  }
  EXPECT_GT(accepted_total, 500);
  EXPECT_GT(rejected_total, 500);
  EXPECT_GT(itself_accepted, 20);  // the self = −1 runs that held the particle
}

// ---- neighbour build: scalar vs SIMD vs O(N²) ----------------------------------------
// Three builds with the particles moved (and wrapped) between them, for the
// re-sort intervals 0 (never: the gather path), 1 (always: contiguous) and 2
// (both): the SIMD list equals the scalar list entry for entry, and both equal
// the O(N²) search as sets.
TEST(NeighborBuildSimd, IdenticalToScalarAndBruteForce) {
  const double lo[3] = {0, 0, 0}, len[3] = {0.2, 0.013, 0.05};
  const bool per[3] = {true, true, false};
  const Box box = make_box(lo, len, per);
  const double skin = 0.002;
  for (bool half : {true, false})
    for (int sort_interval : {0, 1, 2}) {
      SCOPED_TRACE(::testing::Message() << (half ? "half" : "full") << " list, sort_interval " << sort_interval);
      ParticleStore ps = test::random_particles(3000, box, 41), pv = ps;
      NeighborBuilder scalar(box, 0.0025, skin, sort_interval), simd(box, 0.0025, skin, sort_interval);
      simd.set_simd(true);
      NeighborList ls, lv;
      ls.half = lv.half = half;
      std::mt19937_64 rng(43);
      std::uniform_real_distribution<double> u(-1.0, 1.0);
      for (int build = 0; build < 3; ++build) {
        scalar.build(ps, ls);
        simd.build(pv, lv);
        ASSERT_TRUE(ps.id == pv.id);  // the same permutation
        EXPECT_TRUE(ls.offsets == lv.offsets);
        EXPECT_TRUE(ls.neighbor == lv.neighbor);
        EXPECT_TRUE(ls.crossing_offsets == lv.crossing_offsets);
        EXPECT_TRUE(ls.crossing_entry == lv.crossing_entry);
        EXPECT_TRUE(ls.crossing_partner == lv.crossing_partner);
        if (build == 0 || build == 2) {
          std::size_t listed = 0;
          for (std::size_t i = 0; i < pv.size(); ++i) {
            std::set<std::int32_t> expect,
                got(lv.neighbor.begin() + lv.offsets[i], lv.neighbor.begin() + lv.offsets[i + 1]);
            for (std::size_t j = half ? i + 1 : 0; j < pv.size(); ++j) {  // half: j > i only
              if (i == j) continue;
              const Vec3d d = box.min_image(Vec3d{pv.x[j] - pv.x[i], pv.y[j] - pv.y[i], pv.z[j] - pv.z[i]});
              const double cut = pv.radius[i] + pv.radius[j] + skin;
              if (norm2(d) < cut * cut) expect.insert(static_cast<std::int32_t>(j));
            }
            EXPECT_EQ(got, expect) << "particle " << i;
            listed += got.size();
          }
          EXPECT_GT(listed, half ? 1500u : 3000u);
        }
        std::vector<double> dx(ps.size()), dz(ps.size());
        for (std::size_t i = 0; i < ps.size(); ++i) dx[i] = 0.004 * u(rng), dz[i] = 0.001 * u(rng);
        for (ParticleStore* p : {&ps, &pv})  // the same motion for both
          for (std::size_t i = 0; i < p->size(); ++i) {
            p->x[i] += dx[i];
            p->z[i] = std::clamp(p->z[i] + dz[i], 0.0, 0.05);
          }
      }
    }
}

// ---- the whole step -------------------------------------------------------------------
// A heap of 250 paper particles poured between z walls (periodic x/y, Δt = 1e-5
// s, 0.15 s: landed, ~580 pair and ~28 wall contacts), then 2000 steps from that
// state with kernels.simd on and off. The pair and wall kernels round differently
// from their references (~1e-16 relative per force; the integrator and the list
// are bitwise), and contacts amplify such differences step by step (over the
// 15 000 steps of the pour itself they grow to O(1): chaotic, as granular
// flow is). Tolerances over 2000 steps: positions within 1e-12 of the domain
// height, velocities within 1e-10 of the largest speed. Measured: 1.1e-16 m
// (2e-15 of the height) and 4.2e-12 of v_max.
// The heap of the whole-step tests, with one more setting.
Scene heap_scene(const std::string& setting) {
  return test::test_scene({"domain.length=[0.04, 0.013, 0.06]", "domain.periodic=[true, true, false]",
                           "walls[1].position=0.06", "physics.gravity=true", "time.dt=1e-5", setting},
                          test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 250\n");
}
// The largest position and velocity differences between two systems' particles, by id
// (a position that rounds differently may fall into another cell at a re-sort).
struct StateDifference {
  double dx = 0, dv = 0, vmax = 0;  // vmax: the largest speed of `a`
  std::int64_t same = 0;            // positions bitwise equal
};
StateDifference state_difference(const DemSystem& first, const DemSystem& second) {
  const ParticleStore &a = first.particles(), &b = second.particles();
  std::vector<std::size_t> at(a.size());
  for (std::size_t j = 0; j < b.size(); ++j) at[static_cast<std::size_t>(b.id[j])] = j;
  StateDifference r;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::size_t j = at[static_cast<std::size_t>(a.id[i])];
    r.vmax = std::max(r.vmax, std::hypot(a.vx[i], a.vy[i], a.vz[i]));
    const Vec3d d = first.box().min_image(Vec3d{a.x[i] - b.x[j], a.y[i] - b.y[j], a.z[i] - b.z[j]});
    r.dx = std::max({r.dx, std::abs(d.x), std::abs(d.y), std::abs(d.z)});
    r.dv = std::max({r.dv, std::abs(a.vx[i] - b.vx[j]), std::abs(a.vy[i] - b.vy[j]), std::abs(a.vz[i] - b.vz[j])});
    r.same += a.x[i] == b.x[j] && a.y[i] == b.y[j] && a.z[i] == b.z[j];
  }
  return r;
}

TEST(DemStepSimd, StateMatchesScalarAfterSteps) {
  DemSystem pour(heap_scene("kernels.simd=true"));
  pour.run_steps(15000);  // 0.15 s: the heap has landed (~560 pair, ~28 wall contacts)
  const int steps = 2000;
  DemSystem scalar(heap_scene("kernels.simd=false"), pour.particles()),
      simd(heap_scene("kernels.simd=true"), pour.particles());
  scalar.run_steps(steps);
  simd.run_steps(steps);
  const auto [dx, dv, vmax, same] = state_difference(scalar, simd);
  const ParticleStore& a = scalar.particles();
  const DemSnapshot snap = scalar.snapshot();
  EXPECT_GT(snap.wall_contacts, 0);
  EXPECT_GT(snap.pair_contacts, 0);
  std::printf("contacts: %lld wall, %lld pair\n", static_cast<long long>(snap.wall_contacts),
              static_cast<long long>(snap.pair_contacts));
  EXPECT_LE(dx, 1e-12 * 0.06);
  EXPECT_LE(dv, 1e-10 * vmax);
  EXPECT_EQ(scalar.neighbor_builds(), simd.neighbor_builds());
  RecordProperty("max_position_difference", std::to_string(dx));
  RecordProperty("max_velocity_difference_over_vmax", std::to_string(dv / vmax));
  RecordProperty("bitwise_equal_positions", std::to_string(same));
  std::printf("builds: %lld scalar, %lld simd\n", static_cast<long long>(scalar.neighbor_builds()),
              static_cast<long long>(simd.neighbor_builds()));
  std::printf("after %d steps: |dx| <= %.3g m, |dv| <= %.3g of vmax = %.3g m/s, %lld of %zu positions bitwise\n", steps, dx,
              dv / vmax, vmax, static_cast<long long>(same), a.size());
}

// The engine takes the pair kernel's OneSize variant (kernels/contact_forces.hpp)
// exactly when every particle has particle 0's radius, 1/m > 0 and 1/I: the
// poured heap (one material) qualifies; the scalar kernels, one radius or one
// inertia an ulp off, an all-fixed bed or one fixed particle do not. With a
// fixed particle the per-contact m_ij fallback (m_i) matters: the heap then runs
// 2000 steps against the scalar reference within StateMatchesScalarAfterSteps'
// tolerances (OneSize would take m_ij = m/2 for the fixed particle's contacts:
// their damping √2 too small).
TEST(DemStepSimd, OneSizeKernelOnlyWhenEveryParticleHasOneSize) {
  DemSystem pour(heap_scene("kernels.simd=true"));
  pour.run_steps(15000);
  EXPECT_TRUE(pour.one_size_pairs());
  EXPECT_EQ(pour.one_size_evaluations(), pour.step_count() + 1);  // every step's forces, and the first
  EXPECT_FALSE(DemSystem(heap_scene("kernels.simd=false"), pour.particles()).one_size_pairs());
  ParticleStore wider = pour.particles();
  wider.radius[17] = std::nextafter(wider.radius[17], 1.0);
  EXPECT_FALSE(DemSystem(heap_scene("kernels.simd=true"), wider).one_size_pairs());
  ParticleStore stiffer = pour.particles();  // the same radius and mass, another inertia
  stiffer.inv_inertia[17] = std::nextafter(stiffer.inv_inertia[17], 0.0);
  EXPECT_FALSE(DemSystem(heap_scene("kernels.simd=true"), stiffer).one_size_pairs());
  ParticleStore all_fixed = pour.particles();  // every 1/m equal, but 0: m_ij needs the per-contact fallback
  for (std::size_t i = 0; i < all_fixed.size(); ++i) all_fixed.fix(i);
  EXPECT_FALSE(DemSystem(heap_scene("kernels.simd=true"), all_fixed).one_size_pairs());

  // the lowest particle, on the wall and under the others, held fixed
  ParticleStore fixed = pour.particles();
  const std::size_t lowest =
      static_cast<std::size_t>(std::min_element(fixed.z.begin(), fixed.z.end()) - fixed.z.begin());
  fixed.fix(lowest);
  DemSystem scalar(heap_scene("kernels.simd=false"), fixed), simd(heap_scene("kernels.simd=true"), fixed);
  EXPECT_FALSE(simd.one_size_pairs());
  const int steps = 2000;
  scalar.run_steps(steps);
  simd.run_steps(steps);
  const auto [dx, dv, vmax, same] = state_difference(scalar, simd);
  EXPECT_LE(dx, 1e-12 * 0.06);
  EXPECT_LE(dv, 1e-10 * vmax);
  std::printf("one particle fixed, after %d steps: |dx| <= %.3g m, |dv| <= %.3g of vmax\n", steps, dx, dv / vmax);
  // and a refresh after an edit reclassifies: all of one size again
  ParticleStore& q = simd.particles();
  const std::size_t k = static_cast<std::size_t>(q.index_of_id[static_cast<std::size_t>(fixed.id[lowest])]);
  q.inv_mass[k] = pour.particles().inv_mass[0], q.inv_inertia[k] = pour.particles().inv_inertia[0];
  simd.refresh_forces();
  EXPECT_TRUE(simd.one_size_pairs());
}

// The same heap and 2000 steps with the pair kernel's laws in single precision
// (kernels.pair_precision = "float") against double: the accuracy cost of the
// knob on a DEM state. Float rounds each contact force to ~1e-7 of itself,
// and the contacts amplify the differences as above (~4e4 over 2000 steps
// for 1e-16). Tolerances: positions within 1e-8 of the domain height,
// velocities within 1e-5 of the largest speed; measured 8.7e-10 of the height
// (5.2e-11 m) and 5.7e-7 of v_max (printed and recorded).
TEST(DemStepSimd, FloatLawsStateNearDoubleAfterSteps) {
  if (!test::float_pair_laws_run()) GTEST_SKIP() << "no float pair laws here";
  DemSystem pour(heap_scene("kernels.pair_precision=\"double\""));
  pour.run_steps(15000);
  const int steps = 2000;
  DemSystem dbl(heap_scene("kernels.pair_precision=\"double\""), pour.particles()),
      flt(heap_scene("kernels.pair_precision=\"float\""), pour.particles());
  dbl.run_steps(steps);
  flt.run_steps(steps);
  const auto [dx, dv, vmax, same] = state_difference(dbl, flt);
  EXPECT_GT(dbl.snapshot().pair_contacts, 0);
  EXPECT_GT(dv, 0.0) << "the float laws must differ from double (else they did not run)";
  EXPECT_LE(dx, 1e-8 * 0.06);
  EXPECT_LE(dv, 1e-5 * vmax);
  RecordProperty("max_position_difference", std::to_string(dx));
  RecordProperty("max_velocity_difference_over_vmax", std::to_string(dv / vmax));
  std::printf("float laws after %d steps: |dx| <= %.3g m (%.3g of the height), |dv| <= %.3g of vmax = %.3g m/s\n",
              steps, dx, dx / 0.06, dv / vmax, vmax);
}

}  // namespace
}  // namespace slugflow
