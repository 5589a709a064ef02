#pragma once
#include "test_support.hpp"
// Shared by the checkpoint and signal tests: a run's state read back from a
// checkpoint into freshly built systems, and bitwise comparisons of two runs
// (state, frames, .pvd, series).
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "engine/checkpoint.hpp"
#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"
#include "engine/output.hpp"
#include "engine/scene.hpp"
#include "engine/slug_diagnostics.hpp"
#include "test_files.hpp"

namespace slugflow::test {

namespace fs = std::filesystem;

inline std::string scene_text(const Scene& s) {
  std::ostringstream os;
  os << s.resolved;
  return os.str();
}

// The small coupled scene of the tests: the slug scene's channel cut to
// 0.2 m (20 gas columns), 1420 particles in a plug and a layer, gas on at t = 0.
inline std::vector<std::string> small_coupled_overrides() { return small_slug_overrides(); }

// A run's state as a checkpoint holds it, restored into systems built from the scene.
struct RestoredRun {
  std::unique_ptr<DemSystem> dem;
  std::unique_ptr<CoupledSystem> coupled;
  std::unique_ptr<SlugTracker> slugs;
  std::unique_ptr<CsvSeries> series;
  std::unique_ptr<PvdSeries> pvd;
  RunProgress progress;

  RestoredRun(const Scene& scene, const fs::path& checkpoint) {
    dem = std::make_unique<DemSystem>(scene);
    if (scene.gas.enabled) {
      coupled = std::make_unique<CoupledSystem>(*dem, scene);
      slugs = std::make_unique<SlugTracker>(scene.domain_length[0], scene.domain_length[1] * scene.domain_length[2],
                                            scene.gas.cells[0], 0.4, 1.0);
    }
    series = std::make_unique<CsvSeries>("/nonexistent/series.csv", std::vector<std::string>{});
    pvd = std::make_unique<PvdSeries>("/nonexistent/particles.pvd");
    decode_checkpoint(slurp(checkpoint), checkpoint, scene_text(scene), parts());
  }
  CheckpointParts parts() { return {dem.get(), coupled.get(), slugs.get(), series.get(), pvd.get(), &progress}; }
};

template <class T>
std::string bytes_of(T& v) {
  CheckpointWriter w;
  w(v);
  return w.bytes();
}

// Every particle field, the neighbour list with its history, the builder's
// counters, the gas state and the slug tracker: bitwise.
inline void expect_same_state(RestoredRun& a, RestoredRun& b) {
  EXPECT_EQ(a.dem->step_count(), b.dem->step_count());
  const double ta = a.dem->time(), tb = b.dem->time();
  EXPECT_EQ(std::memcmp(&ta, &tb, sizeof(double)), 0);
  std::vector<std::string> fa, fb;
  a.dem->particles().for_each_field([&](auto& v) { fa.push_back(bytes_of(v)); });
  b.dem->particles().for_each_field([&](auto& v) { fb.push_back(bytes_of(v)); });
  ASSERT_EQ(fa.size(), fb.size());
  for (std::size_t f = 0; f < fa.size(); ++f) EXPECT_TRUE(fa[f] == fb[f]) << "particle field #" << f << " differs";
  EXPECT_EQ(a.dem->particles().index_of_id, b.dem->particles().index_of_id);
  EXPECT_TRUE(bytes_of(a.dem->neighbor_list()) == bytes_of(b.dem->neighbor_list())) << "neighbour list / history";
  EXPECT_EQ(a.dem->neighbor_builder().stats().builds, b.dem->neighbor_builder().stats().builds);
  EXPECT_EQ(a.dem->neighbor_builder().stats().sorts, b.dem->neighbor_builder().stats().sorts);
  EXPECT_TRUE(bytes_of(*a.pvd) == bytes_of(*b.pvd)) << ".pvd entries";
  EXPECT_EQ(a.progress.frames_written, b.progress.frames_written);
  ASSERT_EQ(!a.coupled, !b.coupled);
  if (a.coupled) {
    EXPECT_GT(a.coupled->stats().gas_steps, 0);
    EXPECT_EQ(a.coupled->stats().gas_steps, b.coupled->stats().gas_steps);
    EXPECT_TRUE(bytes_of(a.coupled->gas().state()) == bytes_of(b.coupled->gas().state())) << "gas state";
    EXPECT_TRUE(bytes_of(*a.slugs) == bytes_of(*b.slugs)) << "slug tracker";
  }
}

// The text with one CSV column removed (wall_time: wall-clock, never repeatable).
inline std::string without_column(const std::string& csv, const std::string& column) {
  std::istringstream in(csv);
  std::string line, out;
  int drop = -1;
  bool header = true;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::size_t start = 0;
    for (;;) {
      const std::size_t comma = line.find(',', start);
      cells.push_back(line.substr(start, comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    if (header) {
      for (std::size_t i = 0; i < cells.size(); ++i)
        if (cells[i] == column) drop = static_cast<int>(i);
      header = false;
    }
    for (std::size_t i = 0; i < cells.size(); ++i)
      if (static_cast<int>(i) != drop) out += cells[i] + (i + 1 < cells.size() ? "," : "");
    out += '\n';
  }
  return out;
}

// Frames, .pvd and series (without wall_time) of two run directories, byte for byte.
inline void expect_same_outputs(const fs::path& a, const fs::path& b) {
  auto frames = [](const fs::path& d) {
    std::set<std::string> names;
    for (const auto& e : fs::directory_iterator(d / "frames"))
      if (e.path().extension() != ".tmp") names.insert(e.path().filename().string());
    return names;
  };
  const auto fa = frames(a), fb = frames(b);
  EXPECT_EQ(fa, fb);
  EXPECT_FALSE(fa.empty());
  for (const auto& n : fa)
    if (fb.count(n)) {
      EXPECT_TRUE(slurp(a / "frames" / n) == slurp(b / "frames" / n)) << n << " differs";
    }
  EXPECT_EQ(slurp(a / "particles.pvd"), slurp(b / "particles.pvd"));
  const std::string sa = slurp(a / "series.csv"), sb = slurp(b / "series.csv");
  EXPECT_FALSE(sa.empty());
  EXPECT_EQ(without_column(sa, "wall_time"), without_column(sb, "wall_time"));
}

}  // namespace slugflow::test
