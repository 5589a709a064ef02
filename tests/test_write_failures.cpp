// Failing writes (issue 6 item 5), for real: the `slugflow` binary in a child
// process whose writes fail — a file-size limit (RLIMIT_FSIZE with SIGXFSZ
// ignored, so write() returns EFBIG), a full device (a .tmp name pointing at
// /dev/full: ENOSPC), an output path through a regular file (ENOTDIR) and a
// file name taken by a directory (rename: EISDIR). Everything here runs as
// root, so permission bits would not block a write; these failures do.
// Each must exit 2 naming the path and the OS error, leave no .tmp file, and
// leave every file written before the failure complete (engine/output.cpp
// writes NAME.tmp and renames it over NAME).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "engine/scene.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;
using test::slurp;

struct Result {
  int code = -1;
  std::string err;
};

// fork + exec of slugflow ARGS with stdout to /dev/null, stderr to a file, and
// (when fsize > 0) the largest file it may write limited to `fsize` bytes.
Result run_child(const std::vector<std::string>& args, const fs::path& dir, rlim_t fsize = 0) {
  const fs::path err = dir / "child.stderr";
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd_err = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fd_null = ::open("/dev/null", O_RDWR);
    if (fd_err < 0 || fd_null < 0) ::_exit(126);
    ::dup2(fd_null, 0);
    ::dup2(fd_null, 1);
    ::dup2(fd_err, 2);
    if (fsize > 0) {
      ::signal(SIGXFSZ, SIG_IGN);  // write() then fails with EFBIG instead of killing the process
      const rlimit lim{fsize, fsize};
      if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(126);
    }
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(SLUGFLOW_EXE));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(SLUGFLOW_EXE, argv.data());
    ::_exit(127);
  }
  Result r;
  int st = 0;
  if (pid < 0 || ::waitpid(pid, &st, 0) != pid) return r;
  if (WIFEXITED(st)) r.code = WEXITSTATUS(st);
  else if (WIFSIGNALED(st)) r.code = 128 + WTERMSIG(st);
  r.err = slurp(err);
  return r;
}

std::vector<fs::path> tmp_files(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().extension() == ".tmp") out.push_back(e.path());
  return out;
}

// A frame is complete when it ends with the VTK trailer and the Points array
// holds NumberOfPoints x 3 doubles (the layout of engine/output.cpp).
bool complete_frame(const fs::path& p, std::int64_t points) {
  const std::string s = slurp(p);
  const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
  if (s.size() < tail.size() || s.compare(s.size() - tail.size(), tail.size(), tail) != 0) return false;
  std::smatch m;
  if (!std::regex_search(s, m, std::regex(R"re(NumberOfPoints="(\d+)")re")) || std::stoll(m[1]) != points) return false;
  // every appended array: an 8-byte count and that many bytes, exactly filling the blob
  const auto us = s.find('_', s.find("<AppendedData encoding=\"raw\">"));
  std::size_t at = us + 1;
  const std::size_t end = s.size() - tail.size();
  int arrays = 0;
  while (at < end) {
    std::uint64_t bytes = 0;
    if (at + 8 > end) return false;
    std::memcpy(&bytes, s.data() + at, 8);
    at += 8 + bytes;
    ++arrays;
  }
  return at == end && arrays == 8;  // points, id, radius, velocity, omega, force, connectivity, offsets
}

// The files a .pvd lists (file="..." attributes), in order.
std::vector<std::string> pvd_files(const fs::path& p) {
  const std::string text = slurp(p);
  std::vector<std::string> out;
  const std::regex ds(R"re(file="([^"]*)")re");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), ds); it != std::sregex_iterator(); ++it)
    out.push_back((*it)[1]);
  return out;
}

// series.csv: a header and rows of the header's width, every cell a number.
std::size_t complete_series_rows(const fs::path& p) {
  std::stringstream ss(slurp(p));
  std::string line;
  if (!std::getline(ss, line)) return 0;
  const auto width = std::count(line.begin(), line.end(), ',');
  std::size_t rows = 0;
  while (std::getline(ss, line)) {
    if (std::count(line.begin(), line.end(), ',') != width) return 0;
    ++rows;
  }
  return ss.eof() ? rows : 0;
}

// A small, fast DEM run: 10 particles of the pile, a series row every 4 steps
// and a frame every 400; 4000 steps in all.
std::vector<std::string> small_run(const fs::path& out) {
  return {"run",   "builtin:pile", "--out", out.string(), "--threads", "1",
          "--set", "insert[0].count=10", "--set", "time.end=0.01",
          "--set", "output.series_interval=1e-5", "--set", "output.frame_interval=0.001"};
}

// RLIMIT_FSIZE = 16 KiB: frames of 10 particles (~3 KB) fit, series.csv (a row
// of ~250 B every 4 steps) outgrows it after ~60 rows, at a frame's flush.
TEST(WriteFailures, FileSizeLimitExits2NamingThePathAndKeepsEarlierFiles) {
  test::TempDir d("slugflow_test_write");
  const fs::path out = d.path() / "out";
  const Result r = run_child(small_run(out), d.path(), 16 * 1024);
  ASSERT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find((out / "series.csv.tmp").string()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(std::strerror(EFBIG)), std::string::npos) << r.err;  // "File too large"
  EXPECT_TRUE(tmp_files(out).empty());
  // what was written before is complete: the resolved scene loads back, the
  // frames decode, the last good series.csv has whole rows and fits the limit
  EXPECT_NO_THROW((void)load_scene((out / "scene.resolved.toml").string()));
  int frames = 0;
  for (const auto& e : fs::directory_iterator(out / "frames")) {
    EXPECT_TRUE(complete_frame(e.path(), 10)) << e.path();
    ++frames;
  }
  EXPECT_GE(frames, 1);
  // the .pvd is complete XML and every frame it lists is there and complete
  EXPECT_NE(slurp(out / "particles.pvd").find("</VTKFile>"), std::string::npos);
  const auto listed = pvd_files(out / "particles.pvd");
  EXPECT_GE(listed.size(), 1u);
  for (const auto& f : listed) EXPECT_TRUE(complete_frame(out / f, 10)) << f;
  ASSERT_TRUE(fs::exists(out / "series.csv"));
  EXPECT_LE(fs::file_size(out / "series.csv"), 16u * 1024);
  EXPECT_GE(complete_series_rows(out / "series.csv"), 1u);
}

// A full device: series.csv.tmp is a symbolic link to /dev/full, so the
// atomic write opens it and write() fails with ENOSPC.
TEST(WriteFailures, DiskFullExits2NamingThePath) {
  test::TempDir d("slugflow_test_write");
  const fs::path out = d.path() / "out";
  fs::create_directories(out);
  fs::create_symlink("/dev/full", out / "series.csv.tmp");
  const Result r = run_child(small_run(out), d.path());
  ASSERT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find((out / "series.csv.tmp").string()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(std::strerror(ENOSPC)), std::string::npos) << r.err;  // "No space left on device"
  EXPECT_FALSE(fs::exists(fs::symlink_status(out / "series.csv.tmp")));       // removed, not left behind
  EXPECT_FALSE(fs::exists(out / "series.csv"));
  EXPECT_NO_THROW((void)load_scene((out / "scene.resolved.toml").string()));
}

// A full device at the second checkpoint: its .tmp name is a link to
// /dev/full. The run exits 2 naming it; the first checkpoint stays intact (its
// checksum verifies when --resume loads it) and the run resumes from it to the
// end. Checkpoints every 0.002 s = 800 steps of the pile's Δt = 2.5e-6 s.
TEST(WriteFailures, FailedCheckpointWriteKeepsTheLastGoodOne) {
  test::TempDir d("slugflow_test_write");
  const fs::path out = d.path() / "out";
  fs::create_directories(out / "checkpoints");
  const fs::path second = out / "checkpoints" / "ckpt_000000001600.bin.tmp";
  fs::create_symlink("/dev/full", second);
  std::vector<std::string> args = small_run(out);
  args.insert(args.end(), {"--set", "checkpoint.interval=0.002"});
  const Result r = run_child(args, d.path());
  ASSERT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find(second.string()), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(std::strerror(ENOSPC)), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(fs::symlink_status(second)));
  ASSERT_TRUE(fs::exists(out / "checkpoints" / "ckpt_000000000800.bin"));
  const Result resumed = run_child({"run", "--resume", out.string(), "--threads", "1"}, d.path());
  ASSERT_EQ(resumed.code, 0) << resumed.err;
  EXPECT_NE(slurp(out / "summary.json").find("\"completed\""), std::string::npos);
  EXPECT_TRUE(fs::exists(out / "checkpoints" / "ckpt_000000004000.bin"));  // the end, step 4000
}

// --out through a regular file (ENOTDIR), and frames/ taken by a file.
TEST(WriteFailures, OutputPathThroughAFileExits2) {
  test::TempDir d("slugflow_test_write");
  const fs::path file = d.path() / "plain";
  std::ofstream(file) << "keep me\n";
  const Result a = run_child(small_run(file / "sub" / "out"), d.path());
  EXPECT_EQ(a.code, 2) << a.err;
  EXPECT_NE(a.err.find((file / "sub" / "out").string()), std::string::npos) << a.err;
  EXPECT_NE(a.err.find(std::strerror(ENOTDIR)), std::string::npos) << a.err;  // "Not a directory"
  EXPECT_EQ(slurp(file), "keep me\n");

  const fs::path out = d.path() / "out";
  fs::create_directories(out);
  std::ofstream(out / "frames") << "not a directory\n";
  const Result b = run_child(small_run(out), d.path());
  EXPECT_EQ(b.code, 2) << b.err;
  EXPECT_NE(b.err.find((out / "frames").string()), std::string::npos) << b.err;
  EXPECT_EQ(slurp(out / "frames"), "not a directory\n");
}

// The rename step fails: summary.json is a directory, so everything before it
// is written and complete, and the failure names both paths.
TEST(WriteFailures, RenameOverADirectoryExits2AndKeepsTheOutputs) {
  test::TempDir d("slugflow_test_write");
  const fs::path out = d.path() / "out";
  fs::create_directories(out / "summary.json" / "x");
  const Result r = run_child(small_run(out), d.path());
  ASSERT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find((out / "summary.json").string()), std::string::npos) << r.err;
  EXPECT_TRUE(r.err.find(std::strerror(EISDIR)) != std::string::npos ||
              r.err.find(std::strerror(ENOTEMPTY)) != std::string::npos || r.err.find(std::strerror(EEXIST)) != std::string::npos)
      << r.err;
  EXPECT_TRUE(tmp_files(out).empty());
  EXPECT_EQ(complete_series_rows(out / "series.csv"), 1001u);  // t = 0 and every 4th of 4000 steps
  int frames = 0;
  for (const auto& e : fs::directory_iterator(out / "frames")) {
    EXPECT_TRUE(complete_frame(e.path(), 10)) << e.path();
    ++frames;
  }
  EXPECT_EQ(frames, 11);  // t = 0, 0.001, ..., 0.01
}

}  // namespace
}  // namespace slugflow
