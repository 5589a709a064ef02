#pragma once
// The time loop of `slugflow run`: builds the system, advances it to the end
// time, writes frames, series and summary, and reports progress.
#include <filesystem>
#include <string>
#include <vector>

#include "engine/memory.hpp"
#include "engine/phase_timer.hpp"
#include "engine/scene.hpp"

namespace slugflow {

struct RunOptions {
  std::filesystem::path out_dir = "out";
  int threads = 0;        // 0: all cores
  bool progress = false;  // a progress line on stderr (only when it is a terminal)
  std::filesystem::path trace_path;  // non-empty: write a Chrome trace of the phases (engine/trace.hpp)
  std::int64_t trace_steps = 2000;   // steps traced (the first ones): ~8 events, ~800 bytes per step
  // Continue from the newest usable checkpoint in out_dir (engine/checkpoint.hpp)
  // instead of starting afresh; the scene must be the one that wrote it.
  bool resume = false;
  // With resume: the scene's time.end was moved (slugflow run --until) to
  // continue the run past the end it was written with. It must lie past the
  // checkpoint resumed; the run directory's scene.resolved.toml then takes it.
  bool end_moved = false;
  // Tests: behave as if interrupted (SIGINT) right after this step (-1: never).
  std::int64_t stop_at_step = -1;
};

struct RunReport {
  std::string status;  // "completed", "failed" or "interrupted" (SIGINT/SIGTERM; checkpoint written)
  std::string error;   // the StabilityError message when failed
  std::int64_t particles = 0;
  std::int64_t steps = 0;
  double simulated_time = 0;
  double wall_time = 0;  // time loop only (setup excluded)
  double setup_time = 0;
  double ns_per_particle_step = 0;
  PhaseTimes phases;
  MemoryReport memory;  // at the end of the run
  std::string checkpoint;          // the last checkpoint written ("" if none)
  std::size_t checkpoint_bytes = 0;    // its size
  double checkpoint_seconds = 0;       // wall time to encode and write it (fsync included)
  std::string resumed_from;        // the checkpoint a resumed run started from
  bool particles_from_checkpoint = false;  // a resume built its DEM system from the checkpoint (no insertion)
  std::vector<std::string> warnings;  // e.g. a newer checkpoint refused on resume
};

// Throws SceneError (bad scene), IoError (cannot write); a blow-up returns a
// report with status "failed" after writing the outputs of the last good state.
RunReport run_scene(const Scene& scene, const RunOptions& options);

// SIGINT and SIGTERM: the first sets a flag (async-signal-safe) that the time
// loop reads after every step: it finishes the step, writes a checkpoint, the
// series and the summary (status "interrupted") and returns. A second SIGINT
// ends the process at once (_exit(130)).
void install_interrupt_handlers();
bool interrupt_requested();
void clear_interrupt();  // tests

}  // namespace slugflow
