// The coupled CFD-DEM step (issue 4) on cases with an independent answer.
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "engine/coupling/copy_tuner.hpp"
#include "engine/coupling/coupled.hpp"
#include "engine/memory.hpp"
#include "engine/scene.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

constexpr double pi = std::numbers::pi;

// A periodic box of 12 x 3 x 12 lattice spacings a = 13/3 mm (x and z of
// length 12 a, y the paper's 13 mm), walls at z = 0 and 12 a, gas from t = 0
// at 0.5 m/s superficial; `extra` adds the gas grid and any other keys.
constexpr double kBedSpacing = 0.013 / 3, kBedLength = 12 * kBedSpacing;
Scene bed_scene(std::vector<std::string> extra) {
  std::vector<std::string> keys = {
      "domain.length=[" + std::to_string(kBedLength) + ", 0.013, " + std::to_string(kBedLength) + "]",
      "domain.periodic=[true, true, false]", "walls[1].position=" + std::to_string(kBedLength), "time.dt=2e-5",
      "gas.enabled=true", "gas.superficial_velocity=0.5", "gas.start_time=0.0"};
  keys.insert(keys.end(), extra.begin(), extra.end());
  return test::test_scene(keys, test::z_walls);
}

// A fixed simple-cubic bed (spacing a = 13/3 mm) filling a periodic box of
// 4 x 1 x 4 gas cells of 13 mm, each cell holding the same 3 x 3 x 3 block of
// the lattice, so ε is uniform; symmetry planes top and bottom, no gravity.
// At steady state the gas moves uniformly at U/ε and, for set I, the x momentum
// balance of the gas per unit volume is 0 = G − n (f_d + V_p G), so
//   G = n f_d / (1 − n V_p),  f_d = β_DiFelice(ε, U/ε) U/ε,
// evaluated here from the drag formula; the engine's G comes out of its
// flowrate-constrained periodic solve. Set II (−ε∇P in the gas, Σ f_d to it)
// gives ε G = n f_d with the same f_d.
double fixed_bed_pressure_gradient(const std::string& formulation, double& predicted) {
  const double a = kBedSpacing, len = kBedLength;
  const Scene scene = bed_scene({"gas.cells=[4, 1, 4]", "gas.z_boundaries=\"symmetry\"",
                                 "gas.formulation=\"" + formulation + "\"", "gas.tolerance=1e-9",
                                 "gas.max_iterations=2000"});
  ParticleStore p;
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 12; ++i) {
        const std::size_t q = p.add((i + 0.5) * a, (j + 0.5) * a, (k + 0.5) * a, 0.002, 922.0);
        p.fix(q);
      }
  DemSystem dem(scene, std::move(p));
  CoupledSystem coupled(dem, scene);
  coupled.run_steps(800);  // 16 ms ≫ the gas relaxation time ρε/(nβ) ≈ 1.5 ms

  const auto& eps = coupled.porosity().porosity;
  const double eps_m = eps[0];
  for (double e : eps) EXPECT_NEAR(e, eps_m, 1e-12) << "the bed must look uniform to every cell";
  const double volume = len * 0.013 * len;
  const double n = 432 / volume, vp = 4.0 / 3.0 * pi * 8e-9;
  const double w = 0.5 / eps_m;  // interstitial slip
  const DragParams drag{1.205, 1.0e-5};
  const double fd = di_felice_beta(drag, 0.002, eps_m, w) * w;
  predicted = formulation == "I" ? n * fd / (1 - n * vp) : n * fd / eps_m;
  // the gas is uniform at U/ε
  for (double u : coupled.gas().state().u) EXPECT_NEAR(u, w, 1e-6 * w);
  return coupled.gas().state().mean_pressure_gradient;
}

TEST(CoupledFixedBed, PressureDropEqualsSummedDiFeliceDragSetI) {
  double predicted = 0;
  const double G = fixed_bed_pressure_gradient("I", predicted);
  std::printf("  set I: G = %.6f Pa/m, predicted %.6f Pa/m\n", G, predicted);
  EXPECT_NEAR(G, predicted, 1e-7 * predicted);
}

TEST(CoupledFixedBed, PressureDropEqualsSummedDiFeliceDragSetII) {
  double predicted = 0;
  const double G = fixed_bed_pressure_gradient("II", predicted);
  std::printf("  set II: G = %.6f Pa/m, predicted %.6f Pa/m\n", G, predicted);
  EXPECT_NEAR(G, predicted, 1e-7 * predicted);
}


// Near packing the drag law is out of its range: the coupling stops with an
// error naming the bound instead of running on (the slug scene's bed reaches
// ε ≈ 0.34 in its cells; a bound of 0.5 must trip at the first coupling step).
TEST(CoupledGuards, PorosityBelowTheBoundStopsWithAClearError) {
  const Scene scene = load_scene(std::string(SLUGFLOW_SOURCE_DIR) + "/scenes/slug.toml",
                                 {"gas.min_porosity=0.5", "gas.start_time=0.0"});
  DemSystem dem(scene);
  CoupledSystem coupled(dem, scene);
  try {
    coupled.step();
    FAIL() << "no StabilityError";
  } catch (const StabilityError& e) {
    EXPECT_NE(std::string(e.what()).find("gas.min_porosity = 0.5"), std::string::npos) << e.what();
  }
}

// A gas state gone non-finite stops the run naming it (not as "did not
// converge" after max_iterations with a residual of nan): one cell's pressure
// set to NaN between two coupling steps.
TEST(CoupledGuards, ANonFiniteGasStateStopsWithAClearError) {
  const Scene scene = load_scene(std::string(SLUGFLOW_SOURCE_DIR) + "/scenes/slug.toml", {"gas.start_time=0.0"});
  DemSystem dem(scene);
  CoupledSystem coupled(dem, scene);
  coupled.step();
  coupled.gas().state().p[100] = std::nan("");
  try {
    coupled.run_steps(2);
    FAIL() << "no StabilityError";
  } catch (const StabilityError& e) {
    EXPECT_NE(std::string(e.what()).find("gas solve produced non-finite velocities at step "), std::string::npos)
        << e.what();
  }
}

// The least-squares interpolation extrapolates ε to a particle from its cell's
// value and gradient, which can fall below every cell's ε; the sampling clamps
// it at gas.min_porosity, and the coupling counts those samples (the run warns
// and summary.json reports them). On the slug's first coupling step the cells'
// minimum is ≈ 0.3614 (the min_porosity column of series.csv): with the bound
// at 0.36 no cell trips the guard but ~3.5 % of the samples extrapolate below it
// (measured: 388 per step). Nearest-cell sampling takes the cell's own ε ≥ the
// bound, so it never clamps; the scalar sampling counts as the SIMD one does.
TEST(CoupledGuards, InterpolatedPorosityHeldAtTheBoundIsCounted) {
  auto clamped_after_one_step = [](std::vector<std::string> extra) {
    std::vector<std::string> keys = {"gas.min_porosity=0.36", "gas.start_time=0.0"};
    keys.insert(keys.end(), extra.begin(), extra.end());
    const Scene scene = load_scene(std::string(SLUGFLOW_SOURCE_DIR) + "/scenes/slug.toml", keys);
    DemSystem dem(scene);
    CoupledSystem coupled(dem, scene);
    coupled.step();
    EXPECT_GE(coupled.stats().min_porosity, 0.36);  // every cell passes the guard
    return coupled.stats().porosity_clamped_samples;
  };
  const std::int64_t simd = clamped_after_one_step({});
  EXPECT_GT(simd, 100);
  EXPECT_LT(simd, 1100);  // a few per cent of the 11 000 samples
  EXPECT_EQ(clamped_after_one_step({"kernels.simd=false"}), simd);
  EXPECT_EQ(clamped_after_one_step({"gas.interpolation=\"nearest_cell\""}), 0);
  EXPECT_EQ(clamped_after_one_step({"gas.min_porosity=0.2"}), 0);
}

// A single sphere settling in still gas held fixed (gas.solve = false, one-way),
// centroid porosity and nearest-cell interpolation, so the porosity it sees is
// exactly ε = 1 − V_p / V_cell. A viscous gas (η = 0.1 Pa s) keeps Re_p ≈ 0.004,
// in the Re_p → 0 regime of the drag law. Terminal velocity from the force
// balance solved here by bisection: (m − ρf V_p) g = β(ε, v) v, with the drag
// evaluated from SPEC §4's formula written literally (no engine code). 0.1 %.
TEST(CoupledSettling, SingleSphereReachesTheDiFeliceTerminalVelocity) {
  const Scene scene = test::test_scene(
      {"domain.length=[0.1, 0.013, 0.05]", "domain.periodic=[true, true, false]", "walls[1].position=0.05",
       "physics.gravity=true", "time.dt=2e-5", "gas.enabled=true", "gas.cells=[10, 1, 5]", "gas.start_time=0.0",
       "gas.superficial_velocity=0.0", "gas.solve=false", "gas.porosity=\"centroid\"",
       "gas.interpolation=\"nearest_cell\"", "gas.viscosity=0.1"},
      test::z_walls);
  ParticleStore p;
  p.add(0.055, 0.0065, 0.0478, 0.002, 922.0);
  DemSystem dem(scene, std::move(p));
  CoupledSystem coupled(dem, scene);
  coupled.run_steps(4000);  // 0.08 s ≈ 9 relaxation times m/β: within 1e-4 of terminal
  const double vz = dem.particles().vz[0];
  ASSERT_GT(dem.particles().z[0], 0.04) << "must stay in its gas cell (z in [0.04, 0.05))";

  const double r = 0.002, vp = 4.0 / 3.0 * std::numbers::pi * r * r * r, m = 922.0 * vp;
  const double eps = 1.0 - vp / (0.01 * 0.013 * 0.01);
  auto literal_beta = [&](double w) {
    const double re = 2 * 1.205 * r * eps * w / 0.1;
    const double cd0 = std::pow(0.63 + 4.8 / std::sqrt(re), 2);
    const double chi = 3.7 - 0.65 * std::exp(-std::pow(1.5 - std::log10(re), 2) / 2);
    return 0.5 * cd0 * 1.205 * std::numbers::pi * r * r * eps * eps * w * std::pow(eps, -chi);
  };
  const double weight = (m - 1.205 * vp) * 9.81;
  double lo = 1e-6, hi = 10;
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (literal_beta(mid) * mid < weight ? lo : hi) = mid;
  }
  const double vt = 0.5 * (lo + hi);
  std::printf("  terminal velocity: engine %.6f m/s, force balance %.6f m/s (eps = %.4f)\n", -vz, vt, eps);
  EXPECT_NEAR(-vz, vt, 0.001 * vt);
}

// Every position, velocity and spin of a and b bitwise equal (with
// `fluid_force`, also the x and z fluid force), the first difference named.
void expect_same_particles(const ParticleStore& a, const ParticleStore& b, const std::string& where, bool fluid_force) {
  ASSERT_EQ(a.size(), b.size()) << where;
  decltype(ParticleStore::x) ParticleStore::*const fields[] = {
      &ParticleStore::x,  &ParticleStore::y,        &ParticleStore::z,       &ParticleStore::vx,
      &ParticleStore::vy, &ParticleStore::vz,       &ParticleStore::wx,      &ParticleStore::wy,
      &ParticleStore::wz, &ParticleStore::fluid_fx, &ParticleStore::fluid_fz};
  const char* names[] = {"x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "fluid_fx", "fluid_fz"};
  for (std::size_t q = 0; q < (fluid_force ? 11u : 9u); ++q)
    for (std::size_t i = 0; i < a.size(); ++i)
      ASSERT_EQ((a.*fields[q])[i], (b.*fields[q])[i]) << where << ", particle " << i << ", " << names[q];
}

// gas.concurrent (the default) solves the gas on a task while the DEM step
// runs. The two read and write disjoint data, so the run must be bitwise the
// run with the phases in turn: every particle field and the gas after 300
// coupled steps on 2 threads, with neighbour rebuilds (and their Morton
// re-sorts) falling inside the overlapped steps (a 2 µm skin). Both fuse the
// DEM step's first half-kick and drift into the drag loop (overlapped: the
// blocks of the time loop's thread; the others are kicked after the drag
// phase), so both must also equal the unfused order: the whole coupling step
// (couple()), then a whole DEM step (DemSystem::step, whose kick-drift is its
// own loop). Which blocks the other thread takes varies from run to run, so
// the overlapped order with no block fused pins the path after the drag phase.
// The overlapped step hands data between the threads through streamed copies
// or not, as its tuner chooses (copy_tuner.hpp): both ways forced, and the
// tuner's own run (which tries both), must give the same bits too. With the
// copies, a step samples from the last step's copies of x (unless it rebuilt)
// and of v.
TEST(CoupledConcurrentGas, BitwiseEqualToThePhasesInTurn) {
  tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  enum class Order { concurrent, concurrent_kick_after, concurrent_mixed, copies, no_copies, in_turn, unfused };
  auto run = [](Order order) {
    auto o = test::small_slug_overrides();
    const bool concurrent = order != Order::in_turn && order != Order::unfused;
    o.push_back(std::string("gas.concurrent=") + (concurrent ? "true" : "false"));
    o.push_back("neighbor.skin=2e-6");
    const Scene scene = load_scene("builtin:slug", o);
    auto dem = std::make_unique<DemSystem>(scene);
    auto coupled = std::make_unique<CoupledSystem>(*dem, scene);
    coupled->fuse_kick_drift_in_drag(order == Order::concurrent_kick_after ? 0
                                     : order == Order::concurrent_mixed    ? 2
                                                                           : 1);
    if (order == Order::copies || order == Order::no_copies) coupled->force_streamed_copies(order == Order::copies);
    coupled->step();  // turns the gas and the fluid force on (the unfused order then couples every step by hand)
    for (int k = 1; k < 300; ++k) {
      if (order != Order::unfused) {
        coupled->step();
        continue;
      }
      coupled->couple();
      dem->step();
    }
    return std::pair{std::move(dem), std::move(coupled)};
  };
  const auto [dem_on, gas_on] = run(Order::concurrent);
  EXPECT_GE(dem_on->neighbor_builds(), 3);
  // the tuner tried the other way at least once (its first trial ends after ~65 timed steps)
  EXPECT_GE(gas_on->copy_tuner().trials(), 1);
  EXPECT_GT(gas_on->streamed_copy_steps(), 0);
  EXPECT_LT(gas_on->streamed_copy_steps(), 300);
  for (const Order other : {Order::concurrent_kick_after, Order::concurrent_mixed, Order::copies, Order::no_copies,
                            Order::in_turn, Order::unfused}) {
    const auto [dem_off, gas_off] = run(other);
    const char* name = other == Order::in_turn            ? "in turn"
                       : other == Order::unfused          ? "unfused"
                       : other == Order::concurrent_mixed ? "mixed"
                       : other == Order::copies           ? "streamed copies"
                       : other == Order::no_copies        ? "no streamed copies"
                                                          : "kicked after";
    if (other == Order::copies) {
      EXPECT_EQ(gas_off->streamed_copy_steps(), 300) << name;
      // the sampling read the last step's copies of x and v, but at the first step and (x) after a
      // rebuild: 299 − (builds − 1 − [the last step rebuilt]) steps, the first build at the start
      const std::int64_t builds = dem_off->neighbor_builds();
      EXPECT_EQ(gas_off->reused_copies().velocities, 299) << name;
      EXPECT_GE(gas_off->reused_copies().positions, 300 - builds) << name;
      EXPECT_LE(gas_off->reused_copies().positions, 301 - builds) << name;
      EXPECT_LT(gas_off->reused_copies().positions, 299) << name;
    }
    if (other == Order::no_copies) {
      EXPECT_EQ(gas_off->streamed_copy_steps(), 0) << name;
    }
    // overlapped, every block kicked after the drag phase (6 blocks of 256 particles, 300 steps); mixed: at
    // least the odd blocks (3 a step, more when the other thread takes even ones); in turn: none
    if (other == Order::concurrent_kick_after) {
      EXPECT_EQ(gas_off->blocks_kicked_after_drag(), 6 * 300) << name;
    }
    if (other == Order::concurrent_mixed) {
      EXPECT_GE(gas_off->blocks_kicked_after_drag(), 3 * 300) << name;
      EXPECT_LT(gas_off->blocks_kicked_after_drag(), 6 * 300) << name;  // (block 0 is this thread's at first)
    }
    if (other == Order::in_turn) {
      EXPECT_EQ(gas_off->blocks_kicked_after_drag(), 0) << name;
    }
    expect_same_particles(dem_on->particles(), dem_off->particles(), name, true);
    EXPECT_EQ(gas_on->gas().state().u, gas_off->gas().state().u) << name;
    EXPECT_EQ(gas_on->gas().state().p, gas_off->gas().state().p) << name;
    EXPECT_EQ(gas_on->pressure_drop(), gas_off->pressure_drop()) << name;
  }
  EXPECT_GT(gas_on->pressure_drop(), 0.0);
}

// CopyTuner's schedule on synthetic step times: the choice the faster mean
// keeps, both ways round, and the trial's first step untimed (a huge time there
// must not decide). Period 10, trial 4, first period 6.
TEST(CopyTuner, KeepsTheFasterWayAndSkipsTheFirstStepOfATrial) {
  for (const bool copies_faster : {true, false}) {
    CopyTuner t(10, 4, 6);
    EXPECT_TRUE(t.copies());  // starts with the copies
    for (int step = 0; step < 200; ++step) {
      const bool c = t.copies();
      t.record(c == copies_faster ? 1.0 : 1.1);
    }
    EXPECT_EQ(t.copies(), copies_faster) << copies_faster;
    EXPECT_GE(t.trials(), 10);
    EXPECT_EQ(t.switches(), copies_faster ? 0 : 1) << copies_faster;  // once decided, it stays
  }
  // the first step of each trial (and after it) is an outlier: not counted
  CopyTuner t(10, 4, 6);
  for (int k = 0; k < 6; ++k) t.record(1.0);  // the first period, copies: 1.0
  EXPECT_FALSE(t.copies());                // the trial of the other way
  t.record(100.0);                         // its first step: not timed
  for (int k = 0; k < 4; ++k) t.record(0.9);
  EXPECT_FALSE(t.copies());  // 0.9 < 1.0: the other way kept
  EXPECT_EQ(t.switches(), 1);
}

// gas.pressure_tolerance and gas.momentum_tolerance reach the solver's inner
// solves, and loosening them (the defaults 5e-2 / 1e-2 against 1e-6 / 1e-6)
// leaves the step SIMPLE converges to within its own tolerance: 200 coupled
// steps of the small slug, the pressure drop within 1e-5 relative (gas.tolerance
// is 1e-6 on the normalised residuals; 4.8e-7 was measured on the developed
// slug, PERFORMANCE.md "The inner tolerances"), the gas velocities within
// 1e-5 U, with fewer linear iterations in the last step for both solves.
TEST(CoupledInnerTolerances, LooseInnerSolvesConvergeToTheSameStep) {
  auto run = [](const std::vector<std::string>& extra) {
    auto o = test::small_slug_overrides();
    o.insert(o.end(), extra.begin(), extra.end());
    const Scene scene = load_scene("builtin:slug", o);
    auto dem = std::make_unique<DemSystem>(scene);
    auto coupled = std::make_unique<CoupledSystem>(*dem, scene);
    for (int k = 0; k < 200; ++k) coupled->step();
    return std::pair{std::move(dem), std::move(coupled)};
  };
  const auto [dem_loose, loose] = run({});
  const auto [dem_tight, tight] = run({"gas.pressure_tolerance=1e-6", "gas.momentum_tolerance=1e-6"});
  const gas::SimpleStats &a = loose->stats().last, &b = tight->stats().last;
  EXPECT_TRUE(a.converged && b.converged);
  EXPECT_LT(a.pressure_linear_iterations, b.pressure_linear_iterations);
  EXPECT_LT(a.momentum_linear_iterations, b.momentum_linear_iterations);
  EXPECT_GT(tight->pressure_drop(), 0.0);
  EXPECT_NEAR(loose->pressure_drop(), tight->pressure_drop(), 1e-5 * tight->pressure_drop());
  const double U = 2.09;
  const auto &ul = loose->gas().state().u, &ut = tight->gas().state().u;
  const auto &wl = loose->gas().state().w, &wt = tight->gas().state().w;
  for (std::size_t c = 0; c < ul.size(); ++c) {
    ASSERT_NEAR(ul[c], ut[c], 1e-5 * U) << "cell " << c;
    ASSERT_NEAR(wl[c], wt[c], 1e-5 * U) << "cell " << c;
  }
}

// The fused kick-drift on the scenes' other coupling modes: gas every third
// DEM step (the steps between couple nothing and run DemSystem::step whole)
// and one-way coupling (gas.solve = false: the held gas, no solve), each on 2
// threads against the unfused order by hand: couple() on the due steps, then
// DemSystem::step. Bitwise, every particle field after 120 steps.
TEST(CoupledFusedStep, EqualsTheUnfusedOrderWithIntervalsAndHeldGas) {
  tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  for (const char* mode : {"gas.coupling_interval=3", "gas.solve=false"}) {
    auto run = [&](bool fused) {
      auto o = test::small_slug_overrides();
      o.push_back(mode);
      o.push_back("neighbor.skin=2e-6");
      const Scene scene = load_scene("builtin:slug", o);
      auto dem = std::make_unique<DemSystem>(scene);
      auto coupled = std::make_unique<CoupledSystem>(*dem, scene);
      coupled->step();  // turns the gas and the fluid force on
      for (std::int64_t k = 1; k < 120; ++k) {
        if (fused) {
          coupled->step();
          continue;
        }
        if (k % scene.gas.coupling_interval == 0) coupled->couple();
        dem->step();
      }
      return std::pair{std::move(dem), std::move(coupled)};
    };
    const auto [dem_a, gas_a] = run(true);
    const auto [dem_b, gas_b] = run(false);
    expect_same_particles(dem_a->particles(), dem_b->particles(), mode, false);
    double moved = 0;  // the run must do something: the particles move under gas and gravity
    for (double vx : dem_a->particles().vx) moved = std::max(moved, std::abs(vx));
    EXPECT_GT(moved, 0.0) << mode;
    EXPECT_EQ(gas_a->pressure_drop(), gas_b->pressure_drop()) << mode;
    EXPECT_EQ(gas_a->stats().gas_steps, gas_b->stats().gas_steps) << mode;
  }
}

// The coupled step on 1, 2 and 3 threads (3 in an arena of its own, more
// workers than the machine's cores, so other interleavings of the blocks): every
// particle field, the gas and its pressure drop bitwise equal after 300 steps
// with neighbour rebuilds. Every parallel loop of the coupling (porosity lenses,
// drag blocks) and of the DEM step writes per block or per particle and sums in
// an order fixed by the data, and on 2 or more threads the gas solve overlaps
// the DEM step, which must change nothing either (issue 5: "results bitwise
// identical for any thread count").
TEST(CoupledThreads, BitwiseIdenticalForOneTwoAndThreeThreads) {
  auto run = [] {
    auto o = test::small_slug_overrides();
    o.push_back("neighbor.skin=2e-6");
    const Scene scene = load_scene("builtin:slug", o);
    auto dem = std::make_unique<DemSystem>(scene);
    auto coupled = std::make_unique<CoupledSystem>(*dem, scene);
    for (int k = 0; k < 300; ++k) coupled->step();
    return std::pair{std::move(dem), std::move(coupled)};
  };
  auto on_threads = [&](int threads) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
    if (threads <= 2) return run();
    tbb::task_arena arena(threads);
    EXPECT_EQ(arena.max_concurrency(), threads);
    return arena.execute(run);
  };
  const auto [dem_1, gas_1] = on_threads(1);
  EXPECT_GE(dem_1->neighbor_builds(), 3);
  EXPECT_GT(gas_1->pressure_drop(), 0.0);
  for (const int threads : {2, 3}) {
    const auto [dem_n, gas_n] = on_threads(threads);
    const std::string name = std::to_string(threads) + " threads";
    expect_same_particles(dem_1->particles(), dem_n->particles(), name, true);
    EXPECT_EQ(gas_1->gas().state().u, gas_n->gas().state().u) << name;
    EXPECT_EQ(gas_1->gas().state().w, gas_n->gas().state().w) << name;
    EXPECT_EQ(gas_1->gas().state().p, gas_n->gas().state().p) << name;
    EXPECT_EQ(gas_1->pressure_drop(), gas_n->pressure_drop()) << name;
    EXPECT_EQ(dem_1->neighbor_builds(), dem_n->neighbor_builds()) << name;
  }
}

}  // namespace
}  // namespace slugflow

namespace slugflow {
namespace {

// The memory report counts the whole gas solver (state, both matrices, the SIP
// factors of the pressure correction and of each momentum component, the
// SIMPLE arrays), and the scene loader's estimate, which refuses scenes above
// memory.limit, stays an upper bound for it without overstating it by more
// than a quarter (measured on this 12 x 1 x 12 grid: 0.840 of the estimate).
TEST(MemoryReport, GasBytesCountTheSolverWithinTheLoadersEstimate) {
  const double a = kBedSpacing;
  const Scene scene = bed_scene({"gas.cells=[12, 1, 12]"});
  ParticleStore p;
  for (int i = 0; i < 12; ++i) p.fix(p.add((i + 0.5) * a, 0.5 * a, 0.5 * a, 0.002, 922.0));
  DemSystem dem(scene, std::move(p));
  CoupledSystem coupled(dem, scene);
  coupled.run_steps(3);
  const MemoryReport m = measure_memory(dem, &coupled);
  const double estimate = estimate_memory(scene).gas_bytes;
  const double cells = 144, state = (9 * cells + 13 * 12 + 12 * 13) * sizeof(double);  // cell fields and face fluxes
  EXPECT_GT(static_cast<double>(m.gas_bytes), 4 * state) << "the matrices and SIP factors are missing";
  EXPECT_LE(static_cast<double>(m.gas_bytes), estimate);
  EXPECT_GE(static_cast<double>(m.gas_bytes), 0.75 * estimate);
  std::printf("gas bytes: measured %zu, estimate %.0f (%.3f)\n", m.gas_bytes, estimate,
              static_cast<double>(m.gas_bytes) / estimate);
}

}  // namespace
}  // namespace slugflow
