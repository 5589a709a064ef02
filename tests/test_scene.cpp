// Scene loading and checking (issue 2 item 6; STYLE §6): the built-in default
// derives the SPEC §1 numbers, --set overrides land in the resolved table, the
// resolved table reads back to the same scene, restitution derives damping, and
// every hostile input is refused once, at load, with a SceneError that names
// the key, the value and the allowed range.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <initializer_list>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "engine/contact_model.hpp"
#include "engine/insertion.hpp"
#include "engine/scene.hpp"
#include "mini_scene.hpp"

namespace slugflow {
namespace {

const std::string& kMini = test::mini_scene;
std::string edit(const std::string& text, const std::string& line, const std::string& with) {
  return test::edit_line(text, line, with);
}

// 17 significant digits: a double printed so that it reads back exactly.
std::string exact(double v) {
  std::ostringstream os;
  os << std::setprecision(17) << v;
  return os.str();
}

Scene mini(const std::vector<std::string>& overrides = {}) {
  return load_scene_from_string(kMini, "mini.toml", overrides);
}

// Loads and expects a SceneError whose message contains every one of `parts`.
void expect_refused(const std::string& text, const std::vector<std::string>& overrides,
                    std::initializer_list<std::string> parts) {
  try {
    (void)load_scene_from_string(text, "mini.toml", overrides);
    ADD_FAILURE() << "scene was accepted; expected a SceneError containing '" << *parts.begin() << "'";
  } catch (const SceneError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("mini.toml"), std::string::npos) << "message does not name the source: " << msg;
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "missing '" << p << "' in: " << msg;
  }
}

void expect_refused(const std::vector<std::string>& overrides, std::initializer_list<std::string> parts) {
  expect_refused(kMini, overrides, parts);
}

// ---- the built-in default ----------------------------------------------------

// A run continued past its end resumes checkpoints of the same scene with
// another time.end (engine/checkpoint.cpp): only that key may differ.
TEST(Scene, SameSceneButEndTimeComparesEverythingElse) {
  auto text = [](const std::vector<std::string>& o) {
    std::ostringstream os;
    os << load_scene("builtin:slug", o).resolved;
    return os.str();
  };
  const std::string base = text({});
  auto same = [](const std::string& a, const std::string& b) {
    return scene_difference_but_end_time(a, b, "A", "B").empty();
  };
  EXPECT_TRUE(same(base, base));
  EXPECT_TRUE(same(base, text({"time.end=2.5"})));
  EXPECT_FALSE(same(base, text({"time.dt=2e-6"})));
  EXPECT_FALSE(same(base, text({"time.end=2.5", "gas.tolerance=1e-5"})));
  EXPECT_FALSE(same(base, "[time\nend = "));  // not TOML
  // the refusal names the first difference, and a float's sign of zero is one
  EXPECT_EQ(scene_difference_but_end_time(base, text({"time.end=2.5", "gas.tolerance=1e-5"}), "A", "B"),
            "gas.tolerance = 1e-06 in A, 1e-05 in B");
  EXPECT_EQ(scene_difference_but_end_time("[a]\nx = 0.0\n", "[a]\nx = -0.0\n", "A", "B"), "a.x = 0 in A, -0 in B");
  EXPECT_EQ(scene_difference_but_end_time("[a]\nx = [1, 2]\n", "[a]\nx = [1]\n", "A", "B"),
            "a.x has 2 entries in A, 1 in B");
  EXPECT_EQ(scene_difference_but_end_time("[a]\nx = 1\n", "[a]\nx = 1\ny = 2\n", "A", "B"), "a.y only in B");
  EXPECT_EQ(scene_difference_but_end_time("[a]\nx = 1\n", "[a]\nx = \"1\"\n", "A", "B"), "a.x = 1 in A, \"1\" in B");
}

// SPEC §1 "Derived numbers": particle mass 3.09e-5 kg, Rayleigh step ≈ 1.06e-4 s,
// so the paper's 2.5e-6 s is 2.4 % of it. Tolerances: 0.5 % for the mass and 1 %
// for the Rayleigh step (the brief; SPEC prints 3 significant figures).
TEST(Scene, BuiltinDefaultDerivesSpecNumbers) {
  const Scene s = load_scene("");
  EXPECT_EQ(s.name, "slug");
  EXPECT_EQ(s.source, "<built-in slug>");
  EXPECT_EQ(s.particle_count(), 11000);  // SPEC §1: N = 11 000 base
  EXPECT_DOUBLE_EQ(s.dt, 2.5e-6);        // SPEC §1 time step
  EXPECT_NEAR(particle_mass(s.material), 3.09e-5, 0.005 * 3.09e-5);
  const double t_ray = rayleigh_time_step(s.material);
  EXPECT_NEAR(t_ray, 1.06e-4, 0.01 * 1.06e-4);
  EXPECT_NEAR(100.0 * s.dt / t_ray, 2.4, 0.05);  // "2.4 % of it", to SPEC's one decimal
  // the channel: 1.8 x 0.013 x 0.05 m, periodic x and y, walls at z = 0 and 0.05
  EXPECT_EQ(s.domain_length, (std::array<double, 3>{1.8, 0.013, 0.05}));
  EXPECT_EQ(s.periodic, (std::array<bool, 3>{true, true, false}));
  ASSERT_EQ(s.walls.size(), 2u);
  EXPECT_EQ(s.walls[0].axis, 2);
  EXPECT_DOUBLE_EQ(s.walls[1].position, 0.05);
}

// The default compiled into the binary is scenes/slug.toml (README: every file in
// scenes/ is compiled in as builtin:NAME): both load to the same table.
TEST(Scene, BuiltinDefaultIsScenesSlugToml) {
  const Scene a = load_scene("");
  const Scene b = load_scene("builtin:slug");
  const Scene c = load_scene(std::string(SLUGFLOW_SOURCE_DIR) + "/scenes/slug.toml");
  EXPECT_EQ(a.resolved, b.resolved);
  EXPECT_EQ(a.resolved, c.resolved);
}

TEST(Scene, UnknownBuiltinAndMissingFileAreRefused) {
  try {
    (void)load_scene("builtin:nope");
    ADD_FAILURE() << "builtin:nope accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("nope"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("pile"), std::string::npos) << "should list the built-ins: " << e.what();
  }
  const std::string path = std::string(SLUGFLOW_BINARY_DIR) + "/no/such/scene.toml";
  try {
    (void)load_scene(path);
    ADD_FAILURE() << "missing file accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}

// ---- --set overrides ----------------------------------------------------------

TEST(Scene, SetOverrideChangesValueAndResolvedTable) {
  const Scene s = load_scene("builtin:pile", {"time.dt=1e-6", "insert[0].count=200", "physics.rolling_friction=false",
                                  "scene.name=renamed"});
  EXPECT_DOUBLE_EQ(s.dt, 1e-6);
  EXPECT_EQ(s.particle_count(), 200);
  EXPECT_FALSE(s.rolling_friction);
  EXPECT_EQ(s.name, "renamed");  // a bare word is taken as a string (README)
  EXPECT_EQ(s.resolved["time"]["dt"].value<double>(), 1e-6);
  EXPECT_EQ(s.resolved["insert"][0]["count"].value<std::int64_t>(), 200);
  EXPECT_EQ(s.resolved["physics"]["rolling_friction"].value<bool>(), false);
  EXPECT_EQ(s.resolved["scene"]["name"].value<std::string>(), "renamed");
  // and the untouched default is unchanged
  EXPECT_DOUBLE_EQ(load_scene("").dt, 2.5e-6);
}

// gas.refactor_interval follows gas.factorization unless given: 32 with "step"
// (the default; PERFORMANCE.md measures its cost), 1 with "iteration", which keeps
// no factors (an explicit N > 1 with it is refused: tests/test_hostile_input.cpp).
TEST(Scene, RefactorIntervalDefaultFollowsTheFactorization) {
  const Scene step = load_scene("");
  EXPECT_EQ(step.gas.factorization, "step");
  EXPECT_EQ(step.gas.refactor_interval, 32);
  EXPECT_EQ(step.resolved["gas"]["refactor_interval"].value<std::int64_t>(), 32);
  const Scene iteration = load_scene("", {"gas.factorization=\"iteration\""});
  EXPECT_EQ(iteration.gas.refactor_interval, 1);
  EXPECT_EQ(load_scene("", {"gas.refactor_interval=1"}).gas.refactor_interval, 1);
}

// An override is checked exactly like the file: a bad value is refused.
TEST(Scene, SetOverrideIsValidated) {
  try {
    (void)load_scene("builtin:pile", {"time.dt=-1"});
    ADD_FAILURE() << "time.dt=-1 accepted";
  } catch (const SceneError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("time.dt = -1"), std::string::npos) << msg;
    EXPECT_NE(msg.find("(0, inf)"), std::string::npos) << msg;
  }
  expect_refused({"insert[3].count=5"}, {"insert", "[3]"});  // no such region
  try {  // not an assignment
    (void)load_scene("builtin:pile", {"time.dt"});
    ADD_FAILURE() << "--set time.dt (no value) accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("time.dt: expected key=value"), std::string::npos) << e.what();
  }
}

// BUG (engine/scene.cpp:66, split_path): the index text is converted with
// std::stol and its std::invalid_argument escapes load_scene, so
// `slugflow check --set 'insert[x].count=5'` aborts (exit 134, "terminate called
// after throwing an instance of 'std::invalid_argument' what(): stol") instead
// of exiting 1 with a SceneError naming the key.
TEST(Scene, SetOverrideWithNonNumericIndexIsSceneError) {
  EXPECT_THROW((void)load_scene("builtin:pile", {"insert[x].count=5"}), SceneError);
}

// QUESTIONABLE (engine/scene.cpp:339, apply_override): an index on the last
// segment is dropped, so `--set 'physics.gravity[0]=false'` silently sets
// physics.gravity = false (and `--set 'insert[0]=...'` replaces the whole
// array). Expected: an index on a key that is not an array of tables is refused.
TEST(Scene, SetOverrideIndexOnAScalarIsRefused) {
  expect_refused({"physics.gravity[0]=false"}, {"physics.gravity[0]"});
}

// ---- the resolved scene ---------------------------------------------------------

TEST(Scene, ResolvedTableHasEveryDefaultFilledIn) {
  const Scene s = mini();
  const toml::table& r = s.resolved;
  // defaults documented in engine/scene.cpp / README: skin = d/2, etc.
  EXPECT_EQ(r["neighbor"]["skin"].value<double>(), 0.002);
  EXPECT_EQ(r["neighbor"]["sort_interval"].value<std::int64_t>(), 1);
  EXPECT_DOUBLE_EQ(*r["neighbor"]["near_skin"].value<double>(), 0.0002);  // 0.1 x the skin
  EXPECT_EQ(r["neighbor"]["near_policy"].value<std::string>(), "adaptive");
  EXPECT_EQ(r["neighbor"]["rebuild_test"].value<std::string>(), "spread");
  EXPECT_EQ(s.rebuild_test, RebuildTest::spread);
  EXPECT_EQ(r["time"]["max_rayleigh_fraction"].value<double>(), 0.2);
  EXPECT_EQ(r["time"]["allow_unsafe_dt"].value<bool>(), false);
  EXPECT_EQ(r["material"]["rolling_friction"].value<double>(), 0.0);
  EXPECT_EQ(r["stability"]["max_overlap"].value<double>(), 0.5);
  EXPECT_EQ(r["insert"][0]["seed"].value<std::int64_t>(), 1);
  EXPECT_EQ(r["output"]["frame_interval"].value<double>(), 0.05);
  EXPECT_DOUBLE_EQ(s.skin, 0.002);
}

// Field-by-field equality of two scenes (everything a run reads).
void expect_same_scene(const Scene& a, const Scene& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.domain_lo, b.domain_lo);
  EXPECT_EQ(a.domain_length, b.domain_length);
  EXPECT_EQ(a.periodic, b.periodic);
  ASSERT_EQ(a.walls.size(), b.walls.size());
  for (std::size_t w = 0; w < a.walls.size(); ++w) {
    EXPECT_EQ(a.walls[w].axis, b.walls[w].axis);
    EXPECT_EQ(a.walls[w].position, b.walls[w].position);
    EXPECT_EQ(a.walls[w].normal, b.walls[w].normal);
  }
  EXPECT_EQ(a.material.diameter, b.material.diameter);
  EXPECT_EQ(a.material.density, b.material.density);
  EXPECT_EQ(a.material.youngs_modulus, b.material.youngs_modulus);
  EXPECT_EQ(a.material.poisson_ratio, b.material.poisson_ratio);
  EXPECT_EQ(a.material.sliding_friction, b.material.sliding_friction);
  EXPECT_EQ(a.material.rolling_friction, b.material.rolling_friction);
  EXPECT_EQ(a.material.damping, b.material.damping);
  EXPECT_EQ(a.restitution_given, b.restitution_given);
  EXPECT_EQ(a.restitution, b.restitution);
  EXPECT_EQ(a.gravity, b.gravity);
  EXPECT_EQ(a.gravity_vector, b.gravity_vector);
  EXPECT_EQ(a.rolling_friction, b.rolling_friction);
  EXPECT_EQ(a.tangential_history, b.tangential_history);
  ASSERT_EQ(a.inserts.size(), b.inserts.size());
  for (std::size_t k = 0; k < a.inserts.size(); ++k) {
    EXPECT_EQ(a.inserts[k].shape, b.inserts[k].shape);
    EXPECT_EQ(a.inserts[k].height, b.inserts[k].height);
    EXPECT_EQ(a.inserts[k].lo, b.inserts[k].lo);
    EXPECT_EQ(a.inserts[k].hi, b.inserts[k].hi);
    EXPECT_EQ(a.inserts[k].count, b.inserts[k].count);
    EXPECT_EQ(a.inserts[k].seed, b.inserts[k].seed);
    EXPECT_EQ(a.inserts[k].max_attempts_per_particle, b.inserts[k].max_attempts_per_particle);
  }
  EXPECT_EQ(a.dt, b.dt);
  EXPECT_EQ(a.end_time, b.end_time);
  EXPECT_EQ(a.max_rayleigh_fraction, b.max_rayleigh_fraction);
  EXPECT_EQ(a.allow_unsafe_dt, b.allow_unsafe_dt);
  EXPECT_EQ(a.skin, b.skin);
  EXPECT_EQ(a.sort_interval, b.sort_interval);
  EXPECT_EQ(a.frame_interval, b.frame_interval);
  EXPECT_EQ(a.series_interval, b.series_interval);
  EXPECT_EQ(a.write_frames, b.write_frames);
  EXPECT_EQ(a.max_overlap_over_radius, b.max_overlap_over_radius);
  EXPECT_EQ(a.max_speed, b.max_speed);
  EXPECT_EQ(a.check_interval, b.check_interval);
  EXPECT_EQ(a.check_impact_speed, b.check_impact_speed);
  EXPECT_EQ(a.resolved, b.resolved);
}

// The resolved scene written next to the outputs must read back to the same
// run (scene.hpp). Exact equality: the values include 0.1 + 0.2 =
// 0.30000000000000004, which only a 17-digit serialisation preserves.
TEST(Scene, ResolvedTableRoundTripsExactly) {
  const Scene a = load_scene("builtin:pile", {"time.dt=1e-6", "material.sliding_friction=0.30000000000000004",
                                  "insert[0].count=1234", "physics.gravity_vector=[0.1, 0.0, -9.80665]"});
  ASSERT_EQ(a.material.sliding_friction, 0.1 + 0.2);
  std::ostringstream os;
  os << a.resolved;
  const Scene b = load_scene_from_string(os.str(), "resolved.toml");
  expect_same_scene(a, b);
  // and a second generation is a fixed point
  std::ostringstream os2;
  os2 << b.resolved;
  EXPECT_EQ(os.str(), os2.str());
}

// ---- restitution instead of damping -----------------------------------------------

// A scene may give the restitution coefficient; the engine derives γ with
// damping_from_restitution, and e(γ) of that γ returns the input to within the
// RK4 accuracy that contact_model.hpp states (error < 1e-6 in e; 1e-5 allowed).
TEST(Scene, RestitutionDerivesDampingAndRoundTrips) {
  const std::string text = edit(kMini, "damping = 0.1", "restitution = 0.8");
  const Scene s = load_scene_from_string(text, "mini.toml");
  EXPECT_TRUE(s.restitution_given);
  EXPECT_DOUBLE_EQ(s.restitution, 0.8);
  EXPECT_DOUBLE_EQ(s.material.damping, damping_from_restitution(0.8));
  EXPECT_NEAR(restitution_from_damping(s.material.damping), 0.8, 1e-5);
  // more elastic than the paper's γ = 0.1 (README: γ = 0.1 gives e ≈ 0.74)
  EXPECT_GT(s.material.damping, 0.0);
  EXPECT_LT(s.material.damping, 0.1);
  // restitution 1 means no damping
  EXPECT_EQ(load_scene_from_string(edit(kMini, "damping = 0.1", "restitution = 1.0"), "mini.toml").material.damping,
            0.0);
  // the resolved table keeps the restitution, and reads back to the same γ
  EXPECT_FALSE(s.resolved["material"]["damping"]);
  std::ostringstream os;
  os << s.resolved;
  expect_same_scene(s, load_scene_from_string(os.str(), "resolved.toml"));
}

TEST(Scene, RestitutionAndDampingTogetherAreRefused) {
  expect_refused(edit(kMini, "damping = 0.1", "damping = 0.1\nrestitution = 0.8"), {},
                 {"material.damping", "material.restitution", "both"});
  expect_refused({"material.restitution=0.8"}, {"material.damping", "material.restitution"});
}

TEST(Scene, RestitutionOutsideItsRangeIsRefused) {
  const std::string no_damping = edit(kMini, "damping = 0.1", "");
  // [0.01, 1]: below 0.01 the paper's law saturates (γ → ~1.04 as e → 0)
  expect_refused(no_damping, {"material.restitution=0.0"}, {"material.restitution = 0", "[0.01, 1]"});
  expect_refused(no_damping, {"material.restitution=0.005"}, {"material.restitution = 0.005", "[0.01, 1]"});
  expect_refused(no_damping, {"material.restitution=1.2"}, {"material.restitution = 1.2", "[0.01, 1]"});
  expect_refused(no_damping, {}, {"missing required key 'material.damping'"});
}

// ---- hostile inputs: each names key, value and the allowed range -----------------------

TEST(Scene, MalformedTomlNamesTheLine) {
  // line 13 of kMini is "density = 922.0"
  const std::string text = edit(kMini, "density = 922.0", "density = = 922.0");
  expect_refused(text, {}, {"TOML error at line 13"});
  expect_refused(edit(kMini, "[time]", "[time"), {}, {"line 22"});
}

TEST(Scene, WrongTypesAreRefused) {
  expect_refused(edit(kMini, "dt = 2.5e-6", "dt = \"fast\""), {}, {"time.dt = \"fast\"", "must be a number", "(0, inf)", "(line 23)"});
  expect_refused({"insert[0].count=2.5"}, {"insert[0].count = 2.5", "must be an integer", "[1, 50000000]"});
  expect_refused({"domain.periodic=[true, 1, false]"}, {"domain.periodic", "an array of 3 booleans"});
  expect_refused({"domain.length=[0.04, 0.02]"}, {"domain.length", "an array of 3 numbers"});
  expect_refused({"physics.gravity=\"yes\""}, {"physics.gravity = \"yes\"", "true or false"});
  expect_refused({"walls[0].axis=\"w\""}, {"walls[0].axis = \"w\"", "\"x\", \"y\", \"z\""});
  expect_refused({"walls[0].normal=0.5"}, {"walls[0].normal = 0.5", "+1 or -1"});
  expect_refused({"insert[0].region=\"sphere\""}, {"insert[0].region = \"sphere\"", "\"layer\", \"block\""});
  expect_refused(edit(kMini, "[[walls]]", "[walls]"), {}, {"walls", "array of tables"});
  expect_refused({"kernels.pair_precision=\"single\""},
                 {"kernels.pair_precision = \"single\"", "\"double\", \"float\""});
  // the float laws are a SIMD kernel
  expect_refused({"kernels.simd=false", "kernels.pair_precision=\"float\""},
                 {"kernels.pair_precision = \"float\"", "needs kernels.simd = true"});
}

TEST(Scene, MissingRequiredKeysAreNamed) {
  expect_refused(edit(kMini, "density = 922.0", ""), {}, {"missing required key 'material.density'", "(0, inf)"});
  expect_refused(edit(kMini, "dt = 2.5e-6", ""), {}, {"missing required key 'time.dt'"});
  expect_refused(edit(kMini, "length = [0.04, 0.02, 0.04]", ""), {}, {"missing required key 'domain.length'"});
  expect_refused(edit(kMini, "count = 50", ""), {}, {"missing required key 'insert[0].count'"});
  expect_refused(edit(kMini, "axis = \"z\"", ""), {}, {"missing required key 'walls[0].axis'"});
}

TEST(Scene, UnknownKeySuggestsNearestValidName) {
  expect_refused(edit(kMini, "poisson_ratio = 0.33", "poisson_ratio = 0.33\npoison_ratio = 0.3"), {},
                 {"unknown key 'material.poison_ratio'", "did you mean 'material.poisson_ratio'", "(line 16)"});
  expect_refused({"time.ned=1"}, {"unknown key 'time.ned'", "did you mean 'time.end'"});
  expect_refused({"insert[0].cont=3"}, {"unknown key 'insert[0].cont'", "did you mean 'insert[].count'"});
  // nothing near: refused without a wild guess
  try {
    (void)load_scene_from_string(kMini, "mini.toml", {"completely_unrelated_section.some_key=1"});
    ADD_FAILURE() << "unknown key accepted";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown key 'completely_unrelated_section.some_key'"), std::string::npos);
    EXPECT_EQ(std::string(e.what()).find("did you mean"), std::string::npos) << e.what();
  }
}

// QUESTIONABLE (engine/scene.cpp:373 vs 441): the usual typo *replaces* the key.
// Required keys are read before reject_unknown_keys() runs, so the user gets
// "missing required key 'material.poisson_ratio' (a number in (-1, 0.5))" and
// the offending 'material.poison_ratio' (with its line) is never mentioned; the
// README promises "Unknown keys are refused with the nearest valid name".
TEST(Scene, UnknownKeyReplacingARequiredKeyIsNamed) {
  expect_refused(edit(kMini, "poisson_ratio = 0.33", "poison_ratio = 0.33"), {},
                 {"material.poison_ratio", "did you mean 'material.poisson_ratio'"});
}

// TOML's nan and inf are valid floats; none is a physical parameter.
TEST(Scene, NanAndInfAreRefused) {
  expect_refused(edit(kMini, "density = 922.0", "density = nan"), {}, {"material.density = nan", "is outside (0, inf)"});
  expect_refused(edit(kMini, "youngs_modulus = 1.0e7", "youngs_modulus = inf"), {},
                 {"material.youngs_modulus = inf", "is outside (0, inf)"});
  expect_refused({"time.dt=nan"}, {"time.dt = nan"});
  expect_refused({"time.end=-inf"}, {"time.end = -inf", "[0, inf)"});
  expect_refused({"material.poisson_ratio=nan"}, {"material.poisson_ratio = nan", "(-1, 0.5)"});
  expect_refused({"domain.length=[inf, 0.02, 0.04]"}, {"domain.length[0] = inf", "(0, inf)"});
  expect_refused({"domain.lo=[0.0, nan, 0.0]"}, {"domain.lo[1] = nan"});
  expect_refused({"physics.gravity_vector=[0.0, 0.0, -inf]"}, {"physics.gravity_vector[2] = -inf"});
  expect_refused({"walls[0].position=nan"}, {"walls[0].position = nan"});
}

// Keys valid alone that the run could not honour (a review's inputs, each
// accepted before): regions overlapping beyond what insertion can fill (the
// earlier region's particles are obstacles), walls facing out of the domain
// or through an insert region, a damping far past the overdamped limit, a
// measuring sphere smaller than a particle, output intervals below one step,
// more particles than 32-bit indices hold.
TEST(Scene, JointlyImpossibleKeysAreRefused) {
  const std::string second_layer = kMini + "[[insert]]\nregion = \"layer\"\nheight = 0.04\ncount = 280\n";
  expect_refused(second_layer, {},
                 {"insert[1].count = 280 is 0.", "of it from the particles of insert[0] inside it",
                  "random insertion reaches at most 0.38 (allowed count <= "});
  // the same second layer with few enough particles is fine
  EXPECT_EQ(load_scene_from_string(kMini + "[[insert]]\nregion = \"layer\"\nheight = 0.04\ncount = 40\n", "mini.toml")
                .particle_count(),
            90);
  const std::string packed = edit(kMini, "count = 50", "count = 400\nfill = \"packed\"");
  expect_refused(packed +
                     "[[insert]]\nregion = \"block\"\nmin = [0.0, 0.0, 0.0]\nmax = [0.04, 0.02, 0.02]\n"
                     "count = 200\nfill = \"packed\"\n",
                 {}, {"insert[1].count = 200 fills ", "of it from the particles of insert[0] inside it", "0.62"});
  expect_refused({"walls[0].normal=-1"}, {"walls[0]: position = 0 m, normal = -1 leaves 0 m", "particles' side"});
  expect_refused({"walls[0].position=0.02"}, {"insert[0] spans z = [0, 0.04] m, across walls[0] at 0.02 m"});
  expect_refused({"material.damping=1e6"}, {"material.damping = 1e+06", "[0, 2]", "overdamped"});
  EXPECT_EQ(mini({"material.damping=2"}).material.damping, 2.0);
  expect_refused({"output.frame_interval=1e-12"},
                 {"output.frame_interval = 1e-12 s is shorter than time.dt = 2.5e-06 s", "allowed [2.5e-06, inf) s"});
  expect_refused({"checkpoint.interval=1e-9"}, {"checkpoint.interval = 1e-09 s", "or 0 (off)"});
  EXPECT_EQ(mini({"output.series_interval=2.5e-6"}).series_interval, 2.5e-6);  // one step is fine
  expect_refused({"gas.enabled=true", "gas.cells=[4, 1, 4]", "gas.measuring_diameter=1e-6"},
                 {"gas.measuring_diameter = 1e-06 m is below the particle diameter 0.004 m"});
  // 43 disjoint blocks of 5e7 (a region's most) hold 2.15e9 > 2^31 - 1 particles
  std::string many = edit(edit(kMini, "length = [0.04, 0.02, 0.04]", "length = [100.0, 100.0, 100.0]"),
                          "periodic = [true, true, false]", "periodic = [false, false, false]");
  many = edit(edit(edit(many, "region = \"layer\"", "region = \"block\"\nmin = [0.0, 0.0, 0.0]"), "height = 0.04",
                   "max = [10.0, 10.0, 1.0]"),
              "count = 50", "count = 50000000");
  for (int b = 1; b < 43; ++b)
    many += fmt::format(
        "[[insert]]\nregion = \"block\"\nmin = [{0}.0, {1}.0, 2.0]\nmax = [{2}.0, {3}.0, 3.0]\n"
        "count = 50000000\n",
        10 * (b % 10), 10 * (b / 10), 10 * (b % 10) + 10, 10 * (b / 10) + 10);
  many += "[memory]\nlimit = 1e300\n";
  expect_refused(many, {}, {"the insert regions hold 2150000000 particles in all; allowed up to 2147483647"});
}

// A --set that replaces a section (or a list of them) with a plain value is
// refused naming the --set (review finding: `--set time=5` dropped the file's
// [time] and reported "missing required key 'time.dt'").
TEST(Scene, SetReplacingASectionByAValueIsRefused) {
  expect_refused({"time=5"}, {"--set time=5: 'time' is a section; set a key inside it, e.g. --set time.KEY="});
  expect_refused({"insert=3"}, {"--set insert=3: 'insert' is a list of sections", "--set insert[0].KEY="});
  EXPECT_EQ(mini({"time={dt=1e-6, end=0.02}"}).end_time, 0.02);  // a section for a section is fine
}

TEST(Scene, NegativeOrZeroWhereForbiddenIsRefused) {
  expect_refused({"material.diameter=0"}, {"material.diameter = 0", "(0, inf)"});
  expect_refused({"material.density=-922"}, {"material.density = -922", "(0, inf)"});
  expect_refused({"material.youngs_modulus=0"}, {"material.youngs_modulus = 0", "(0, inf)"});
  expect_refused({"material.sliding_friction=-0.1"}, {"material.sliding_friction = -0.1", "[0, inf)"});
  expect_refused({"material.damping=-0.1"}, {"material.damping = -0.1", "[0, 2]"});
  expect_refused({"time.dt=0"}, {"time.dt = 0", "(0, inf)"});
  expect_refused({"time.dt=-1e-6"}, {"time.dt = -1e-06", "(0, inf)"});
  expect_refused({"time.end=-1"}, {"time.end = -1", "[0, inf)"});
  expect_refused({"insert[0].count=0"}, {"insert[0].count = 0", "[1, 50000000]"});
  expect_refused({"insert[0].height=0"}, {"insert[0].height = 0", "(0, 0.04]"});
  expect_refused({"neighbor.skin=0"}, {"neighbor.skin = 0", "(0, inf)"});
  // the near list's reach: from 0 (off) to below the Verlet skin
  expect_refused({"neighbor.near_skin=-1e-4"}, {"neighbor.near_skin = -0.0001", "[0, 0.002)", "below neighbor.skin"});
  expect_refused({"neighbor.near_skin=0.002"}, {"neighbor.near_skin = 0.002", "[0, 0.002)"});
  expect_refused({"neighbor.near_policy=\"sometimes\""},
                 {"neighbor.near_policy = \"sometimes\"", "\"adaptive\", \"always\""});
  expect_refused({"neighbor.rebuild_test=\"never\""},
                 {"neighbor.rebuild_test = \"never\"", "\"spread\", \"displacement\""});
  EXPECT_EQ(mini({"neighbor.rebuild_test=\"displacement\""}).rebuild_test, RebuildTest::displacement);
  expect_refused({"neighbor.skin=0.001", "neighbor.near_skin=0.0015"}, {"neighbor.near_skin = 0.0015", "[0, 0.001)"});
  EXPECT_EQ(mini({"neighbor.near_skin=0"}).near_skin, 0.0);
  EXPECT_DOUBLE_EQ(mini({"neighbor.skin=0.001"}).near_skin, 0.0001);  // the default follows the skin
  expect_refused({"output.frame_interval=0"}, {"output.frame_interval = 0", "(0, inf)"});
  expect_refused({"domain.length=[0.04, 0.0, 0.04]"}, {"domain.length[1] = 0", "(0, inf)"});
  expect_refused({"stability.max_speed=-1"}, {"stability.max_speed = -1"});
  // zero is allowed where it is physical: a frictionless, undamped material
  const Scene s = mini({"material.sliding_friction=0", "material.damping=0", "time.end=0"});
  EXPECT_EQ(s.material.sliding_friction, 0.0);
  EXPECT_EQ(s.material.damping, 0.0);
}

// ν ∈ (−1, 0.5): 0.5 is the incompressible limit where E* = E / (2(1 − ν²)) is
// still finite but G and the Hertz–Mindlin slip ratio (2 − ν)/(2(1 − ν)) are not
// meaningful for an elastic solid; above 0.5 the material is unstable.
TEST(Scene, PoissonRatioMustBeBelowOneHalf) {
  expect_refused({"material.poisson_ratio=0.5"}, {"material.poisson_ratio = 0.5", "is outside (-1, 0.5)"});
  expect_refused({"material.poisson_ratio=0.6"}, {"material.poisson_ratio = 0.6", "is outside (-1, 0.5)"});
  expect_refused({"material.poisson_ratio=-1"}, {"material.poisson_ratio = -1", "is outside (-1, 0.5)"});
  EXPECT_DOUBLE_EQ(mini({"material.poisson_ratio=0.49"}).material.poisson_ratio, 0.49);
  EXPECT_DOUBLE_EQ(mini({"material.poisson_ratio=0"}).material.poisson_ratio, 0.0);
}

// Issue 2 item 9: dt above a safe fraction (default 20 %) of the Rayleigh step
// is refused unless the scene says time.allow_unsafe_dt = true.
TEST(Scene, TimeStepAboveRayleighFractionNeedsExplicitPermission) {
  const double t_ray = rayleigh_time_step(mini().material);
  const std::string over = "time.dt=" + exact(0.25 * t_ray);
  const std::string under = "time.dt=" + exact(0.19 * t_ray);
  expect_refused({over}, {"time.dt = ", "% of the Rayleigh time step", "time.max_rayleigh_fraction = 0.2",
                          "time.allow_unsafe_dt"});
  EXPECT_NEAR(mini({under}).dt, 0.19 * t_ray, 1e-6 * t_ray);
  const Scene unsafe = mini({over, "time.allow_unsafe_dt=true"});
  EXPECT_TRUE(unsafe.allow_unsafe_dt);
  EXPECT_NEAR(unsafe.dt, 0.25 * t_ray, 1e-6 * t_ray);
  EXPECT_NEAR(mini({over, "time.max_rayleigh_fraction=0.3"}).dt, 0.25 * t_ray, 1e-6 * t_ray);
  // the limit follows the material: a stiffer material shortens the Rayleigh step
  expect_refused({"material.youngs_modulus=1e10"}, {"time.dt = 2.5e-06", "Rayleigh"});
}

// Random sequential insertion of equal spheres jams at a solid fraction of
// 0.3841 (Zhang & Torquato, PRE 88, 053312 (2013)); the scene refuses more.
TEST(Scene, MoreParticlesThanRandomInsertionCanFitAreRefused) {
  // layer 0.04 x 0.02 x 0.04 m, periodic in x and y: the centres reach
  // 0.04 x 0.02 x (0.04 − d) = 2.88e-5 m³, V_p = 3.351e-8 m³: 0.38 allows 326
  expect_refused({"insert[0].count=1000"}, {"insert[0].count = 1000", "1.164 particle volumes per volume reachable",
                                            "0.38", "allowed count <= 326"});
  expect_refused({"insert[0].count=400"}, {"insert[0].count = 400", "allowed count <= 326"});
  EXPECT_EQ(mini({"insert[0].count=300"}).particle_count(), 300);
}

// BUG (engine/scene.cpp:455-466 vs engine/insertion.cpp:35-40): the load-time
// fill check divides by the nominal region volume, but insertion keeps centres
// a radius inside every bounded face, so the accessible volume is smaller and
// a scene that `slugflow check` accepts fails later in `slugflow run`. Input: a
// 2 cm cube block with count = 90 (check: 0.377 <= 0.38, accepted); the
// accessible cube is 1.6 cm, i.e. a fill of 0.736, and insert_particles throws
// "placed only N non-overlapping particles". Likewise a layer thinner than d
// (height = 0.003) passes load and fails insertion ("thinner than one particle
// diameter"). Expected: whatever load_scene accepts can be inserted (STYLE §6:
// check a scene once, at load).
TEST(Scene, WhatLoadAcceptsCanBeInserted) {
  const std::string block = edit(edit(kMini, "region = \"layer\"", "region = \"block\""), "height = 0.04",
                                 "min = [0.0, 0.0, 0.0]\nmax = [0.02, 0.02, 0.02]");
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {block, {"insert[0].count=90"}}, {kMini, {"insert[0].height=0.003", "insert[0].count=1"}}};
  for (const auto& [text, overrides] : cases) {
    Scene s;
    try {
      s = load_scene_from_string(text, "mini.toml", overrides);
    } catch (const SceneError&) {
      continue;  // refused at load: what the fix would do
    }
    EXPECT_NO_THROW((void)insert_particles(s)) << overrides[0] << " passed load_scene but insertion failed";
  }
}

// QUESTIONABLE (engine/scene.cpp:254-259 with schema_key at 76): the unknown-key
// check compares index-free names ("insert[].min"), so a key that only one
// region kind reads is accepted silently on the other kind whenever some region
// of that kind exists: with a layer insert[0] and a block insert[1], the layer
// may carry `min`/`max` and the block `height = 0.5` (outside a layer's
// (0, 0.04]) and both are ignored. Expected: a key the region does not use is
// refused as unknown.
TEST(Scene, KeyOfTheOtherRegionKindIsRefused) {
  const std::string two = kMini + R"([[insert]]
region = "block"
min = [0.0, 0.0, 0.03]
max = [0.04, 0.02, 0.04]
count = 10
)";
  expect_refused(two, {"insert[1].height=0.5"}, {"insert[1].height"});
  expect_refused(two, {"insert[0].min=[0.0, 0.0, 0.0]"}, {"insert[0].min"});
}

TEST(Scene, BlockRegionOutsideTheDomainIsRefused) {
  const std::string block = edit(edit(kMini, "region = \"layer\"", "region = \"block\""), "height = 0.04",
                                 "min = [0.0, 0.0, 0.0]\nmax = [0.02, 0.02, 0.02]");
  EXPECT_EQ(load_scene_from_string(block, "mini.toml").inserts[0].shape, InsertRegion::Shape::block);
  expect_refused(block, {"insert[0].min=[-0.01, 0.0, 0.0]"},
                 {"insert[0].min[0] = -0.01", "0 <= min < max <= 0.04"});
  expect_refused(block, {"insert[0].max=[0.02, 0.02, 0.05]"}, {"insert[0].", "max[2] = 0.05", "0 <= min < max <= 0.04"});
  expect_refused(block, {"insert[0].max=[0.02, 0.0, 0.02]"}, {"max[1] = 0", "min < max"});
  expect_refused(block, {"insert[0].max=[0.02, 0.02]"}, {"insert[0].max", "an array of 3 numbers"});
  expect_refused({"insert[0].height=0.05"}, {"insert[0].height = 0.05", "(0, 0.04]"});
}

TEST(Scene, WallOnPeriodicAxisIsRefused) {
  expect_refused({"walls[0].axis=\"x\""}, {"walls[0].axis = \"x\"", "periodic"});
  expect_refused({"domain.periodic=[true, true, true]"}, {"walls[0].axis = \"z\"", "periodic"});
  expect_refused({"walls[0].position=0.1"}, {"walls[0].position = 0.1", "[0, 0.04]"});
  // a wall on a bounded axis is fine
  const Scene s = mini({"domain.periodic=[false, true, false]", "walls[0].axis=\"x\"", "walls[0].position=0.04",
                        "walls[0].normal=-1"});
  EXPECT_EQ(s.walls[0].axis, 0);
  EXPECT_EQ(s.walls[0].normal, -1.0);
}

// Minimum image needs the cutoff d + skin below half of every periodic length
// (mini: y is 0.02 m, so skin < 0.01 − 0.004 = 0.006 m).
TEST(Scene, SkinTooLargeForPeriodicThicknessIsRefused) {
  expect_refused({"neighbor.skin=0.006"}, {"neighbor.skin = 0.006", "domain.length[1]/2 = 0.01", "skin < 0.006"});
  expect_refused({"neighbor.skin=0.05"}, {"neighbor.skin = 0.05"});
  EXPECT_DOUBLE_EQ(mini({"neighbor.skin=0.0059"}).skin, 0.0059);
  // z is bounded: a thin z does not limit the skin
  EXPECT_DOUBLE_EQ(mini({"neighbor.skin=0.0059", "domain.length=[0.04, 0.02, 0.011]", "insert[0].height=0.011"}).skin,
                   0.0059);
  // the default channel is 0.013 m thick: d + skin = 6 mm < 6.5 mm; skin 2.5 mm is refused
  std::ostringstream channel;
  channel << load_scene("builtin:pile").resolved;
  expect_refused(channel.str(), {"neighbor.skin=0.0025"}, {"neighbor.skin = 0.0025", "domain.length[1]/2 = 0.0065"});
}


// A gas grid finer than the particles makes no sense for the unresolved model:
// refused with the key, the cell size and the largest allowed count.
TEST(Scene, GasCellsFinerThanAParticleAreRefused) {
  try {
    (void)load_scene("builtin:slug", {"gas.cells=[900, 1, 7]"});
    ADD_FAILURE() << "accepted";
  } catch (const SceneError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("gas.cells[0] = 900"), std::string::npos) << m;
    EXPECT_NE(m.find("allowed up to 450 cells"), std::string::npos) << m;
  }
  EXPECT_NO_THROW((void)load_scene("builtin:slug", {"gas.cells=[450, 1, 7]"}));
}

}  // namespace
}  // namespace slugflow
