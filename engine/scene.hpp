#pragma once
// A scene: everything a run needs, read once from TOML, checked once, with the
// key, value and allowed range named in every error (STYLE §6). The table is
// kept with every default filled in, so the resolved scene can be written next
// to the outputs and read back to the same run.
#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <toml++/toml.h>

#include "engine/contact_model.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/integrate.hpp"  // RebuildTest

namespace slugflow {

struct SceneError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct InsertRegion {
  enum class Shape { layer, block };
  Shape shape = Shape::layer;
  double height = 0;                   // layer: z ∈ [lo_z, lo_z + height]
  std::array<double, 3> lo{}, hi{};    // block corners; a layer spans the domain in x and y
  std::int64_t count = 0;
  std::uint64_t seed = 1;
  std::int64_t max_attempts_per_particle = 2000;
  // "random": random sequential insertion (loose, up to φ ≈ 0.38);
  // "lattice": a random choice of `count` sites of a triangular lattice in x–z
  // stacked along y (dense, up to φ ≈ 0.55), jittered within the site gap.
  bool lattice = false;
  // "packed": `count` random centres pushed apart until no two overlap (a
  // random dense packing, up to φ ≈ 0.62 of the region; see insertion.cpp).
  bool packed = false;
  double lattice_gap = 0.02;  // site spacing = d (1 + gap)
};

// The gas phase and its coupling to the particles (SPEC §3–4). Off unless the
// scene has gas.enabled = true; then the particle–fluid force enters the DEM.
struct GasSpec {
  bool enabled = false;
  std::array<int, 3> cells{180, 1, 7};
  double density = 1.205;             // ρf [kg/m³]
  double viscosity = 1.0e-5;          // η [Pa s] (the paper's table value)
  double superficial_velocity = 2.09; // u [m/s]: mass flow ρf u A held exactly (periodic x)
  double start_time = 0.4;            // gas switched on [s]
  int coupling_interval = 1;          // K: DEM steps per gas solve
  std::string formulation = "I";      // SPEC §3 table: "I" (paper), "II", "III"
  std::string porosity = "spherical_cell";   // or "centroid"
  std::string interpolation = "least_squares";  // or "nearest_cell"
  double measuring_diameter = 0.012;  // spherical cell diameter (3 d)
  std::string z_boundaries = "wall";  // "wall" (no slip) or "symmetry"
  double min_porosity = 0.2;          // below this the run stops: the drag law is out of range
  int max_iterations = 200;           // SIMPLE iterations per gas step
  double tolerance = 1e-6;            // SIMPLE residual tolerance
  bool solve = true;                  // false: the gas is held at its initial state (still, or
                                      // uniform at the superficial velocity): one-way coupling
  double alpha_u = 1.0;               // momentum under-relaxation: 1 suits the paper's tiny Δt
  double alpha_p = 1.0;               // pressure under-relaxation
  // Relative residuals of the linear solves inside a SIMPLE iteration: each
  // pressure correction's and each momentum component's (SIMPLE itself
  // iterates to gas.tolerance, which bounds the converged step whatever the
  // inner solves left). Measured on the developed slug (PERFORMANCE.md, "The
  // inner tolerances"), 4000 coupled steps at the paper's settings against
  // 1e-6 / 1e-6 with gas.tolerance 1e-9: 5e-2 / 1e-2 move the pressure drop by
  // 4.8e-7 relative (1e-3 / 1e-4: 1.8e-7) and cut the gas solve by ~22 %;
  // SIMPLE's iteration count stays 4.0 (6.1 at Δt = 1e-5 s). Looser pressure
  // solves (1e-1) add SIMPLE iterations at Δt = 1e-5 s.
  double pressure_tolerance = 5e-2;
  double momentum_tolerance = 1e-2;
  // Start each gas step's SIMPLE iterations from the linear extrapolation of
  // the last two steps (GasParams::extrapolate_start); false: from the last step.
  bool extrapolate_start = true;
  // When SIMPLE recomputes its SIP factorisations (GasParams::factorization):
  // "step", at the first iteration of each gas step (the later iterations
  // precondition with those factors), or "iteration", at every iteration.
  std::string factorization = "step";
  int refactor_interval = 32;  // gas steps one set of SIP factors serves ("step" only; GasParams::refactor_interval)
  // Solve the gas on a task while the DEM step runs (CoupledSystem::step):
  // bitwise the same results; false runs the phases one after another.
  bool concurrent = true;
};

// [checkpoint]: when `slugflow run` writes a checkpoint (engine/checkpoint.hpp);
// one is always written at the end of a run and on SIGINT/SIGTERM.
struct CheckpointSpec {
  double interval = 0;       // simulated seconds between checkpoints (0: off)
  double wall_interval = 0;  // wall-clock seconds between checkpoints (0: off)
  int keep = 2;              // newest checkpoints kept; older ones are removed
};

struct Scene {
  std::string source;  // file name, or "<built-in NAME>"
  std::string name;

  std::array<double, 3> domain_lo{0, 0, 0};
  std::array<double, 3> domain_length{1.8, 0.013, 0.05};
  std::array<bool, 3> periodic{true, true, false};
  std::vector<Wall> walls;

  Material material;
  bool restitution_given = false;
  double restitution = 0;  // when given, material.damping is derived from it

  bool gravity = true;
  std::array<double, 3> gravity_vector{0, 0, -9.81};
  bool rolling_friction = true;
  bool tangential_history = true;

  std::vector<InsertRegion> inserts;

  double dt = 2.5e-6;
  double end_time = 0.5;
  double max_rayleigh_fraction = 0.2;
  bool allow_unsafe_dt = false;

  double skin = 0.002;
  // neighbor.near_skin [m]: the near list's reach beyond contact
  // (engine/near_list.hpp); 0: the pair kernel walks the whole Verlet list.
  double near_skin = 0.0002;
  // neighbor.near_policy: "adaptive" uses the near list only through Verlet
  // intervals long enough for it to pay (DemSystem::step_after_drift);
  // "always" through every one. The forces are the same bits either way.
  bool near_adaptive = true;
  // neighbor.rebuild_test: "spread" rebuilds a list when the box of the
  // displacements since its build outgrows the skin, "displacement" when one
  // particle has moved half of it (kernels/integrate.hpp, RebuildTest).
  RebuildTest rebuild_test = RebuildTest::spread;
  int sort_interval = 1;
  bool half_list = true;  // neighbor.list: each pair once (half) or from both sides (full)

  double frame_interval = 0.05;
  double series_interval = 0.005;
  bool write_frames = true;

  double max_overlap_over_radius = 0.5;
  double max_speed = 50.0;
  int check_interval = 50;

  double check_impact_speed = 1.0;

  bool simd = true;  // kernels.simd: the vectorised kernels (false: every scalar reference)
  // kernels.pair_precision = "float": the pair kernel's contact laws in single
  // precision (the geometry, the history and the sums stay double); "double",
  // the default, is bitwise the reference.
  bool float_laws = false;

  GasSpec gas;
  // memory.limit [bytes]: the most the scene may need by estimate_memory();
  // 0 (the default) means the machine's physical memory (sysconf).
  double memory_limit = 0;
  CheckpointSpec checkpoint;

  toml::table resolved;  // the input with --set applied and every default filled in

  std::int64_t particle_count() const;
};

// What a run of the scene will hold, estimated from the scene alone so that a
// scene that cannot fit is refused at load, before anything is allocated.
// Per particle: every ParticleStore field (SLUGFLOW_PARTICLE_FIELDS, wall
// history, id map, permute scratch) and the neighbour list entries within the
// cutoff d + skin at random close packing (φ = 0.64), each entry with its
// tangential history and the builder's carry-over copy. Per cell: the
// insertion hash grid (cells of side d), the neighbour cell grid (side d + skin,
// at most 1024 per axis) and, with gas, the gas fields and coefficients.
struct MemoryEstimate {
  double particle_bytes = 0;       // N x per_particle
  double per_particle = 0;         // bytes per particle (store + neighbour list)
  double neighbor_entries = 0;     // list entries per particle assumed
  double insertion_grid_bytes = 0;
  double neighbor_grid_bytes = 0;
  double gas_bytes = 0;
  double coupling_grid_bytes = 0;  // the coupling's per-cell fields
  double total() const {
    return particle_bytes + insertion_grid_bytes + neighbor_grid_bytes + gas_bytes + coupling_grid_bytes;
  }
};
MemoryEstimate estimate_memory(const Scene& s);
// Physical memory of the machine [bytes] (sysconf; 0 if unknown).
double physical_memory_bytes();

// Names of the scenes compiled into the binary (the first is the default).
std::vector<std::string> builtin_scene_names();

// Loads a scene from a file, or the named built-in scene when `path` is empty or
// "builtin:NAME"; applies `overrides` ("key=value", value in TOML syntax, bare
// words taken as strings) first. Throws SceneError with a complete message.
Scene load_scene(const std::string& path, const std::vector<std::string>& overrides = {});
Scene load_scene_from_string(const std::string& toml_text, const std::string& source,
                             const std::vector<std::string>& overrides = {});

// Where two resolved scene texts (Scene::resolved, printed) differ but for
// time.end: a run continued past its end (slugflow run --resume DIR --until T)
// may resume a checkpoint of the same scene with another end time, which no
// state depends on. "" if only time.end (or nothing) differs; else, for a
// refusal's message, the first key and both values ("insert[0].count = 600 in
// <a_name>, 599 in <b_name>"), or the parse error of text that does not parse.
std::string scene_difference_but_end_time(const std::string& a, const std::string& b, const std::string& a_name,
                                          const std::string& b_name);

}  // namespace slugflow
