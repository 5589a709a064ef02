// The SIMD Di Felice kernel (kernels/drag_simd.hpp) against its scalar
// reference di_felice_beta (kernels/drag.hpp), lane by lane (STYLE §9), for each
// instruction set built, every tail length, and the Re_p → 0 limit; and the
// coupling's block-wise particle forces against the per-particle formula; the
// SIMD sphere-intersection volumes (kernels/sphere_lens_simd.hpp) lane by lane
// against sphere_intersection_volume, and compute_porosity with them against
// compute_porosity with the scalar reference; the measuring-sphere stencil
// (kernels/measuring_stencil_simd.hpp) and the gas sampled at the particles
// (kernels/gas_sample_simd.hpp) lane by lane against their references.
//
// Tolerance: xsimd's exp/log/pow are ~1 ulp polynomials, libm's are correctly
// rounded or nearly so; chained through pow(ε, 2 − χ(log10 Re)) the two differ
// by a few 1e-16 relative. We allow 1e-13 relative: a wrong coefficient or a
// lane mix-up is off by orders of magnitude more.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/coupling/coupled.hpp"
#include "engine/insertion.hpp"
#include "kernels/drag.hpp"
#include "kernels/drag_simd.hpp"
#include "kernels/gas_sample_simd.hpp"
#include "kernels/measuring_stencil_simd.hpp"
#include "kernels/sphere_lens_simd.hpp"
#include "kernels/stream_copy.hpp"
#include "simd_test_archs.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

struct DragData {
  std::vector<double> radius, eps, slip, beta;
};

DragData random_drag_data(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> r(0.001, 0.003), e(0.36, 1.0), lw(-9.0, 1.5);
  DragData d;
  for (std::size_t i = 0; i < n; ++i) {
    d.radius.push_back(r(rng));
    d.eps.push_back(e(rng));
    d.slip.push_back(i % 7 == 3 ? 0.0 : std::pow(10.0, lw(rng)));  // Re_p from 0 to ~10⁴
  }
  d.beta.assign(n, -1.0);
  return d;
}

template <class Arch>
void check_against_scalar() {
  const DragParams prm{1.205, 1.0e-5};
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  for (std::size_t n = 1; n <= 4 * W + W - 1; ++n) {  // every tail length, several full batches
    DragData d = random_drag_data(n, 7 + n);
    d.beta.push_back(-1.0);  // a sentinel past the end: the tail must not store beyond n
    di_felice_beta_batch<Arch>(prm, d.radius.data(), d.eps.data(), d.slip.data(), d.beta.data(), n);
    for (std::size_t i = 0; i < n; ++i) {
      const double ref = di_felice_beta(prm, d.radius[i], d.eps[i], d.slip[i]);
      ASSERT_TRUE(std::isfinite(d.beta[i])) << "lane " << i << " of " << n;
      EXPECT_NEAR(d.beta[i], ref, 1e-13 * ref) << "lane " << i << " of " << n << ", w = " << d.slip[i];
    }
    EXPECT_EQ(d.beta[n], -1.0) << "the tail wrote past the end, n = " << n;
  }
  // the four-batch loop issues the one-batch operations side by side: the same
  // bits (two rounds of four batches and one single batch compared; a tail of 3
  // after them, checked by the loop above)
  using B = xsimd::batch<double, Arch>;
  const std::size_t n = 9 * W + 3;
  const DragData d = random_drag_data(n, 5);
  std::vector<double> beta(n);
  di_felice_beta_batch<Arch>(prm, d.radius.data(), d.eps.data(), d.slip.data(), beta.data(), n);
  for (std::size_t i = 0; i + W <= n; i += W) {
    alignas(64) double one[W];
    di_felice_beta<Arch>(prm, B::load_unaligned(d.radius.data() + i), B::load_unaligned(d.eps.data() + i),
                         B::load_unaligned(d.slip.data() + i))
        .store_aligned(one);
    for (std::size_t l = 0; l < W; ++l) EXPECT_EQ(beta[i + l], one[l]) << "lane " << i + l;
  }
}

TEST(DragSimd, MatchesScalarLaneByLane) {
#if XSIMD_WITH_AVX512F
  if (test::cpu_runs<xsimd::avx512f>()) check_against_scalar<xsimd::avx512f>();
#endif
#if XSIMD_WITH_AVX2
  if (test::cpu_runs<xsimd::avx2>()) check_against_scalar<xsimd::avx2>();
#endif
  check_against_scalar<DragArch>();
}

TEST(DragSimd, StokesLimitAtZeroSlip) {
  // w = 0: β = 5.76 π η R ε^{1−χ} with χ = 3.7 (the kernel header's limit).
  const DragParams prm{1.205, 1.0e-5};
  std::vector<double> r(9, 0.002), e(9, 0.5), w(9, 0.0), b(9);
  di_felice_beta_batch<DragArch>(prm, r.data(), e.data(), w.data(), b.data(), 9);
  const double expected = 5.76 * M_PI * 1.0e-5 * 0.002 * std::pow(0.5, 1.0 - 3.7);
  for (double v : b) EXPECT_NEAR(v, expected, 1e-12 * expected);
}

// Lens volumes: every regime of the piecewise law (inside, lens, apart, and
// the two boundaries d = |ra − rb| and d = ra + rb), a radius per lane (the
// porosity batches many particles per call), every tail length, and no store
// past the end. Same expression in both (kernels/sphere_lens.hpp); the
// compiler may contract differently, so 1e-14 relative (a lane mix-up or a
// wrong branch is off by 1e-3 or more: neighbouring distances differ by that).
template <class Arch>
void check_lens_against_scalar() {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  const double ra = 0.006;  // the paper's measuring sphere; particle radii around the paper's 2 mm, per lane
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> radius(0.001, 0.003), frac(0.0, 1.2);
  for (std::size_t n = 1; n <= 4 * W + W - 1; ++n) {
    std::vector<double> d(n), rb(n);
    for (std::size_t e = 0; e < n; ++e) {
      rb[e] = e % 5 == 4 ? ra : radius(rng);  // and spheres of the measuring sphere's size
      d[e] = frac(rng) * (ra + rb[e]);
    }
    d[0] = (n % 3 == 0) ? ra - rb[0] : (n % 3 == 1) ? ra + rb[0] : 0.0;  // the boundaries and d = 0
    std::vector<double> values(n + 1);
    for (std::size_t e = 0; e < n; ++e) values[e] = d[e] * d[e];
    values[n] = -1.0;  // sentinel
    sphere_intersection_volumes_from_dist2<Arch>(ra, rb.data(), values.data(), n);
    for (std::size_t e = 0; e < n; ++e) {
      const double ref = sphere_intersection_volume(ra, rb[e], std::sqrt(d[e] * d[e]));
      const double scale = 4.0 / 3.0 * M_PI * rb[e] * rb[e] * rb[e];
      ASSERT_TRUE(std::isfinite(values[e])) << "lane " << e << " of " << n << ", d = " << d[e];
      EXPECT_NEAR(values[e], ref, 1e-14 * scale) << "lane " << e << " of " << n << ", d = " << d[e] << ", rb = " << rb[e];
    }
    EXPECT_EQ(values[n], -1.0) << "the tail wrote past the end, n = " << n;
  }
}

template <class Arch>
class LensSimd : public ::testing::Test {};
TYPED_TEST_SUITE(LensSimd, test::BuiltArchs);

TYPED_TEST(LensSimd, MatchesScalarLaneByLane) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  check_lens_against_scalar<TypeParam>();
}

// A coordinate along `ax` for the lane-by-lane tests below: on a face, on a
// centre, just inside `reach` of a centre, drifted up to `drift` outside the
// extent (between neighbour builds), with probability `far` a few periods
// away, else uniform; on a bounded axis kept `margin` inside the extent
// (margin < 0: not kept).
double lane_test_coordinate(const LatticeAxis& ax, std::mt19937_64& rng, double reach, double drift, double far,
                            double margin) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double pick = u(rng), c = std::floor(u(rng) * ax.n);
  double x;
  if (pick < 0.2) x = ax.lo + c * ax.h;                                               // a face
  else if (pick < 0.35) x = ax.centre(static_cast<int>(c));                           // a centre
  else if (pick < 0.5) x = ax.centre(static_cast<int>(c)) + (pick < 0.425 ? 1 : -1) * reach * (1 - 1e-9);
  else if (pick < 0.6) x = ax.lo - drift * u(rng);                                    // drifted below the extent
  else if (pick < 0.7) x = ax.lo + ax.period + drift * u(rng);                        // and above it
  else if (pick < 0.7 + far) x = ax.lo + (u(rng) < 0.5 ? -3.3 : 4.1) * ax.period;     // far away
  else x = ax.lo + u(rng) * ax.period;
  if (!ax.periodic && margin >= 0) x = std::clamp(x, ax.lo + margin, ax.lo + ax.period - margin);
  return x;
}

// The measuring-sphere stencil and its lenses (kernels/measuring_stencil_simd.hpp)
// against the scalar reference measuring_lenses, lane by lane, for every tail
// length, on three lattices: the paper's (x periodic, y periodic with one cell,
// the reach spanning it: a "whole" axis, and more than half of it, so both
// y images of a particle near its ends count; z bounded), a fully periodic one with
// two cells along y (whole, and its far images count too), and one with a bounded axis of 3
// cells that the reach over-spans (its stencil starts at cell 0). Positions:
// on faces, on centres, just inside a centre's reach, just outside the extent
// (drift between neighbour builds), and at random. The cells are the same
// expressions in both (t and the centres with mul_add): exact. The
// volumes: 1e-14 of the particle volume, the batch lens's tolerance above
// (a wrong cell, a missed wrap or a lane mix-up moves a lens by far more).
template <class Arch>
void check_stencil_against_scalar() {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  struct Case {
    int n[3];
    double h[3];
    bool periodic[3];
  };
  const Case cases[] = {{{180, 1, 7}, {0.01, 0.013, 0.05 / 7}, {true, true, false}},
                        {{5, 2, 4}, {0.009, 0.008, 0.011}, {true, true, true}},
                        {{6, 2, 3}, {0.01, 0.0065, 0.004}, {true, true, false}}};
  const double rm = 0.006;
  for (const Case& cs : cases) {
    MeasuringStencil st;
    st.measuring_radius = rm;
    const double r_max = 0.0025;
    for (int a = 0; a < 3; ++a)  // shifted origins on x and y
      st.axis[a] = make_stencil_axis(lattice_axis(a == 0 ? 0.0037 : a == 1 ? -0.001 : 0.0, cs.h[a], cs.n[a], cs.periodic[a]),
                                     rm + r_max);
    ASSERT_TRUE(st.axis[1].whole);  // each case has a whole axis
    // and the reach (8.5 mm) exceeds half its period (13, 16 and 13 mm), so the
    // lenses sum both y images of a particle near the period's ends
    ASSERT_TRUE(st.axis[1].far_image);
    const std::size_t slots = static_cast<std::size_t>(st.slots());
    std::mt19937_64 rng(23);
    std::uniform_real_distribution<double> radius(0.001, r_max);
    for (std::size_t count = 1; count <= 4 * W + W - 1; ++count) {
      std::vector<double> pos[3], rb(count);
      for (std::size_t l = 0; l < count; ++l) {
        rb[l] = radius(rng);
        for (int a = 0; a < 3; ++a) pos[a].push_back(lane_test_coordinate(st.axis[a], rng, rm + rb[l], 0.0015, 0.0, rb[l]));
      }
      const std::size_t stride = (count + W - 1) / W * W;
      std::vector<double> cell(slots * stride, -1.0), vol(slots * stride, -1.0);
      measuring_lenses_batch<Arch>(st, pos[0].data(), pos[1].data(), pos[2].data(), rb.data(), count, cell.data(),
                                   vol.data(), stride);
      std::vector<double> ref_cell(slots), ref_vol(slots);
      for (std::size_t l = 0; l < count; ++l) {
        measuring_lenses(st, pos[0][l], pos[1][l], pos[2][l], rb[l], ref_cell.data(), ref_vol.data(), 1);
        const double vp = 4.0 / 3.0 * M_PI * rb[l] * rb[l] * rb[l];
        // the cells whose measuring sphere the particle meets, over the whole
        // lattice (minimum image on periodic axes)
        int brute = 0;
        for (int k = 0; k < cs.n[2]; ++k)
          for (int j = 0; j < cs.n[1]; ++j)
            for (int i = 0; i < cs.n[0]; ++i) {
              const int idx[3] = {i, j, k};
              double d2 = 0;
              for (int a = 0; a < 3; ++a) {
                const StencilAxis& ax = st.axis[a];
                double d = pos[a][l] - ax.centre(idx[a]);
                if (ax.periodic) d -= ax.period * std::round(d / ax.period);
                d2 += d * d;
              }
              brute += sphere_intersection_volume(rm, rb[l], std::sqrt(d2)) > 0;
            }
        int hits = 0;
        for (std::size_t s = 0; s < slots; ++s) {
          const std::string where =
              fmt::format("lattice {}x{}x{}, lane {} of {}, slot {}", cs.n[0], cs.n[1], cs.n[2], l, count, s);
          ASSERT_EQ(cell[s * stride + l], ref_cell[s]) << where;
          ASSERT_TRUE(std::isfinite(vol[s * stride + l])) << where;
          EXPECT_NEAR(vol[s * stride + l], ref_vol[s], 1e-14 * vp) << where;
          EXPECT_EQ(vol[s * stride + l] > 0, ref_vol[s] > 0) << where;
          hits += ref_vol[s] > 0;
        }
        EXPECT_EQ(hits, brute) << "lattice " << cs.n[0] << "x" << cs.n[1] << "x" << cs.n[2] << ", lane " << l;
      }
    }
  }
}

template <class Arch>
class StencilSimd : public ::testing::Test {};
TYPED_TEST_SUITE(StencilSimd, test::BuiltArchs);

TYPED_TEST(StencilSimd, MatchesScalarLaneByLane) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  check_stencil_against_scalar<TypeParam>();
}

// The particle–fluid forces over batches (fluid_forces_batch) against the
// scalar reference fluid_forces, for every tail length and the three
// formulations: random radii, ε, β, slips and cell gradients, every fifth
// particle fixed (its force 0, its reaction kept). The same expressions in the
// same order; GCC may contract a product and a sum into an FMA differently in
// the scalar and the batch code, so 1e-15 of each component's scale (a lane
// mix-up, a wrong cell or formulation moves a force by O(1) of it).
template <class Arch>
void check_fluid_forces_against_scalar() {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  std::mt19937_64 rng(53);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::size_t cells = 1260;
  std::vector<double> grad_p(3 * cells);
  for (double& g : grad_p) g = 2e4 * (u(rng) - 0.5);
  for (const int formulation : {1, 2, 3}) {
    FluidForceParams fp;
    fp.formulation = formulation;
    fp.gas_density = 1.205;
    fp.gravity[2] = -9.81;
    fp.mean_gradient = 4.1e3;
    for (std::size_t count = 1; count <= 4 * W + W - 1; ++count) {
      std::vector<double> radius(count), eps(count), beta(count), sx(count), sy(count), sz(count), inv_mass(count);
      std::vector<std::int32_t> cell(count);
      for (std::size_t l = 0; l < count; ++l) {
        radius[l] = 0.001 + 0.002 * u(rng);
        eps[l] = 0.36 + 0.64 * u(rng);
        beta[l] = 1e-3 * u(rng);
        sx[l] = 10 * (u(rng) - 0.3), sy[l] = u(rng) - 0.5, sz[l] = 2 * (u(rng) - 0.5);
        inv_mass[l] = l % 5 == 2 ? 0.0 : 1.0 / (1e-4 * (1 + u(rng)));
        cell[l] = static_cast<std::int32_t>(cells * u(rng));
      }
      std::vector<double> ref[6], got[6];
      for (int q = 0; q < 6; ++q) ref[q].assign(count, -1.0), got[q].assign(count, -1.0);
      fluid_forces(fp, radius.data(), eps.data(), beta.data(), sx.data(), sy.data(), sz.data(), cell.data(),
                   grad_p.data(), inv_mass.data(), count, ref[0].data(), ref[1].data(), ref[2].data(), ref[3].data(),
                   ref[4].data(), ref[5].data());
      fluid_forces_batch<Arch>(fp, radius.data(), eps.data(), beta.data(), sx.data(), sy.data(), sz.data(), cell.data(),
                               grad_p.data(), inv_mass.data(), count, got[0].data(), got[1].data(), got[2].data(),
                               got[3].data(), got[4].data(), got[5].data());
      for (int q = 0; q < 6; ++q) {
        double scale = 0;
        for (double v : ref[q]) scale = std::max(scale, std::abs(v));
        for (std::size_t l = 0; l < count; ++l)
          ASSERT_NEAR(got[q][l], ref[q][l], 1e-15 * scale)
              << "formulation " << formulation << ", " << count << " particles, lane " << l << ", output " << q;
      }
      for (std::size_t l = 0; l < count; ++l)  // a fixed particle feels nothing but still resists the gas
        if (inv_mass[l] == 0.0) {
          EXPECT_EQ(got[0][l], 0.0);
          EXPECT_NE(got[3][l], 0.0);
        }
    }
  }
}

template <class Arch>
class FluidForceSimd : public ::testing::Test {};
TYPED_TEST_SUITE(FluidForceSimd, test::BuiltArchs);

TYPED_TEST(FluidForceSimd, MatchesScalarLaneByLane) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  check_fluid_forces_against_scalar<TypeParam>();
}

// The packing of the stencil hits into the CSR run (compact_lenses_batch)
// against the scalar reference compact_lenses, for every tail length and for
// 1 to 9 slots (9: past the AVX-512 path's 8, the reference itself): random
// volumes with ~2/3 misses, some particles with no hit at all (the centre-cell
// entry), cells up to the paper grid's 1260. Bitwise: the same sums, division
// and products (a lane or slot mix-up, or a sum in another order, changes bits).
// Independently of the reference: each particle's entries are its positive
// slots in slot order, and its weights sum to 1 within 1e-15.
template <class Arch>
void check_compaction_against_scalar() {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (std::size_t slots = 1; slots <= 9; ++slots)
    for (std::size_t count = 1; count <= 4 * W + W - 1; ++count) {
      const std::size_t stride = (count + W - 1) / W * W;
      std::vector<double> cell(slots * stride), vol(slots * stride);
      for (std::size_t q = 0; q < cell.size(); ++q) {
        cell[q] = std::floor(1260 * u(rng));
        vol[q] = u(rng) < 0.35 ? 1e-7 * u(rng) : 0.0;
      }
      for (std::size_t l = 0; l < count; l += 3)  // every third particle: no hit
        for (std::size_t s = 0; s < slots; ++s) vol[s * stride + l] = 0.0;
      auto centre = [](std::size_t l) { return static_cast<std::int32_t>(7 * l + 1); };
      const std::size_t room = count * slots + 1;
      std::vector<std::int32_t> c_ref(room, -1), c_simd(room, -1), n_ref(count, -1), n_simd(count, -1);
      std::vector<double> v_ref(room, -1), v_simd(room, -1), w_ref(room, -1), w_simd(room, -1);
      const std::size_t e_ref = compact_lenses(cell.data(), vol.data(), stride, slots, count, centre, c_ref.data(),
                                               v_ref.data(), w_ref.data(), n_ref.data());
      const std::size_t e_simd = compact_lenses_batch<Arch>(cell.data(), vol.data(), stride, slots, count, centre,
                                                            c_simd.data(), v_simd.data(), w_simd.data(), n_simd.data());
      const std::string where = fmt::format("{} slots, {} particles", slots, count);
      ASSERT_EQ(e_simd, e_ref) << where;
      ASSERT_EQ(n_simd, n_ref) << where;
      for (std::size_t e = 0; e < e_ref; ++e) {
        ASSERT_EQ(c_simd[e], c_ref[e]) << where << ", entry " << e;
        ASSERT_EQ(std::bit_cast<std::uint64_t>(v_simd[e]), std::bit_cast<std::uint64_t>(v_ref[e]))
            << where << ", entry " << e;
        ASSERT_EQ(std::bit_cast<std::uint64_t>(w_simd[e]), std::bit_cast<std::uint64_t>(w_ref[e]))
            << where << ", entry " << e;
      }
      // the masked stores leave the rest alone (9 slots: the reference's junk entry)
      for (std::size_t e = e_simd; e < room && slots <= 8; ++e)
        ASSERT_TRUE(c_simd[e] == -1 && v_simd[e] == -1 && w_simd[e] == -1) << where << ", slot " << e << " written";
      std::size_t e = 0;
      for (std::size_t l = 0; l < count; ++l) {
        std::vector<std::int32_t> hits;
        for (std::size_t s = 0; s < slots; ++s)
          if (vol[s * stride + l] > 0) hits.push_back(static_cast<std::int32_t>(cell[s * stride + l]));
        if (hits.empty()) hits.push_back(centre(l));
        ASSERT_EQ(static_cast<std::size_t>(n_simd[l]), hits.size()) << where << ", particle " << l;
        double sum = 0;
        for (std::size_t h = 0; h < hits.size(); ++h, ++e) {
          EXPECT_EQ(c_simd[e], hits[h]) << where << ", particle " << l;
          sum += w_simd[e];
        }
        EXPECT_NEAR(sum, 1.0, 1e-15) << where << ", particle " << l;
      }
    }
}

template <class Arch>
class CompactSimd : public ::testing::Test {};
TYPED_TEST_SUITE(CompactSimd, test::BuiltArchs);

TYPED_TEST(CompactSimd, MatchesScalarBitwise) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  if constexpr (!std::is_same_v<TypeParam, xsimd::avx512f>)
    GTEST_SKIP() << "no batch compaction for this instruction set: it is the scalar reference";
#if !defined(__AVX512VL__)
  FAIL() << "an AVX-512 build without AVX-512VL: compact_lenses_batch falls back to the reference";
#endif
  check_compaction_against_scalar<TypeParam>();
}

// The gas sampled at the particles (kernels/gas_sample_simd.hpp) against the
// scalar reference sample_gas, lane by lane, for every tail length: random cell
// values and gradients on the paper's lattice (x periodic, y one periodic
// cell, z bounded) and on one with a y velocity (3 periodic y cells);
// positions on faces, on centres, drifted up to a skin outside the period or
// the bounded extent (clamped), and a few many periods away (the batch's
// modulo fallback). With AVX-512 also from the cells' rows (GasCellFields::rows,
// pack_gas_row). Same expressions in the same order (mul_add and dot for the
// centres and dot products): the cells and every value bitwise equal.
template <class Arch>
void check_sample_against_scalar() {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  for (const int ny : {1, 3}) {
    const int n[3] = {180, ny, 7};
    const double len[3] = {1.8, 0.013, 0.05};
    const std::size_t cells = static_cast<std::size_t>(n[0] * n[1] * n[2]);
    std::mt19937_64 rng(31 + ny);
    std::uniform_real_distribution<double> u(0.0, 1.0), value(-3.0, 3.0);
    std::vector<double> field[4], grad[4];
    for (int q = 0; q < 4; ++q) {
      for (std::size_t c = 0; c < cells; ++c) field[q].push_back(q == 3 ? 0.4 + 0.6 * u(rng) : value(rng));
      for (std::size_t c = 0; c < 3 * cells; ++c) grad[q].push_back(q == 3 ? 20.0 * value(rng) : 100.0 * value(rng));
    }
    GasCellFields f{field[0].data(), ny > 1 ? field[1].data() : nullptr, field[2].data(), field[3].data(),
                    grad[0].data(),  ny > 1 ? grad[1].data() : nullptr,  grad[2].data(),  grad[3].data(),
                    {},              0.36};
    // an x origin beyond one period (idle tail lanes, at 0, then sit far outside)
    const double lo[3] = {5.0, -0.001, 0.0};
    for (int a = 0; a < 3; ++a) f.axis[a] = lattice_axis(lo[a], len[a] / n[a], n[a], a < 2);
    aligned_vector<double> rows(16 * cells);
    for (std::size_t c = 0; c < cells; ++c) pack_gas_row(f, c, rows.data() + 16 * c);
    for (std::size_t count = 1; count <= 4 * W + W - 1; ++count) {
      std::vector<double> pos[3], vel[3];
      for (std::size_t l = 0; l < count; ++l)
        for (int a = 0; a < 3; ++a) {
          pos[a].push_back(lane_test_coordinate(f.axis[a], rng, 0.008, 0.002, 0.02, -1.0));
          vel[a].push_back(value(rng));
        }
      const std::size_t padded = (count + W - 1) / W * W;
      std::vector<std::int32_t> cell(padded);
      std::vector<double> eps(padded), sx(padded), sy(padded), sz(padded);
      for (const bool by_rows : {false, true}) {  // gathers from the arrays; the rows (AVX-512 only)
        if (by_rows && !samples_gas_by_rows<Arch>) continue;
        // outputs start as garbage for each path: the rows must not pass on the gathers' results
        std::fill(cell.begin(), cell.end(), -1);
        for (auto* v : {&eps, &sx, &sy, &sz}) std::fill(v->begin(), v->end(), std::nan(""));
        GasCellFields g = f;
        if (by_rows) g.rows = rows.data();
        sample_gas_batch<Arch>(g, pos[0].data(), pos[1].data(), pos[2].data(), vel[0].data(), vel[1].data(),
                               vel[2].data(), count, cell.data(), eps.data(), sx.data(), sy.data(), sz.data());
        for (std::size_t l = 0; l < count; ++l) {
          const GasSample ref = sample_gas(f, {pos[0][l], pos[1][l], pos[2][l]}, {vel[0][l], vel[1][l], vel[2][l]});
          const std::string where =
              fmt::format("ny {}, {}, lane {} of {}, at ({}, {}, {})", ny, by_rows ? "rows" : "gathers", l, count,
                          pos[0][l], pos[1][l], pos[2][l]);
          ASSERT_EQ(cell[l], ref.cell) << where;
          EXPECT_EQ(eps[l], ref.eps) << where;
          EXPECT_EQ(sx[l], ref.slip.x) << where;
          EXPECT_EQ(sy[l], ref.slip.y) << where;
          EXPECT_EQ(sz[l], ref.slip.z) << where;
        }
      }
    }
  }
}

template <class Arch>
class SampleSimd : public ::testing::Test {};
TYPED_TEST_SUITE(SampleSimd, test::BuiltArchs);

TYPED_TEST(SampleSimd, MatchesScalarLaneByLane) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  check_sample_against_scalar<TypeParam>();
}

// A 0.2 m periodic section of the paper's channel (SPEC §1: 13 mm thick, walls
// at z = 0 and 0.05 m) with `count` particles inserted at random in its lowest
// `height` metres; `toml` and `overrides` add to the scene.
Scene channel_section_with_block(double height, int count, int seed, const std::string& toml = "",
                                 std::vector<std::string> overrides = {}) {
  const std::string block = fmt::format(
      "\n[[insert]]\nregion = \"block\"\nmin = [0.0, 0.0, 0.0]\nmax = [0.2, 0.013, {}]\ncount = {}\nseed = {}\n",
      height, count, seed);
  overrides.insert(overrides.begin(), {"domain.length=[0.2, 0.013, 0.05]", "domain.periodic=[true, true, false]"});
  return test::test_scene(overrides, test::channel_walls + block + toml);
}

// stream_copy (kernels/stream_copy.hpp) against a plain copy: every element of
// the range copied exactly, none outside written, for starts at every offset
// from the vector alignment and lengths across the scalar head, the streamed
// body and the tail.
TEST(StreamCopy, EqualsAPlainCopyOfTheRange) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  aligned_vector<double> src(64);
  for (double& v : src) v = u(rng);
  for (std::size_t start = 0; start < 9; ++start)
    for (std::size_t count = 0; start + count <= 48; ++count) {
      aligned_vector<double> dst(64, -7.0);
      stream_copy(src.data() + start, dst.data() + start, count);
      stream_fence();
      for (std::size_t i = 0; i < dst.size(); ++i) {
        const double want = i >= start && i < start + count ? src[i] : -7.0;
        ASSERT_EQ(dst[i], want) << "start " << start << ", count " << count << ", element " << i;
      }
    }
}

// The paper's gas cells (20 along the section's x, 1, 7) over a scene's domain.
CellLattice paper_cells_over(const Scene& scene) {
  CellLattice g;
  for (int a = 0; a < 3; ++a) {
    g.n[a] = a == 0 ? 20 : a == 1 ? 1 : 7;
    g.lo[a] = scene.domain_lo[a];
    g.h[a] = scene.domain_length[a] / g.n[a];
    g.periodic[a] = scene.periodic[a];
  }
  return g;
}

// compute_porosity with kernels.simd on and off, on a random dense block in a
// periodic channel section with the paper's gas cells: the same cells per
// particle (the SIMD lanes keep the vol > 0 filter), and porosities and
// weights within 1e-14 (the lens tolerance above, summed over ~50 lenses per
// cell).
TEST(PorositySimd, MatchesScalarReference) {
  const Scene scene = channel_section_with_block(0.05, 1201, 9);  // not a multiple of a batch: a tail
  DemSystem dem(scene);
  const CellLattice g = paper_cells_over(scene);
  PorosityField scalar, simd;
  compute_porosity(dem.particles(), g, {PorosityModel::spherical_cell, 0.012, false}, scalar);
  compute_porosity(dem.particles(), g, {PorosityModel::spherical_cell, 0.012, true}, simd);
  ASSERT_EQ(simd.offsets, scalar.offsets);
  ASSERT_EQ(simd.cell, scalar.cell);
  double min_eps = 1.0;
  for (std::size_t c = 0; c < g.cells(); ++c) {
    EXPECT_NEAR(simd.porosity[c], scalar.porosity[c], 1e-14) << "cell " << c;
    min_eps = std::min(min_eps, scalar.porosity[c]);
  }
  EXPECT_LT(min_eps, 0.8);  // the block is dense enough for the lenses to matter
  for (std::size_t e = 0; e < scalar.weight.size(); ++e) EXPECT_NEAR(simd.weight[e], scalar.weight[e], 1e-14) << e;
}

// The porosity ahead runs its blocks on the gas task's thread alone
// (PorosityThreads::this_one), the porosity in turn on every thread: the
// fixed blocks give the same bits either way (CoupledSystem::porosity_ahead).
TEST(PorositySimd, OneThreadIsBitwiseEveryThread) {
  const Scene scene = channel_section_with_block(0.05, 1201, 9);
  DemSystem dem(scene);
  const CellLattice g = paper_cells_over(scene);
  tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  for (const bool simd : {false, true}) {
    PorosityField every, one;
    const PorosityOptions opt{PorosityModel::spherical_cell, 0.012, simd};
    compute_porosity(dem.particles(), g, opt, every, nullptr, PorosityThreads::all);
    // `one` reused as the time loop reuses its fields: first fewer entries (a
    // smaller sphere), then the other path, then this one with more entries
    compute_porosity(dem.particles(), g, {PorosityModel::spherical_cell, 0.006, simd}, one, nullptr,
                     PorosityThreads::this_one);
    const std::size_t fewer = one.cell.size();
    compute_porosity(dem.particles(), g, opt, one, nullptr, PorosityThreads::all);
    compute_porosity(dem.particles(), g, opt, one, nullptr, PorosityThreads::this_one);
    ASSERT_GT(every.cell.size(), dem.particles().size()) << "particles share cells: several blocks' runs";
    ASSERT_LT(fewer, every.cell.size());
    ASSERT_EQ(one.cell.size(), every.cell.size()) << simd;
    ASSERT_EQ(one.weight.size(), every.weight.size()) << simd;
    ASSERT_EQ(one.lens.size(), every.lens.size()) << simd;
    EXPECT_EQ(one.offsets, every.offsets) << simd;
    EXPECT_EQ(one.cell, every.cell) << simd;
    EXPECT_EQ(std::memcmp(one.weight.data(), every.weight.data(), every.weight.size() * sizeof(double)), 0) << simd;
    EXPECT_EQ(std::memcmp(one.lens.data(), every.lens.data(), every.lens.size() * sizeof(double)), 0) << simd;
    EXPECT_EQ(std::memcmp(one.porosity.data(), every.porosity.data(), every.porosity.size() * sizeof(double)), 0)
        << simd;
  }
}

// The coupling's block-wise forces (interpolation from per-cell gradients,
// SIMD β) against the per-particle formula evaluated here from the public
// pieces (compute_porosity, interpolate(), LsqGradient, scalar drag), for
// formulation I: f = f_d − V_p ∇P. The gas is held (gas.solve = false), so its
// state is the one the forces were computed from.
TEST(CoupledForces, BlockwiseMatchesPerParticleFormula) {
  const Scene scene = channel_section_with_block(0.02, 400, 5, R"(
[gas]
enabled = true
cells = [20, 1, 7]
start_time = 0.0
solve = false
)",
                                                 {"physics.gravity=true", "time.dt=2.5e-6"});
  DemSystem dem(scene);
  CoupledSystem coupled(dem, scene);
  coupled.run_steps(400);  // the particles fall and move: ε differs from the first coupling's
  coupled.couple();
  const ParticleStore& p = dem.particles();
  const CellLattice& g = coupled.lattice();
  const LsqGradient grad(g);
  const gas::GasState& s = coupled.gas().state();  // held since the first coupling
  const DragParams prm{scene.gas.density, scene.gas.viscosity};
  // ε as couple() builds it: the porosity plus the hand-back of its drift from
  // the first coupling's total (which the held gas still carries in s.eps)
  PorosityField pf;
  compute_porosity(p, g, {PorosityModel::spherical_cell, scene.gas.measuring_diameter}, pf);
  double ref_total = 0, total = 0, solid = 0;
  for (std::size_t c = 0; c < g.cells(); ++c) {
    ref_total += s.eps[c];
    total += pf.porosity[c];
    solid += 1.0 - pf.porosity[c];
  }
  std::vector<double> eps(g.cells());
  for (std::size_t c = 0; c < g.cells(); ++c)
    eps[c] = pf.porosity[c] + (ref_total - total) * (1.0 - pf.porosity[c]) / solid;
  const double G = s.mean_pressure_gradient;
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3d pos{p.x[i], p.y[i], p.z[i]};
    const Vec3d u{interpolate(g, grad, InterpolationModel::least_squares, s.u, pos), 0.0,
                  interpolate(g, grad, InterpolationModel::least_squares, s.w, pos)};
    const double e =
        std::clamp(interpolate(g, grad, InterpolationModel::least_squares, eps, pos), scene.gas.min_porosity, 1.0);
    int idx[3];
    const std::size_t c = cell_of(g, pos, idx);
    const Vec3d gradp = grad.gradient(s.p, c) + Vec3d{-G, 0.0, scene.gas.density * scene.gravity_vector[2]};
    const double r = p.radius[i];
    const Vec3d f = di_felice_drag(prm, r, e, u, {p.vx[i], p.vy[i], p.vz[i]}) - (4.0 / 3.0 * M_PI * r * r * r) * gradp;
    worst = std::max({worst, std::abs(f.x - p.fluid_fx[i]), std::abs(f.y - p.fluid_fy[i]),
                      std::abs(f.z - p.fluid_fz[i])});
    scale = std::max(scale, std::sqrt(norm2(f)));
  }
  ASSERT_GT(scale, 0.0);
  EXPECT_LT(worst, 1e-12 * scale) << "largest force " << scale << " N";
}

}  // namespace
}  // namespace slugflow
