// slugflow: the command.
//   slugflow run   [SCENE.toml] [--out DIR] [--threads N] [--set key=value]... [--trace FILE [--trace-steps N]]
//   slugflow run   --resume DIR [--threads N]
//   slugflow check [SCENE.toml] [--set key=value]...
//   slugflow scenes
// Exit status: 0 success, 1 bad input (scene or command line), 2 I/O failure,
// 3 the run stopped on a stability check (outputs of the last good state kept),
// 4 interrupted by SIGINT/SIGTERM after writing a checkpoint and the outputs
// (continue with --resume DIR; a second SIGINT exits at once with 130).
// A checkpoint that cannot be resumed from (corrupt, truncated, another
// version or scene) is bad input: 1.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <iostream>

#include "engine/checkpoint.hpp"
#include "engine/contact_model.hpp"
#include "engine/dem.hpp"
#include "engine/output.hpp"
#include "engine/run.hpp"
#include "engine/scene.hpp"

namespace {

using namespace slugflow;

constexpr int exit_bad_input = 1;
constexpr int exit_io = 2;
constexpr int exit_unstable = 3;
constexpr int exit_interrupted = 4;

void print_check(const Scene& s) {
  const Material& m = s.material;
  const double mass = particle_mass(m);
  const double vp = mass / m.density;
  const double t_ray = rayleigh_time_step(m);
  const ContactParams cp = derive_contact_params(m, s.dt);
  const double r = 0.5 * m.diameter;
  const HertzImpact pp = hertz_impact(cp.e_star, 0.5 * r, 0.5 * mass, s.check_impact_speed);
  const HertzImpact pw = hertz_impact(cp.e_star, r, mass, s.check_impact_speed);
  double volume = 1;
  for (double l : s.domain_length) volume *= l;
  const auto n = s.particle_count();
  const double cutoff = m.diameter + s.skin;
  int cells[3];
  // as the neighbour grid lays them out (engine/neighbor.cpp: at most 1024 per axis, the Morton code's 10 bits)
  for (int a = 0; a < 3; ++a)
    cells[a] = static_cast<int>(std::clamp(std::floor(s.domain_length[a] / cutoff), 1.0, 1024.0));

  fmt::print("scene            {} ({})\n", s.name, s.source);
  fmt::print("domain           {:g} x {:g} x {:g} m, periodic x:{} y:{} z:{}, {} wall(s)\n", s.domain_length[0],
             s.domain_length[1], s.domain_length[2], s.periodic[0], s.periodic[1], s.periodic[2], s.walls.size());
  fmt::print("particles        {} of d = {:g} m, rho = {:g} kg/m^3\n", n, m.diameter, m.density);
  fmt::print("particle mass    {:.4g} kg, volume {:.4g} m^3\n", mass, vp);
  fmt::print("solid fraction   {:.4f} of the domain (V_domain / V_p = {:.0f})\n", n * vp / volume, volume / vp);
  fmt::print("E*               {:.4g} Pa, slip ratio dt_max/dn = {:.4g}\n", cp.e_star, cp.slip_ratio);
  fmt::print("damping gamma    {:.6g}{} -> restitution {:.4f} (paper's damping law)\n", m.damping,
             s.restitution_given ? fmt::format(" (from restitution {:g})", s.restitution) : std::string(),
             restitution_from_damping(m.damping));
  fmt::print("Rayleigh step    {:.4g} s\n", t_ray);
  fmt::print("Hertz contact    particle-particle {:.4g} s, max overlap {:.3g} d; particle-wall {:.4g} s (at {:g} m/s)\n",
             pp.contact_time, pp.max_overlap / m.diameter, pw.contact_time, s.check_impact_speed);
  fmt::print("time step        {:.4g} s = {:.2f} % of Rayleigh, 1/{:.0f} of the p-p contact time (limit {:.0f} % of Rayleigh{})\n",
             s.dt, 100 * s.dt / t_ray, pp.contact_time / s.dt, 100 * s.max_rayleigh_fraction,
             s.allow_unsafe_dt ? ", overridden" : "");
  fmt::print("steps            {} to t = {:g} s\n", std::llround(s.end_time / s.dt), s.end_time);
  fmt::print("neighbour cells  {} x {} x {} = {} (cutoff d + skin = {:g} m, skin {:g} m = {:.2f} d)\n", cells[0],
             cells[1], cells[2], std::int64_t{cells[0]} * cells[1] * cells[2], cutoff, s.skin, s.skin / m.diameter);
  fmt::print("physics          gravity:{} rolling_friction:{} tangential_history:{} gas:{}\n", s.gravity,
             s.rolling_friction, s.tangential_history, s.gas.enabled);
  fmt::print("pair kernel      {}\n", s.simd ? fmt::format("simd ({})", simd_architecture()) : std::string("scalar reference"));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"slugflow: CFD-DEM of dense-phase pneumatic conveying"};
  app.require_subcommand(1);

  std::string scene_path;
  std::vector<std::string> overrides;
  std::string out_dir;
  int threads = 0;
  std::string trace_path;
  std::int64_t trace_steps = 2000;

  auto* run = app.add_subcommand("run", "run a scene (the built-in default when none is given)");
  run->add_option("scene", scene_path, "scene file (.toml) or builtin:NAME");
  run->add_option("--out", out_dir, "output directory (default out/<scene name>)");
  run->add_option("--threads", threads, "worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  // one key=value per --set (repeat it), so that a scene path after it stays the scene path
  auto add_set_option = [&](CLI::App* command) {
    command->add_option("--set", overrides, "override a scene key, e.g. --set time.dt=1e-5")
        ->expected(1)
        ->allow_extra_args(false)
        ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  };
  add_set_option(run);
  std::string resume_dir;
  auto* resume_option =
      run->add_option("--resume", resume_dir,
                      "continue the run in DIR from its newest usable checkpoint (scene from DIR/scene.resolved.toml)")
          ->excludes("scene")
          ->excludes("--out")
          ->excludes("--set");
  double until = 0;
  run->add_option("--until", until,
                  "with --resume: continue to this simulated time [s] instead of the scene's time.end (a completed run "
                  "goes on; DIR/scene.resolved.toml takes the new end)")
      ->needs(resume_option)
      ->check(CLI::Validator(
          [](std::string& text) {
            double t = 0;
            try {
              std::size_t used = 0;
              t = std::stod(text, &used);
              if (used != text.size()) t = 0;
            } catch (const std::exception&) {
            }
            return t > 0 && std::isfinite(t) ? std::string()
                                             : fmt::format("{} is not a positive time; allowed (0, inf) s", text);
          },
          "SECONDS"));
  auto* trace_option =
      run->add_option("--trace", trace_path, "write a per-step phase trace (Chrome trace-event JSON, ui.perfetto.dev)");
  run->add_option("--trace-steps", trace_steps, "steps the trace covers, from the start (default 2000)")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1000000}))
      ->needs(trace_option);  // (without --trace it was ignored, silently)

  auto* check = app.add_subcommand("check", "validate a scene and print what it derives");
  check->add_option("scene", scene_path, "scene file (.toml) or builtin:NAME");
  add_set_option(check);

  auto* scenes = app.add_subcommand("scenes", "list the built-in scenes");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : exit_bad_input;
  }

  if (*scenes) {
    for (const auto& n : builtin_scene_names()) fmt::print("{}\n", n);
    return 0;
  }
  try {
    // A resumed run reads its scene back from the run directory (or, if that
    // file is gone, from the newest checkpoint, which embeds it).
    const bool resume = !resume_dir.empty();
    const std::filesystem::path resolved_file = std::filesystem::path(resume_dir) / "scene.resolved.toml";
    // --until moves time.end (the checkpoints of the scene with its old end still resume)
    const std::vector<std::string> end_moved =
        until > 0 ? std::vector<std::string>{fmt::format("time.end={}", until)} : std::vector<std::string>{};
    const Scene scene = !resume ? load_scene(scene_path, overrides)
                        : std::filesystem::exists(resolved_file)
                            ? load_scene(resolved_file.string(), end_moved)
                            : [&] {
                                const auto all = list_checkpoints(resume_dir);
                                if (all.empty())
                                  throw CheckpointError(fmt::format("{}: no scene.resolved.toml and no checkpoint to "
                                                                    "resume from", resume_dir));
                                // the newest whose embedded scene reads, as the resume itself falls
                                // back to older checkpoints (a corrupt newest one must not end it here)
                                std::string refused;
                                for (const auto& c : all) {
                                  try {
                                    return load_scene_from_string(checkpoint_scene_text(c), c.string(), end_moved);
                                  } catch (const CheckpointError& e) {
                                    std::fprintf(stderr, "slugflow: warning: %s\n", e.what());
                                    refused += fmt::format("\n  {}", e.what());
                                  }
                                }
                                throw CheckpointError(fmt::format(
                                    "{}: no scene.resolved.toml, and no checkpoint's scene could be read:{}",
                                    resume_dir, refused));
                              }();
    if (*check) {
      print_check(scene);
      return 0;
    }
    RunOptions opt;
    opt.out_dir = resume                ? std::filesystem::path(resume_dir)
                  : out_dir.empty() ? std::filesystem::path("out") / scene.name
                                    : std::filesystem::path(out_dir);
    opt.resume = resume;
    opt.end_moved = until > 0;
    opt.threads = threads;
    opt.trace_path = trace_path;
    if (!trace_path.empty()) {  // refused now, not after the run it would have traced
      const std::filesystem::path parent = std::filesystem::path(trace_path).parent_path();
      std::error_code ec;
      if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) {
        std::fprintf(stderr, "slugflow: --trace %s: the directory %s does not exist\n", trace_path.c_str(),
                     parent.string().c_str());
        return exit_bad_input;
      }
    }
    opt.trace_steps = trace_steps;
    opt.progress = true;
    const bool tty = ::isatty(STDOUT_FILENO);
    if (tty) fmt::print("slugflow: running {} ({} particles) into {}\n", scene.name, scene.particle_count(), opt.out_dir.string());
    install_interrupt_handlers();
    const RunReport rep = run_scene(scene, opt);
    for (const auto& w : rep.warnings) std::fprintf(stderr, "slugflow: warning: %s\n", w.c_str());
    if (!rep.resumed_from.empty()) fmt::print("resumed from {}\n", rep.resumed_from);
    fmt::print("{}: {} steps, {:.4g} s simulated, {:.3f} s wall ({:.1f} ns per particle-step), outputs in {}\n",
               rep.status, rep.steps, rep.simulated_time, rep.wall_time, rep.ns_per_particle_step, opt.out_dir.string());
    const PhaseTimes& ph = rep.phases;
    const double total = ph.total();
    const double ps = static_cast<double>(rep.steps) * static_cast<double>(rep.particles);
    const auto rows = ph.rows();
    auto per = [&](std::size_t b) { return rep.particles > 0 ? static_cast<double>(b) / rep.particles : 0.0; };
    fmt::print("  {:<12} {:>10} {:>7} {:>12}\n", "phase", "seconds", "%", "ns/p-step");
    for (const auto& [name, t] : rows)
      fmt::print("  {:<12} {:>10.3f} {:>7.1f} {:>12.2f}\n", name, t, total > 0 ? 100 * t / total : 0.0,
                 ps > 0 ? 1e9 * t / ps : 0.0);
    if (total > rep.wall_time * 1.001)  // the concurrent gas solve (gas.concurrent) overlaps the DEM phases
      fmt::print(
          "  (the phases sum to {:.3f} s, more than the wall time: the gas solve and the next porosity ran alongside "
          "the DEM step)\n",
          total);
    const MemoryReport& mem = rep.memory;
    fmt::print("  memory       {:.0f} bytes per particle (store {:.0f}, list {:.0f}, history {:.0f}, coupling {:.0f}, "
               "gas {:.0f}); peak RSS {:.1f} MiB\n",
               mem.bytes_per_particle(), per(mem.particle_store_bytes), per(mem.neighbor_list_bytes),
               per(mem.history_bytes), per(mem.coupling_bytes), per(mem.gas_bytes),
               static_cast<double>(mem.peak_rss_bytes) / (1024.0 * 1024.0));
    if (!trace_path.empty()) fmt::print("  trace        {} (the first {} steps at most)\n", trace_path, trace_steps);
    if (!rep.checkpoint.empty())
      fmt::print("  checkpoint   {} ({} bytes, {:.1f} ms)\n", rep.checkpoint, rep.checkpoint_bytes,
                 1e3 * rep.checkpoint_seconds);
    if (rep.status == "interrupted") {
      std::fprintf(stderr, "slugflow: interrupted at step %lld; continue with: slugflow run --resume %s\n",
                   static_cast<long long>(rep.steps), opt.out_dir.string().c_str());
      return exit_interrupted;
    }
    if (rep.status != "completed") {
      std::fprintf(stderr, "slugflow: run stopped: %s\n", rep.error.c_str());
      return exit_unstable;
    }
    return 0;
  } catch (const SceneError& e) {
    std::fprintf(stderr, "slugflow: %s\n", e.what());
    return exit_bad_input;
  } catch (const CheckpointError& e) {
    std::fprintf(stderr, "slugflow: %s\n", e.what());
    return exit_bad_input;
  } catch (const IoError& e) {
    std::fprintf(stderr, "slugflow: %s\n", e.what());
    return exit_io;
  } catch (const std::filesystem::filesystem_error& e) {  // e.g. a path too long for the file system
    std::fprintf(stderr, "slugflow: %s\n", e.what());
    return exit_io;
  } catch (const std::exception& e) {  // a message and an exit status rather than std::terminate's abort
    std::fprintf(stderr, "slugflow: error: %s\n", e.what());
    return exit_io;
  }
}
