// Building blocks of the CFD-DEM coupling (issue 4): exact sphere–sphere
// intersection, spherical-cell porosity with wall truncation and periodic
// images, conservative force spreading, and the Re_p → 0-safe Di Felice drag.
// References: Monte Carlo volume estimates written here (independent of the
// closed forms), and the drag formula of SPEC §4 evaluated literally.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "engine/coupling/interpolation.hpp"
#include "engine/coupling/porosity.hpp"
#include "kernels/drag.hpp"

namespace slugflow {
namespace {

constexpr double pi = std::numbers::pi;

// Monte Carlo: fraction of points of the cube around sphere a that lie in both spheres.
double monte_carlo_lens(double ra, double rb, double d, int samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-ra, ra);
  int hits = 0;
  for (int s = 0; s < samples; ++s) {
    const double x = u(rng), y = u(rng), z = u(rng);
    if (x * x + y * y + z * z <= ra * ra && (x - d) * (x - d) + y * y + z * z <= rb * rb) ++hits;
  }
  return 8 * ra * ra * ra * hits / samples;
}

TEST(SphereIntersection, MatchesMonteCarloAndItsLimits) {
  const double rm = 0.006, rp = 0.002;
  EXPECT_DOUBLE_EQ(sphere_intersection_volume(rm, rp, 0.0), 4.0 / 3.0 * pi * rp * rp * rp);
  EXPECT_DOUBLE_EQ(sphere_intersection_volume(rm, rp, 0.0039), 4.0 / 3.0 * pi * rp * rp * rp);
  EXPECT_EQ(sphere_intersection_volume(rm, rp, 0.008), 0.0);
  EXPECT_EQ(sphere_intersection_volume(rm, rp, 0.0081), 0.0);
  // continuous at both ends of the lens range (relative 1e-6 over a 1e-9 m step)
  const double full = 4.0 / 3.0 * pi * rp * rp * rp;
  EXPECT_NEAR(sphere_intersection_volume(rm, rp, 0.004 + 1e-9), full, 1e-6 * full);
  EXPECT_NEAR(sphere_intersection_volume(rm, rp, 0.008 - 1e-9), 0.0, 1e-6 * full);
  // the lens against 2e6 Monte Carlo samples: 4 standard errors
  for (double d : {0.0045, 0.006, 0.007}) {
    const int n = 2'000'000;
    const double mc = monte_carlo_lens(rp, rm, d, n, 3);  // sample in the small sphere's cube
    const double cube = 8 * rp * rp * rp;
    const double p = mc / cube;
    const double sigma = cube * std::sqrt(p * (1 - p) / n);
    EXPECT_NEAR(sphere_intersection_volume(rm, rp, d), mc, 4 * sigma + 1e-15) << d;
  }
}

// The paper's channel lattice: 180 x 1 x 7 cells over 1.8 x 0.013 x 0.05 m,
// periodic in x and y (y: particles periodic, gas one cell), walls in z.
CellLattice paper_lattice() {
  CellLattice g;
  g.n[0] = 180;
  g.n[1] = 1;
  g.n[2] = 7;
  g.h[0] = 0.01;
  g.h[1] = 0.013;
  g.h[2] = 0.05 / 7;
  g.periodic[0] = g.periodic[1] = true;
  return g;
}

TEST(Porosity, EmptyDomainIsOneAndSpheresAreCutByTheWalls) {
  const CellLattice g = paper_lattice();
  ParticleStore none;
  PorosityField f;
  compute_porosity(none, g, {}, f);
  for (double e : f.porosity) EXPECT_EQ(e, 1.0);
  // ΔV_sphere of the bottom cell (centre 3.57 mm above the wall, R = 6 mm) is
  // the sphere less the cap below z = 0: V − π t²(3R − t)/3 with t = R − z_c.
  const double r = 0.006, zc = 0.5 * 0.05 / 7, t = r - zc;
  const double expected = 4.0 / 3.0 * pi * r * r * r - pi * t * t * (3 * r - t) / 3.0;
  EXPECT_NEAR(f.measuring_volume[g.index(0, 0, 0)], expected, 1e-15);
  EXPECT_NEAR(f.measuring_volume[g.index(5, 0, 6)], expected, 1e-15);  // top cell, by symmetry
  EXPECT_NEAR(f.measuring_volume[g.index(5, 0, 3)], 4.0 / 3.0 * pi * r * r * r, 1e-15);
  // SPEC §1: the spherical cell of 3 d has 9.05e-7 m³
  EXPECT_NEAR(f.measuring_volume[g.index(5, 0, 3)], 9.05e-7, 0.005e-7);
}

// A simple-cubic packing (spacing 4.4 mm) through a fully periodic box: every
// cell's ε against a Monte Carlo estimate of the void fraction of its measuring
// sphere, with particle membership tested by brute force over all periodic
// images (independent of the lens formula and of the cell search).
TEST(Porosity, RegularPackingMatchesMonteCarlo) {
  CellLattice g;
  const double a = 0.0044, r = 0.002;
  const int m = 8;  // 8 lattice spacings per side
  for (int ax = 0; ax < 3; ++ax) {
    g.n[ax] = 4;
    g.h[ax] = m * a / 4;
    g.periodic[ax] = true;
  }
  ParticleStore p;
  for (int k = 0; k < m; ++k)
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) p.add((i + 0.3) * a, (j + 0.6) * a, (k + 0.1) * a, r, 922.0);
  PorosityField f;
  compute_porosity(p, g, {PorosityModel::spherical_cell, 0.012}, f);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.006, 0.006);
  const double len = m * a;
  auto in_particle = [&](double x, double y, double z) {
    for (std::size_t q = 0; q < p.size(); ++q) {
      auto mi = [len](double d) { return d - len * std::round(d / len); };
      const double dx = mi(x - p.x[q]), dy = mi(y - p.y[q]), dz = mi(z - p.z[q]);
      if (dx * dx + dy * dy + dz * dz <= r * r) return true;
    }
    return false;
  };
  for (int c : {0, 21, 42, 63}) {
    const int i = c % 4, j = (c / 4) % 4, k = c / 16;
    const double cx = g.centre(0, i), cy = g.centre(1, j), cz = g.centre(2, k);
    int inside = 0, solid = 0;
    while (inside < 40000) {
      const double x = u(rng), y = u(rng), z = u(rng);
      if (x * x + y * y + z * z > 0.006 * 0.006) continue;
      ++inside;
      solid += in_particle(cx + x, cy + y, cz + z);
    }
    const double phi = static_cast<double>(solid) / inside;
    const double sigma = std::sqrt(phi * (1 - phi) / inside);
    EXPECT_NEAR(1.0 - f.porosity[c], phi, 4 * sigma) << "cell " << c;
  }
  // the lattice's solid fraction, π d³ / (6 a³) = 0.393, is what the cells see on average
  double mean = 0;
  for (double e : f.porosity) mean += (1 - e) / f.porosity.size();
  EXPECT_NEAR(mean, pi * 8 * r * r * r / (6 * a * a * a), 0.02);
}

// The cell search against a brute-force sum: every cell's solid volume is Σ over
// all particles and all their periodic images (−1, 0, +1 periods per periodic
// axis: SPEC §4, "periodic images count") of the exact lens with the cell's
// measuring sphere, no cell search at all. On the paper's lattice and `thin`
// (one 13 mm y cell, reach 7.5 mm) a particle near y = 0 or 13 mm reaches a
// centre through both of its y images (a review found the search took the
// nearest only). Particles are placed anywhere in the
// box, on cell faces and centres, on the reach boundary, and a little outside
// the periodic extent (positions drift up to skin/2 past it between neighbour
// builds). Lattices: the paper's (x periodic, one periodic y cell, z bounded),
// a fully periodic one whose reach spans the whole period along y, and one
// with a bounded axis of two 6.5 mm cells, fewer than a reach can span (the
// search's stencil is then the whole axis and must start at cell 0: a review
// found it started below 0 and missed the top cell).
// Tolerance 1e-11 of a particle's volume (1.4e-19 m³) per cell: the two sums
// differ only in how a centre distance is rounded (δd of a few ulp of the box,
// 1e-17 to 4e-16 m), which moves a lens by at most π r² δd ≤ 3e-21 m³, summed
// over the 5 to 170 particles a cell sees here; a cell missed by the search
// costs far more (the particles placed 1e-5 of the reach inside a centre's
// reach have lenses of ~2e-17 m³, one a cell further in ~1e-9 m³).
TEST(Porosity, CellSearchFindsEveryLensOfABruteForceSum) {
  CellLattice small;
  small.n[0] = 5, small.n[1] = 2, small.n[2] = 4;
  small.h[0] = 0.009, small.h[1] = 0.008, small.h[2] = 0.011;
  small.periodic[0] = small.periodic[1] = small.periodic[2] = true;
  CellLattice thin;
  thin.n[0] = 6, thin.n[1] = 1, thin.n[2] = 2;
  thin.h[0] = 0.01, thin.h[1] = 0.013, thin.h[2] = 0.0065;
  thin.periodic[0] = thin.periodic[1] = true;
  for (const CellLattice& g : {paper_lattice(), small, thin}) {
    const double len[3] = {g.n[0] * g.h[0], g.n[1] * g.h[1], g.n[2] * g.h[2]};
    std::mt19937_64 rng(17);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    ParticleStore p;
    // r = 2.5 mm: the reach (8.5 mm) exceeds half of `small`'s 16 mm y period
    // too, so a far image is summed on an axis of two cells as well as of one
    const double r = 0.0025, rm = 0.006;
    for (int q = 0; q < 3001; ++q) {  // not a multiple of a batch: compute_porosity's tail
      double x[3];
      for (int a = 0; a < 3; ++a) {
        const double pick = u(rng), cell = std::floor(u(rng) * g.n[a]);
        if (pick < 0.2) x[a] = cell * g.h[a];                            // on a cell face
        else if (pick < 0.35) x[a] = (cell + 0.5) * g.h[a];              // on a centre
        else if (pick < 0.5)  // just inside the reach of a centre, on either side
          x[a] = (cell + 0.5) * g.h[a] + (pick < 0.425 ? 1 : -1) * (rm + r) * (1 - 1e-5);
        else if (pick < 0.6) x[a] = -0.0015 * u(rng);                    // just below the extent
        else if (pick < 0.7) x[a] = len[a] + 0.0015 * u(rng);            // just above it
        else x[a] = u(rng) * len[a];
        if (!g.periodic[a]) x[a] = std::clamp(x[a], r, len[a] - r);
      }
      p.add(x[0], x[1], x[2], r, 922.0);
    }
    PorosityField f;
    compute_porosity(p, g, {PorosityModel::spherical_cell, 2 * rm}, f);
    const double vp = 4.0 / 3.0 * pi * r * r * r;
    for (int k = 0; k < g.n[2]; ++k)
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i) {
          const double c[3] = {g.centre(0, i), g.centre(1, j), g.centre(2, k)};
          double solid = 0;
          for (std::size_t q = 0; q < p.size(); ++q) {
            const double x[3] = {p.x[q], p.y[q], p.z[q]};
            for (int ix = -1; ix <= 1; ++ix)
              for (int iy = -1; iy <= 1; ++iy)
                for (int iz = -1; iz <= 1; ++iz) {
                  const int shift[3] = {ix, iy, iz};
                  double d2 = 0;
                  bool image = true;
                  for (int a = 0; a < 3; ++a) {
                    image = image && (g.periodic[a] || shift[a] == 0);
                    const double d = x[a] + shift[a] * len[a] - c[a];
                    d2 += d * d;
                  }
                  if (image) solid += sphere_intersection_volume(rm, r, std::sqrt(d2));
                }
          }
          EXPECT_NEAR(f.solid_volume[g.index(i, j, k)], solid, 1e-11 * vp) << "cell " << i << " " << j << " " << k;
        }
  }
}

// Σ_c F_c V_c = Σ_i f_i to round-off: the exchange obeys Newton's third law.
TEST(Porosity, SpreadForcesAreExactlyConservative) {
  const CellLattice g = paper_lattice();
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ParticleStore p;
  for (int q = 0; q < 2000; ++q) p.add(1.8 * u(rng), 0.013 * u(rng), 0.002 + 0.046 * u(rng), 0.002, 922.0);
  for (auto model : {PorosityModel::spherical_cell, PorosityModel::centroid}) {
    PorosityField f;
    compute_porosity(p, g, {model, 0.012}, f);
    std::vector<double> fx(p.size()), fy(p.size()), fz(p.size());
    double sx = 0, sy = 0, sz = 0, scale = 0;
    for (std::size_t q = 0; q < p.size(); ++q) {
      fx[q] = u(rng) - 0.3;
      fy[q] = u(rng) - 0.5;
      fz[q] = u(rng) - 0.7;
      sx += fx[q];
      sy += fy[q];
      sz += fz[q];
      scale += std::abs(fx[q]) + std::abs(fy[q]) + std::abs(fz[q]);
    }
    std::vector<double> Fx(g.cells()), Fy(g.cells()), Fz(g.cells());
    spread_particle_forces(f, g, fx, fy, fz, Fx, Fy, Fz);
    {  // without Fy (a gas without y momentum): x and z the same bits
      std::vector<double> Gx(g.cells(), 1.0), Gz(g.cells(), 1.0);
      spread_particle_forces(f, g, fx, fy, fz, Gx, {}, Gz);
      EXPECT_EQ(Gx, Fx);
      EXPECT_EQ(Gz, Fz);
    }
    double tx = 0, ty = 0, tz = 0;
    for (std::size_t c = 0; c < g.cells(); ++c) {
      tx += Fx[c] * g.cell_volume();
      ty += Fy[c] * g.cell_volume();
      tz += Fz[c] * g.cell_volume();
    }
    EXPECT_NEAR(tx, sx, 1e-13 * scale);
    EXPECT_NEAR(ty, sy, 1e-13 * scale);
    EXPECT_NEAR(tz, sz, 1e-13 * scale);
    // every particle's weights sum to one
    for (std::size_t q = 0; q < p.size(); ++q) {
      double s = 0;
      for (std::int32_t e = f.offsets[q]; e < f.offsets[q + 1]; ++e) s += f.weight[e];
      EXPECT_NEAR(s, 1.0, 1e-14);
    }
  }
}

// The SPEC §4 formula written literally (singular at Re_p = 0).
double literal_beta(const DragParams& p, double radius, double eps, double w) {
  const double re = 2 * p.gas_density * radius * eps * w / p.gas_viscosity;
  const double cd0 = std::pow(0.63 + 4.8 / std::sqrt(re), 2);
  const double chi = 3.7 - 0.65 * std::exp(-std::pow(1.5 - std::log10(re), 2) / 2);
  return 0.5 * cd0 * p.gas_density * pi * radius * radius * eps * eps * w * std::pow(eps, -chi);
}

TEST(DiFeliceDrag, EqualsTheLiteralFormulaAndStaysFiniteAtZeroSlip) {
  const DragParams p;  // air, η as the paper's table
  for (double eps : {0.4, 0.7, 1.0})
    for (double w : {1e-4, 1e-2, 0.5, 2.0, 20.0})
      EXPECT_NEAR(di_felice_beta(p, 0.002, eps, w), literal_beta(p, 0.002, eps, w),
                  1e-13 * literal_beta(p, 0.002, eps, w))
          << eps << " " << w;
  // Re_p → 0: finite, continuous, and the Stokes-like limit 5.76 π η R ε^{1−3.7}
  for (double eps : {0.4, 1.0}) {
    const double b0 = di_felice_beta(p, 0.002, eps, 0.0);
    ASSERT_TRUE(std::isfinite(b0));
    EXPECT_NEAR(b0, 5.76 * pi * p.gas_viscosity * 0.002 * std::pow(eps, 1 - 3.7), 1e-12 * b0);
    EXPECT_NEAR(di_felice_beta(p, 0.002, eps, 1e-12), b0, 1e-4 * b0);
    const Vec3d f = di_felice_drag(p, 0.002, eps, {1, 2, 3}, {1, 2, 3});
    EXPECT_EQ(f.x, 0.0);
    EXPECT_EQ(f.z, 0.0);
  }
}


// Eq. 5 with the weighted least-squares gradient reproduces linear fields
// exactly (to round-off) everywhere, wall cells included; in 2D (one cell in y)
// the y gradient is zero. Nearest-cell returns the cell value.
TEST(Interpolation, LeastSquaresIsExactForLinearFields) {
  for (int ny : {1, 5}) {
    CellLattice g;
    g.n[0] = 12;
    g.n[1] = ny;
    g.n[2] = 7;
    g.h[0] = 0.01;
    g.h[1] = 0.013 / ny;
    g.h[2] = 0.05 / 7;
    const LsqGradient grad(g);
    auto field = [&](double x, double y, double z) { return 3.0 + 20.0 * x - (ny > 1 ? 7.0 * y : 0.0) + 41.0 * z; };
    std::vector<double> phi(g.cells());
    for (int k = 0; k < g.n[2]; ++k)
      for (int j = 0; j < g.n[1]; ++j)
        for (int i = 0; i < g.n[0]; ++i) phi[g.index(i, j, k)] = field(g.centre(0, i), g.centre(1, j), g.centre(2, k));
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int s = 0; s < 500; ++s) {
      const Vec3d pos{0.12 * u(rng), 0.013 * u(rng), 0.05 * u(rng)};
      const double exact = field(pos.x, ny > 1 ? pos.y : g.centre(1, 0), pos.z);
      EXPECT_NEAR(interpolate(g, grad, InterpolationModel::least_squares, phi, pos), exact, 1e-12) << ny;
      int idx[3];
      const std::size_t c = cell_of(g, pos, idx);
      EXPECT_EQ(interpolate(g, grad, InterpolationModel::nearest_cell, phi, pos), phi[c]);
    }
  }
}

// LsqGradient::gradients (by axis, in pieces of a row) against gradient() (the
// neighbour list, per cell) on every cell: equal to the last bit (== also takes
// a −0 for +0, the one difference the sums allow). Lattices: the paper's 2D
// grid; 3D with walls in y and z; a periodic axis of 2 cells (whose high
// neighbour is the low one, listed once); a bounded x; a single x cell (each
// row one cell, both of its ends), bounded and periodic; a periodic x of 2
// cells. Ranges split at cells that are not row ends, and a range of one cell
// at a row end (clamped to the lattice: empty where it has fewer cells).
TEST(Interpolation, GradientsByAxisEqualTheNeighbourList) {
  std::vector<CellLattice> lattices;
  lattices.push_back(paper_lattice());
  CellLattice g3;
  g3.n[0] = 9, g3.n[1] = 4, g3.n[2] = 5;
  g3.h[0] = 0.01, g3.h[1] = 0.004, g3.h[2] = 0.007;
  g3.periodic[0] = true;
  lattices.push_back(g3);
  CellLattice two = g3;
  two.n[1] = 2;
  two.periodic[1] = true;
  lattices.push_back(two);
  CellLattice bounded = g3;
  bounded.n[0] = 70;
  bounded.periodic[0] = false;
  lattices.push_back(bounded);
  CellLattice one_x = g3;
  one_x.n[0] = 1;
  one_x.periodic[0] = false;
  lattices.push_back(one_x);
  one_x.periodic[0] = true;
  lattices.push_back(one_x);
  CellLattice two_x = g3;
  two_x.n[0] = 2;
  lattices.push_back(two_x);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (std::size_t t = 0; t < lattices.size(); ++t) {
    const CellLattice& g = lattices[t];
    const LsqGradient grad(g);
    const std::size_t nc = g.cells();
    std::vector<double> phi(nc);
    for (double& v : phi) v = u(rng);
    const std::size_t nx = static_cast<std::size_t>(g.n[0]);
    const std::vector<std::pair<std::size_t, std::size_t>> splits = {{0, nc},      {0, 5}, {5, nx + 3}, {nx + 3, nc},
                                                                     {nx - 1, nx}, {0, 1}, {nc - 1, nc}};
    for (auto [b, e] : splits) {
      b = std::min(b, nc), e = std::clamp(e, b, nc);
      std::vector<Vec3d> out(nc, Vec3d{-7.0, -7.0, -7.0});
      grad.gradients(phi, out.data(), b, e);
      for (std::size_t c = 0; c < nc; ++c) {
        const Vec3d want = c >= b && c < e ? grad.gradient(phi, c) : Vec3d{-7.0, -7.0, -7.0};
        const std::string where = "lattice " + std::to_string(t) + ", cell " + std::to_string(c) + ", range [" +
                                  std::to_string(b) + ", " + std::to_string(e) + ")";
        EXPECT_EQ(out[c].x, want.x) << where;
        EXPECT_EQ(out[c].y, want.y) << where;
        EXPECT_EQ(out[c].z, want.z) << where;
      }
    }
  }
}

// On a periodic axis the neighbour across the boundary is used at its image
// distance: a field linear in z but periodic in x is exact at x near 0 and L.
TEST(Interpolation, PeriodicNeighboursUseTheirImage) {
  CellLattice g = paper_lattice();
  const LsqGradient grad(g);
  std::vector<double> phi(g.cells());
  for (int k = 0; k < 7; ++k)
    for (int i = 0; i < 180; ++i) phi[g.index(i, 0, k)] = std::cos(2 * pi * g.centre(0, i) / 1.8) + 5 * g.centre(2, k);
  for (double x : {0.001, 1.799, 0.9}) {
    const double got = interpolate(g, grad, InterpolationModel::least_squares, phi, {x, 0.006, 0.02});
    // second-order accurate in x: error ≤ h²/2 |φ''| = 0.5e-4 (2π/1.8)² ≈ 6e-4
    EXPECT_NEAR(got, std::cos(2 * pi * x / 1.8) + 5 * 0.02, 7e-4) << x;
  }
}

}  // namespace
}  // namespace slugflow
