#include "engine/run.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/file.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engine/checkpoint.hpp"
#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"
#include "engine/insertion.hpp"
#include "engine/output.hpp"
#include "engine/slug_diagnostics.hpp"
#include "engine/trace.hpp"

namespace slugflow {

namespace {

// Text for a TOML comment, which must be UTF-8 without control characters
// but tab (TOML 1.0): any other byte, as a path may hold (Linux allows all but
// '/' and NUL), goes in as \xNN, so that scene.resolved.toml still parses. A
// backslash stays: applied to its own output it changes nothing.
std::string toml_comment_text(std::string_view s) {
  std::string out;
  auto is_continuation = [&](std::size_t at) {
    return at < s.size() && (static_cast<unsigned char>(s[at]) & 0xC0) == 0x80;
  };
  for (std::size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    // a well-formed sequence's length (0: not one): no overlong forms, no surrogates, ≤ U+10FFFF
    std::size_t len = 0;
    if (b >= 0x20 && b < 0x7F)
      len = 1;
    else if (b == '\t')
      len = 1;
    else if (b >= 0xC2 && b <= 0xDF)
      len = is_continuation(i + 1) ? 2 : 0;
    else if (b >= 0xE0 && b <= 0xEF) {
      const auto c = i + 1 < s.size() ? static_cast<unsigned char>(s[i + 1]) : 0;
      const bool second = b == 0xE0   ? c >= 0xA0 && c <= 0xBF
                          : b == 0xED ? c >= 0x80 && c <= 0x9F
                                      : is_continuation(i + 1);
      len = second && is_continuation(i + 2) ? 3 : 0;
    } else if (b >= 0xF0 && b <= 0xF4) {
      const auto c = i + 1 < s.size() ? static_cast<unsigned char>(s[i + 1]) : 0;
      const bool second = b == 0xF0   ? c >= 0x90 && c <= 0xBF
                          : b == 0xF4 ? c >= 0x80 && c <= 0x8F
                                      : is_continuation(i + 1);
      len = second && is_continuation(i + 2) && is_continuation(i + 3) ? 4 : 0;
    }
    if (len == 0) {
      out += fmt::format("\\x{:02X}", b);
      ++i;
    } else {
      out.append(s, i, len);
      i += len;
    }
  }
  return out;
}

using clock_type = std::chrono::steady_clock;
double seconds_since(clock_type::time_point t0) {
  return std::chrono::duration<double>(clock_type::now() - t0).count();
}

// Set by the first SIGINT/SIGTERM, read by the time loop after each step.
volatile std::sig_atomic_t interrupt_flag = 0;

extern "C" void on_interrupt(int sig) {
  if (sig == SIGINT && interrupt_flag) ::_exit(130);  // the second Ctrl-C: at once (async-signal-safe)
  if (!interrupt_flag) {  // write(2) is async-signal-safe; fprintf is not
    static constexpr char msg[] =
        "\nslugflow: interrupted: finishing the step, writing a checkpoint and the outputs (Ctrl-C again: exit at "
        "once)\n";
    [[maybe_unused]] const ssize_t w = ::write(STDERR_FILENO, msg, sizeof msg - 1);
  }
  interrupt_flag = 1;
}

std::int64_t steps_for(double interval, double dt) { return std::max<std::int64_t>(1, std::llround(interval / dt)); }

nlohmann::json phases_json(const PhaseTimes& ph, double particle_steps) {
  nlohmann::json j = nlohmann::json::object();
  const auto rows = ph.rows();
  const double total = ph.total();
  for (const auto& [name, t] : rows)
    j[name] = {{"seconds", t},
               {"percent", total > 0 ? 100.0 * t / total : 0.0},
               {"ns_per_particle_step", particle_steps > 0 ? 1e9 * t / particle_steps : 0.0}};
  return j;
}

// Removes DIR/frames' particles_N.vtp and gas_N.vti with N ≥ first (only our
// own pattern): all of an earlier run's (first = 0), or those a resumed
// checkpoint had not written yet (a killed run's later frames). N is every
// digit up to the extension ({:06d} grows to 7 past 999 999).
void remove_frames_from(const std::filesystem::path& frames, std::size_t first) {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(frames, ec)) {
    const std::string name = entry.path().filename().string();
    for (const auto& [prefix, extension] : {std::pair{"particles_", ".vtp"}, std::pair{"gas_", ".vti"}}) {
      const std::size_t len = std::strlen(prefix), dot = name.find('.', len);
      if (name.rfind(prefix, 0) != 0 || dot == std::string::npos || dot == len || dot - len > 18 ||
          name.substr(dot) != extension)
        continue;
      const std::string digits = name.substr(len, dot - len);
      if (digits.find_first_not_of("0123456789") == std::string::npos && std::stoull(digits) >= first)
        std::filesystem::remove(entry.path(), ec);
    }
  }
}

RunReport run_in_arena(const Scene& scene, const RunOptions& opt, int threads) {
  std::error_code ec;
  std::filesystem::create_directories(opt.out_dir, ec);
  if (ec) throw IoError(fmt::format("cannot create output directory {}: {}", opt.out_dir.string(), ec.message()));
  // One run per directory: a second one into the same DIR (two `slugflow run`
  // of one scene share out/NAME by default) would mix their outputs, both
  // exiting 0. DIR/.lock is held (flock) for the run; the kernel drops it when
  // the process ends, however it ends.
  struct DirectoryLock {
    int fd = -1;
    ~DirectoryLock() {
      if (fd >= 0) ::close(fd);
    }
  } lock;
  const std::filesystem::path lock_path = opt.out_dir / ".lock";
  lock.fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock.fd < 0) throw IoError(fmt::format("cannot open {}: {}", lock_path.string(), std::strerror(errno)));
  RunReport report;
  if (::flock(lock.fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    // A file system without flock (NFS without its lock manager: ENOLCK; some
    // FUSE ones: EOPNOTSUPP, ENOSYS) cannot keep two runs apart, but must not
    // stop every run (review finding): the run goes on and says so.
    if (err == ENOLCK || err == EOPNOTSUPP || err == ENOTSUP || err == ENOSYS)
      report.warnings.push_back(
          fmt::format("cannot lock {} ({}): the file system does not lock files, so nothing "
                      "keeps a second run out of {}",
                      lock_path.string(), std::strerror(err), opt.out_dir.string()));
    else
      throw IoError(err == EWOULDBLOCK
                        ? fmt::format("{}: another slugflow run is writing into this directory ({} is locked); "
                                      "wait for it, or give this run another --out",
                                      opt.out_dir.string(), lock_path.string())
                        : fmt::format("cannot lock {}: {}", lock_path.string(), std::strerror(err)));
  }
  // DIR/scene.resolved.toml: the scene as resolved, under a line naming its source
  auto write_resolved_scene = [&](const std::string& source) {
    std::ostringstream os;
    os << "# Resolved scene: the input with --set applied and every default filled in.\n"
       << "# Source: " << toml_comment_text(source) << "\n"
       << scene.resolved << "\n";
    write_atomic(opt.out_dir / "scene.resolved.toml", os.str());
  };

  // Checkpoints: the resolved scene text is embedded and its hash checked on resume.
  const std::string scene_text = [&] {
    std::ostringstream os;
    os << scene.resolved;
    return os.str();
  }();
  // gas.enabled with the gas starting at or after the end: a run without any coupling step, said so
  if (scene.gas.enabled && scene.gas.start_time >= scene.end_time)
    report.warnings.push_back(
        fmt::format("gas.start_time = {:g} s is not before time.end = {:g} s: this run has no "
                    "gas (DEM only)",
                    scene.gas.start_time, scene.end_time));
  const auto t_setup = clock_type::now();
  // A resume starts from the checkpoint's particles (the state is restored below);
  // the scene's insertion runs only for a new run.
  ParticleStore resumed;
  std::string refusal;
  report.particles_from_checkpoint =
      opt.resume && latest_checkpoint_particles(opt.out_dir, scene_text, resumed, &refusal);
  // No checkpoint passes: refused now, before an insertion that would only
  // delay the refusal (or end in an insertion error that hides it).
  if (opt.resume && !report.particles_from_checkpoint) throw CheckpointError(refusal);
  DemSystem dem(scene, report.particles_from_checkpoint ? std::move(resumed) : insert_particles(scene));
  std::unique_ptr<CoupledSystem> coupled;
  if (scene.gas.enabled) coupled = std::make_unique<CoupledSystem>(dem, scene);
  report.setup_time = seconds_since(t_setup);
  dem.phase_times() = PhaseTimes{};  // the first build and forces are set-up, not the time loop
  report.particles = static_cast<std::int64_t>(dem.particles().size());
  std::unique_ptr<PhaseTrace> trace;  // --trace: the first opt.trace_steps steps, written by finish()
  if (!opt.trace_path.empty()) trace = std::make_unique<PhaseTrace>(dem.phase_times(), opt.trace_steps);

  const double dt = scene.dt;
  const std::int64_t total_steps = std::llround(scene.end_time / dt);
  const std::int64_t series_every = steps_for(scene.series_interval, dt);
  const std::int64_t frame_every = steps_for(scene.frame_interval, dt);

  std::vector<std::string> columns = {"time", "step", "kinetic_energy", "rotational_energy", "potential_energy",
                                      "pair_contacts", "wall_contacts", "max_overlap_over_d", "max_speed",
                                      "momentum_x", "momentum_y", "momentum_z", "neighbor_builds", "wall_time"};
  if (coupled)  // SPEC §5 signals: overall drop, axial ΔP between x = 1.0 and 1.04 m, radial ΔP at x = 1.0 m
    for (const char* c : {"gas_on", "pressure_drop", "dp_axial_1.00_1.04", "dp_radial_1.00", "min_porosity",
                          "simple_iterations", "gas_mass_flow", "slugs", "slug_front", "slug_tail", "slug_length",
                          "slug_concentration", "slug_front_unwrapped", "slug_velocity",
                          "slug_mean_particle_velocity", "solid_flowrate_1.00", "slug_fluid_force_over_weight",
                          "slug_wall_force_over_weight", "slug_particle_force_over_weight"})
      columns.emplace_back(c);
  // Slugs by the paper's rule on the gas columns' cross-sections (SPEC §5).
  std::unique_ptr<SlugTracker> slugs;
  if (coupled)
    slugs = std::make_unique<SlugTracker>(scene.domain_length[0], scene.domain_length[1] * scene.domain_length[2],
                                          scene.gas.cells[0], 0.4, 1.0);
  CsvSeries series(opt.out_dir / "series.csv", columns);
  PvdSeries pvd(opt.out_dir / "particles.pvd");
  std::size_t frames_written = 0;
  std::filesystem::create_directories(opt.out_dir / "frames", ec);
  if (ec) throw IoError(fmt::format("cannot create {}: {}", (opt.out_dir / "frames").string(), ec.message()));
  // Frames of an earlier run into the same directory would sit beside this
  // run's series without being in its .pvd: remove them (only our own pattern).
  // A resumed run keeps them: its .pvd lists them, and it rewrites the later ones.
  // So are an earlier run's checkpoints: a resume must find this run's only.
  if (!opt.resume) {
    remove_frames_from(opt.out_dir / "frames", 0);
    for (const auto& old : list_checkpoints(opt.out_dir)) std::filesystem::remove(old, ec);
    // and its summary and .pvd, which would describe that run beside this one's files until
    // this one writes its own (a run without frames writes no .pvd at all)
    std::filesystem::remove(opt.out_dir / "summary.json", ec);
    std::filesystem::remove(opt.out_dir / "particles.pvd", ec);
    // The scene goes in once the set-up above has succeeded: a run that fails
    // there (an insertion that cannot place its particles) leaves an earlier
    // run in DIR as it was, resumable. (A resumed run's scene was read from this file.)
    write_resolved_scene(scene.source);
  }

  RunProgress run_progress;
  run_progress.threads = threads;
  const CheckpointParts parts{&dem, coupled.get(), slugs.get(), &series, &pvd, &run_progress};
  if (opt.resume) {
    const auto path = load_latest_checkpoint(opt.out_dir, scene_text, parts, &report.warnings);
    report.resumed_from = path.string();
    // A resume may move time.end (scene_difference_but_end_time), but not to before
    // the checkpoint; --until must move it past the checkpoint, by a step at least.
    const std::int64_t at = dem.step_count();
    if (at > total_steps || (opt.end_moved && at == total_steps))
      throw SceneError(
          fmt::format("{} {} s: the run in {} is already at t = {:.9g} s (step {}, {}); allowed: {:.9g} s or later",
                      opt.end_moved ? "--until" : "time.end =", scene.end_time, opt.out_dir.string(), dem.time(), at,
                      path.filename().string(), static_cast<double>(at + (opt.end_moved ? 1 : 0)) * dt));
    if (opt.end_moved) {
      // the directory's scene takes the new end; its Source line keeps the run's first input
      std::string source = scene.source;
      {
        std::ifstream old(opt.out_dir / "scene.resolved.toml");
        std::string line;
        while (std::getline(old, line))
          if (line.rfind("# Source: ", 0) == 0) {
            source = line.substr(10, line.find(", with time.end moved") - 10);
            break;
          }
      }
      write_resolved_scene(fmt::format("{}, with time.end moved to {} s by --until", source, scene.end_time));
    }
    frames_written = run_progress.frames_written;
    // DIR becomes this trajectory's at once: a run killed after this checkpoint
    // left later frames, .pvd entries and series rows on disk, which the .pvd
    // and series would otherwise list until the next frame and flush (and
    // forever, for a resume stopped before them). Frames are numbered in order:
    // those from frames_written on are the abandoned trajectory's.
    remove_frames_from(opt.out_dir / "frames", frames_written);
    if (pvd.size() > 0 || std::filesystem::exists(opt.out_dir / "particles.pvd", ec)) pvd.write();
    series.flush();
    if (run_progress.threads != threads)
      report.warnings.push_back(fmt::format("{} was written with {} threads, resuming with {}: the continuation is "
                                            "bitwise identical only at the same thread count",
                                            path.string(), run_progress.threads, threads));
    run_progress.threads = threads;
  }
  const std::int64_t checkpoint_every =
      scene.checkpoint.interval > 0 ? steps_for(scene.checkpoint.interval, dt) : 0;
  // The time-loop clock continues from the checkpoint's wall time.
  const auto t0 = clock_type::now() - std::chrono::duration_cast<clock_type::duration>(
                                          std::chrono::duration<double>(run_progress.wall_seconds));
  auto last_checkpoint_wall = clock_type::now();
  // Full pressure P(x) at mid-height, linear between cell centres along x.
  auto pressure_at_x = [&](double x, int k) {
    const auto& lat = coupled->lattice();
    const double h = lat.h[0];
    const double f = x / h - 0.5;
    const int i0 = static_cast<int>(std::floor(f));
    const double w = f - i0;
    // full_pressure accepts i shifted by whole periods (eq. 8)
    return (1 - w) * coupled->pressure_at(i0, 0, k) + w * coupled->pressure_at(i0 + 1, 0, k);
  };
  auto add_series_row = [&] {
    const DemSnapshot s = dem.snapshot();
    std::vector<double> row = {dem.time(), static_cast<double>(dem.step_count()), s.kinetic_energy,
                               s.rotational_energy, s.potential_energy, static_cast<double>(s.pair_contacts),
                               static_cast<double>(s.wall_contacts), s.max_overlap_over_d, s.max_speed,
                               s.momentum[0], s.momentum[1], s.momentum[2],
                               static_cast<double>(dem.neighbor_builds()), seconds_since(t0)};
    if (coupled) {
      const int nz = coupled->lattice().n[2];
      const bool on = coupled->gas_on() && coupled->stats().gas_steps > 0;
      row.insert(row.end(),
                 {on ? 1.0 : 0.0, on ? coupled->pressure_drop() : 0.0,
                  on ? pressure_at_x(1.0, nz / 2) - pressure_at_x(1.04, nz / 2) : 0.0,
                  on ? pressure_at_x(1.0, 0) - pressure_at_x(1.0, nz - 1) : 0.0, coupled->stats().min_porosity,
                  static_cast<double>(coupled->stats().last.iterations), coupled->stats().last.mass_flow});
      const SlugSample ss = slugs->sample(dem.particles(), dem.time());
      const Slug none{};
      const Slug& big = ss.slugs.empty() ? none : ss.slugs[0];
      const double g = std::sqrt(scene.gravity_vector[0] * scene.gravity_vector[0] +
                                 scene.gravity_vector[1] * scene.gravity_vector[1] +
                                 scene.gravity_vector[2] * scene.gravity_vector[2]);
      const SlugForces sf = ss.slugs.empty() || g == 0
                                ? SlugForces{}
                                : slug_axial_forces(dem.particles(), big, scene.domain_length[0], dem.wall_force_x(), g);
      row.insert(row.end(), {static_cast<double>(ss.slugs.size()), big.front, big.tail, big.length,
                             big.concentration, ss.front_unwrapped, ss.slug_velocity, big.mean_particle_velocity,
                             ss.solid_flowrate, sf.fluid, sf.wall, sf.particle});
    }
    series.add_row(row);
  };
  // Gas frame: ε, P (full, eq. 8), interstitial u, and the cell-averaged particle
  // velocity (eq. 10, weighted by the particles' cell weights) as cell data.
  std::vector<double> pfull, pvx, pvy, pvz, pw, zero_v;
  auto write_gas_frame = [&](std::size_t frame) {
    const CellLattice& lat = coupled->lattice();
    const auto& st = coupled->gas().state();
    const std::size_t nc = lat.cells();
    pfull.resize(nc);
    pvx.assign(nc, 0.0);
    pvy.assign(nc, 0.0);
    pvz.assign(nc, 0.0);
    pw.assign(nc, 0.0);
    for (int k = 0; k < lat.n[2]; ++k)
      for (int j = 0; j < lat.n[1]; ++j)
        for (int i = 0; i < lat.n[0]; ++i) pfull[lat.index(i, j, k)] = coupled->pressure_at(i, j, k);
    const PorosityField& pf = coupled->porosity();
    const ParticleStore& p = dem.particles();
    if (pf.offsets.size() == p.size() + 1)
      for (std::size_t q = 0; q < p.size(); ++q)
        for (std::int32_t e = pf.offsets[q]; e < pf.offsets[q + 1]; ++e) {
          const std::size_t c = static_cast<std::size_t>(pf.cell[e]);
          pvx[c] += pf.weight[e] * p.vx[q];
          pvy[c] += pf.weight[e] * p.vy[q];
          pvz[c] += pf.weight[e] * p.vz[q];
          pw[c] += pf.weight[e];
        }
    for (std::size_t c = 0; c < nc; ++c)
      if (pw[c] > 0) {
        pvx[c] /= pw[c];
        pvy[c] /= pw[c];
        pvz[c] /= pw[c];
      }
    if (st.v.size() != nc) zero_v.assign(nc, 0.0);  // 2D (ny = 1): the gas has no v
    const double* v = st.v.size() == nc ? st.v.data() : zero_v.data();
    const std::vector<CellArray> arrays = {{"porosity", {st.eps.data()}},
                                           {"pressure", {pfull.data()}},
                                           {"gas_velocity", {st.u.data(), v, st.w.data()}},
                                           {"particle_velocity", {pvx.data(), pvy.data(), pvz.data()}}};
    const std::string name = fmt::format("frames/gas_{:06d}.vti", frame);
    write_atomic(opt.out_dir / name, vti_cells(lat.n, lat.h, arrays));
    pvd.add(dem.time(), name, 1);
  };
  auto write_frame = [&] {
    if (!scene.write_frames) return;
    const std::size_t frame = frames_written++;
    const std::string name = fmt::format("frames/particles_{:06d}.vtp", frame);
    write_atomic(opt.out_dir / name, vtp_particles(dem.particles()));
    pvd.add(dem.time(), name, 0);
    if (coupled && coupled->stats().gas_steps > 0) write_gas_frame(frame);
  };
  auto write_summary = [&] {
    const double ps = static_cast<double>(report.steps) * static_cast<double>(report.particles);
    nlohmann::json j;
    j["scene"] = scene.name;
    j["source"] = scene.source;
    j["status"] = report.status;
    if (!report.error.empty()) j["error"] = report.error;
    j["threads"] = threads;
    j["particles"] = report.particles;
    j["steps"] = report.steps;
    j["dt"] = dt;
    j["simulated_time"] = report.simulated_time;
    j["setup_seconds"] = report.setup_time;
    j["wall_seconds"] = report.wall_time;
    j["particle_steps_per_second"] = report.wall_time > 0 ? ps / report.wall_time : 0.0;
    j["ns_per_particle_step"] = report.ns_per_particle_step;
    j["phases"] = phases_json(report.phases, ps);
    j["neighbor_builds"] = dem.neighbor_builds();
    j["morton_sorts"] = dem.neighbor_builder().stats().sorts;
    j["pair_kernel_sizes"] = dem.one_size_pairs() ? "one" : "per_particle";  // (OneSize, kernels/contact_forces.hpp)
    {  // distinct pairs either way: a full list holds each pair twice
      const NeighborList& l = dem.neighbor_list();
      j["neighbor_list"] = l.half ? "half" : "full";
      j["list_entries"] = l.pairs();
      j["pairs_in_list"] = l.half ? l.pairs() : l.pairs() / 2;
      const NearList& near = dem.near_list();  // (neighbor.near_skin; 0 builds when off)
      j["near_list_builds"] = near.builds;
      j["near_list_entries"] = near.entries();
      j["near_list_skipped_intervals"] = dem.near_list_skipped_intervals();  // (near_policy = "adaptive")
    }
    if (coupled) {  // the overlapped step's hand-over through streamed copies (engine/coupling/copy_tuner.hpp)
      j["streamed_copy_steps"] = coupled->streamed_copy_steps();
      j["copy_tuner_trials"] = coupled->copy_tuner().trials();
      j["porosity_clamped_samples"] = coupled->stats().porosity_clamped_samples;
      j["max_porosity_shift"] = coupled->stats().max_porosity_shift;
    }
    j["memory"] = memory_json(report.memory);
    if (report.status == "failed") {  // the state in memory failed its checks: do not report it
      write_atomic(opt.out_dir / "summary.json",
                   j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
      return;
    }
    const DemSnapshot s = dem.snapshot();
    j["final"] = {{"kinetic_energy", s.kinetic_energy},     {"rotational_energy", s.rotational_energy},
                  {"pair_contacts", s.pair_contacts},       {"wall_contacts", s.wall_contacts},
                  {"max_overlap_over_d", s.max_overlap_over_d}, {"max_speed", s.max_speed}};
    write_atomic(opt.out_dir / "summary.json", j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
  };
  auto finish = [&](const char* status) {
    report.status = status;
    if (coupled && coupled->stats().porosity_clamped_samples > 0)
      report.warnings.push_back(fmt::format(
          "{} particle samples of the interpolated porosity fell to gas.min_porosity = {:g} and were held there "
          "(the drag used the bound; summary.json: porosity_clamped_samples). The least-squares extrapolation "
          "goes below the cells' porosity next to steep gradients: gas.interpolation = \"nearest_cell\" or "
          "coarser gas.cells avoid it",
          coupled->stats().porosity_clamped_samples, scene.gas.min_porosity));
    report.steps = dem.step_count();
    report.simulated_time = dem.time();
    report.wall_time = seconds_since(t0);
    report.phases = dem.phase_times();
    const double ps = static_cast<double>(report.steps) * static_cast<double>(report.particles);
    report.ns_per_particle_step = ps > 0 ? 1e9 * report.wall_time / ps : 0.0;
    report.memory = measure_memory(dem, coupled.get());
    // the series and the summary first: a trace that cannot be written must not cost them
    series.flush();
    write_summary();
    if (trace) write_atomic(opt.trace_path, trace->json());
  };

  // Of a state that passed the stability checks only (the caller checks).
  auto checkpoint = [&] {
    ScopedPhase t(dem.phase_times().output);
    const auto tw = clock_type::now();
    run_progress.frames_written = frames_written;
    run_progress.wall_seconds = seconds_since(t0);
    report.checkpoint =
        write_checkpoint(opt.out_dir, dem.step_count(), scene_text, parts, scene.checkpoint.keep, &report.checkpoint_bytes)
            .string();
    report.checkpoint_seconds = seconds_since(tw);
    last_checkpoint_wall = clock_type::now();
  };

  if (!opt.resume) {
    PhaseTrace::Step traced(trace.get(), 0);  // "step 0": the output of the initial state
    ScopedPhase t(dem.phase_times().output);
    add_series_row();
    write_frame();
    series.flush();
  }
  const bool progress = opt.progress && ::isatty(STDERR_FILENO);
  auto last_progress = clock_type::now();
  try {
    while (dem.step_count() < total_steps) {
      PhaseTrace::Step traced(trace.get(), dem.step_count() + 1);  // this iteration, output included
      if (coupled) coupled->step();
      else dem.step();
      const std::int64_t k = dem.step_count();
      const bool series_due = k % series_every == 0 || k == total_steps;
      const bool frame_due = k % frame_every == 0 || k == total_steps;
      if (series_due || frame_due) {
        {  // output is written only of a state that passed the checks
          ScopedPhase tc(dem.phase_times().other);
          dem.check_stability();
        }
        ScopedPhase t(dem.phase_times().output);
        if (series_due) add_series_row();
        if (frame_due) {
          write_frame();
          series.flush();
        }
      }
      const bool interrupted = interrupt_flag != 0 || k == opt.stop_at_step;
      const bool checkpoint_due =
          k < total_steps && (interrupted || (checkpoint_every > 0 && k % checkpoint_every == 0) ||
                              (scene.checkpoint.wall_interval > 0 &&
                               seconds_since(last_checkpoint_wall) >= scene.checkpoint.wall_interval));
      if (checkpoint_due) {
        {
          ScopedPhase tc(dem.phase_times().other);
          dem.check_stability();
        }
        checkpoint();
      }
      if (interrupted && k < total_steps) {
        if (progress) std::fprintf(stderr, "\n");
        finish("interrupted");
        return report;
      }
      if (progress && seconds_since(last_progress) > 0.5) {
        last_progress = clock_type::now();
        const double wall = seconds_since(t0);
        const double frac = static_cast<double>(k) / static_cast<double>(total_steps);
        const double rate = static_cast<double>(k) * static_cast<double>(report.particles) / wall;
        std::fprintf(stderr, "\r  t = %.4f s  %5.1f %%  ETA %6.0f s  %.3g particle-steps/s   ", dem.time(),
                     100.0 * frac, wall * (1.0 - frac) / std::max(frac, 1e-12), rate);
      }
    }
  } catch (const StabilityError& e) {
    if (progress) std::fprintf(stderr, "\n");
    report.error = e.what();
    finish("failed");
    return report;
  }
  if (progress) std::fprintf(stderr, "\n");
  {
    PhaseTrace::Step traced(trace.get(), dem.step_count() + 1, PhaseTrace::Step::Kind::end);
    checkpoint();  // the end state passed the checks at k == total_steps above
  }
  finish("completed");
  return report;
}

}  // namespace

// The run in an arena of exactly `threads` slots, not only under a cap on the
// threads: TBB's static partitioner cuts a loop into as many pieces as the
// arena has slots, and the DEM step relies on one piece per thread to keep each
// block on one core (engine/dem.cpp, for_blocks). With the default arena,
// --threads 2 on a 16-core machine would cut every loop into 16 pieces shared
// by 2 threads in no fixed way.
RunReport run_scene(const Scene& scene, const RunOptions& opt) {
  const int threads = opt.threads > 0 ? opt.threads : tbb::info::default_concurrency();
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
  tbb::task_arena arena(threads);
  return arena.execute([&] { return run_in_arena(scene, opt, threads); });
}

void install_interrupt_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_interrupt;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;  // file writes in progress complete; the loop polls the flag
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
}

bool interrupt_requested() { return interrupt_flag != 0; }
void clear_interrupt() { interrupt_flag = 0; }

}  // namespace slugflow
