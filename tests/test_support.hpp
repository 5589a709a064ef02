#pragma once
// Small scenes for tests: the paper's particles (SPEC §1) in a box that the test
// shapes with --set-style overrides and extra TOML (walls).
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "engine/dem.hpp"
#include "engine/scene.hpp"
#include "kernels/box.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow::test {

// Whether this build has the pair kernel's float laws (kernels.pair_precision
// = "float") and this CPU runs them.
inline bool float_pair_laws_run() { return kFloatPairLaws && xsimd::available_architectures().avx512f; }

inline Scene test_scene(const std::vector<std::string>& overrides = {}, const std::string& extra_toml = "") {
  const std::string text = R"(
[scene]
name = "test"
[domain]
length = [0.1, 0.1, 0.1]
periodic = [true, true, true]
[material]
diameter = 0.004
density = 922.0
youngs_modulus = 1.0e7
poisson_ratio = 0.33
sliding_friction = 0.3
rolling_friction = 0.01
[physics]
gravity = false
[time]
dt = 1.0e-7
end = 0.01
)" + extra_toml;
  // γ = 0.1 (the paper's) unless the test gives the damping or a restitution
  std::vector<std::string> all = overrides;
  bool damping_given = false;
  for (const auto& o : overrides)
    damping_given |= o.rfind("material.damping=", 0) == 0 || o.rfind("material.restitution=", 0) == 0;
  if (!damping_given) all.insert(all.begin(), "material.damping=0.1");
  return load_scene_from_string(text, "<test scene>", all);
}

// n particles of radius 1.5–2.5 mm at uniform random positions in the box
// (overlaps allowed: for neighbour-search tests), density 922 kg/m³.
inline ParticleStore random_particles(std::size_t n, const Box& box, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ParticleStore p;
  for (std::size_t i = 0; i < n; ++i)
    p.add(box.lo[0] + u(rng) * box.len[0], box.lo[1] + u(rng) * box.len[1], box.lo[2] + u(rng) * box.len[2],
          0.0015 + 0.001 * u(rng), 922.0);
  return p;
}

// builtin:slug cut to a 0.2 m period (20 x 1 x 7 gas cells of 0.01 m): the
// packed plug 0.1 m long from floor to roof (1076 particles, the scene's 0.555)
// and the 0.016 m layer either side (172 + 172), gas on from t = 0.
inline std::vector<std::string> small_slug_overrides() {
  return {"domain.length=[0.2, 0.013, 0.05]",    "gas.cells=[20, 1, 7]",
          "insert[0].min=[0.05, 0.0, 0.0]",      "insert[0].max=[0.15, 0.013, 0.05]",
          "insert[0].count=1076",                "insert[1].max=[0.05, 0.013, 0.016]",
          "insert[1].count=172",                 "insert[2].min=[0.15, 0.0, 0.0]",
          "insert[2].max=[0.2, 0.013, 0.016]",   "insert[2].count=172",
          "gas.start_time=0.0"};
}

// The walls z = 0 and z = `top` (TOML for extra_toml).
inline std::string z_walls_to(const std::string& top) {
  return "\n[[walls]]\naxis = \"z\"\nposition = 0.0\nnormal = 1\n[[walls]]\naxis = \"z\"\nposition = " + top +
         "\nnormal = -1\n";
}
// Every particle field and every history entry of the Verlet list (with the
// near list's written back) as bytes: for bitwise comparisons of two runs.
inline std::vector<std::vector<char>> state_bytes(DemSystem& dem) {
  std::vector<std::vector<char>> out;
  dem.particles().for_each_field([&](const auto& f) {
    const char* b = reinterpret_cast<const char*>(f.data());
    out.emplace_back(b, b + f.size() * sizeof(f[0]));
  });
  const NeighborList& l = dem.neighbor_list();
  for (const auto* h : {&l.hist_x, &l.hist_y, &l.hist_z}) {
    const char* b = reinterpret_cast<const char*>(h->data());
    out.emplace_back(b, b + h->size() * sizeof(double));
  }
  return out;
}

// For a box made bounded in z, and for the paper's channel (SPEC §1).
inline const std::string z_walls = z_walls_to("0.1");
inline const std::string channel_walls = z_walls_to("0.05");

}  // namespace slugflow::test
