// The per-step phase trace (slugflow run --trace, engine/trace.hpp): a tiny DEM
// run and a tiny coupled run write Chrome trace-event JSON; the tests parse it
// with nlohmann::json and check that
//   - every event is well formed ("X" events: name, ph, ts, dur, pid, tid, args.step);
//   - each traced step has exactly one "step" event, and its phases lie inside it
//     in time and do not overlap one another;
//   - per phase, the traced durations sum to the phase table of summary.json.
// Tolerances: ts and dur are written in µs with 3 decimals, i.e. whole ns, the
// same clock readings ScopedPhase adds to the table, so the sums agree to rounding:
// 1 ns per event (each duration is rounded to the ns once) plus
// 1e-12 s of floating-point summation. Nesting is checked exactly (integer ns).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "engine/run.hpp"
#include "engine/scene.hpp"
#include "test_support.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

using nlohmann::json;

// ts / dur in integer ns (they are written with exactly 3 decimals of µs)
std::int64_t ns(const json& v) { return std::llround(v.get<double>() * 1000.0); }

struct Parsed {
  json trace, summary;
  std::map<std::int64_t, json> steps;                  // step -> its "step" event
  std::map<std::int64_t, std::vector<json>> phases;    // step -> its phase events
  std::map<std::string, std::pair<std::int64_t, int>> total_ns;  // phase -> (Σ dur, events)
};

// Runs the scene with a trace, parses trace and summary into `p` and checks the events.
void run_traced(const Scene& scene, const std::filesystem::path& dir, std::int64_t trace_steps, Parsed& p,
                bool resume = false) {
  RunOptions opt;
  opt.resume = resume;
  opt.out_dir = dir / "out";
  opt.threads = 2;
  opt.trace_path = dir / "trace.json";
  opt.trace_steps = trace_steps;
  const RunReport rep = run_scene(scene, opt);
  EXPECT_EQ(rep.status, "completed") << rep.error;
  EXPECT_FALSE(std::filesystem::exists(dir / "trace.json.tmp"));  // written atomically
  p.trace = json::parse(test::slurp(opt.trace_path));
  p.summary = json::parse(test::slurp(opt.out_dir / "summary.json"));
  const std::set<std::string> names = {"neighbor", "contacts", "walls", "integration", "porosity", "drag",
                                       "gas",      "output",   "other", "step",        "end"};
  EXPECT_TRUE(p.trace.at("traceEvents").is_array());
  for (const json& e : p.trace.at("traceEvents")) {
    ASSERT_TRUE(e.at("name").is_string() && e.at("ph").is_string()) << e.dump();
    EXPECT_EQ(e.at("pid"), 1);
    const int tid = e.at("tid");
    EXPECT_TRUE(tid == 1 || tid == 2) << e.dump();  // the time loop, the concurrent gas solve
    if (e.at("ph") == "M") continue;  // process / thread names
    ASSERT_EQ(e.at("ph"), "X") << e.dump();
    const std::string name = e.at("name");
    EXPECT_TRUE(names.count(name)) << name;
    ASSERT_TRUE(e.at("ts").is_number() && e.at("dur").is_number()) << e.dump();
    EXPECT_GE(e.at("ts").get<double>(), 0.0);
    EXPECT_GE(e.at("dur").get<double>(), 0.0);
    const std::int64_t step = e.at("args").at("step");
    if (tid == 2) {  // the concurrent task: the spreading of the forces (drag), the gas solve, the next porosity
      EXPECT_TRUE(name == "gas" || name == "drag" || name == "porosity") << name << " on the second track";
    }
    if (name == "step" || name == "end") {  // "end": the final output, as step = last + 1
      EXPECT_FALSE(p.steps.count(step)) << "two step events for step " << step;
      p.steps[step] = e;
    } else {
      p.phases[step].push_back(e);
      auto& [sum, count] = p.total_ns[name];
      sum += ns(e.at("dur"));
      ++count;
    }
  }
  // nesting: the phases of a step inside it, on each track back to back at most
  for (auto& [step, list] : p.phases) {
    ASSERT_TRUE(p.steps.count(step)) << "phase events of step " << step << " without its step event";
    const std::int64_t s0 = ns(p.steps[step].at("ts")), s1 = s0 + ns(p.steps[step].at("dur"));
    std::sort(list.begin(), list.end(), [](const json& a, const json& b) { return ns(a.at("ts")) < ns(b.at("ts")); });
    std::map<int, std::int64_t> last_end{{1, s0}, {2, s0}};
    for (const json& e : list) {
      const std::int64_t b = ns(e.at("ts")), end = b + ns(e.at("dur"));
      std::int64_t& track_end = last_end[e.at("tid").get<int>()];
      EXPECT_GE(b, track_end) << "step " << step << ": " << e.dump() << " overlaps the phase before it";
      EXPECT_LE(end, s1) << "step " << step << ": " << e.dump() << " ends after its step";
      track_end = end;
    }
  }
}

void expect_sums_match_table(const Parsed& p, const std::vector<std::string>& phases) {
  for (const std::string& name : phases) {
    const double table = p.summary.at("phases").at(name).at("seconds");
    const auto it = p.total_ns.find(name);
    const double traced = it == p.total_ns.end() ? 0.0 : 1e-9 * static_cast<double>(it->second.first);
    const int events = it == p.total_ns.end() ? 0 : it->second.second;
    EXPECT_NEAR(traced, table, 1e-9 * events + 1e-12) << name << " over " << events << " events";
  }
}

TEST(Trace, DemRunPhasesNestInStepsAndSumToThePhaseTable) {
  test::TempDir dir("slugflow_test_trace");
  // 200 particles of the paper's pile, 400 steps, a frame every 100: output inside steps too
  const Scene scene = load_scene("builtin:pile", {"domain.length=[0.05, 0.013, 0.05]", "insert[0].count=200",
                                                  "time.end=0.001", "output.frame_interval=0.00025",
                                                  "output.series_interval=0.00025"});
  Parsed p;
  ASSERT_NO_FATAL_FAILURE(run_traced(scene, dir.path(), 10000, p));
  const std::int64_t steps = p.summary.at("steps");
  ASSERT_EQ(steps, 400);
  ASSERT_EQ(static_cast<std::int64_t>(p.steps.size()), steps + 2);  // 0 (initial output) .. 400, 401 "end"
  EXPECT_EQ(p.steps.begin()->first, 0);
  EXPECT_EQ(p.steps.rbegin()->second.at("name"), "end");
  EXPECT_EQ(p.steps.rbegin()->first, steps + 1);
  EXPECT_EQ(p.trace.at("otherData").at("dropped_events"), 0);
  // every step has its two kicks, its pair and wall contacts
  for (std::int64_t s = 1; s <= steps; ++s) {
    std::map<std::string, int> count;
    for (const json& e : p.phases.at(s)) ++count[e.at("name").get<std::string>()];
    EXPECT_EQ(count["integration"], 2) << "step " << s;
    EXPECT_EQ(count["contacts"], 1) << "step " << s;
    EXPECT_EQ(count["walls"], 1) << "step " << s;
  }
  EXPECT_GE(p.total_ns.at("output").second, 1 + 4);  // initial state + 4 frames (+ the end checkpoint)
  expect_sums_match_table(p, {"neighbor", "contacts", "walls", "integration", "output", "other"});
}

TEST(Trace, TraceStepsBoundsTheTrace) {
  test::TempDir dir("slugflow_test_trace");
  const Scene scene = load_scene("builtin:pile", {"domain.length=[0.05, 0.013, 0.05]", "insert[0].count=200",
                                                  "time.end=0.0001"});
  Parsed p;
  ASSERT_NO_FATAL_FAILURE(run_traced(scene, dir.path(), 5, p));
  ASSERT_EQ(p.summary.at("steps"), 40);
  ASSERT_EQ(p.steps.size(), 6u);  // 0..5
  EXPECT_EQ(p.steps.rbegin()->first, 5);
  EXPECT_EQ(p.phases.rbegin()->first, 5);
  EXPECT_EQ(p.trace.at("otherData").at("traced_steps"), 5);
}

// The slug scene on a 0.2 m period (0.01 m gas cells, 20 x 1 x 7), gas every
// step from t = 0, 20 steps.
Scene small_coupled_scene() {
  auto o = test::small_slug_overrides();
  o.emplace_back("time.end=0.00005");
  return load_scene("builtin:slug", o);
}

// Each step's porosity is computed once: in its own step on the time loop's
// track, or ahead, on the gas task's track of the step before (after that
// step's gas solve). Returns the number computed ahead.
int expect_porosity_once_per_step(const Parsed& p, std::int64_t first, std::int64_t last) {
  auto porosity_on = [&](std::int64_t s, int tid) {
    int n = 0;
    if (p.phases.count(s))
      for (const json& e : p.phases.at(s)) n += e.at("name") == "porosity" && e.at("tid") == tid;
    return n;
  };
  int ahead = 0;
  for (std::int64_t s = first; s <= last; ++s) {
    const int before = s > first ? porosity_on(s - 1, 2) : 0;
    EXPECT_EQ(porosity_on(s, 1) + before, 1) << "step " << s;
    ahead += before;
  }
  return ahead;
}

TEST(Trace, CoupledRunTracesPorosityDragAndGasInEveryStep) {
  test::TempDir dir("slugflow_test_trace");
  const Scene scene = small_coupled_scene();
  Parsed p;
  ASSERT_NO_FATAL_FAILURE(run_traced(scene, dir.path(), 1000, p));
  const std::int64_t steps = p.summary.at("steps");
  ASSERT_EQ(steps, 20);
  for (std::int64_t s = 1; s <= steps; ++s) {
    std::map<std::string, int> count;
    for (const json& e : p.phases.at(s)) ++count[e.at("name").get<std::string>()];
    EXPECT_EQ(count["drag"], 2) << "step " << s;  // the particle forces; the spreading, with the gas solve
    EXPECT_EQ(count["gas"], 1) << "step " << s;
    // 2 threads and gas.concurrent (the default): the solve is on its own track
    for (const json& e : p.phases.at(s))
      if (e.at("name") == "gas") {
        EXPECT_EQ(e.at("tid"), 2) << "step " << s;
      }
  }
  // the next step's porosity on the gas task: on every step here but those
  // before a neighbour rebuild (none are due in these 20 steps)
  EXPECT_EQ(expect_porosity_once_per_step(p, 1, steps), steps - 1);
  expect_sums_match_table(p, {"neighbor", "contacts", "walls", "integration", "porosity", "drag", "gas", "output",
                              "other"});
}

// A neighbour rebuild re-sorts the particle store while the gas task runs, so a
// step that rebuilds computes no porosity ahead (it would read the positions
// as they are permuted) and the step after it computes its own. A 2 µm skin
// makes the small slug rebuild several times in 300 steps. (The near list's
// builds are timed as "neighbor" too: it is off here, so that every
// "neighbor" event is a Verlet build; its builds permute nothing.)
TEST(Trace, NoPorosityIsComputedAheadOnARebuildStep) {
  test::TempDir dir("slugflow_test_trace");
  auto o = test::small_slug_overrides();
  o.emplace_back("time.end=0.00075");
  o.emplace_back("neighbor.skin=2e-6");
  o.emplace_back("neighbor.near_skin=0");
  Parsed p;
  ASSERT_NO_FATAL_FAILURE(run_traced(load_scene("builtin:slug", o), dir.path(), 1000, p));
  const std::int64_t steps = p.summary.at("steps");
  ASSERT_EQ(steps, 300);
  int rebuilds = 0, ahead = 0;
  for (std::int64_t s = 1; s <= steps; ++s) {
    int rebuilt = 0, porosity_ahead = 0;
    for (const json& e : p.phases.at(s)) {
      rebuilt += e.at("name") == "neighbor";
      porosity_ahead += e.at("name") == "porosity" && e.at("tid") == 2;
    }
    EXPECT_EQ(porosity_ahead, rebuilt ? 0 : 1) << "step " << s << (rebuilt ? " rebuilds" : "");
    rebuilds += rebuilt > 0;
    ahead += porosity_ahead;
  }
  EXPECT_GE(rebuilds, 3);
  EXPECT_GE(ahead, 100);
  EXPECT_EQ(expect_porosity_once_per_step(p, 1, steps), ahead - 1);  // (the last step's is for step 301)
}

// After --resume the phase totals come back from the checkpoint; the trace must
// hold only the resumed steps' own intervals. (Before the coupling timed its
// phases with ScopedPhase, the first resumed step got one porosity, drag and
// gas event as long as all the coupling time before the checkpoint: the
// nesting check in run_traced failed on it.)
TEST(Trace, ResumedCoupledRunTracesOnlyItsOwnSteps) {
  test::TempDir dir("slugflow_test_trace");
  const Scene scene = small_coupled_scene();
  RunOptions first;
  first.out_dir = dir.path() / "out";
  first.threads = 2;
  first.stop_at_step = 10;
  ASSERT_EQ(run_scene(scene, first).status, "interrupted");
  Parsed p;
  ASSERT_NO_FATAL_FAILURE(run_traced(scene, dir.path(), 1000, p, true));
  ASSERT_EQ(p.summary.at("steps"), 20);
  EXPECT_EQ(p.steps.begin()->first, 11);  // the first step after the checkpoint
  const double table_gas = p.summary.at("phases").at("gas").at("seconds");
  for (std::int64_t s = 11; s <= 20; ++s) {
    std::map<std::string, int> count;
    for (const json& e : p.phases.at(s)) ++count[e.at("name").get<std::string>()];
    EXPECT_EQ(count["gas"], 1) << "step " << s;
  }
  // the checkpoint holds no porosity computed ahead: step 11 computes its own
  expect_porosity_once_per_step(p, 11, 20);
  // the resumed steps' gas time is part of the table's (which includes steps 1–10)
  EXPECT_LT(1e-9 * static_cast<double>(p.total_ns.at("gas").first), table_gas);
}

}  // namespace
}  // namespace slugflow
