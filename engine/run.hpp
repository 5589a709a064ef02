#pragma once
// The time loop of `slugflow run`: builds the system, advances it to the end
// time, writes frames, series and summary, and reports progress.
#include <filesystem>
#include <string>

#include "engine/phase_timer.hpp"
#include "engine/scene.hpp"

namespace slugflow {

struct RunOptions {
  std::filesystem::path out_dir = "out";
  int threads = 0;        // 0: all cores
  bool progress = false;  // a progress line on stderr (only when it is a terminal)
};

struct RunReport {
  std::string status;  // "completed" or "failed"
  std::string error;   // the StabilityError message when failed
  std::int64_t particles = 0;
  std::int64_t steps = 0;
  double simulated_time = 0;
  double wall_time = 0;  // time loop only (setup excluded)
  double setup_time = 0;
  double ns_per_particle_step = 0;
  PhaseTimes phases;
};

// Throws SceneError (bad scene), IoError (cannot write); a blow-up returns a
// report with status "failed" after writing the outputs of the last good state.
RunReport run_scene(const Scene& scene, const RunOptions& options);

}  // namespace slugflow
