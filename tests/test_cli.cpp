// The `slugflow` command (issue 2 items 7–9), run as a user runs it: the real
// binary, with stdout and stderr redirected to files (so neither is a
// terminal). Exit status contract (apps/slugflow.cpp, README): 0 success,
// 1 bad input, 2 an output could not be written, 3 a stability check stopped
// the run.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "engine/contact_model.hpp"
#include "engine/scene.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;

// A fresh directory per test, removed afterwards.
struct TempDir : test::TempDir {
  TempDir() : test::TempDir("slugflow_test_cli") {}
};
using test::slurp;

struct Result {
  int code = -1;
  std::string out, err;
};

// Runs `slugflow ARGS` with stdin from /dev/null and stdout/stderr into files.
Result slugflow(const std::string& args, const fs::path& scratch) {
  const fs::path out = scratch / "cli.stdout", err = scratch / "cli.stderr";
  const std::string cmd = std::string("'") + SLUGFLOW_EXE + "' " + args + " </dev/null >'" + out.string() + "' 2>'" +
                          err.string() + "'";
  const int st = std::system(cmd.c_str());
  Result r;
  if (WIFEXITED(st)) r.code = WEXITSTATUS(st);
  else if (WIFSIGNALED(st)) r.code = 128 + WTERMSIG(st);
  r.out = slurp(out);
  r.err = slurp(err);
  fs::remove(out);
  fs::remove(err);
  return r;
}

std::string quote(const fs::path& p) {
  std::string q(1, '\'');
  q += p.string();
  q += '\'';
  return q;
}

std::vector<fs::path> tmp_files(const fs::path& dir) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().extension() == ".tmp") out.push_back(e.path());
  return out;
}

// The number after `label` (a regex) in `text`, NaN when absent.
double number_after(const std::string& text, const std::string& label) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex(label + R"(\s*([-+0-9.eE]+))"))) return std::nan("");
  return std::stod(m[1]);
}

#define EXPECT_CONTAINS(hay, needle) EXPECT_NE(std::string(hay).find(needle), std::string::npos) << "in: " << (hay)

// ---- a frame, decoded (VTK XML PolyData, raw appended data, UInt64 headers) ----

struct Frame {
  bool ok = false;
  std::int64_t points = -1;
  std::vector<double> xyz;
};

Frame read_frame(const fs::path& p) {
  Frame f;
  const std::string s = slurp(p);
  const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
  const auto ad = s.find("<AppendedData encoding=\"raw\">");
  if (ad == std::string::npos || s.size() < tail.size() || s.substr(s.size() - tail.size()) != tail) return f;
  const auto us = s.find('_', ad);
  if (us == std::string::npos) return f;
  const std::string header = s.substr(0, us);
  const std::string blob = s.substr(us + 1, s.size() - tail.size() - us - 1);
  std::smatch m;
  if (!std::regex_search(header, m, std::regex(R"re(NumberOfPoints="(\d+)")re"))) return f;
  f.points = std::stoll(m[1]);
  if (!std::regex_search(header, m, std::regex(R"re(Name="Points" NumberOfComponents="3" format="appended" offset="(\d+)")re")))
    return f;
  const std::size_t off = std::stoul(m[1]);
  std::uint64_t bytes = 0;
  if (off + 8 > blob.size()) return f;
  std::memcpy(&bytes, blob.data() + off, 8);
  if (bytes != 24u * static_cast<std::uint64_t>(f.points) || off + 8 + bytes > blob.size()) return f;
  f.xyz.resize(bytes / 8);
  std::memcpy(f.xyz.data(), blob.data() + off + 8, bytes);
  f.ok = true;
  return f;
}

// (timestep, file) of every DataSet of a .pvd, in file order.
std::vector<std::pair<double, std::string>> pvd_entries(const fs::path& p) {
  const std::string text = slurp(p);
  std::vector<std::pair<double, std::string>> out;
  const std::regex ds(R"re(<DataSet timestep="([^"]*)" group="" part="0" file="([^"]*)"/>)re");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), ds); it != std::sregex_iterator(); ++it)
    out.emplace_back(std::stod((*it)[1]), (*it)[2]);
  return out;
}

std::vector<std::vector<std::string>> csv_rows(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::stringstream ss(slurp(p));
  for (std::string line; std::getline(ss, line);) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

// ---- check ------------------------------------------------------------------------

// `check` prints what it derives; the numbers are SPEC §1's "Derived numbers".
TEST(Cli, CheckDefaultPrintsDerivedNumbers) {
  TempDir d;
  const Result r = slugflow("check", d.path());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "");
  const std::string& o = r.out;
  EXPECT_CONTAINS(o, "scene            slug (<built-in slug>)");
  EXPECT_EQ(number_after(o, "particles"), 11000);
  // SPEC: particle mass 3.09e-5 kg (0.5 %); Rayleigh step ≈ 1.06e-4 s (1 %)
  EXPECT_NEAR(number_after(o, "particle mass"), 3.09e-5, 0.005 * 3.09e-5);
  EXPECT_NEAR(number_after(o, "Rayleigh step"), 1.06e-4, 0.01 * 1.06e-4);
  // SPEC: Hertz contact time ≈ 2.7e-4 s at 1 m/s (two figures: ±2 %)
  EXPECT_NEAR(number_after(o, "Hertz contact    particle-particle"), 2.7e-4, 0.02 * 2.7e-4);
  EXPECT_CONTAINS(o, "(at 1 m/s)");
  // SPEC: the paper's step is 2.4 % of the Rayleigh step; N fills 31.5 % of the
  // pipe; Vpipe / Vp ≈ 34 915 (each to the last digit SPEC prints)
  EXPECT_NEAR(number_after(o, "time step        2.5e-06 s ="), 2.4, 0.05);
  EXPECT_NEAR(number_after(o, "solid fraction"), 0.315, 0.0005);
  EXPECT_NEAR(number_after(o, "V_domain / V_p ="), 34915, 1);
  // the printed restitution is the engine's e(γ = 0.1), to the 4 decimals shown
  EXPECT_NEAR(number_after(o, "-> restitution"), restitution_from_damping(0.1), 5e-5);
  // cells of side ≥ d + skin = 6 mm: floor(1.8/0.006) x floor(0.013/0.006) x floor(0.05/0.006)
  EXPECT_CONTAINS(o, "neighbour cells  300 x 2 x 8 = 4800");
  EXPECT_CONTAINS(o, "steps            6000000 to t = 15 s");
}

// A wide domain: the grid as the neighbour builder lays it out, at most 1024
// cells per axis (review finding: check printed 16666 x 16666 x 8 =
// -2072922848, the product overflowing an int and the cap ignored).
TEST(Cli, CheckPrintsTheNeighbourGridAsBuilt) {
  TempDir d;
  const Result r = slugflow("check builtin:pile --set 'domain.length=[100.0, 100.0, 0.05]'", d.path());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_CONTAINS(r.out, "neighbour cells  1024 x 1024 x 8 = 8388608");
}

// One key=value per --set: a scene path after a --set stays the scene path
// (review finding: --set took every following argument, so `check --set
// time.end=0.1 SCENE` refused "--set SCENE: expected key=value"); two values
// after one --set are refused.
TEST(Cli, SetTakesOneValueAndTheScenePathMayFollow) {
  TempDir d;
  const Result r = slugflow("check --set time.end=0.1 --set 'insert[0].count=200' builtin:pile", d.path());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_CONTAINS(r.out, "scene            pile (<built-in pile>)");
  EXPECT_CONTAINS(r.out, "steps            40000 to t = 0.1 s");
  EXPECT_EQ(number_after(r.out, "particles"), 200);
  const Result two = slugflow("check builtin:pile --set time.end=0.1 'insert[0].count=200'", d.path());
  EXPECT_NE(two.code, 0);
  EXPECT_CONTAINS(two.err, "insert[0].count=200");
}

// Options and keys that would do nothing say so (a review's findings: they
// were ignored silently): --trace-steps without --trace is refused; a gas that
// starts at or after time.end is a warning.
TEST(Cli, WhatWouldDoNothingIsSaid) {
  TempDir d;
  const Result steps = slugflow("run builtin:pile --out " + quote(d.path() / "a") + " --trace-steps 10", d.path());
  EXPECT_EQ(steps.code, 1);
  EXPECT_CONTAINS(steps.err, "--trace-steps requires --trace");
  const Result gas = slugflow("run builtin:pile --out " + quote(d.path() / "b") +
                                  " --set 'insert[0].count=10' --set time.end=0.0001 --set gas.enabled=true"
                                  " --set 'gas.cells=[5, 1, 7]'",
                              d.path());
  EXPECT_EQ(gas.code, 0) << gas.err;
  EXPECT_CONTAINS(gas.err, "gas.start_time = 0.4 s is not before time.end = 0.0001 s: this run has no gas");
}

TEST(Cli, CheckAppliesSet) {
  TempDir d;
  const Result r = slugflow("check builtin:pile --set time.dt=1e-6 --set 'insert[0].count=200'", d.path());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(number_after(r.out, "particles"), 200);
  EXPECT_CONTAINS(r.out, "time step        1e-06 s");
}

// The line number of the first line of `text` starting with `prefix` (1-based).
int line_of(const std::string& text, const std::string& prefix) {
  std::stringstream ss(text);
  int n = 0;
  for (std::string l; std::getline(ss, l);) {
    ++n;
    if (l.rfind(prefix, 0) == 0) return n;
  }
  return -1;
}

std::string replace_line(const std::string& text, const std::string& prefix, const std::string& with) {
  std::stringstream ss(text), out;
  for (std::string l; std::getline(ss, l);) out << (l.rfind(prefix, 0) == 0 ? with : l) << '\n';
  return out.str();
}

TEST(Cli, CheckBrokenSceneFileExits1NamingFileKeyValue) {
  TempDir d;
  const std::string pile = slurp(fs::path(SLUGFLOW_SOURCE_DIR) / "scenes/pile.toml");
  const int line = line_of(pile, "poisson_ratio");
  ASSERT_GT(line, 0);
  const fs::path bad = d.path() / "bad scene.toml";  // a space: the path must survive quoting
  std::ofstream(bad) << replace_line(pile, "poisson_ratio", "poisson_ratio = 0.6");
  const Result r = slugflow("check " + quote(bad), d.path());
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.out, "") << "nothing derived is printed for a refused scene";
  EXPECT_CONTAINS(r.err, bad.string());
  EXPECT_CONTAINS(r.err, "material.poisson_ratio = 0.6 is outside (-1, 0.5)");
  EXPECT_CONTAINS(r.err, "(line " + std::to_string(line) + ")");

  const fs::path broken = d.path() / "broken.toml";
  const int dline = line_of(pile, "density");
  std::ofstream(broken) << replace_line(pile, "density", "density = 922.0.0");
  const Result t = slugflow("check " + quote(broken), d.path());
  EXPECT_EQ(t.code, 1);
  EXPECT_CONTAINS(t.err, broken.string());
  EXPECT_CONTAINS(t.err, "TOML error at line " + std::to_string(dline));

  const Result m = slugflow("check " + quote(d.path() / "missing.toml"), d.path());
  EXPECT_EQ(m.code, 1);
  EXPECT_CONTAINS(m.err, (d.path() / "missing.toml").string());
}

TEST(Cli, BadSetExits1) {
  TempDir d;
  const Result r = slugflow("check --set time.dt=-1", d.path());
  EXPECT_EQ(r.code, 1);
  EXPECT_CONTAINS(r.err, "time.dt = -1 is outside (0, inf)");
  // and `run` refuses it before creating any output
  const fs::path out = d.path() / "out";
  const Result s = slugflow("run builtin:pile --out " + quote(out) + " --set time.dt=-1", d.path());
  EXPECT_EQ(s.code, 1);
  EXPECT_CONTAINS(s.err, "time.dt");
  EXPECT_FALSE(fs::exists(out));
  const Result u = slugflow("check --set material.poison_ratio=0.3", d.path());
  EXPECT_EQ(u.code, 1);
  EXPECT_CONTAINS(u.err, "did you mean 'material.poisson_ratio'");
}

// BUG (engine/scene.cpp:66): std::stol on the index text throws
// std::invalid_argument, which nothing catches: the command aborts with exit
// status 134 ("terminate called after throwing an instance of
// 'std::invalid_argument'  what():  stol") instead of exiting 1 with a message.
TEST(Cli, SetWithNonNumericIndexExits1) {
  TempDir d;
  const Result r = slugflow("check --set 'insert[x].count=5'", d.path());
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_CONTAINS(r.err, "insert[x]");
}

// QUESTIONABLE (engine/scene.cpp:149/153 via apply_override:320): a --set value
// is parsed as the one-line document "v = VALUE", so its error says "(line 1)"
// as if line 1 of the scene file were wrong: `slugflow check --set
// material.density=nan` prints "<built-in pile>: material.density = nan is
// outside (0, inf) kg/m^3 (line 1)" (line 1 of pile.toml is a comment).
// Expected: the message says the value came from --set, and gives no line.
TEST(Cli, SetErrorDoesNotClaimASceneLine) {
  TempDir d;
  const Result r = slugflow("check --set material.density=nan", d.path());
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.err.find("(line 1)"), std::string::npos) << r.err;
  EXPECT_CONTAINS(r.err, "--set");
}

TEST(Cli, ThreadsZeroIsRejected) {
  TempDir d;
  const fs::path out = d.path() / "out";
  for (const char* n : {"0", "-2", "many"}) {
    const Result r = slugflow("run builtin:pile --out " + quote(out) + " --threads " + n, d.path());
    EXPECT_EQ(r.code, 1) << "--threads " << n;
    EXPECT_CONTAINS(r.err, "--threads");
  }
  EXPECT_FALSE(fs::exists(out)) << "a refused command line must not start a run";
}

// --until continues a completed run (README, "Checkpoints"): it needs
// --resume, a positive time and one past the run's; the continuation then
// ends where a run to that time ends (test_checkpoint checks the bits).
TEST(Cli, UntilContinuesACompletedRun) {
  TempDir d;
  const fs::path out = d.path() / "out";
  const Result first = slugflow(
      "run builtin:pile --out " + quote(out) + " --threads 2 --set 'insert[0].count=200' --set time.end=0.0005",
      d.path());
  ASSERT_EQ(first.code, 0) << first.err;
  EXPECT_CONTAINS(first.out, "completed: 200 steps");
  const Result no_resume = slugflow("run builtin:pile --until 1", d.path());
  EXPECT_EQ(no_resume.code, 1);
  EXPECT_CONTAINS(no_resume.err, "--until requires --resume");
  for (const char* t : {"0", "-1", "soon"}) {
    const Result r = slugflow("run --resume " + quote(out) + " --until " + t, d.path());
    EXPECT_EQ(r.code, 1) << t;
    EXPECT_CONTAINS(r.err, std::string("--until: ") + t + " is not a positive time; allowed (0, inf) s");
  }
  const Result early = slugflow("run --resume " + quote(out) + " --until 0.0004", d.path());
  EXPECT_EQ(early.code, 1);
  EXPECT_CONTAINS(early.err, "--until 0.0004 s: the run in ");
  EXPECT_CONTAINS(early.err, "is already at t = 0.0005 s (step 200");
  const Result more = slugflow("run --resume " + quote(out) + " --threads 2 --until 0.001", d.path());
  ASSERT_EQ(more.code, 0) << more.err;
  EXPECT_CONTAINS(more.out, "resumed from");
  EXPECT_CONTAINS(more.out, "completed: 400 steps, 0.001 s simulated");
  EXPECT_EQ(load_scene((out / "scene.resolved.toml").string()).end_time, 0.001);
  std::ifstream resolved(out / "scene.resolved.toml");
  const std::string text((std::istreambuf_iterator<char>(resolved)), std::istreambuf_iterator<char>());
  EXPECT_CONTAINS(text, "# Source: <built-in pile>, with time.end moved to 0.001 s by --until\n");
}

TEST(Cli, NoSubcommandOrUnknownOptionExits1) {
  TempDir d;
  EXPECT_EQ(slugflow("", d.path()).code, 1);
  EXPECT_EQ(slugflow("check --frobnicate", d.path()).code, 1);
  const Result s = slugflow("scenes", d.path());
  EXPECT_EQ(s.code, 0);
  EXPECT_EQ(s.out.rfind("slug\n", 0), 0u) << "the default is listed first: " << s.out;
}

// ---- run ----------------------------------------------------------------------------

// The built-in channel with 200 particles for 2 ms (800 steps), a frame every
// millisecond: frames at t = 0, 0.001, 0.002. Run once for the tests below.
class CliRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    out_ = dir_->path() / "out";
    result_ = new Result(slugflow("run builtin:pile --out " + quote(out_) +
                                      " --threads 2 --set 'insert[0].count=200' --set time.end=0.002"
                                      " --set output.frame_interval=0.001",
                                  dir_->path()));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete dir_;
  }
  static TempDir* dir_;
  static fs::path out_;
  static Result* result_;
};
TempDir* CliRun::dir_ = nullptr;
fs::path CliRun::out_;
Result* CliRun::result_ = nullptr;

TEST_F(CliRun, TinyRunExits0AndWritesEveryOutput) {
  ASSERT_EQ(result_->code, 0) << result_->err;
  for (const char* f : {"scene.resolved.toml", "series.csv", "particles.pvd", "summary.json"})
    EXPECT_TRUE(fs::is_regular_file(out_ / f)) << f;
  EXPECT_TRUE(tmp_files(out_).empty()) << "a .tmp file was left behind";
  EXPECT_CONTAINS(result_->out, "completed: 800 steps");
}

// The resolved scene is a scene: it loads and gives the run's settings back.
TEST_F(CliRun, ResolvedSceneReloadsToTheRunSettings) {
  ASSERT_EQ(result_->code, 0);
  const Scene s = load_scene((out_ / "scene.resolved.toml").string());
  const Scene want = load_scene("builtin:pile", {"insert[0].count=200", "time.end=0.002", "output.frame_interval=0.001"});
  EXPECT_EQ(s.particle_count(), 200);
  EXPECT_EQ(s.end_time, 0.002);
  EXPECT_EQ(s.frame_interval, 0.001);
  EXPECT_EQ(s.resolved, want.resolved);
}

TEST_F(CliRun, FramesAndPvdAgree) {
  ASSERT_EQ(result_->code, 0);
  const auto entries = pvd_entries(out_ / "particles.pvd");
  ASSERT_EQ(entries.size(), 3u);
  const double times[] = {0.0, 0.001, 0.002};
  std::size_t vtp_files = 0;
  for (const auto& e : fs::directory_iterator(out_ / "frames")) vtp_files += e.path().extension() == ".vtp";
  EXPECT_EQ(vtp_files, 3u);
  for (std::size_t k = 0; k < entries.size(); ++k) {
    EXPECT_NEAR(entries[k].first, times[k], 1e-12);
    const Frame f = read_frame(out_ / entries[k].second);
    ASSERT_TRUE(f.ok) << entries[k].second;
    EXPECT_EQ(f.points, 200);
    for (std::size_t i = 0; i < 200; ++i) {  // inside the channel (periodic x, y; walls at z = 0, 0.05)
      EXPECT_GE(f.xyz[3 * i + 2], 0.0);
      EXPECT_LE(f.xyz[3 * i + 2], 0.05);
    }
  }
}

TEST_F(CliRun, SeriesCsvHasTheDocumentedColumns) {
  ASSERT_EQ(result_->code, 0);
  const auto rows = csv_rows(out_ / "series.csv");
  ASSERT_GE(rows.size(), 3u);  // header, t = 0, t = end
  const auto& h = rows[0];
  for (const char* c : {"time", "step", "kinetic_energy", "rotational_energy", "pair_contacts", "wall_contacts",
                        "max_overlap_over_d", "max_speed", "neighbor_builds", "wall_time"})
    EXPECT_NE(std::find(h.begin(), h.end(), c), h.end()) << "no column " << c;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), h.size()) << "row " << i;
    for (const auto& c : rows[i]) EXPECT_TRUE(std::isfinite(std::stod(c))) << c;
  }
  EXPECT_EQ(std::stod(rows[1][0]), 0.0);
  EXPECT_NEAR(std::stod(rows.back()[0]), 0.002, 1e-12);
  EXPECT_EQ(rows.back()[1], "800");
  // 2 ms of free fall from rest: the fastest particle moves at g t = 0.01962 m/s
  // (no contacts yet: particles are inserted apart and a radius off the walls)
  const auto col = std::find(h.begin(), h.end(), "max_speed") - h.begin();
  EXPECT_NEAR(std::stod(rows.back()[col]), 9.81 * 0.002, 1e-6);
}

TEST_F(CliRun, SummaryJsonHasTheDocumentedKeys) {
  ASSERT_EQ(result_->code, 0);
  const nlohmann::json j = nlohmann::json::parse(slurp(out_ / "summary.json"));
  EXPECT_EQ(j.at("status"), "completed");
  EXPECT_EQ(j.at("steps"), 800);
  EXPECT_EQ(j.at("particles"), 200);
  EXPECT_EQ(j.at("threads"), 2);
  EXPECT_EQ(j.at("dt").get<double>(), 2.5e-6);
  EXPECT_NEAR(j.at("simulated_time").get<double>(), 0.002, 1e-12);
  EXPECT_FALSE(j.contains("error"));
  const double wall = j.at("wall_seconds"), rate = j.at("particle_steps_per_second"), ns = j.at("ns_per_particle_step");
  ASSERT_GT(wall, 0);
  EXPECT_NEAR(rate, 200.0 * 800.0 / wall, 1e-9 * rate);
  EXPECT_NEAR(ns, 1e9 * wall / (200.0 * 800.0), 1e-9 * ns);
  double percent = 0;
  for (const char* p : {"neighbor", "contacts", "integration", "output"}) {
    ASSERT_TRUE(j.at("phases").contains(p)) << p;
    const auto& ph = j["phases"][p];
    EXPECT_GE(ph.at("seconds").get<double>(), 0.0) << p;
    EXPECT_GE(ph.at("ns_per_particle_step").get<double>(), 0.0) << p;
    EXPECT_NEAR(ph["ns_per_particle_step"].get<double>(), 1e9 * ph["seconds"].get<double>() / (200.0 * 800.0), 1e-6);
  }
  for (const auto& [name, ph] : j.at("phases").items()) percent += ph.at("percent").get<double>();
  EXPECT_NEAR(percent, 100.0, 1e-9);
  EXPECT_GT(j["phases"]["output"]["seconds"].get<double>(), 0.0);  // three frames were written
  EXPECT_TRUE(j.contains("final"));
}

// QUESTIONABLE (engine/run.cpp:221-224 vs 288): the phase times include the
// set-up work done in the DemSystem constructor (first neighbour build, first
// forces), which wall_seconds excludes, so on a short run the phases add up to
// more than the wall time they are said to split (tiny run above: phases
// 7.2 ms, wall_seconds 6.1 ms), and phases.*.ns_per_particle_step is charged
// with set-up. Expected: phases partition wall_seconds (or setup is its own row).
TEST_F(CliRun, PhaseTimesFitInsideWallTime) {
  ASSERT_EQ(result_->code, 0);
  const nlohmann::json j = nlohmann::json::parse(slurp(out_ / "summary.json"));
  double sum = 0;
  for (const auto& [name, ph] : j.at("phases").items()) sum += ph.at("seconds").get<double>();
  EXPECT_LE(sum, j.at("wall_seconds").get<double>());
}

// Not a terminal: no progress line (it is drawn with '\r'), no banner, and
// nothing on stderr for a successful run.
TEST_F(CliRun, QuietWhenNotATerminal) {
  ASSERT_EQ(result_->code, 0);
  EXPECT_EQ(result_->out.find('\r'), std::string::npos);
  EXPECT_EQ(result_->err.find('\r'), std::string::npos);
  EXPECT_EQ(result_->err, "");
  EXPECT_EQ(result_->out.find("slugflow: running"), std::string::npos);
}

// A --trace into a directory that does not exist is refused before the run
// (it used to run to the end, then exit 2 without summary.json: the trace was
// written before it). And a scene path with a byte that is not UTF-8 (Linux
// allows any) used to abort the summary's JSON dump (std::terminate, exit 134).
TEST(Cli, TraceIntoAMissingDirectoryIsRefusedBeforeTheRun) {
  TempDir d;
  const fs::path out = d.path() / "out", trace = d.path() / "no_such_dir" / "t.json";
  const Result r = slugflow("run builtin:pile --out " + quote(out) +
                                " --set 'insert[0].count=10' --set time.end=0.0001" + " --trace " + quote(trace),
                            d.path());
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_CONTAINS(r.err,
                  "--trace " + trace.string() + ": the directory " + trace.parent_path().string() + " does not exist");
  EXPECT_FALSE(fs::exists(out)) << "a refused command line must not start a run";
}

TEST(Cli, SummaryOfASceneWhosePathIsNotUtf8) {
  TempDir d;
  const fs::path scene = d.path() / "p\xe9.toml", out = d.path() / "out";
  fs::copy_file(fs::path(SLUGFLOW_SOURCE_DIR) / "scenes" / "pile.toml", scene);
  const Result shown = slugflow("check " + quote(scene), d.path());
  ASSERT_EQ(shown.code, 0) << "the test's scene must load: " << shown.err;
  const Result r = slugflow(
      "run " + quote(scene) + " --out " + quote(out) + " --set 'insert[0].count=10' --set time.end=0.0001", d.path());
  EXPECT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(slurp(out / "summary.json"));
  EXPECT_EQ(j["status"], "completed");
  EXPECT_CONTAINS(j["source"].get<std::string>(), "p\xef\xbf\xbd.toml");  // the byte as U+FFFD
}

// scene.resolved.toml names its source in a comment, which TOML wants UTF-8
// without control characters (review finding: a newline in the scene's path
// made the comment's tail a line of TOML, and a byte that is not UTF-8 made
// the file invalid: the resume that reads DIR's scene then failed). Such bytes
// go in as \xNN; the resume runs and the file loads.
TEST(Cli, AResumeReadsTheSceneOfAPathWithANewlineOrANonUtf8Byte) {
  for (const std::string name : {"a\nb = 1.toml", "p\xe9.toml", "t\tab.toml"}) {
    TempDir d;
    const fs::path scene = d.path() / name, out = d.path() / "out";
    fs::copy_file(fs::path(SLUGFLOW_SOURCE_DIR) / "scenes" / "pile.toml", scene);
    const Result first = slugflow(
        "run " + quote(scene) + " --out " + quote(out) + " --set 'insert[0].count=10' --set time.end=0.0001", d.path());
    ASSERT_EQ(first.code, 0) << first.err;
    const Result more = slugflow("run --resume " + quote(out) + " --until 0.0002", d.path());
    EXPECT_EQ(more.code, 0) << name << ": " << more.err;
    EXPECT_EQ(load_scene((out / "scene.resolved.toml").string()).end_time, 0.0002) << name;
    const std::string text = slurp(out / "scene.resolved.toml");
    const std::string shown = name == "p\xe9.toml" ? "p\\xE9.toml" : name[0] == 'a' ? "a\\x0Ab = 1.toml" : name;
    EXPECT_CONTAINS(text,
                    "# Source: " + (d.path() / shown).string() + ", with time.end moved to 0.0002 s by --until\n");
  }
}

// One run per directory (review finding: two runs into one DIR mixed their
// outputs, both exiting 0): a run refuses a DIR whose .lock another process
// holds, and runs once it is free.
TEST(Cli, ADirectoryAnotherRunHoldsIsRefused) {
  TempDir d;
  const fs::path out = d.path() / "out";
  fs::create_directories(out);
  const int fd = ::open((out / ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);
  const std::string args = "run builtin:pile --out " + quote(out) + " --set 'insert[0].count=10' --set time.end=0.0001";
  const Result held = slugflow(args, d.path());
  EXPECT_EQ(held.code, 2) << held.err;
  EXPECT_CONTAINS(held.err, "another slugflow run is writing into this directory");
  EXPECT_FALSE(fs::exists(out / "scene.resolved.toml")) << "a refused run must write nothing";
  ::close(fd);
  const Result free = slugflow(args, d.path());
  EXPECT_EQ(free.code, 0) << free.err;
}

// A new run into a DIR that holds a completed one: if its set-up fails (an
// insertion that cannot place its particles), the earlier run stays as it was
// and resumable (its scene.resolved.toml was overwritten first); if it runs,
// nothing of the earlier run's summary or .pvd is left beside its own.
TEST(Cli, ANewRunReplacesAnEarlierOneOnlyOnceItsSetUpSucceeds) {
  TempDir d;
  const fs::path out = d.path() / "out";
  const Result first =
      slugflow("run builtin:pile --out " + quote(out) +
                   " --set 'insert[0].count=200' --set time.end=0.0005 --set output.frame_interval=0.00025",
               d.path());
  ASSERT_EQ(first.code, 0) << first.err;
  ASSERT_TRUE(fs::exists(out / "particles.pvd"));
  const std::string scene_before = slurp(out / "scene.resolved.toml");
  const Result failed = slugflow(
      "run builtin:pile --out " + quote(out) + " --set time.end=0.001 --set 'insert[0].max_attempts_per_particle=1'",
      d.path());
  EXPECT_EQ(failed.code, 1) << failed.err;
  EXPECT_CONTAINS(failed.err, "placed only");
  EXPECT_EQ(slurp(out / "scene.resolved.toml"), scene_before);
  const Result resumed = slugflow("run --resume " + quote(out) + " --until 0.00075", d.path());
  EXPECT_EQ(resumed.code, 0) << resumed.err;
  EXPECT_CONTAINS(resumed.out, "completed: 300 steps");
  const Result no_frames = slugflow("run builtin:pile --out " + quote(out) +
                                        " --set 'insert[0].count=200' --set time.end=0.0005 --set output.frames=false",
                                    d.path());
  ASSERT_EQ(no_frames.code, 0) << no_frames.err;
  EXPECT_FALSE(fs::exists(out / "particles.pvd")) << "the earlier run's .pvd lists frames this run removed";
  EXPECT_EQ(nlohmann::json::parse(slurp(out / "summary.json"))["steps"], 200);
}

// With DIR/scene.resolved.toml gone the resume reads its scene from a
// checkpoint: from the newest whose embedded scene reads, not only the newest
// (review finding: a corrupt newest checkpoint ended the resume there, though
// the resume itself falls back to the previous one).
TEST(Cli, ResumeWithoutTheSceneFileSkipsACorruptNewestCheckpoint) {
  TempDir d;
  const fs::path out = d.path() / "out";
  const Result first =
      slugflow("run builtin:pile --out " + quote(out) +
                   " --set 'insert[0].count=50' --set time.end=0.0005 --set checkpoint.interval=0.00025",
               d.path());
  ASSERT_EQ(first.code, 0) << first.err;
  const fs::path newest = out / "checkpoints" / "ckpt_000000000200.bin";
  ASSERT_TRUE(fs::exists(newest));
  ASSERT_TRUE(fs::exists(out / "checkpoints" / "ckpt_000000000100.bin"));
  std::string bytes = slurp(newest);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x5a);
  std::ofstream(newest, std::ios::binary | std::ios::trunc) << bytes;
  fs::remove(out / "scene.resolved.toml");
  const Result resumed = slugflow("run --resume " + quote(out) + " --until 0.00075", d.path());
  EXPECT_EQ(resumed.code, 0) << resumed.err;
  EXPECT_CONTAINS(resumed.err, "ckpt_000000000200.bin");
  EXPECT_CONTAINS(resumed.out, "resumed from");
  EXPECT_CONTAINS(resumed.out, "ckpt_000000000100.bin");
  EXPECT_CONTAINS(resumed.out, "completed: 300 steps");
}

// A resume that no checkpoint of DIR can serve is refused with the
// checkpoints' reasons before any set-up (review finding: it ran the scene's
// insertion first, whose own failure then hid the reason).
TEST(Cli, AResumeNoCheckpointServesIsRefusedBeforeTheInsertion) {
  TempDir d;
  const fs::path out = d.path() / "out";
  const Result first =
      slugflow("run builtin:pile --out " + quote(out) + " --set 'insert[0].count=200' --set time.end=0.0005", d.path());
  ASSERT_EQ(first.code, 0) << first.err;
  std::string scene = slurp(out / "scene.resolved.toml");
  for (const auto& [from, to] : {std::pair<std::string, std::string>{"count = 200\n", "count = 11000\n"},
                                 {"max_attempts_per_particle = 2000\n", "max_attempts_per_particle = 1\n"}}) {
    const auto at = scene.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    scene.replace(at, from.size(), to);
  }
  std::ofstream(out / "scene.resolved.toml", std::ios::trunc) << scene;
  const Result r = slugflow("run --resume " + quote(out), d.path());
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_CONTAINS(r.err, "no usable checkpoint");
  EXPECT_CONTAINS(r.err, "insert[0].count = 200 in the checkpoint, 11000 in this scene");
  EXPECT_EQ(r.err.find("placed only"), std::string::npos) << r.err;
}

TEST(Cli, UncreatableOutputDirectoryExits2NamingThePath) {
  TempDir d;
  const fs::path file = d.path() / "plain_file";
  std::ofstream(file) << "not a directory\n";
  const fs::path out = file / "out";
  const Result r = slugflow("run builtin:pile --out " + quote(out) + " --set 'insert[0].count=10' --set time.end=0", d.path());
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_CONTAINS(r.err, out.string());
  EXPECT_EQ(slurp(file), "not a directory\n");
}

// A real blow-up: E = 1e9 Pa makes the Rayleigh step 1.06e-5 s (E^{-1/2}), and
// dt = 8e-5 s (7.5 times that, allowed explicitly) overshoots every wall impact
// — one step of overlap at 1 m/s already gives a Hertz force that accelerates
// the particle by ~1e6 m/s², so its speed passes stability.max_speed = 50 m/s
// within ~20 ms. The run must exit 3, say why, and keep the earlier frames.
TEST(Cli, BlowUpExits3AndKeepsTheGoodFrames) {
  TempDir d;
  const fs::path out = d.path() / "out";
  const double end = 0.05;
  const Result r = slugflow("run builtin:pile --out " + quote(out) +
                                " --threads 2 --set 'insert[0].count=200' --set time.end=0.05"
                                " --set output.frame_interval=0.005 --set time.dt=8e-5 --set time.allow_unsafe_dt=true"
                                " --set material.youngs_modulus=1e9",
                            d.path());
  ASSERT_EQ(r.code, 3) << r.out << r.err;
  EXPECT_CONTAINS(r.err, "run stopped");
  const nlohmann::json j = nlohmann::json::parse(slurp(out / "summary.json"));
  EXPECT_EQ(j.at("status"), "failed");
  const std::string error = j.at("error");
  EXPECT_FALSE(error.empty());
  EXPECT_CONTAINS(r.err, error);
  EXPECT_TRUE(error.find("stability.") != std::string::npos || error.find("non-finite") != std::string::npos) << error;
  const double t_fail = j.at("simulated_time");
  EXPECT_LT(t_fail, end);
  EXPECT_LT(j.at("steps").get<std::int64_t>(), std::llround(end / 8e-5));
  EXPECT_FALSE(j.contains("final")) << "the failed state must not be reported as a result";

  const auto entries = pvd_entries(out / "particles.pvd");
  ASSERT_GE(entries.size(), 2u) << "the blow-up should come after a few frames";
  for (std::size_t k = 0; k < entries.size(); ++k) {
    EXPECT_LE(entries[k].first, t_fail);
    if (k) {
      EXPECT_GT(entries[k].first, entries[k - 1].first);
    }
    const Frame f = read_frame(out / entries[k].second);
    ASSERT_TRUE(f.ok) << entries[k].second << " is not a complete frame";
    EXPECT_EQ(f.points, 200);
    for (double c : f.xyz) ASSERT_TRUE(std::isfinite(c)) << entries[k].second;
    for (std::size_t i = 0; i < 200; ++i) {
      EXPECT_GE(f.xyz[3 * i + 2], -0.004) << entries[k].second;  // within the stability check's d of the walls
      EXPECT_LE(f.xyz[3 * i + 2], 0.054) << entries[k].second;
    }
  }
  const auto rows = csv_rows(out / "series.csv");
  ASSERT_GE(rows.size(), 2u);
  for (std::size_t i = 1; i < rows.size(); ++i)
    for (const auto& c : rows[i]) EXPECT_TRUE(std::isfinite(std::stod(c))) << "series row " << i;
  EXPECT_TRUE(tmp_files(out).empty());
}

}  // namespace
}  // namespace slugflow
