// Hostile input (issue 6 item 4): broken and adversarial scenes and --set
// overrides, table by table. Every case must be refused with a SceneError (and,
// through the command, exit status 1) whose message names the source, the key,
// the value and the allowed range; nothing may crash, hang or be accepted
// silently. tests/test_scene.cpp holds the first cases of each kind; these
// extend them (every kind of key, every section, the parser itself, memory).
// The suite also runs under AddressSanitizer and UBSan in CI (label `input`).
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "engine/contact_model.hpp"
#include "engine/insertion.hpp"
#include "engine/particles.hpp"
#include "engine/scene.hpp"
#include "mini_scene.hpp"
#include "test_files.hpp"

namespace slugflow {
namespace {

namespace fs = std::filesystem;

// The scene loader tests' small scene (mini_scene.hpp), and its line editor
// with the text last so that most cases read edit(line, with).
const std::string& kBase = test::mini_scene;
std::string edit(const std::string& line, const std::string& with, const std::string& text = kBase) {
  return test::edit_line(text, line, with);
}

// A coupled scene: the paper's channel with gas, shortened (builtin:slug).
std::string slug_text() {
  std::ostringstream os;
  os << load_scene("builtin:slug").resolved;
  return os.str();
}

struct Case {
  std::string what;                    // the input, in words
  std::string text;                    // scene text
  std::vector<std::string> overrides;  // --set
  std::vector<std::string> expect;     // every one must appear in the message
};

// Runs every case; returns how many were refused as expected.
int run_cases(const std::vector<Case>& cases, const std::string& source = "hostile.toml") {
  int ok = 0;
  for (const Case& c : cases) {
    try {
      (void)load_scene_from_string(c.text, source, c.overrides);
      ADD_FAILURE() << c.what << ": accepted; expected a SceneError containing '" << c.expect.front() << "'";
    } catch (const SceneError& e) {
      const std::string msg = e.what();
      bool all = true;
      // --set syntax errors name the override instead of the file
      if (msg.find(source) == std::string::npos && msg.find("--set") == std::string::npos &&
          msg.find("key '") == std::string::npos) {
        ADD_FAILURE() << c.what << ": message names neither the source nor the override: " << msg;
        all = false;
      }
      for (const auto& p : c.expect)
        if (msg.find(p) == std::string::npos) {
          ADD_FAILURE() << c.what << ": missing '" << p << "' in: " << msg;
          all = false;
        }
      ok += all;
    } catch (const std::exception& e) {
      ADD_FAILURE() << c.what << ": threw " << typeid(e).name() << " (" << e.what() << ") instead of SceneError";
    }
  }
  std::printf("[ inputs   ] %d of %zu refused as expected\n", ok, cases.size());
  return ok;
}

#define EXPECT_ALL_REFUSED(cases) EXPECT_EQ(run_cases(cases), static_cast<int>((cases).size()))

// ---- the parser -------------------------------------------------------------------------

// Malformed TOML: refused with the line, never a crash. The deep nesting and
// the 10 MB line check that the parser neither recurses without bound nor
// chokes; toml++ limits nesting to 256 levels.
TEST(HostileInput, MalformedToml) {
  std::string garbage(4096, '\0');
  std::mt19937 rng(6);
  for (auto& ch : garbage) ch = static_cast<char>(rng() & 0xFF);
  const std::string long_line = "[scene]\nname = \"" + std::string(10 * 1024 * 1024, 'x') + "\n";  // unterminated, 10 MB
  const std::string long_number = "[time]\ndt = " + std::string(10 * 1024 * 1024, '1') + "\n";
  const std::string deep_array = "[scene]\nname = " + std::string(100000, '[') + "\n";
  std::string deep_inline = "[scene]\nname = ";
  for (int i = 0; i < 20000; ++i) deep_inline += "{a = ";
  const std::vector<Case> cases = {
      {"unterminated basic string", edit("name = \"mini\"", "name = \"mini"), {}, {"TOML error at line 2"}},
      {"unterminated literal string", edit("name = \"mini\"", "name = 'mini"), {}, {"TOML error at line 2"}},
      {"unterminated multi-line string", edit("name = \"mini\"", "name = \"\"\"mini"), {}, {"TOML error at line"}},
      {"unterminated array", edit("length = [0.04, 0.02, 0.04]", "length = [0.04, 0.02, 0.04"), {},
       {"TOML error at line"}},
      {"unterminated table header", edit("[material]", "[material"), {}, {"TOML error at line 11"}},
      {"empty table header", edit("[material]", "[]"), {}, {"TOML error at line 11"}},
      {"table header with a trailing dot", edit("[material]", "[material.]"), {}, {"TOML error at line 11"}},
      {"unclosed array-of-tables header", edit("[[insert]]", "[[insert]"), {}, {"TOML error at line 18"}},
      {"table defined twice", kBase + "[material]\ndiameter = 0.004\n", {}, {"TOML error at line", "material"}},
      {"key defined twice", edit("density = 922.0", "density = 922.0\ndensity = 900.0"), {},
       {"TOML error at line 14"}},
      {"value without a key", edit("density = 922.0", "= 922.0"), {}, {"TOML error at line 13"}},
      {"key without a value", edit("density = 922.0", "density ="), {}, {"TOML error at line 13"}},
      {"two values on a line", edit("density = 922.0", "density = 922.0 923.0"), {}, {"TOML error at line 13"}},
      {"invalid escape", edit("name = \"mini\"", "name = \"ba\\qse\""), {}, {"TOML error at line 2"}},
      {"integer overflow", edit("count = 50", "count = 99999999999999999999"), {}, {"TOML error at line 21"}},
      {"NUL byte in a value", edit("name = \"mini\"", std::string("name = \"ba\0se\"", 14)), {}, {"TOML error at line 2"}},
      {"binary garbage", garbage, {}, {"TOML error"}},
      {"10 MB unterminated string", long_line, {}, {"TOML error at line 2"}},
      {"10 MB integer", long_number, {}, {"TOML error at line 2"}},
      {"100000 nested arrays", deep_array, {}, {"TOML error at line 2"}},
      {"20000 nested inline tables", deep_inline, {}, {"TOML error at line 2"}},
      // fuzz/fuzz_scene: non-ASCII where toml++ 3.3 asks "is this whitespace?"
      // hits __builtin_unreachable; refused before the parser sees it
      {"non-ASCII in a key (fuzz finding)", edit("density = 922.0", "dens\xC2\xA7ty = 922.0"), {},
       {"TOML error at line 13, column 5", "non-ASCII byte 0xC2"}},
      {"non-ASCII after a value", edit("density = 922.0", "density = 922.0 \xCF\x86"), {}, {"line 13", "non-ASCII"}},
      {"non-ASCII in a quoted key", edit("density = 922.0", "\"\xCF\x86\" = 922.0"), {}, {"line 13", "non-ASCII"}},
      {"non-ASCII after a backslash in a multi-line string",
       edit("name = \"mini\"", "name = \"\"\"a\\\n\xCF\x86\"\"\""), {}, {"line 3", "non-ASCII"}},
      {"non-ASCII in a --set value", kBase, {"scene.name=\xCF\x86"}, {"--set scene.name=", "non-ASCII"}},
      {"empty file", "", {}, {"missing required key 'domain.length'"}},
      {"only a comment", "# nothing here\n", {}, {"missing required key 'domain.length'"}},
  };
  EXPECT_ALL_REFUSED(cases);
  // positive controls: non-ASCII in comments, a BOM, "#" inside strings, and
  // multi-line strings ending in extra quotes are fine
  const std::string fine = "\xEF\xBB\xBF# \xCF\x86 = 0.64, \xC2\xA7 1\n" +
                           edit("name = \"mini\"", "name = \"\"\"a # b\"\"\"\"\" # \xCF\x86 \xC3\xA9") +
                           "# \xE2\x80\x94 the end\n";
  Scene s;
  ASSERT_NO_THROW(s = load_scene_from_string(fine, "fine.toml"));
  EXPECT_EQ(s.name, "a # b\"\"");
}

// ---- types: every kind of key --------------------------------------------------------------

TEST(HostileInput, WrongTypeForEveryKindOfKey) {
  const std::vector<Case> cases = {
      // number
      {"number as boolean",
       kBase,
       {"material.density=true"},
       {"material.density = true", "must be a number", "(0, inf)"}},
      {"number as array", kBase, {"material.density=[922.0]"}, {"material.density = [ 922.0 ]", "must be a number"}},
      {"number as table", kBase, {"material.density={v=1}"}, {"material.density = { v = 1 }", "must be a number"}},
      {"number as date", kBase, {"time.dt=1979-05-27"}, {"time.dt = 1979-05-27", "must be a number", "(0, inf)"}},
      {"number as time", kBase, {"time.end=07:32:00"}, {"time.end = 07:32:00", "must be a number", "[0, inf)"}},
      {"number as string with a number in it", kBase, {"time.dt=\"1e-6\""}, {"time.dt = \"1e-6\"", "must be a number"}},
      // integer
      {"integer as string",
       kBase,
       {"insert[0].count=\"50\""},
       {"insert[0].count = \"50\"", "must be an integer", "[1, 50000000]"}},
      {"integer as boolean",
       kBase,
       {"neighbor.sort_interval=true"},
       {"neighbor.sort_interval = true", "must be an integer", "[0, 1000000]"}},
      {"integer as float",
       kBase,
       {"stability.check_interval=50.0"},
       {"stability.check_interval = 50.0", "must be an integer"}},
      {"integer as array", kBase, {"insert[0].seed=[1]"}, {"insert[0].seed = [ 1 ]", "must be an integer"}},
      // boolean
      {"boolean as integer", kBase, {"physics.rolling_friction=1"}, {"physics.rolling_friction = 1", "true or false"}},
      {"boolean as string", kBase, {"output.frames=\"false\""}, {"output.frames = \"false\"", "true or false"}},
      {"boolean as bare word", kBase, {"kernels.simd=yes"}, {"kernels.simd = \"yes\"", "true or false"}},
      // choice
      {"choice as integer", kBase, {"walls[0].axis=2"}, {"walls[0].axis = 2", "one of \"x\", \"y\", \"z\""}},
      {"choice, wrong case",
       kBase,
       {"insert[0].region=\"Layer\""},
       {"insert[0].region = \"Layer\"", "\"layer\", \"block\""}},
      {"choice as array", kBase, {"insert[0].fill=[\"lattice\"]"}, {"insert[0].fill", "\"random\", \"lattice\""}},
      // text
      {"text as integer", kBase, {"scene.name=1"}, {"scene.name = 1", "must be a string"}},
      // vectors of 3
      {"vec3 as scalar", kBase, {"domain.lo=0.0"}, {"domain.lo = 0.0", "an array of 3 numbers"}},
      {"vec3 with 4 elements", kBase, {"domain.lo=[0.0, 0.0, 0.0, 0.0]"}, {"domain.lo", "an array of 3 numbers"}},
      {"vec3 of strings",
       kBase,
       {"physics.gravity_vector=[\"0\", \"0\", \"-9.81\"]"},
       {"physics.gravity_vector", "an array of 3 numbers"}},
      {"vec3 of arrays", kBase, {"domain.length=[[1.0], [2.0], [3.0]]"}, {"domain.length", "an array of 3 numbers"}},
      {"vec3 as table", kBase, {"domain.length={x=1}"}, {"domain.length = { x = 1 }", "an array of 3 numbers"}},
      {"bool3 of integers", kBase, {"domain.periodic=[1, 1, 0]"}, {"domain.periodic", "an array of 3 booleans"}},
      {"bool3 as boolean", kBase, {"domain.periodic=true"}, {"domain.periodic = true", "an array of 3 booleans"}},
      // arrays of tables and sections
      {"array of tables as scalar", kBase, {"insert=5"}, {"--set insert=5: 'insert' is a list of sections"}},
      {"array of tables as empty array", kBase, {"walls=[]"}, {"walls must be an array of tables ([[walls]])"}},
      {"array of tables as inline table", edit("[[insert]]", "[insert]"), {}, {"insert must be an array of tables"}},
      {"section as scalar", kBase, {"gas=1"}, {"gas.enabled", "gas is not a table"}},
      {"section as array", kBase, {"kernels=[1]"}, {"kernels.simd", "kernels is not a table"}},
      {"section as scalar (required keys)", kBase, {"material=5"}, {"--set material=5: 'material' is a section"}},
      {"gas key of the wrong type", kBase, {"gas.enabled=\"true\""}, {"gas.enabled = \"true\"", "true or false"}},
      {"gas cells as numbers", kBase, {"gas.cells=180"}, {"gas.cells = 180", "an array of 3 numbers"}},
      {"gas formulation as integer", kBase, {"gas.formulation=1"}, {"gas.formulation = 1", "\"I\", \"II\", \"III\""}},
      {"memory limit as string", kBase, {"memory.limit=\"8GB\""}, {"memory.limit = \"8GB\"", "must be a number"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ---- missing and unknown keys ---------------------------------------------------------------

TEST(HostileInput, MissingRequiredKeys) {
  const std::string block = edit("height = 0.04", "min = [0.0, 0.0, 0.0]\nmax = [0.04, 0.02, 0.01]",
                                 edit("region = \"layer\"", "region = \"block\""));
  const std::vector<Case> cases = {
      {"youngs_modulus", edit("youngs_modulus = 1.0e7", ""), {}, {"missing required key 'material.youngs_modulus'", "(0, inf)"}},
      {"poisson_ratio", edit("poisson_ratio = 0.33", ""), {}, {"missing required key 'material.poisson_ratio'", "(-1, 0.5)"}},
      {"sliding_friction", edit("sliding_friction = 0.3", ""), {}, {"missing required key 'material.sliding_friction'", "[0, inf)"}},
      {"diameter", edit("diameter = 0.004", ""), {}, {"missing required key 'material.diameter'"}},
      {"time.end", edit("end = 0.01", ""), {}, {"missing required key 'time.end'", "[0, inf)"}},
      {"insert region", edit("region = \"layer\"", ""), {}, {"missing required key 'insert[0].region'", "\"layer\", \"block\""}},
      {"layer height", edit("height = 0.04", ""), {}, {"missing required key 'insert[0].height'"}},
      {"block max", edit("max = [0.04, 0.02, 0.01]", "", block), {}, {"missing required key 'insert[0].max'", "3 numbers"}},
      {"wall position", edit("position = 0.0", ""), {}, {"missing required key 'walls[0].position'", "[0, 0.04]"}},
      {"wall normal", edit("normal = 1", ""), {}, {"missing required key 'walls[0].normal'", "[-1, 1]"}},
      {"whole [material] section", edit("[material]", "[materials]"), {},
       {"missing required key 'material.diameter'", "the scene has 'materials' (line 11)", "did you mean 'material'"}},
      {"whole [time] section", edit("dt = 2.5e-6", "", edit("end = 0.01", "", edit("[time]", ""))), {},
       {"missing required key 'time.dt'"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

TEST(HostileInput, UnknownKeysSuggestTheNearestValidName) {
  const std::vector<Case> cases = {
      {"section typo", kBase + "[stabilty]\nmax_speed = 10.0\n", {}, {"unknown key 'stabilty.max_speed'",
                                                                      "did you mean 'stability.max_speed'", "(line 26)"}},
      {"key typo in output", kBase, {"output.frame_intreval=0.1"}, {"unknown key 'output.frame_intreval'",
                                                                   "did you mean 'output.frame_interval'"}},
      {"key typo in a wall", kBase, {"walls[0].nromal=1"}, {"unknown key 'walls[0].nromal'", "did you mean 'walls[].normal'"}},
      {"key typo in gas", kBase, {"gas.formulaton=\"I\""}, {"unknown key 'gas.formulaton'", "did you mean 'gas.formulation'"}},
      {"key typo in kernels", kBase, {"kernels.smd=false"}, {"unknown key 'kernels.smd'", "did you mean 'kernels.simd'"}},
      {"key typo in memory", kBase, {"memory.limt=1e9"}, {"unknown key 'memory.limt'", "did you mean 'memory.limit'"}},
      {"array-of-tables typo", kBase + "[[insrt]]\nregion = \"layer\"\n", {}, {"unknown key 'insrt[0].region'",
                                                                               "did you mean 'insert[].region'"}},
      {"nested too deep", kBase, {"material.diameter.value=1"}, {"--set material.diameter.value=1", "diameter is not a table"}},
      {"an unknown key inside a dotted path", kBase, {"time..dt=1"}, {"key 'time..dt'", "empty name in the path"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ---- values physics forbids -----------------------------------------------------------------------

TEST(HostileInput, NanInfNegativeZeroWherePhysicsForbids) {
  const std::vector<Case> cases = {
      {"rolling friction < 0", kBase, {"material.rolling_friction=-0.01"}, {"material.rolling_friction = -0.01", "[0, inf)"}},
      {"rolling friction nan", kBase, {"material.rolling_friction=nan"}, {"material.rolling_friction = nan", "[0, inf)"}},
      {"restitution nan", edit("damping = 0.1", "restitution = nan"), {}, {"material.restitution = nan", "[0.01, 1]"}},
      {"density inf", kBase, {"material.density=inf"}, {"material.density = inf", "(0, inf)"}},
      {"diameter < 0", kBase, {"material.diameter=-0.004"}, {"material.diameter = -0.004", "(0, inf)"}},
      {"series interval nan", kBase, {"output.series_interval=nan"}, {"output.series_interval = nan", "(0, inf)"}},
      {"series interval 0", kBase, {"output.series_interval=0"}, {"output.series_interval = 0", "(0, inf)"}},
      {"max overlap above a radius", kBase, {"stability.max_overlap=1.5"}, {"stability.max_overlap = 1.5", "(0, 1]"}},
      {"max overlap 0", kBase, {"stability.max_overlap=0"}, {"stability.max_overlap = 0", "(0, 1]"}},
      {"check interval 0", kBase, {"stability.check_interval=0"}, {"stability.check_interval = 0", "[1, 1000000]"}},
      {"sort interval < 0", kBase, {"neighbor.sort_interval=-1"}, {"neighbor.sort_interval = -1", "[0, 1000000]"}},
      {"impact speed 0", kBase, {"check.impact_speed=0"}, {"check.impact_speed = 0", "(0, inf)"}},
      {"lattice gap 0", kBase, {"insert[0].lattice_gap=0"}, {"insert[0].lattice_gap = 0", "(0, 1]"}},
      {"lattice gap > 1", kBase, {"insert[0].lattice_gap=1.5"}, {"insert[0].lattice_gap = 1.5", "(0, 1]"}},
      {"attempts 0", kBase, {"insert[0].max_attempts_per_particle=0"}, {"max_attempts_per_particle = 0", "[1, 1000000]"}},
      {"negative seed", kBase, {"insert[0].seed=-1"}, {"insert[0].seed = -1", "[0, 9223372036854775807]"}},
      {"rayleigh fraction 0", kBase, {"time.max_rayleigh_fraction=0"}, {"time.max_rayleigh_fraction = 0", "(0, 1]"}},
      {"wall normal nan", kBase, {"walls[0].normal=nan"}, {"walls[0].normal = nan", "[-1, 1]"}},
      {"wall normal 0", kBase, {"walls[0].normal=0"}, {"walls[0].normal = 0", "+1 or -1"}},
      {"memory limit < 0", kBase, {"memory.limit=-1"}, {"memory.limit = -1", "[0, inf)"}},
      {"domain far from the origin", kBase, {"domain.lo=[1e300, 0.0, 0.0]"},
       {"domain.lo[0] = 1e+300", "within [-1e6, 1e6] m"}},
      {"domain of 1e300 m", kBase, {"domain.length=[1e300, 0.02, 0.04]"}, {"domain.length[0] = 1e+300", "[-1e6, 1e6]"}},
      {"particles far smaller than the domain", kBase,
       {"material.diameter=1e-12", "time.allow_unsafe_dt=true", "neighbor.skin=1e-12", "insert[0].count=1"},
       {"material.diameter = 1e-12", "domain.length[0] = 0.04", "2^30"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ν ∈ (−1, 0.5): the values right at and above the incompressible limit.
TEST(HostileInput, PoissonRatioAtAndAboveOneHalf) {
  const std::vector<Case> cases = {
      {"0.5 + 1 ulp", kBase, {"material.poisson_ratio=0.5000000000000001"}, {"material.poisson_ratio = 0.5", "(-1, 0.5)"}},
      {"1e300", kBase, {"material.poisson_ratio=1e300"}, {"material.poisson_ratio = 1e+300", "(-1, 0.5)"}},
      {"inf", kBase, {"material.poisson_ratio=inf"}, {"material.poisson_ratio = inf", "(-1, 0.5)"}},
      {"-1 - 1 ulp", kBase, {"material.poisson_ratio=-1.0000000000000002"}, {"material.poisson_ratio = -1", "(-1, 0.5)"}},
  };
  EXPECT_ALL_REFUSED(cases);
  // the largest double below 0.5 is accepted: the range is open at 0.5 exactly
  EXPECT_NO_THROW((void)load_scene_from_string(kBase, "hostile.toml", {"material.poisson_ratio=0.49999999999999994"}));
}

// ---- time step and step counts ---------------------------------------------------------------------

TEST(HostileInput, TimeStepBeyondTheStableLimitAndStepCounts) {
  const double t_ray = rayleigh_time_step(load_scene_from_string(kBase, "hostile.toml").material);
  char at_limit[64];
  std::snprintf(at_limit, sizeof at_limit, "time.dt=%.17g", 1.0001 * t_ray);
  const std::vector<Case> cases = {
      {"dt of 1 s", kBase, {"time.dt=1.0"}, {"time.dt = 1 s", "% of the Rayleigh time step", "time.allow_unsafe_dt"}},
      {"dt of 1e300 s", kBase, {"time.dt=1e300"}, {"time.dt = 1e+300 s", "Rayleigh"}},
      {"dt just above the Rayleigh step with fraction 1", kBase, {at_limit, "time.max_rayleigh_fraction=1"},
       {"time.dt", "100.0 % of the Rayleigh time step", "time.max_rayleigh_fraction = 1"}},
      // run.cpp rounds end / dt to a 64-bit step count: past 9.2e18 that is undefined
      {"end of 1e300 s", kBase, {"time.end=1e300"}, {"time.end = 1e+300 s", "steps of time.dt", "allowed up to 1e+15 steps"}},
      {"dt of 1e-300 s", kBase, {"time.dt=1e-300"}, {"time.end = 0.01 s", "1e+298 steps", "1e+15"}},
      {"frame interval of 1e300 s", kBase, {"output.frame_interval=1e300"},
       {"output.frame_interval = 1e+300 s", "allowed up to 1e+15 steps"}},
      {"series interval of 1e300 s", kBase, {"output.series_interval=1e300"}, {"output.series_interval = 1e+300 s"}},
      // (its llround overflowed to LLONG_MIN, which max(1, ...) turned into a checkpoint every step)
      {"checkpoint interval of 1e300 s", kBase, {"checkpoint.interval=1e300"},
       {"checkpoint.interval = 1e+300 s", "allowed up to 1e+15 steps"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ---- regions ---------------------------------------------------------------------------------------

TEST(HostileInput, RegionsOutsideTheDomainOrOverfilled) {
  const std::string block = edit("height = 0.04", "min = [0.0, 0.0, 0.0]\nmax = [0.04, 0.02, 0.01]",
                                 edit("region = \"layer\"", "region = \"block\""));
  const std::vector<Case> cases = {
      {"block entirely outside", block, {"insert[0].min=[1.0, 1.0, 1.0]", "insert[0].max=[2.0, 2.0, 2.0]"},
       {"insert[0].min[0] = 1, max[0] = 2", "0 <= min < max <= 0.04"}},
      {"block of zero width", block, {"insert[0].max=[0.0, 0.02, 0.01]"}, {"min[0] = 0, max[0] = 0", "min < max"}},
      {"block with nan corner", block, {"insert[0].min=[nan, 0.0, 0.0]"}, {"insert[0].min", "nan"}},
      {"block below the domain in z", block, {"insert[0].min=[0.0, 0.0, -0.01]"}, {"min[2] = -0.01", "0 <= min"}},
      {"block thinner than a particle", block, {"insert[0].max=[0.04, 0.02, 0.003]"},
       {"insert[0] is 0.003 m thick along z", "thinner than one particle diameter"}},
      {"layer above the domain", kBase, {"insert[0].height=1.0"}, {"insert[0].height = 1", "(0, 0.04]"}},
      {"random fill past 0.38 in a block", block, {"insert[0].count=200"}, {"insert[0].count = 200", "allowed count <= "}},
      {"two regions, the second overfilled", kBase + "[[insert]]\nregion = \"layer\"\nheight = 0.01\ncount = 400\n", {},
       {"insert[1].count = 400", "random insertion reaches at most 0.38"}},
      {"lattice with more particles than sites", kBase, {"insert[0].fill=\"lattice\"", "insert[0].count=5000"},
       {"insert[0].count = 5000", "lattice", "allowed count <= "}},
      {"count above the range", kBase, {"insert[0].count=50000001"}, {"insert[0].count = 50000001", "[1, 50000000]"}},
      {"count of 2^63 - 1", kBase, {"insert[0].count=9223372036854775807"}, {"[1, 50000000]"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// The lattice bound at load is at least what insertion can place, and exactly
// it where no site is skipped (x periodic and spanned): the count the message
// allows is inserted, one more is refused.
TEST(HostileInput, LatticeBoundMatchesInsertion) {
  std::string msg;
  try {
    (void)load_scene_from_string(kBase, "hostile.toml", {"insert[0].fill=\"lattice\"", "insert[0].count=5000"});
  } catch (const SceneError& e) {
    msg = e.what();
  }
  std::smatch m;
  ASSERT_TRUE(std::regex_search(msg, m, std::regex(R"(allowed count <= (\d+))"))) << msg;
  const std::string most = m[1];
  const Scene s = load_scene_from_string(kBase, "hostile.toml", {"insert[0].fill=\"lattice\"", "insert[0].count=" + most});
  const ParticleStore p = insert_particles(s);
  EXPECT_EQ(static_cast<std::int64_t>(p.size()), std::stoll(most));
  EXPECT_THROW((void)load_scene_from_string(kBase, "hostile.toml",
                                            {"insert[0].fill=\"lattice\"",
                                             "insert[0].count=" + std::to_string(std::stoll(most) + 1)}),
               SceneError);
}

// ---- memory ----------------------------------------------------------------------------------------

// The estimate, recomputed here from its stated parts (engine/scene.hpp):
// ParticleStore fields + wall history + id map + permute scratch, φ (rc/r)^3
// list entries of 4 + 4 + 24 + 8 + 24 bytes, 28 bytes of builder scratch, the
// near list.
double expected_per_particle(const Scene& s) {
  const double fields = 25 * 8 + 4 * 4 + 8;  // SLUGFLOW_PARTICLE_FIELDS: 25 doubles, 4 int32, 1 int64
  const double d = s.material.diameter, rc = d + s.skin;
  // list entries: 64 B each (partner, owner, history, the builder's copy); a
  // half list holds half of them and adds a crossing slot (4 B) per entry, at
  // most a crossing entry (its entry and partner, 8 B, and a 64-byte reaction
  // line) per entry and the crossing offsets per particle
  const double full_entries = 0.64 * std::pow(rc / (0.5 * d), 3);
  const double list = s.half_list ? 0.5 * full_entries * (64 + 64 + 12) + 32 : full_entries * 64 + 28;
  // the near list (neighbor.near_skin): its entries within d + near_skin, 40 B
  // each (partner, owner, Verlet entry, crossing slot, history), an offset, 3
  // reference positions and (with walls) 1 B of wall runs per particle, a
  // build flag per Verlet entry
  const double half = s.half_list ? 0.5 : 1.0;
  const double near = s.near_skin > 0 ? half * 0.64 * std::pow((d + s.near_skin) / (0.5 * d), 3) * 40 + 28 +
                                            (s.walls.empty() ? 0 : 1) + half * full_entries
                                      : 0.0;
  return fields + 24.0 * static_cast<double>(s.walls.size()) + 4 + 20 + list + near;
}

TEST(HostileInput, EstimateFollowsItsStatedParts) {
  const Scene s = load_scene("builtin:pile");
  const MemoryEstimate e = estimate_memory(s);
  std::size_t field_bytes = 0;
  ParticleStore probe;  // the field list itself: a field added later changes both sides
  probe.add(0, 0, 0, 0.002, 922.0);
  probe.for_each_field([&](auto& v) { field_bytes += sizeof(v[0]); });
  EXPECT_EQ(field_bytes, 25u * 8 + 4 * 4 + 8) << "ParticleStore fields changed: update expected_per_particle";
  EXPECT_NEAR(e.per_particle, expected_per_particle(s), 1e-9 * e.per_particle);
  const Scene full = load_scene_from_string(kBase, "full.toml", {"neighbor.list=\"full\""});
  EXPECT_NEAR(estimate_memory(full).per_particle, expected_per_particle(full), 1e-9 * e.per_particle);
  const Scene no_near = load_scene_from_string(kBase, "no_near.toml", {"neighbor.near_skin=0"});
  EXPECT_NEAR(estimate_memory(no_near).per_particle, expected_per_particle(no_near), 1e-9 * e.per_particle);
  EXPECT_GT(e.per_particle, estimate_memory(no_near).per_particle + 100);  // (the near list: ~155 B)
  EXPECT_NEAR(e.particle_bytes, 11000 * e.per_particle, 1e-9 * e.particle_bytes);
  // the paper's channel: 450 x 3 x 12 insertion cells of 24 bytes, 300 x 2 x 8 neighbour cells of 136
  EXPECT_DOUBLE_EQ(e.insertion_grid_bytes, 450.0 * 3 * 12 * 24);
  EXPECT_DOUBLE_EQ(e.neighbor_grid_bytes, 300.0 * 2 * 8 * 136);
  const MemoryEstimate g = estimate_memory(load_scene("builtin:slug"));
  // 85 doubles per cell, and the SIP lane sweeps' 6 per slot, (180 + 7) steps x 8 lanes, in 3 solvers
  EXPECT_DOUBLE_EQ(g.gas_bytes, 180.0 * 1 * 7 * 85 * 8 + 3 * 6 * (180.0 + 7) * 8 * 8);
  EXPECT_DOUBLE_EQ(g.coupling_grid_bytes, 180.0 * 1 * 7 * (46 * 8 + 4 + 6 * 28));
  EXPECT_EQ(e.coupling_grid_bytes, 0.0);  // no gas: no coupling cells
}

// A scene is refused iff its estimate exceeds memory.limit (default: the
// physical memory), before anything is allocated, with the estimate in bytes.
TEST(HostileInput, HugeCountsAreRefusedBeforeAllocating) {
  const double ram = physical_memory_bytes();
  ASSERT_GT(ram, 0);
  // 40 million particles on a 1000 x 1000 m floor: the fill is low (0.04), the
  // memory is not (> 50 GB at ~1.4 kB each); refused at load, in microseconds
  const std::vector<std::string> huge = {"domain.length=[1000.0, 1000.0, 0.04]", "insert[0].count=40000000"};
  const Scene would = [&] {
    try {
      return load_scene_from_string(kBase, "hostile.toml", {huge[0], huge[1], "memory.limit=1e15"});
    } catch (const SceneError& e) {
      ADD_FAILURE() << "with a 1 PB limit the scene loads: " << e.what();
      return Scene{};
    }
  }();
  const double need = estimate_memory(would).total();
  ASSERT_GT(need, ram) << "this machine has more than " << need << " bytes: pick a larger count";
  const std::vector<Case> cases = {
      {"40 million particles",
       kBase,
       huge,
       {"the scene needs an estimated", "40000000 particles x", "memory.limit", "(the physical memory)"}},
      {"a gas grid in a long channel",
       slug_text(),
       {"domain.length=[1000.0, 0.013, 0.05]", "gas.cells=[4096, 1, 7]", "memory.limit=1e7"},
       {"the scene needs an estimated", "gas 2.42e+07 B", "memory.limit = 1e+07 bytes"}},
  };
  EXPECT_ALL_REFUSED(cases);
  // the limit is the boundary: just above the estimate loads, just below is refused
  const Scene base = load_scene_from_string(kBase, "hostile.toml");
  const double est = estimate_memory(base).total();
  char above[64], below[64];
  std::snprintf(above, sizeof above, "memory.limit=%.17g", est * 1.001);
  std::snprintf(below, sizeof below, "memory.limit=%.17g", est * 0.999);
  EXPECT_NO_THROW((void)load_scene_from_string(kBase, "hostile.toml", {above}));
  EXPECT_ALL_REFUSED((std::vector<Case>{{"limit just below the estimate", kBase, {below}, {"needs an estimated"}}}));
}

// ---- gas -------------------------------------------------------------------------------------------

TEST(HostileInput, GasGridAndKeysOutOfRange) {
  const std::string slug = slug_text();
  const std::vector<Case> cases = {
      {"cells finer than d along z", slug, {"gas.cells=[180, 1, 13]"}, {"gas.cells[2] = 13", "below the particle diameter",
                                                                        "allowed up to 12 cells"}},
      {"cells finer than d along y", slug, {"gas.cells=[180, 4, 7]"}, {"gas.cells[1] = 4", "allowed up to 3 cells"}},
      {"too few periodic cells", slug, {"gas.cells=[2, 1, 7]"}, {"gas.cells[0] = 2", ">= 3"}},
      {"zero cells", slug, {"gas.cells=[0, 1, 7]"}, {"gas.cells[0] = 0", "[1, 4096]"}},
      {"4097 cells", slug, {"gas.cells=[4097, 1, 7]"}, {"gas.cells[0] = 4097", "[1, 4096]"}},
      {"fractional cells", slug, {"gas.cells=[180.5, 1, 7]"}, {"gas.cells[0] = 180.5", "whole number"}},
      {"density 0", slug, {"gas.density=0"}, {"gas.density = 0", "(0, inf)"}},
      {"viscosity < 0", slug, {"gas.viscosity=-1e-5"}, {"gas.viscosity = -1e-05", "(0, inf)"}},
      {"viscosity nan", slug, {"gas.viscosity=nan"}, {"gas.viscosity = nan"}},
      {"superficial velocity < 0", slug, {"gas.superficial_velocity=-2.09"}, {"gas.superficial_velocity = -2.09", "[0, inf)"}},
      {"superficial velocity inf", slug, {"gas.superficial_velocity=inf"}, {"gas.superficial_velocity = inf"}},
      {"start time < 0", slug, {"gas.start_time=-1"}, {"gas.start_time = -1", "[0, inf)"}},
      {"coupling interval 0", slug, {"gas.coupling_interval=0"}, {"gas.coupling_interval = 0", "[1, 100000]"}},
      {"formulation IV", slug, {"gas.formulation=\"IV\""}, {"gas.formulation = \"IV\"", "\"I\", \"II\", \"III\""}},
      {"porosity model", slug, {"gas.porosity=\"voronoi\""}, {"gas.porosity = \"voronoi\"", "\"spherical_cell\", \"centroid\""}},
      {"interpolation", slug, {"gas.interpolation=\"cubic\""}, {"gas.interpolation = \"cubic\"", "\"least_squares\""}},
      {"z boundaries", slug, {"gas.z_boundaries=\"periodic\""}, {"gas.z_boundaries = \"periodic\"", "\"wall\", \"symmetry\""}},
      {"measuring diameter 0", slug, {"gas.measuring_diameter=0"}, {"gas.measuring_diameter = 0", "(0, inf)"}},
      {"measuring diameter 1e300", slug, {"gas.measuring_diameter=1e300"},
       {"gas.measuring_diameter = 1e+300", "(0, 0.013]", "shortest domain side"}},
      {"min porosity 1", slug, {"gas.min_porosity=1"}, {"gas.min_porosity = 1", "(0, 1)"}},
      {"max iterations 0", slug, {"gas.max_iterations=0"}, {"gas.max_iterations = 0", "[1, 100000]"}},
      {"tolerance 0", slug, {"gas.tolerance=0"}, {"gas.tolerance = 0", "(0, 1)"}},
      {"pressure tolerance 1", slug, {"gas.pressure_tolerance=1"}, {"gas.pressure_tolerance = 1", "(0, 1)"}},
      {"momentum tolerance 0", slug, {"gas.momentum_tolerance=0"}, {"gas.momentum_tolerance = 0", "(0, 1)"}},
      {"refactor interval 0", slug, {"gas.refactor_interval=0"}, {"gas.refactor_interval = 0", "[1, 100000]"}},
      {"factors kept across steps, refactorised every iteration", slug,
       {"gas.refactor_interval=8", "gas.factorization=\"iteration\""},
       {"gas.refactor_interval = 8", "gas.factorization = \"step\"", "\"iteration\""}},
      {"alpha_u 0", slug, {"gas.alpha_u=0"}, {"gas.alpha_u = 0", "(0, 1]"}},
      {"alpha_p 1.5", slug, {"gas.alpha_p=1.5"}, {"gas.alpha_p = 1.5", "(0, 1]"}},
      {"gas with a bounded x", slug, {"domain.periodic=[false, true, false]"}, {"gas.enabled = true", "domain.periodic"}},
      // reach (0.03 + 0.004) / 2 m over 4 mm cells: up to floor(8.5) + 1 = 9 cells
      // along x, above the porosity's per-axis scratch of 8 (was accepted, then
      // aborted the run)
      {"measuring sphere over too many cells", slug,
       {"domain.length=[1.8, 0.05, 0.05]", "gas.cells=[450, 1, 7]", "gas.measuring_diameter=0.03"},
       {"gas.measuring_diameter = 0.03", "spans more than 8 gas cells", "along x", "allowed below 0.028 m"}},
      {"gas in a domain off the origin", slug,
       {"domain.lo=[0.1, 0.0, 0.0]", "insert[1].min=[0.1, 0.0, 0.0]"},  // the layer block starts at x = 0: move it in
       {"domain.lo[0] = 0.1", "start at 0"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ---- --set -------------------------------------------------------------------------------------------

TEST(HostileInput, MalformedSetPathsAndValues) {
  const std::vector<Case> cases = {
      {"no '='", kBase, {"time.dt"}, {"--set time.dt: expected key=value"}},
      {"empty key", kBase, {"=1"}, {"--set =1: expected key=value"}},
      {"unclosed index", kBase, {"insert[0.count=5"}, {"key 'insert[0.count'", "malformed index"}},
      {"junk after the index", kBase, {"insert[0]x.count=5"}, {"key 'insert[0]x.count'", "malformed index"}},
      {"negative index", kBase, {"insert[-1].count=5"}, {"key 'insert[-1].count'", "non-negative integer"}},
      {"empty index", kBase, {"insert[].count=5"}, {"key 'insert[].count'", "non-negative integer"}},
      {"7-digit index", kBase, {"insert[1000000].count=5"}, {"key 'insert[1000000].count'", "non-negative integer"}},
      {"index past the end", kBase, {"walls[1].axis=\"x\""}, {"--set walls[1].axis=\"x\"", "walls has no element [1]"}},
      {"index on a table", kBase, {"time[0].dt=1e-6"}, {"--set time[0].dt=1e-6", "time has no element [0]"}},
      {"index on the last segment", kBase, {"walls[0]={axis=\"z\"}"}, {"'walls[0]' indexes into a value"}},
      {"leading dot", kBase, {".dt=1"}, {"key '.dt'", "empty name"}},
      {"trailing dot", kBase, {"time.=1"}, {"key 'time.'", "empty name"}},
      {"index without a name", kBase, {"[0].count=1"}, {"key '[0].count'", "empty name"}},
      {"through a value", kBase, {"time.dt.x=1"}, {"--set time.dt.x=1", "dt is not a table"}},
      {"value with a second '='", kBase, {"time.dt=1e-5=2"}, {"time.dt = \"1e-5=2\"", "must be a number", "(0, inf)"}},
      {"unterminated string value", kBase, {"time.dt=\"1e-5"}, {"time.dt = \"\"1e-5\"", "must be a number"}},
      {"unterminated array value", kBase, {"domain.length=[0.04, 0.02"}, {"domain.length", "an array of 3 numbers"}},
      {"empty value", kBase, {"time.dt="}, {"time.dt = \"\"", "must be a number"}},
      {"a value with a newline (the rest was dropped)",
       kBase,
       {"time.dt=1e-6\n[x]\ny=1"},
       {"--set time.dt", "spans several lines"}},
      {"override of a section", kBase, {"time=1"}, {"--set time=1: 'time' is a section; set a key inside it"}},
      {"the good value, then a bad one", kBase, {"time.dt=1e-6", "time.dt=-1"}, {"time.dt = -1", "(0, inf)"}},
  };
  EXPECT_ALL_REFUSED(cases);
}

// ---- the command ---------------------------------------------------------------------------------------

struct Result {
  int code = -1;
  std::string err;
};

Result slugflow(const std::string& args, const fs::path& dir) {
  const fs::path err = dir / "stderr";
  const std::string cmd = std::string("'") + SLUGFLOW_EXE + "' " + args + " </dev/null >/dev/null 2>'" + err.string() + "'";
  const int st = std::system(cmd.c_str());
  Result r;
  if (WIFEXITED(st)) r.code = WEXITSTATUS(st);
  else if (WIFSIGNALED(st)) r.code = 128 + WTERMSIG(st);
  r.err = test::slurp(err);
  return r;
}

// Through the binary: exit 1 (never a signal, never 0), the message on stderr
// names the file and the key; `run` refuses before creating the output.
TEST(HostileInput, CommandExitsOneAndNamesTheFile) {
  test::TempDir d("slugflow_test_hostile");
  const fs::path scene = d.path() / "bad scene.toml";
  struct CliCase {
    std::string file_text, args, expect;
  };
  std::string garbage(2048, '\0');
  std::mt19937 rng(7);
  for (auto& ch : garbage) ch = static_cast<char>(rng() & 0xFF);
  const std::vector<CliCase> cases = {
      {kBase, "--set material.poisson_ratio=0.5", "material.poisson_ratio = 0.5 is outside (-1, 0.5)"},
      {garbage, "", "TOML error"},
      {edit("density = 922.0", "dens\xC2\xA7ty = 922.0"), "", "non-ASCII"},
      {kBase, "--set 'insert[0].count=40000000' --set 'domain.length=[1000.0, 1000.0, 0.04]'", "needs an estimated"},
      {kBase, "--set 'insert[x].count=5'", "insert[x].count"},
      {kBase, "--set time.end=1e300", "allowed up to 1e+15 steps"},
  };
  for (const auto& c : cases) {
    std::ofstream(scene, std::ios::binary) << c.file_text;
    for (const char* cmd : {"check", "run"}) {
      const fs::path out = d.path() / "out";
      const std::string extra = std::string(cmd) == "run" ? " --out '" + out.string() + "'" : "";
      const Result r = slugflow(std::string(cmd) + " '" + scene.string() + "' " + c.args + extra, d.path());
      EXPECT_EQ(r.code, 1) << cmd << " " << c.args << ": " << r.err;
      EXPECT_NE(r.err.find(c.expect), std::string::npos) << cmd << " " << c.args << ": " << r.err;
      if (c.args.find("insert[x]") == std::string::npos) {  // --set syntax errors name the key, not the file
        EXPECT_NE(r.err.find(scene.string()), std::string::npos) << r.err;
      }
      if (std::string(cmd) == "run") {  // check is given no output directory
        EXPECT_FALSE(fs::exists(out)) << "run created its output before refusing the scene";
      }
    }
  }
}

}  // namespace
}  // namespace slugflow
