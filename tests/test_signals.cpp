// Signals and kill -9 (issue 6 item 3), with the real `slugflow` binary in a
// child process (fork/exec), on the small coupled scene (checkpoint_support.hpp).
//
// Invariants checked:
//  - SIGINT / SIGTERM: exit status 4, summary.json says "interrupted", a
//    checkpoint of the step reached is on disk, and `--resume` then ends
//    bitwise where an uninterrupted run ends (state, frames, .pvd, series
//    without its wall_time column);
//  - a second SIGINT ends the process at once with 130;
//  - SIGKILL at 5 seeded random moments: after each, every file in the run
//    directory is complete (JSON parses, VTK files end with </VTKFile>, CSV
//    lines are whole, checkpoints pass their checksum; *.tmp is allowed), and
//    resuming after the last kill still ends bitwise where the uninterrupted run ends.
#include <fcntl.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "checkpoint_support.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;
using test::slurp;
using namespace std::chrono_literals;

#define EXPECT_CONTAINS(hay, needle) EXPECT_NE(std::string(hay).find(needle), std::string::npos) << "in: " << (hay)

// 1200 steps of the small coupled scene (about 3 s on 2 threads), a checkpoint
// every 20 steps, a series row every 10, a frame every 100.
std::vector<std::string> scene_args() {
  std::vector<std::string> a;
  auto o = test::small_coupled_overrides();
  for (const char* s :
       {"time.end=0.003", "output.series_interval=2.5e-5", "output.frame_interval=2.5e-4", "checkpoint.interval=5e-5"})
    o.emplace_back(s);
  a.emplace_back("run");
  a.emplace_back("builtin:slug");
  for (const auto& s : o) {
    a.emplace_back("--set");
    a.push_back(s);
  }
  return a;
}

// Starts `slugflow ARGS` with stdout/stderr into DIR/../NAME.out|err; returns its pid.
pid_t spawn(const std::vector<std::string>& args, const fs::path& log) {
  std::vector<std::string> all = {SLUGFLOW_EXE};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : all) argv.push_back(s.data());
  argv.push_back(nullptr);
  const std::string out = log.string() + ".out", err = log.string() + ".err";
  const pid_t pid = ::fork();
  if (pid == 0) {  // only async-signal-safe calls until exec
    const int fo = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fe = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fi = ::open("/dev/null", O_RDONLY);
    ::dup2(fi, 0);
    ::dup2(fo, 1);
    ::dup2(fe, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

// Exit code, or 128 + signal; -1 on timeout (the child is then killed).
int wait_for(pid_t pid, std::chrono::milliseconds timeout = 60s) {
  const auto t0 = std::chrono::steady_clock::now();
  int st = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid, &st, WNOHANG);
    if (r == pid) break;
    if (std::chrono::steady_clock::now() - t0 > timeout) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &st, 0);
      return -1;
    }
    std::this_thread::sleep_for(2ms);
  }
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

bool wait_until(const std::function<bool()>& cond, std::chrono::milliseconds timeout = 30s) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!cond()) {
    if (std::chrono::steady_clock::now() - t0 > timeout) return false;
    std::this_thread::sleep_for(1ms);
  }
  return true;
}

int run_to_end(std::vector<std::string> args, const fs::path& log) { return wait_for(spawn(args, log)); }

// Step of the newest checkpoint in DIR (ckpt_<step>.bin), −1 if none.
std::int64_t newest_checkpoint_step(const fs::path& dir) {
  const auto all = list_checkpoints(dir);
  if (all.empty()) return -1;
  return std::stoll(all.front().stem().string().substr(5));
}

// Waits until the run in DIR has checkpointed step `step` or later, or until
// the child has exited (it is then reaped by the caller's wait_for). Progress,
// not wall time, places the signals: a quiet machine runs the 1200 steps in
// well under a second, a loaded one in several.
void wait_for_progress(pid_t pid, const fs::path& dir, std::int64_t step) {
  wait_until([&] {
    if (newest_checkpoint_step(dir) >= step) return true;
    siginfo_t info{};  // exited? (WNOWAIT: leave it for wait_for to reap)
    return ::waitid(P_PID, static_cast<id_t>(pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == pid;
  });
}

std::vector<std::string> with(std::vector<std::string> a, std::initializer_list<std::string> more) {
  a.insert(a.end(), more);
  return a;
}

// Every file a run leaves is whole: see the header comment.
void expect_no_half_written_file(const fs::path& dir) {
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const fs::path& p = e.path();
    const std::string ext = p.extension().string(), name = p.string();
    if (ext == ".tmp") continue;  // a write the kill interrupted: never renamed into place
    if (p.filename() == ".lock") {  // the run's directory lock (run.cpp): empty, held by flock only
      EXPECT_EQ(fs::file_size(p), 0u) << name;
      continue;
    }
    const std::string b = slurp(p);
    if (ext == ".json") {
      EXPECT_FALSE(nlohmann::json::parse(b, nullptr, false).is_discarded()) << name;  // parse without throwing
    } else if (ext == ".vtp" || ext == ".vti" || ext == ".pvd") {
      const std::string end = "</VTKFile>\n";
      EXPECT_TRUE(b.size() > end.size() && b.compare(b.size() - end.size(), end.size(), end) == 0) << name;
    } else if (ext == ".csv") {
      ASSERT_FALSE(b.empty()) << name;
      EXPECT_EQ(b.back(), '\n') << name;
      std::istringstream in(b);
      std::string line;
      std::getline(in, line);
      const auto commas = std::count(line.begin(), line.end(), ',');
      while (std::getline(in, line)) EXPECT_EQ(std::count(line.begin(), line.end(), ','), commas) << name;
    } else if (ext == ".toml") {
      EXPECT_NO_THROW((void)load_scene(name)) << name;
    } else if (ext == ".bin") {
      EXPECT_NO_THROW((void)checkpoint_scene_text(p)) << name;
    } else {
      ADD_FAILURE() << "unexpected file " << name;
    }
  }
}

class Signals : public ::testing::Test {
 protected:
  // One uninterrupted run, the reference of the tests that compare (made on
  // first use: ctest runs each test in its own process).
  static void TearDownTestSuite() {
    delete reference_;
    reference_ = nullptr;
  }
  static fs::path ref() {
    if (!reference_) {
      reference_ = new test::TempDir("slugflow_sig_ref");
      EXPECT_EQ(run_to_end(with(scene_args(), {"--out", (reference_->path() / "run").string(), "--threads", "2"}),
                           reference_->path() / "log"),
                0)
          << slurp(reference_->path() / "log.err");
    }
    return reference_->path() / "run";
  }

  // The resumed run ends where the reference ends, bit for bit.
  void expect_same_as_reference(const fs::path& run) {
    const Scene scene = load_scene((ref() / "scene.resolved.toml").string());
    test::RestoredRun a(scene, list_checkpoints(ref()).front()), b(scene, list_checkpoints(run).front());
    EXPECT_EQ(a.dem->step_count(), 1200);
    test::expect_same_state(a, b);
    test::expect_same_outputs(ref(), run);
  }

  // Starts the run, waits for its time loop (the first series row), lets it
  // run `after`, sends `sig`.
  // Sends `sig` once the run has checkpointed step `step` (of 1200).
  int interrupt(int sig, std::int64_t step) {
    const pid_t pid = spawn(with(scene_args(), {"--out", run_dir().string(), "--threads", "2"}), log_);
    wait_for_progress(pid, run_dir(), step);
    ::kill(pid, sig);
    return wait_for(pid);
  }
  fs::path run_dir() const { return dir_.path() / "run"; }

  static test::TempDir* reference_;
  test::TempDir dir_{"slugflow_sig"};
  fs::path log_ = dir_.path() / "log";
};
test::TempDir* Signals::reference_ = nullptr;

void signal_then_resume(int sig, int code, const fs::path& dir, const fs::path& log) {
  EXPECT_EQ(code, 4) << slurp(log.string() + ".err");
  const auto summary = nlohmann::json::parse(slurp(dir / "summary.json"));
  EXPECT_EQ(summary["status"], "interrupted");
  const std::int64_t steps = summary["steps"];
  EXPECT_GT(steps, 0);
  EXPECT_LT(steps, 1200) << "signal " << sig << " came after the end";
  const auto all = list_checkpoints(dir);
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.front().filename(), fmt::format("ckpt_{:012d}.bin", steps)) << "checkpoint of the step reached";
  EXPECT_CONTAINS(slurp(log.string() + ".err"), "--resume");
  EXPECT_EQ(run_to_end({"run", "--resume", dir.string(), "--threads", "2"}, log), 0) << slurp(log.string() + ".err");
  EXPECT_CONTAINS(slurp(log.string() + ".out"), "resumed from");
}

TEST_F(Signals, SigintCheckpointsExitsWith4AndResumesBitwise) {
  const int code = interrupt(SIGINT, 200);
  signal_then_resume(SIGINT, code, run_dir(), log_);
  expect_same_as_reference(run_dir());
}

TEST_F(Signals, SigtermCheckpointsExitsWith4AndResumesBitwise) {
  const int code = interrupt(SIGTERM, 600);
  signal_then_resume(SIGTERM, code, run_dir(), log_);
  expect_same_as_reference(run_dir());
}

// The first SIGINT is sent during set-up (inserting the 11 000 particles of
// the default scene, well over 100 ms here), so the second, sent as soon as the
// handler has said it got the first, arrives while the run cannot have ended.
TEST_F(Signals, SecondSigintExitsAtOnce) {
  const pid_t pid = spawn({"run", "builtin:slug", "--out", run_dir().string(), "--set", "time.end=1"}, log_);
  ASSERT_TRUE(wait_until([&] { return fs::exists(run_dir() / "scene.resolved.toml"); }));
  ::kill(pid, SIGINT);
  ASSERT_TRUE(wait_until([&] { return slurp(log_.string() + ".err").find("interrupted") != std::string::npos; }));
  const auto t0 = std::chrono::steady_clock::now();
  ::kill(pid, SIGINT);
  EXPECT_EQ(wait_for(pid), 130);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  EXPECT_FALSE(fs::exists(run_dir() / "summary.json"));
}

TEST_F(Signals, KillNineAtRandomMomentsLosesNothing) {
  // Seeded kill points: once the run has checkpointed a random step between
  // its progress so far and the end (1200 steps, checkpoints every 20), plus a
  // random 0–15 ms, so a kill lands in a step, in an output write or in a
  // checkpoint write, whatever the machine's speed.
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> fraction(0.1, 0.7);
  std::uniform_int_distribution<int> extra_ms(0, 15);
  int killed = 0;
  std::string points;
  for (int round = 0; round < 5; ++round) {
    const bool resume = !list_checkpoints(run_dir()).empty();
    const auto args = resume ? std::vector<std::string>{"run", "--resume", run_dir().string(), "--threads", "2"}
                             : with(scene_args(), {"--out", run_dir().string(), "--threads", "2"});
    const pid_t pid = spawn(args, log_);
    const std::int64_t done = std::max<std::int64_t>(0, newest_checkpoint_step(run_dir()));
    const auto target = done + static_cast<std::int64_t>(fraction(rng) * static_cast<double>(1200 - done));
    const int ms = extra_ms(rng);
    wait_for_progress(pid, run_dir(), target);
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    ::kill(pid, SIGKILL);
    const int code = wait_for(pid);
    if (code == 128 + SIGKILL) ++killed;
    const auto all = list_checkpoints(run_dir());
    points += fmt::format(" step {} + {} ms{} -> {};", target, ms, resume ? " (resumed)" : "",
                          all.empty() ? std::string("no checkpoint") : all.front().filename().string());
    if (fs::exists(run_dir())) expect_no_half_written_file(run_dir());
  }
  std::printf("  kill points:%s\n", points.c_str());
  EXPECT_GE(killed, 3) << "most kills must hit a running process:" << points;
  ASSERT_FALSE(list_checkpoints(run_dir()).empty()) << points;
  EXPECT_EQ(run_to_end({"run", "--resume", run_dir().string(), "--threads", "2"}, log_), 0)
      << slurp(log_.string() + ".err");
  expect_no_half_written_file(run_dir());
  expect_same_as_reference(run_dir());
}

// --resume on damaged or missing checkpoints: exit 1, the path and the reason.
TEST_F(Signals, ResumeRefusesDamagedCheckpoints) {
  EXPECT_EQ(run_to_end({"run", "--resume", (dir_.path() / "nothing").string()}, log_), 1);
  EXPECT_CONTAINS(slurp(log_.string() + ".err"), "no scene.resolved.toml and no checkpoint");

  fs::copy(ref(), run_dir(), fs::copy_options::recursive);
  for (const auto& p : list_checkpoints(run_dir())) {  // flip one bit in each
    std::string b = slurp(p);
    b[b.size() / 2] ^= 0x04;
    std::ofstream(p, std::ios::binary | std::ios::trunc) << b;
  }
  EXPECT_EQ(run_to_end({"run", "--resume", run_dir().string()}, log_), 1);
  const std::string err = slurp(log_.string() + ".err");
  EXPECT_CONTAINS(err, "no usable checkpoint");
  EXPECT_CONTAINS(err, list_checkpoints(run_dir()).front().string());
  EXPECT_CONTAINS(err, "checksum");
}

// On a file system that does not lock files (flock: ENOLCK, here through an
// LD_PRELOAD shim), the run goes on with a warning that nothing keeps a second
// run out (review finding: every run there was refused, exit 2).
TEST(DirectoryLock, AFileSystemWithoutFlockRunsWithAWarning) {
  test::TempDir d("slugflow_flock");
  const fs::path out = d.path() / "out", log = d.path() / "run";
  ::setenv("LD_PRELOAD", FLOCK_UNSUPPORTED_SHIM, 1);
  const pid_t pid = spawn(
      {"run", "builtin:pile", "--out", out.string(), "--set", "insert[0].count=10", "--set", "time.end=0.0001"}, log);
  ::unsetenv("LD_PRELOAD");
  EXPECT_EQ(wait_for(pid), 0) << slurp(log.string() + ".err");
  EXPECT_CONTAINS(slurp(log.string() + ".err"), "cannot lock " + (out / ".lock").string() +
                                                    " (No locks available): the file system does not lock files");
  EXPECT_EQ(nlohmann::json::parse(slurp(out / "summary.json"))["status"], "completed");
}

}  // namespace
}  // namespace slugflow
