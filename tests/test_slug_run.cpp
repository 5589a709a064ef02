// A short run of the paper's slug scene (issue 4 item 9): scenes/slug.toml with
// the gas switched on from the start (no settling), 0.05 s of simulated time at
// the paper's settings (Δt = 2.5e-6 s, gas every step). Checks what must hold
// however short the run: it completes; the gas mass flow is held at ρf u A in
// every sample (SPEC §3); the pressure drop over the period is positive and
// finite; the slug is found by the 0.4 rule with a plausible concentration.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>
#include <vector>
#include <fstream>
#include <sstream>

#include "engine/run.hpp"
#include "engine/scene.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

std::vector<std::map<std::string, double>> read_csv(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> names;
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) names.push_back(c);
  std::vector<std::map<std::string, double>> rows;
  while (std::getline(in, line)) {
    std::stringstream ls(line);
    std::map<std::string, double> row;
    std::size_t k = 0;
    for (std::string c; std::getline(ls, c, ',') && k < names.size(); ++k) row[names[k]] = std::stod(c);
    rows.push_back(row);
  }
  return rows;
}

TEST(SlugRun, ShortCoupledRunHoldsTheFlowAndFindsTheSlug) {
  test::TempDir dir("slugflow_test_slug");
  const Scene scene = load_scene(std::string(SLUGFLOW_SOURCE_DIR) + "/scenes/slug.toml",
                                 {"gas.start_time=0.0", "time.end=0.05", "output.series_interval=0.005",
                                  "output.frame_interval=0.025"});
  RunOptions opt;
  opt.out_dir = dir.path();
  const RunReport rep = run_scene(scene, opt);
  ASSERT_EQ(rep.status, "completed") << rep.error;
  const auto rows = read_csv(dir.path() / "series.csv");
  ASSERT_GE(rows.size(), 10u);
  const double mdot = 1.205 * 2.09 * 0.013 * 0.05;  // ρf u A
  int gas_rows = 0;
  for (const auto& r : rows) {
    if (r.at("gas_on") == 0) continue;
    ++gas_rows;
    EXPECT_NEAR(r.at("gas_mass_flow"), mdot, 1e-9 * mdot) << "t = " << r.at("time");
    EXPECT_TRUE(std::isfinite(r.at("pressure_drop")) && r.at("pressure_drop") > 0) << r.at("pressure_drop");
    EXPECT_GE(r.at("slugs"), 1);
    EXPECT_GT(r.at("slug_concentration"), 0.4);
    EXPECT_LT(r.at("slug_concentration"), 0.7);
    EXPECT_LE(r.at("simple_iterations"), 20);
  }
  EXPECT_GE(gas_rows, 10);
  const auto& last = rows.back();
  std::printf("  t = %.3f s: pressure drop %.1f Pa, axial dP(1.00-1.04) %.1f Pa, slug %.3f m long at %.3f, "
              "front speed %.3f m/s; %.0f ns per particle-step (gas %.0f %%)\n",
              last.at("time"), last.at("pressure_drop"), last.at("dp_axial_1.00_1.04"), last.at("slug_length"),
              last.at("slug_concentration"), last.at("slug_velocity"), rep.ns_per_particle_step,
              100 * rep.phases.gas / rep.phases.total());
}

}  // namespace
}  // namespace slugflow
