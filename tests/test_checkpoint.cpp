// Checkpoint / resume (issue 6 items 1–2), in process through run_scene.
//
// Invariant checked: a run of 2N steps straight and the same run stopped
// after N steps (checkpoint) and resumed for N more end in the same state,
// bit for bit — every particle field, the neighbour list with its contact
// history, the gas fields, the slug tracker — and write the same frames, the
// same .pvd and the same series.csv byte for byte (its wall_time column,
// wall-clock seconds, excepted). And every damaged checkpoint is refused with
// a message naming the file and what is wrong.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "checkpoint_support.hpp"
#include "engine/gas/gas_solver.hpp"
#include "engine/insertion.hpp"
#include "engine/particles.hpp"
#include "engine/run.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;
using test::slurp;

void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

#define EXPECT_CONTAINS(hay, needle) EXPECT_NE(std::string(hay).find(needle), std::string::npos) << "in: " << (hay)

// DEM only: the small scene (checkpoint_support.hpp) with 600 in its plug, without
// gas, pressed into contact by 300 g (gravity 3000 m/s^2) so that contacts
// form, history accumulates and the list is rebuilt (skin 0.2 mm, about 30
// builds, a Morton re-sort every third) within 2N = 600 steps of 2.5 µs. A
// series row every 10 steps, a frame every 100, a checkpoint every 100 (two kept).
std::vector<std::string> dem_overrides(const std::string& count = "600") {
  auto o = test::small_coupled_overrides();
  for (auto& s : o)
    if (s.rfind("insert[0].count=", 0) == 0) s = "insert[0].count=" + count;
  for (const char* s : {"gas.enabled=false", "physics.gravity_vector=[0, 0, -3000]", "neighbor.skin=2e-4",
                        "neighbor.sort_interval=3", "time.end=0.0015", "output.series_interval=2.5e-5",
                        "output.frame_interval=2.5e-4", "checkpoint.interval=2.5e-4"})
    o.emplace_back(s);
  return o;
}
Scene dem_scene() { return load_scene("builtin:slug", dem_overrides()); }

// The small coupled scene (checkpoint_support.hpp): 2N = 120 steps, gas every step.
Scene coupled_scene(const std::vector<std::string>& extra = {}) {
  auto o = test::small_coupled_overrides();
  for (const char* s :
       {"time.end=3e-4", "output.series_interval=2.5e-5", "output.frame_interval=1e-4", "checkpoint.interval=7.5e-5"})
    o.emplace_back(s);
  o.insert(o.end(), extra.begin(), extra.end());
  return load_scene("builtin:slug", o);
}

RunReport run(const Scene& s, const fs::path& dir, bool resume = false, std::int64_t stop = -1) {
  RunOptions o;
  o.out_dir = dir;
  o.threads = 2;
  o.resume = resume;
  o.stop_at_step = stop;
  return run_scene(s, o);
}

fs::path final_checkpoint(const fs::path& dir) {
  const auto all = list_checkpoints(dir);
  EXPECT_FALSE(all.empty());
  return all.empty() ? fs::path() : all.front();
}

void straight_vs_resumed(const Scene& scene, std::int64_t stop, bool dem_only = false) {
  test::TempDir a("slugflow_ckpt_a"), b("slugflow_ckpt_b");
  const RunReport ra = run(scene, a.path());
  ASSERT_EQ(ra.status, "completed") << ra.error;
  const RunReport rb1 = run(scene, b.path(), false, stop);
  ASSERT_EQ(rb1.status, "interrupted") << rb1.error;
  EXPECT_EQ(rb1.steps, stop);
  const RunReport rb2 = run(scene, b.path(), true);
  ASSERT_EQ(rb2.status, "completed") << rb2.error;
  EXPECT_EQ(fs::path(rb2.resumed_from).filename(), fmt::format("ckpt_{:012d}.bin", stop));
  EXPECT_TRUE(rb2.warnings.empty());
  // the resume built its DEM system from the checkpoint's particles, not the scene's insertion
  EXPECT_FALSE(ra.particles_from_checkpoint);
  EXPECT_TRUE(rb2.particles_from_checkpoint);
  EXPECT_EQ(ra.steps, rb2.steps);

  test::RestoredRun sa(scene, final_checkpoint(a.path())), sb(scene, final_checkpoint(b.path()));
  EXPECT_EQ(sa.dem->step_count(), ra.steps);
  if (dem_only) {  // the case exercises what a resume must carry over
    EXPECT_GT(sa.dem->neighbor_builds(), 10);
    EXPECT_GT(sa.dem->neighbor_builder().stats().sorts, 3);
    const auto& h = sa.dem->neighbor_list().hist_x;
    EXPECT_GT(std::count_if(h.begin(), h.end(), [](double v) { return v != 0.0; }), 100) << "contact history";
  }
  test::expect_same_state(sa, sb);
  test::expect_same_outputs(a.path(), b.path());
}

TEST(Checkpoint, DemOnlyResumeIsBitwiseIdentical) { straight_vs_resumed(dem_scene(), 300, true); }

// A completed run continued past its end (slugflow run --resume DIR --until T):
// the scene with a later time.end resumes the first run's final checkpoint
// (RunOptions::end_moved) and ends bitwise where a straight run to T ends, with
// the same frames, .pvd and series. The first end, 0.00075 s = 300 steps, is on
// the series, frame and checkpoint grids, so the first run's rows at its end
// are rows the straight run writes too.
TEST(Checkpoint, RunContinuedPastItsEndIsBitwiseTheLongerRun) {
  test::TempDir a("slugflow_until_a"), b("slugflow_until_b");
  const Scene longer = dem_scene();  // to 0.0015 s
  auto shorter_overrides = dem_overrides();
  shorter_overrides.emplace_back("time.end=0.00075");
  const Scene shorter = load_scene("builtin:slug", shorter_overrides);
  ASSERT_EQ(run(longer, a.path()).status, "completed");
  const RunReport first = run(shorter, b.path());
  ASSERT_EQ(first.status, "completed") << first.error;
  EXPECT_EQ(first.steps, 300);
  RunOptions o;
  o.out_dir = b.path();
  o.threads = 2;
  o.resume = true;
  o.end_moved = true;
  const RunReport continued = run_scene(longer, o);
  ASSERT_EQ(continued.status, "completed") << continued.error;
  EXPECT_EQ(fs::path(continued.resumed_from).filename(), fmt::format("ckpt_{:012d}.bin", 300));
  EXPECT_EQ(continued.steps, 600);
  test::RestoredRun sa(longer, final_checkpoint(a.path())), sb(longer, final_checkpoint(b.path()));
  EXPECT_EQ(sb.dem->step_count(), 600);
  test::expect_same_state(sa, sb);
  test::expect_same_outputs(a.path(), b.path());
  // the directory's scene now ends at the new end: a plain resume takes it
  EXPECT_EQ(load_scene((b.path() / "scene.resolved.toml").string()).end_time, 0.0015);
  EXPECT_CONTAINS(slurp(b.path() / "scene.resolved.toml"), "by --until");
  // the refusal of resuming `shorter` with these options ("" and a failure if it resumed)
  auto refusal = [&](const char* what) {
    try {
      run_scene(shorter, o);
    } catch (const SceneError& e) {
      return std::string(e.what());
    }
    ADD_FAILURE() << what;
    return std::string();
  };
  // an end at or before the run's time is refused, naming it, and leaves the directory's scene alone
  const std::string until_earlier = refusal("continued to an earlier end");
  EXPECT_CONTAINS(until_earlier, "--until 0.00075 s");
  EXPECT_CONTAINS(until_earlier, "already at t = 0.0015 s (step 600");
  EXPECT_CONTAINS(until_earlier, "allowed: 0.0015025 s or later");
  EXPECT_EQ(load_scene((b.path() / "scene.resolved.toml").string()).end_time, 0.0015);
  // nor does a plain resume take an end before the checkpoint (a hand-edited scene.resolved.toml)
  o.end_moved = false;
  const std::string earlier = refusal("resumed to an end before the checkpoint");
  EXPECT_CONTAINS(earlier, "time.end = 0.00075 s");
  EXPECT_CONTAINS(earlier, "allowed: 0.0015 s or later");
  // without end_moved, another end time is still the same scene to resume
  auto later = dem_overrides();
  later.emplace_back("time.end=0.00175");
  EXPECT_EQ(run_scene(load_scene("builtin:slug", later), o).steps, 700);
}

// Stopped between two periodic checkpoints (the stop writes its own).
TEST(Checkpoint, DemOnlyResumeBetweenCheckpoints) { straight_vs_resumed(dem_scene(), 137, true); }

TEST(Checkpoint, CoupledResumeIsBitwiseIdentical) { straight_vs_resumed(coupled_scene(), 60); }

// gas.refactor_interval = 16 carries SIP factors across steps, so the stop at
// step 60 falls between two factorisations (at 48 and 64): the checkpoint must
// hold the factors and their age for the resumed run to continue bitwise.
TEST(Checkpoint, CoupledResumeWithFactorsKeptAcrossStepsIsBitwiseIdentical) {
  straight_vs_resumed(coupled_scene({"gas.refactor_interval=16"}), 60);
}

// The overlapped step's copy tuner and its count of streamed-copy steps are
// checkpointed, so that a resumed run's summary covers the whole run: the
// restored count is the one the interrupted run reported (2 threads; the tuner
// starts with the copies, so the count is not 0).
TEST(Checkpoint, StreamedCopyStepsSurviveAResume) {
  const Scene scene = coupled_scene();
  test::TempDir d("slugflow_ckpt_copies");
  ASSERT_EQ(run(scene, d.path(), false, 60).status, "interrupted");
  const nlohmann::json j = nlohmann::json::parse(slurp(d.path() / "summary.json"));
  const std::int64_t reported = j.at("streamed_copy_steps").get<std::int64_t>();
  EXPECT_GT(reported, 0);
  test::RestoredRun r(scene, final_checkpoint(d.path()));
  EXPECT_EQ(r.coupled->streamed_copy_steps(), reported);
  EXPECT_EQ(r.coupled->copy_tuner().trials(), j.at("copy_tuner_trials").get<std::int64_t>());
}

// The round trip itself: encode → decode into fresh systems → encode again gives the same bytes.
TEST(Checkpoint, EncodeDecodeRoundTrip) {
  const Scene scene = coupled_scene();
  test::TempDir d("slugflow_ckpt_rt");
  ASSERT_EQ(run(scene, d.path(), false, 30).status, "interrupted");
  const fs::path p = final_checkpoint(d.path());
  test::RestoredRun r(scene, p);
  EXPECT_EQ(r.dem->step_count(), 30);
  EXPECT_TRUE(encode_checkpoint(test::scene_text(scene), r.parts()) == slurp(p));
}

// What reading `written` back into `back` says: "accepted", or the CheckpointError's message.
template <class T>
std::string read_back_into(T written, T back, const char* file) {
  CheckpointWriter w;
  w(written);
  CheckpointReader r(w.bytes(), file);
  try {
    r(back);
  } catch (const CheckpointError& e) {
    return std::string(e.what());
  }
  return std::string("accepted");
}

// A neighbour list read back whole but inconsistent (a valid checksum does not
// prove the contents) is refused before the rebuild of its owners and
// crossing entries indexes with it.
TEST(Checkpoint, InconsistentNeighbourListIsRefused) {
  auto read_back = [](NeighborList written) {
    NeighborList back;
    back.half = true;
    return read_back_into(std::move(written), std::move(back), "list.bin");
  };
  NeighborList good;  // 3 particles: 0 lists 1 and 2, 1 lists 2
  good.offsets = {0, 2, 3, 3};
  good.neighbor = {1, 2, 2};
  good.hist_x = good.hist_y = good.hist_z = {0.0, 0.0, 0.0};
  EXPECT_EQ(read_back(good), "accepted");
  NeighborList bad = good;
  bad.offsets = {0, 3, 2, 3};
  EXPECT_CONTAINS(read_back(bad), "list.bin: damaged checkpoint: neighbour list: offsets[2] = 2 < offsets[1] = 3");
  bad = good, bad.neighbor[1] = 7;
  EXPECT_CONTAINS(read_back(bad), "entry 1 names particle 7, outside [0, 3)");
  bad = good, bad.offsets.back() = 5;
  EXPECT_CONTAINS(read_back(bad), "the offsets end at 5, the list has 3 entries");
  bad = good, bad.offsets.front() = 1;
  EXPECT_CONTAINS(read_back(bad), "the first offset is 1");
  bad = good, bad.hist_y.pop_back();
  EXPECT_CONTAINS(read_back(bad), "2 history values for 3 entries");
  bad = good, bad.offsets.clear();
  EXPECT_CONTAINS(read_back(bad), "0 offsets for 0 particles");
}

// The gas solver's SIP factors (kept across steps with gas.refactor_interval)
// bound the sweeps' loops, and its state the cell loops: those of another grid
// are refused on reading.
TEST(Checkpoint, GasFactorsOfAnotherGridAreRefused) {
  auto solver = [](int nx, int nz = 3) {
    gas::GasParams prm;
    prm.factorization = gas::Factorization::PerStep;
    prm.refactor_interval = 4;
    prm.mass_flow = 1.205 * 2.0 * 0.013 * 0.05;
    return gas::GasSolver(gas::Grid{nx, 1, nz, 0.01 * nx, 0.013, 0.05}, gas::Boundaries::periodic_channel(), prm);
  };
  gas::GasSolver written = solver(6);
  written.step(2.5e-6, std::vector<double>(18, 0.6), {});  // factorises
  EXPECT_EQ(read_back_into(written, solver(6), "gas.bin"), "accepted");
  EXPECT_CONTAINS(read_back_into(written, solver(5), "gas.bin"), "gas.bin: damaged checkpoint: the gas solver's");
  // the same nx ny, another nz (the factors' own test compared nx ny alone): the state does not fit
  EXPECT_CONTAINS(read_back_into(written, solver(6, 4), "gas.bin"),
                  "gas.bin: damaged checkpoint: the gas solver's state does not fit its grid");
}

// The same for the particle store: every field, wall history and the id map
// must have one entry per particle (the resume runs a neighbour build on the
// store before the rest of the checkpoint is restored).
TEST(Checkpoint, InconsistentParticleStoreIsRefused) {
  auto read_back = [](ParticleStore written) {
    return read_back_into(std::move(written), ParticleStore{}, "particles.bin");
  };
  const ParticleStore good = insert_particles(dem_scene());
  ASSERT_GT(good.size(), 100u);
  ASSERT_FALSE(good.wall_history.empty());
  EXPECT_EQ(read_back(good), "accepted");
  ParticleStore bad = good;
  bad.vy.pop_back();
  EXPECT_CONTAINS(read_back(bad),
                  fmt::format("particles.bin: damaged checkpoint: particles: vy has {} entries for {} particles",
                              good.size() - 1, good.size()));
  bad = good, bad.wall_history[1].push_back(0.0);
  EXPECT_CONTAINS(read_back(bad), "wall history 1 has");
  bad = good, std::swap(bad.index_of_id[3], bad.index_of_id[4]);
  EXPECT_CONTAINS(read_back(bad), "index_of_id does not invert id");
}

// A resume builds its DEM system from the particles latest_checkpoint_particles
// reads: they must be those the full restore then holds (the probe reads the
// parts in the file's order: the progress, then the DEM system's store).
TEST(Checkpoint, ProbedParticlesAreTheRestoredOnes) {
  const Scene scene = dem_scene();
  test::TempDir d("slugflow_ckpt_probe");
  ASSERT_EQ(run(scene, d.path(), false, 120).status, "interrupted");
  ParticleStore probed;
  ASSERT_TRUE(latest_checkpoint_particles(d.path(), test::scene_text(scene), probed));
  test::RestoredRun r(scene, final_checkpoint(d.path()));
  const ParticleStore& restored = r.dem->particles();
  EXPECT_TRUE(probed.inconsistency().empty());
  EXPECT_EQ(probed.id, restored.id);
  EXPECT_EQ(probed.x, restored.x);
  EXPECT_EQ(probed.vz, restored.vz);
  EXPECT_EQ(probed.wy, restored.wy);
  EXPECT_EQ(probed.radius, restored.radius);
  EXPECT_EQ(probed.wall_history, restored.wall_history);
  ParticleStore none;  // another scene's checkpoints are not read (another end time alone is the same scene)
  EXPECT_FALSE(
      latest_checkpoint_particles(d.path(), test::scene_text(load_scene("builtin:slug", dem_overrides("599"))), none));
  EXPECT_EQ(none.size(), 0u);
}

class Damaged : public ::testing::Test {
 protected:
  void SetUp() override {
    const RunReport rep = run(scene_, dir_.path(), false, 150);  // checkpoints at 100 and 150
    ASSERT_EQ(rep.status, "interrupted");
    all_ = list_checkpoints(dir_.path());
    ASSERT_EQ(all_.size(), 2u);
    latest_ = all_[0];
    bytes_ = slurp(latest_);
  }
  std::string refusal(const std::string& bytes, const std::string& text) {
    const fs::path p = dir_.path() / "damaged.bin";
    spit(p, bytes);
    test::RestoredRun probe(scene_, all_[1]);  // a valid state to decode into
    try {
      decode_checkpoint(slurp(p), p, text, probe.parts());
    } catch (const CheckpointError& e) {
      EXPECT_CONTAINS(e.what(), p.string());
      return e.what();
    }
    ADD_FAILURE() << "accepted";
    return "";
  }
  const Scene scene_ = dem_scene();
  test::TempDir dir_{"slugflow_ckpt_bad"};
  std::vector<fs::path> all_;
  fs::path latest_;
  std::string bytes_;
};

TEST_F(Damaged, TruncatedIsRefused) {
  const std::string text = test::scene_text(scene_);
  EXPECT_CONTAINS(refusal(bytes_.substr(0, bytes_.size() / 2), text), "truncated");
  EXPECT_CONTAINS(refusal(bytes_.substr(0, bytes_.size() - 1), text), "truncated");
  EXPECT_CONTAINS(refusal(bytes_.substr(0, 17), text), "truncated");
  EXPECT_CONTAINS(refusal("", text), "truncated");
}

TEST_F(Damaged, FlippedBitIsRefusedByTheChecksum) {
  const std::string text = test::scene_text(scene_);
  for (std::size_t at : {std::size_t{40}, bytes_.size() / 3, bytes_.size() - 1}) {
    std::string b = bytes_;
    b[at] ^= 0x10;
    EXPECT_CONTAINS(refusal(b, text), "checksum");
  }
}

TEST_F(Damaged, OtherVersionAndBadMagicAreRefused) {
  const std::string text = test::scene_text(scene_);
  std::string b = bytes_;
  const std::uint32_t v = 99;
  std::memcpy(b.data() + 8, &v, sizeof v);
  EXPECT_CONTAINS(refusal(b, text), "version 99");
  b = bytes_;
  b[0] = 'X';
  EXPECT_CONTAINS(refusal(b, text), "not a slugflow checkpoint");
}

TEST_F(Damaged, CheckpointOfAnotherSceneIsRefused) {
  const Scene other = load_scene("builtin:slug", dem_overrides("599"));
  EXPECT_CONTAINS(refusal(bytes_, test::scene_text(other)), "another scene");
  EXPECT_CONTAINS(refusal(bytes_, test::scene_text(other)),
                  "insert[0].count = 600 in the checkpoint, 599 in this scene");
  // another end time too does not make it the same scene
  auto other_and_later = dem_overrides("599");
  other_and_later.emplace_back("time.end=0.002");
  EXPECT_CONTAINS(refusal(bytes_, test::scene_text(load_scene("builtin:slug", other_and_later))),
                  "only time.end may differ");
  // and through the run: a resume with another scene refuses every candidate
  RunOptions o;
  o.out_dir = dir_.path();
  o.threads = 2;
  o.resume = true;
  try {
    run_scene(other, o);
    ADD_FAILURE() << "resumed another scene";
  } catch (const CheckpointError& e) {
    EXPECT_CONTAINS(e.what(), "no usable checkpoint");
    EXPECT_CONTAINS(e.what(), latest_.string());
    EXPECT_CONTAINS(e.what(), "another scene");
  }
}

// A corrupt newest checkpoint: the resume falls back to the previous one, says
// so, and still ends bitwise where the straight run ends.
TEST_F(Damaged, CorruptLatestFallsBackToThePrevious) {
  std::string b = bytes_;
  b[b.size() / 2] ^= 0x01;
  spit(latest_, b);
  const RunReport rep = run(scene_, dir_.path(), true);
  ASSERT_EQ(rep.status, "completed") << rep.error;
  EXPECT_EQ(fs::path(rep.resumed_from), all_[1]);
  EXPECT_TRUE(rep.particles_from_checkpoint);  // (the previous one's: the newest fails its checksum)
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_CONTAINS(rep.warnings[0], latest_.string());
  EXPECT_CONTAINS(rep.warnings[0], "checksum");

  test::TempDir a("slugflow_ckpt_ref");
  ASSERT_EQ(run(scene_, a.path()).status, "completed");
  test::RestoredRun sa(scene_, final_checkpoint(a.path())), sb(scene_, final_checkpoint(dir_.path()));
  test::expect_same_state(sa, sb);
  test::expect_same_outputs(a.path(), dir_.path());
}

// After that fallback, the corrupt checkpoint of a later step belongs to the
// abandoned trajectory: the resumed run's first checkpoint removes it (review
// finding: it counted towards checkpoint.keep, so the good 100 went and the
// corrupt 150 stayed, refused again at every resume).
TEST_F(Damaged, ALaterCheckpointOfTheAbandonedTrajectoryIsRemoved) {
  std::string b = bytes_;
  b[b.size() / 2] ^= 0x01;
  spit(latest_, b);
  const RunReport rep = run(scene_, dir_.path(), true, 120);  // stopped at 120: a checkpoint there
  ASSERT_EQ(rep.status, "interrupted") << rep.error;
  EXPECT_EQ(fs::path(rep.resumed_from), all_[1]);
  const auto now = list_checkpoints(dir_.path());
  ASSERT_EQ(now.size(), 2u);
  EXPECT_EQ(now[0].filename().string(), "ckpt_000000000120.bin");
  EXPECT_EQ(now[1], all_[1]) << "checkpoint.keep = 2: the good older one stays";
}

// A run killed after a checkpoint leaves later frames, .pvd entries and
// series rows on disk. The resume makes DIR its own trajectory's at once, also
// when it stops before its next frame (review finding: the .pvd kept listing
// the killed run's later frames, and they stayed in frames/).
TEST(Checkpoint, AResumeDropsTheKilledRunsLaterFrames) {
  test::TempDir d("slugflow_ckpt_frames");
  const Scene s = dem_scene();  // a frame and a checkpoint every 100 steps, 600 steps
  ASSERT_EQ(run(s, d.path()).status, "completed");
  ASSERT_TRUE(fs::exists(d.path() / "frames" / "particles_000006.vtp"));
  fs::remove(d.path() / "checkpoints" / "ckpt_000000000600.bin");  // as if killed before it: 500 is the last
  const RunReport rep = run(s, d.path(), true, 520);               // and stopped before the next frame
  ASSERT_EQ(rep.status, "interrupted") << rep.error;
  EXPECT_FALSE(fs::exists(d.path() / "frames" / "particles_000006.vtp"));
  EXPECT_TRUE(fs::exists(d.path() / "frames" / "particles_000005.vtp"));
  const std::string pvd = slurp(d.path() / "particles.pvd");
  EXPECT_EQ(pvd.find("particles_000006.vtp"), std::string::npos) << pvd;
  EXPECT_NE(pvd.find("particles_000005.vtp"), std::string::npos) << pvd;
  const std::string series = slurp(d.path() / "series.csv");
  const std::string last = series.substr(series.rfind('\n', series.size() - 2) + 1);
  EXPECT_EQ(last.rfind("0.0013,520,", 0), 0u) << last;
}

TEST_F(Damaged, NoUsableCheckpointIsRefused) {
  for (const auto& p : all_) spit(p, slurp(p).substr(0, 100));
  RunOptions o;
  o.out_dir = dir_.path();
  o.resume = true;
  try {
    run_scene(scene_, o);
    ADD_FAILURE() << "resumed from truncated checkpoints";
  } catch (const CheckpointError& e) {
    for (const auto& p : all_) EXPECT_CONTAINS(e.what(), p.string());
    EXPECT_CONTAINS(e.what(), "truncated");
  }
  fs::remove_all(dir_.path() / "checkpoints");
  try {
    run_scene(scene_, o);
    ADD_FAILURE() << "resumed without a checkpoint";
  } catch (const CheckpointError& e) {
    EXPECT_CONTAINS(e.what(), "no checkpoint");
  }
}

TEST(Checkpoint, KeepsTheNewestN) {
  test::TempDir d("slugflow_ckpt_keep");
  Scene s = load_scene("builtin:pile", {"insert[0].count=200", "time.end=2.5e-4", "checkpoint.interval=2.5e-5",
                                        "checkpoint.keep=3", "output.frames=false"});
  ASSERT_EQ(run(s, d.path()).status, "completed");
  const auto all = list_checkpoints(d.path());
  ASSERT_EQ(all.size(), 3u);  // of 10 written: steps 80, 90 and the end, 100
  EXPECT_EQ(all[0].filename(), "ckpt_000000000100.bin");
  EXPECT_EQ(all[2].filename(), "ckpt_000000000080.bin");
}

// Past step 1e12 the names grow a 13th digit: they are still listed, in step
// order (not name order), and a new checkpoint still removes the later ones
// (review finding: the listing wanted exactly 12 digits and the pruning compared
// names, so ckpt_1000000000000 was invisible and counted as earlier than
// ckpt_999999999998).
// Checkpoint files of one small state under chosen step numbers, in a DIR of their own.
class CheckpointFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(run(scene_, run_.path()).status, "completed");
    state_ = std::make_unique<test::RestoredRun>(scene_, list_checkpoints(run_.path()).front());
  }
  void write(std::int64_t step, int keep) {
    write_checkpoint(d_.path(), step, test::scene_text(scene_), state_->parts(), keep);
  }
  std::vector<std::string> names() const {
    std::vector<std::string> out;
    for (const auto& p : list_checkpoints(d_.path())) out.push_back(p.filename().string());
    return out;
  }
  const Scene scene_ = load_scene("builtin:pile", {"insert[0].count=20", "time.end=2.5e-5", "output.frames=false"});
  test::TempDir run_{"slugflow_ckpt_files_run"}, d_{"slugflow_ckpt_files"};
  std::unique_ptr<test::RestoredRun> state_;
};

TEST_F(CheckpointFiles, StepsPast1e12AreListedAndPrunedByNumber) {
  for (const std::int64_t step : {5LL, 999'999'999'999LL, 1'000'000'000'000LL}) write(step, 10);
  EXPECT_EQ(names(),
            (std::vector<std::string>{"ckpt_1000000000000.bin", "ckpt_999999999999.bin", "ckpt_000000000005.bin"}));
  write(999'999'999'998LL, 10);
  EXPECT_EQ(names(), (std::vector<std::string>{"ckpt_999999999998.bin", "ckpt_000000000005.bin"}));
}

// A checkpoint of another format version in DIR is another build's (review
// finding: bisecting between builds in one DIR, a resume that refused a later
// checkpoint of the other build removed it at its first checkpoint): a new
// checkpoint neither removes it nor counts it towards checkpoint.keep; its own
// later and older ones go as before.
TEST_F(CheckpointFiles, AnotherFormatVersionsCheckpointIsLeftAlone) {
  for (const std::int64_t step : {100, 200, 300}) write(step, 10);
  const fs::path other = d_.path() / "checkpoints" / "ckpt_000000000300.bin";
  std::string b = slurp(other);
  b[8] = static_cast<char>(kCheckpointVersion + 1);  // the version field, after the 8-byte magic
  spit(other, b);
  write(150, 1);
  EXPECT_EQ(names(), (std::vector<std::string>{"ckpt_000000000300.bin", "ckpt_000000000150.bin"}))
      << "200 (later, this build's) and 100 (beyond keep = 1) go; 300 (another version) stays, not counted";
}

// checkpoint.wall_interval: any positive interval shorter than a step gives a
// checkpoint after every step (the wall clock is read once per step).
TEST(Checkpoint, WallIntervalWritesCheckpoints) {
  test::TempDir d("slugflow_ckpt_wall");
  Scene s = load_scene("builtin:pile", {"insert[0].count=200", "time.end=5e-5", "checkpoint.wall_interval=1e-9",
                                        "checkpoint.keep=1000", "output.frames=false"});
  ASSERT_EQ(run(s, d.path()).status, "completed");
  EXPECT_EQ(list_checkpoints(d.path()).size(), 20u);  // steps 1 … 19 and the end, 20
}

TEST(Checkpoint, SceneKeysAreChecked) {
  auto refused = [](const std::string& set) {
    try {
      load_scene("builtin:pile", {set});
    } catch (const SceneError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_CONTAINS(refused("checkpoint.interval=-1"), "checkpoint.interval = -1 is outside [0, inf)");
  EXPECT_CONTAINS(refused("checkpoint.wall_interval=nan"), "checkpoint.wall_interval");
  EXPECT_CONTAINS(refused("checkpoint.keep=0"), "checkpoint.keep = 0 is outside [1, 1000]");
  EXPECT_CONTAINS(refused("checkpoint.intervall=1"), "did you mean 'checkpoint.interval'");
  const Scene s = load_scene("builtin:pile");
  EXPECT_EQ(s.checkpoint.interval, 0.0);
  EXPECT_EQ(s.checkpoint.wall_interval, 0.0);
  EXPECT_EQ(s.checkpoint.keep, 2);
}

// fnv1a64 against the published FNV-1a 64 test vectors (Fowler/Noll/Vo).
TEST(Checkpoint, Fnv1a64KnownValues) {
  EXPECT_EQ(fnv1a64(""), 0xcbf29ce484222325ull);
  EXPECT_EQ(fnv1a64("a"), 0xaf63dc4c8601ec8cull);
  EXPECT_EQ(fnv1a64("foobar"), 0x85944171f73967e8ull);
}

}  // namespace
}  // namespace slugflow
