#include "engine/scene.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "engine/builtin_scenes.hpp"
#include "engine/coupling/porosity.hpp"
#include "engine/particles.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/simd_arch.hpp"

namespace slugflow {

namespace {

constexpr double inf = std::numeric_limits<double>::infinity();

struct Range {
  double lo, hi;
  bool lo_open, hi_open;
  bool contains(double v) const {
    return std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  std::string str() const {
    auto num = [](double v) { return std::isinf(v) ? std::string(v < 0 ? "-inf" : "inf") : fmt::format("{:g}", v); };
    return fmt::format("{}{}, {}{}", lo_open ? '(' : '[', num(lo), num(hi), hi_open ? ')' : ']');
  }
};
constexpr Range positive{0, inf, true, true};
constexpr Range non_negative{0, inf, false, true};
constexpr Range any_finite{-inf, inf, true, true};
constexpr Range unit_closed{0, 1, false, false};

std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

// One path segment: a key, optionally indexing into an array of tables.
struct Segment {
  std::string key;
  long index = -1;
};

std::vector<Segment> split_path(const std::string& path) {
  std::vector<Segment> out;
  std::stringstream ss(path);
  std::string part;
  while (std::getline(ss, part, '.')) {
    Segment s;
    if (part.empty() || part[0] == '[')  // "time..dt", ".x", "[0].x": a name is missing
      throw SceneError(fmt::format("key '{}': empty name in the path (expected section.key or section[N].key)", path));
    const auto br = part.find('[');
    if (br != std::string::npos && part.back() == ']') {
      s.key = part.substr(0, br);
      const std::string digits = part.substr(br + 1, part.size() - br - 2);
      if (digits.empty() || digits.size() > 6 || digits.find_first_not_of("0123456789") != std::string::npos)
        throw SceneError(fmt::format("key '{}': the index in '{}' must be a non-negative integer", path, part));
      s.index = std::stol(digits);
    } else if (part.find_first_of("[]") != std::string::npos) {
      throw SceneError(fmt::format("key '{}': malformed index in '{}' (expected name[N])", path, part));
    } else {
      s.key = part;
    }
    out.push_back(s);
  }
  if (!path.empty() && path.back() == '.')
    throw SceneError(fmt::format("key '{}': empty name in the path (expected section.key or section[N].key)", path));
  return out;
}

// The table that holds the last segment of a path, creating missing tables on
// the way; `fail(why)` reports a step through a missing array element or a
// non-table (it must throw).
template <class Fail>
toml::table& parent_table(toml::table& root, const std::vector<Segment>& segs, Fail&& fail) {
  toml::table* t = &root;
  for (std::size_t i = 0; i + 1 < segs.size(); ++i) {
    toml::node* child = t->get(segs[i].key);
    if (!child) child = &t->insert_or_assign(segs[i].key, toml::table{}).first->second;
    if (segs[i].index >= 0) {
      auto* arr = child->as_array();
      if (!arr || static_cast<std::size_t>(segs[i].index) >= arr->size())
        fail(fmt::format("{} has no element [{}]", segs[i].key, segs[i].index));
      child = arr->get(static_cast<std::size_t>(segs[i].index));
    }
    t = child->as_table();
    if (!t) fail(fmt::format("{} is not a table", segs[i].key));
  }
  return *t;
}

// "insert[3].count" -> "insert[].count": the schema does not depend on the index.
std::string schema_key(const std::string& path) {
  std::string out;
  bool in_index = false;
  for (char c : path) {
    if (c == '[') {
      in_index = true;
      out += "[]";
    } else if (c == ']') {
      in_index = false;
    } else if (!in_index) {
      out += c;
    }
  }
  return out;
}

std::string describe(const toml::node& n) {
  std::ostringstream os;
  n.visit([&os](const auto& v) {
    if constexpr (toml::is_string<decltype(v)>) os << '"' << v.get() << '"';
    else os << v;
  });
  return os.str();
}

class SceneReader {
 public:
  SceneReader(toml::table& root, std::string source) : root_(root), source_(std::move(source)) {}

  [[noreturn]] void fail(const std::string& msg) const { throw SceneError(fmt::format("{}: {}", source_, msg)); }

  toml::node* find(const std::string& path) {
    known_.insert(schema_key(path));
    toml::node* node = &root_;
    for (const Segment& s : split_path(path)) {
      auto* t = node->as_table();
      if (!t) return nullptr;
      node = t->get(s.key);
      if (!node) return nullptr;
      if (s.index >= 0) {
        auto* arr = node->as_array();
        if (!arr || static_cast<std::size_t>(s.index) >= arr->size()) return nullptr;
        node = arr->get(static_cast<std::size_t>(s.index));
      }
    }
    return node;
  }

  // Writes a default into the table so that the resolved scene is complete.
  template <class V>
  void put(const std::string& path, V&& value) {
    const auto segs = split_path(path);
    parent_table(root_, segs, [&](const std::string& why) { fail(fmt::format("{}: {}", path, why)); })
        .insert_or_assign(segs.back().key, std::forward<V>(value));
  }

  double number(const std::string& key, std::optional<double> def, Range range, const char* unit = "") {
    toml::node* n = find(key);
    double v;
    if (!n) {
      if (!def) fail(fmt::format("missing required key '{}' (a number in {}{}){}", key, range.str(), unit, misspelling_of(key)));
      v = *def;
      put(key, v);
    } else if (auto f = n->value<double>(); f && (n->is_floating_point() || n->is_integer())) {
      v = *f;
    } else {
      fail(fmt::format("{} = {} must be a number in {}{}{}", key, describe(*n), range.str(), unit,
                       line_of(*n)));
    }
    if (!range.contains(v))
      fail(fmt::format("{} = {:g} is outside {}{}{}", key, v, range.str(), unit, n ? line_of(*n) : std::string()));
    return v;
  }

  std::int64_t integer(const std::string& key, std::optional<std::int64_t> def, std::int64_t lo, std::int64_t hi) {
    toml::node* n = find(key);
    if (!n) {
      if (!def) fail(fmt::format("missing required key '{}' (an integer in [{}, {}]){}", key, lo, hi, misspelling_of(key)));
      put(key, *def);
      return *def;
    }
    if (!n->is_integer()) fail(fmt::format("{} = {} must be an integer in [{}, {}]{}", key, describe(*n), lo, hi, line_of(*n)));
    const std::int64_t v = n->as_integer()->get();
    if (v < lo || v > hi) fail(fmt::format("{} = {} is outside [{}, {}]{}", key, v, lo, hi, line_of(*n)));
    return v;
  }

  bool boolean(const std::string& key, bool def) {
    toml::node* n = find(key);
    if (!n) {
      put(key, def);
      return def;
    }
    if (!n->is_boolean()) fail(fmt::format("{} = {} must be true or false{}", key, describe(*n), line_of(*n)));
    return n->as_boolean()->get();
  }

  std::string choice(const std::string& key, std::optional<std::string> def, const std::vector<std::string>& allowed) {
    toml::node* n = find(key);
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + fmt::format("\"{}\"", a);
    if (!n) {
      if (!def) fail(fmt::format("missing required key '{}' (one of {}){}", key, list, misspelling_of(key)));
      put(key, *def);
      return *def;
    }
    if (!n->is_string()) fail(fmt::format("{} = {} must be one of {}{}", key, describe(*n), list, line_of(*n)));
    const std::string v = n->as_string()->get();
    if (std::find(allowed.begin(), allowed.end(), v) == allowed.end())
      fail(fmt::format("{} = \"{}\" is not one of {}{}", key, v, list, line_of(*n)));
    return v;
  }

  std::string text(const std::string& key, const std::string& def) {
    toml::node* n = find(key);
    if (!n) {
      put(key, def);
      return def;
    }
    if (!n->is_string()) fail(fmt::format("{} = {} must be a string{}", key, describe(*n), line_of(*n)));
    return n->as_string()->get();
  }

  template <class T, class Get>
  std::array<T, 3> triple(const std::string& key, std::optional<std::array<T, 3>> def, const char* what, Get get) {
    toml::node* n = find(key);
    if (!n) {
      if (!def) fail(fmt::format("missing required key '{}' ({}){}", key, what, misspelling_of(key)));
      toml::array arr;
      for (const T& v : *def) arr.push_back(v);
      put(key, std::move(arr));
      return *def;
    }
    auto* arr = n->as_array();
    if (!arr || arr->size() != 3) fail(fmt::format("{} = {} must be {}{}", key, describe(*n), what, line_of(*n)));
    std::array<T, 3> out{};
    for (std::size_t i = 0; i < 3; ++i) {
      auto v = get(*arr->get(i));
      if (!v) fail(fmt::format("{} = {} must be {}{}", key, describe(*n), what, line_of(*n)));
      out[i] = *v;
    }
    return out;
  }

  std::array<double, 3> vec3(const std::string& key, std::optional<std::array<double, 3>> def, Range range) {
    auto out = triple<double>(key, def, "an array of 3 numbers", [](const toml::node& e) -> std::optional<double> {
      if (e.is_floating_point() || e.is_integer()) return e.value<double>();
      return std::nullopt;
    });
    for (int i = 0; i < 3; ++i)
      if (!range.contains(out[i]))
        fail(fmt::format("{}[{}] = {:g} is outside {}{}", key, i, out[i], range.str(), line_of(*find(key))));
    return out;
  }

  std::array<bool, 3> bool3(const std::string& key, std::array<bool, 3> def) {
    return triple<bool>(key, def, "an array of 3 booleans", [](const toml::node& e) -> std::optional<bool> {
      if (e.is_boolean()) return e.as_boolean()->get();
      return std::nullopt;
    });
  }

  std::size_t array_length(const std::string& key) {
    toml::node* n = find(key);
    if (!n) return 0;
    auto* arr = n->as_array();
    if (!arr || !arr->is_array_of_tables()) fail(fmt::format("{} must be an array of tables ([[{}]])", key, key));
    return arr->size();
  }

  // For a missing key: a present sibling key with a close name (a typo), if any.
  std::string misspelling_of(const std::string& path) const {
    const auto dot = path.rfind('.');
    const std::string parent = dot == std::string::npos ? std::string() : path.substr(0, dot);
    const std::string name = dot == std::string::npos ? path : path.substr(dot + 1);
    const toml::node* node = parent.empty() ? &root_ : find_raw(parent);
    const toml::table* t = node ? node->as_table() : nullptr;
    if (!t && !node && !parent.empty() && parent.find_first_of(".[") == std::string::npos) {
      // the whole section is missing: a misspelt [section] instead?
      for (const auto& [k, v] : root_) {
        const std::string cand(k.str());
        if (edit_distance(cand, parent) <= std::max<std::size_t>(2, parent.size() / 4))
          return fmt::format("; the scene has '{}'{}: did you mean '{}'?", cand, line_of(v), parent);
      }
    }
    if (!t) return "";
    for (const auto& [k, v] : *t) {
      const std::string cand(k.str());
      if (cand != name && edit_distance(cand, name) <= std::max<std::size_t>(2, name.size() / 4))
        return fmt::format("; the scene has '{}{}'{}: did you mean '{}'?", parent.empty() ? "" : parent + ".", cand,
                           line_of(v), path);
    }
    return "";
  }

  // Every key present in the input must have been asked for by the schema.
  void reject_unknown_keys() {
    std::vector<std::string> present;
    collect(root_, "", present);
    for (const auto& p : present) {
      const std::string k = schema_key(p);
      if (known_.count(k)) continue;
      std::string best;
      std::size_t best_d = 1000;
      for (const auto& cand : known_) {
        const std::size_t d = edit_distance(k, cand);
        if (d < best_d) {
          best_d = d;
          best = cand;
        }
      }
      const auto* node = find_raw(p);
      fail(fmt::format("unknown key '{}'{}{}", p,
                       best_d <= std::max<std::size_t>(3, k.size() / 3) ? fmt::format(" (did you mean '{}'?)", best)
                                                                       : std::string(),
                       node ? line_of(*node) : std::string()));
    }
  }

  static std::string line_of(const toml::node& n) {
    const auto& src = n.source();
    if (src.path && src.path->rfind("--set", 0) == 0) return fmt::format(" (given by {})", *src.path);
    if (src.begin.line == 0) return "";
    return fmt::format(" (line {})", src.begin.line);
  }

 private:
  const toml::node* find_raw(const std::string& path) const {
    const toml::node* node = &root_;
    for (const Segment& s : split_path(path)) {
      auto* t = node->as_table();
      if (!t) return nullptr;
      node = t->get(s.key);
      if (!node) return nullptr;
      if (s.index >= 0) node = node->as_array()->get(static_cast<std::size_t>(s.index));
    }
    return node;
  }
  static void collect(const toml::table& t, const std::string& prefix, std::vector<std::string>& out) {
    for (const auto& [k, v] : t) {
      const std::string path = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
      if (auto* sub = v.as_table()) {
        collect(*sub, path, out);
      } else if (auto* arr = v.as_array(); arr && arr->is_array_of_tables() && !arr->empty()) {
        for (std::size_t i = 0; i < arr->size(); ++i) collect(*arr->get(i)->as_table(), fmt::format("{}[{}]", path, i), out);
      } else {
        out.push_back(path);
      }
    }
  }

  toml::table& root_;
  std::string source_;
  std::set<std::string> known_;
};

void refuse_non_ascii(const std::string& text, const std::string& source);  // below, with parse_or_throw

void apply_override(toml::table& root, const std::string& assignment, const std::string& source) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw SceneError(fmt::format("--set {}: expected key=value (e.g. --set time.dt=1e-5)", assignment));
  const std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  refuse_non_ascii(text, "--set " + assignment);
  // "v = 1\n[x]\ny = 2" parses, and all but v would be dropped silently
  if (text.find_first_of("\r\n") != std::string::npos)
    throw SceneError(fmt::format("--set {}: the value spans several lines; give one TOML value", key));
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + text, "--set " + assignment);  // the source names the override in errors
  } catch (const toml::parse_error&) {
    parsed = toml::table{{"v", text}};  // a bare word is a string
  }
  toml::node& value = *parsed.get("v");
  const auto segs = split_path(key);
  toml::table& t = parent_table(root, segs, [&](const std::string& why) {
    throw SceneError(fmt::format("{}: --set {}: {}", source, assignment, why));
  });
  if (segs.back().index >= 0)
    throw SceneError(fmt::format("{}: --set {}: '{}' indexes into a value; set a key inside it, e.g. {}[{}].count=...",
                                 source, assignment, key, segs.back().key, segs.back().index));
  // A table (a section, or [[insert]]/[[walls]]) replaced by a value of another
  // kind drops all its keys, and the error then blames a missing key the file
  // has (a review found `--set time=5` reported as "missing required key 'time.dt'").
  if (const toml::node* old = t.get(segs.back().key);
      old && (old->is_table() || old->is_array_of_tables()) && old->type() != value.type())
    throw SceneError(fmt::format("{}: --set {}: '{}' is a {}; set a key inside it, e.g. --set {}{}.KEY=...", source,
                                 assignment, key, old->is_table() ? "section" : "list of sections", key,
                                 old->is_table() ? "" : "[0]"));
  t.insert_or_assign(segs.back().key, std::move(value));
}

int axis_index(const std::string& a) { return a == "x" ? 0 : a == "y" ? 1 : 2; }

// [checkpoint]: intervals in simulated and wall-clock seconds (0 = off) and
// how many files to keep (the newest; at least one, so a resume always has one).
void read_checkpoint_section(SceneReader& r, CheckpointSpec& c) {
  c.interval = r.number("checkpoint.interval", 0.0, non_negative, " s (simulated; 0 = off)");
  c.wall_interval = r.number("checkpoint.wall_interval", 0.0, non_negative, " s (wall clock; 0 = off)");
  c.keep = static_cast<int>(r.integer("checkpoint.keep", 2, 1, 1000));
}

Scene read_scene(toml::table& root, const std::string& source) {
  SceneReader r(root, source);
  Scene s;
  s.source = source;
  s.name = r.text("scene.name", "unnamed");

  s.domain_lo = r.vec3("domain.lo", std::array<double, 3>{0, 0, 0}, any_finite);
  s.domain_length = r.vec3("domain.length", std::nullopt, positive);
  s.periodic = r.bool3("domain.periodic", std::array<bool, 3>{false, false, false});

  const std::size_t nw = r.array_length("walls");
  for (std::size_t w = 0; w < nw; ++w) {
    const std::string p = fmt::format("walls[{}].", w);
    Wall wall;
    wall.axis = axis_index(r.choice(p + "axis", std::nullopt, {"x", "y", "z"}));
    const double lo = s.domain_lo[wall.axis], hi = lo + s.domain_length[wall.axis];
    wall.position = r.number(p + "position", std::nullopt, Range{lo, hi, false, false}, " m (inside the domain)");
    const double nrm = r.number(p + "normal", std::nullopt, Range{-1, 1, false, false});
    if (nrm != 1.0 && nrm != -1.0) r.fail(fmt::format("{}normal = {:g} must be +1 or -1 (the side the particles are on)", p, nrm));
    wall.normal = nrm;
    if (s.periodic[wall.axis])
      r.fail(fmt::format("{}axis = \"{}\" is periodic (domain.periodic); a wall needs a bounded axis", p, "xyz"[wall.axis]));
    s.walls.push_back(wall);
  }

  Material& m = s.material;
  m.diameter = r.number("material.diameter", std::nullopt, positive, " m");
  m.density = r.number("material.density", std::nullopt, positive, " kg/m^3");
  m.youngs_modulus = r.number("material.youngs_modulus", std::nullopt, positive, " Pa");
  m.poisson_ratio = r.number("material.poisson_ratio", std::nullopt, Range{-1, 0.5, true, true});
  m.sliding_friction = r.number("material.sliding_friction", std::nullopt, non_negative);
  m.rolling_friction = r.number("material.rolling_friction", 0.0, non_negative);
  const bool has_damping = r.find("material.damping") != nullptr;
  const bool has_restitution = r.find("material.restitution") != nullptr;
  if (has_damping && has_restitution)
    r.fail("material.damping and material.restitution are both given; give one (restitution derives damping)");
  if (has_restitution) {
    s.restitution_given = true;
    // below 0.01 the law saturates (γ → ~1.04 as e → 0) and the inversion slows: refuse it
    s.restitution = r.number("material.restitution", std::nullopt, Range{0.01, 1, false, false});
    m.damping = damping_from_restitution(s.restitution);
  } else {
    // Beyond γ ≈ 1.1 the paper's law is overdamped (restitution 0): larger
    // values buy nothing and, ~30 at the paper's dt, make the explicit
    // damping unstable (a review's estimate) and the restitution check's RK4 too.
    m.damping = r.number("material.damping", std::nullopt, Range{0, 2, false, false},
                         " (1.1 and above: overdamped, restitution 0)");
  }

  s.gravity = r.boolean("physics.gravity", true);
  s.gravity_vector = r.vec3("physics.gravity_vector", std::array<double, 3>{0, 0, -9.81}, any_finite);
  s.rolling_friction = r.boolean("physics.rolling_friction", true);
  s.tangential_history = r.boolean("physics.tangential_history", true);
  const std::size_t ni = r.array_length("insert");
  for (std::size_t k = 0; k < ni; ++k) {
    const std::string p = fmt::format("insert[{}].", k);
    InsertRegion reg;
    const std::string shape = r.choice(p + "region", std::nullopt, {"layer", "block"});
    auto refuse_other_kind = [&](const char* other_key, const char* kind) {
      if (const toml::node* n = r.find(p + other_key))
        r.fail(fmt::format("{}{} is not a key of a \"{}\" region{}", p, other_key, kind, SceneReader::line_of(*n)));
    };
    if (shape == "layer") {
      refuse_other_kind("min", "layer");
      refuse_other_kind("max", "layer");
      reg.shape = InsertRegion::Shape::layer;
      reg.height = r.number(p + "height", std::nullopt, Range{0, s.domain_length[2], true, false}, " m (up to domain.length[2])");
      reg.lo = s.domain_lo;
      reg.hi = {s.domain_lo[0] + s.domain_length[0], s.domain_lo[1] + s.domain_length[1], s.domain_lo[2] + reg.height};
    } else {
      refuse_other_kind("height", "block");
      reg.shape = InsertRegion::Shape::block;
      reg.lo = r.vec3(p + "min", std::nullopt, any_finite);
      reg.hi = r.vec3(p + "max", std::nullopt, any_finite);
      for (int a = 0; a < 3; ++a) {
        const double dlo = s.domain_lo[a], dhi = dlo + s.domain_length[a];
        if (reg.lo[a] < dlo || reg.hi[a] > dhi || reg.lo[a] >= reg.hi[a])
          r.fail(fmt::format("{}min[{}] = {:g}, max[{}] = {:g}: the block must satisfy {:g} <= min < max <= {:g} (the domain)",
                             p, a, reg.lo[a], a, reg.hi[a], dlo, dhi));
      }
    }
    reg.count = r.integer(p + "count", std::nullopt, 1, 50'000'000);
    const std::string fill = r.choice(p + "fill", "random", {"random", "lattice", "packed"});
    reg.lattice = fill == "lattice";
    reg.packed = fill == "packed";
    reg.lattice_gap = r.number(p + "lattice_gap", 0.02, Range{0, 1, true, false}, " (fraction of d)");
    reg.seed = static_cast<std::uint64_t>(r.integer(p + "seed", 1, 0, std::numeric_limits<std::int64_t>::max()));
    reg.max_attempts_per_particle = r.integer(p + "max_attempts_per_particle", 2000, 1, 1'000'000);
    s.inserts.push_back(reg);
  }

  s.dt = r.number("time.dt", std::nullopt, positive, " s");
  s.end_time = r.number("time.end", std::nullopt, non_negative, " s");
  s.max_rayleigh_fraction = r.number("time.max_rayleigh_fraction", 0.2, Range{0, 1, true, false});
  s.allow_unsafe_dt = r.boolean("time.allow_unsafe_dt", false);

  s.skin = r.number("neighbor.skin", 0.5 * m.diameter, positive, " m");
  s.near_skin =
      r.number("neighbor.near_skin", 0.1 * s.skin, Range{0, s.skin, false, true}, " m (0: off; below neighbor.skin)");
  s.near_adaptive = r.choice("neighbor.near_policy", "adaptive", {"adaptive", "always"}) == "adaptive";
  s.rebuild_test = r.choice("neighbor.rebuild_test", "spread", {"spread", "displacement"}) == "spread"
                       ? RebuildTest::spread
                       : RebuildTest::displacement;
  s.sort_interval = static_cast<int>(r.integer("neighbor.sort_interval", 1, 0, 1'000'000));
  s.half_list = r.choice("neighbor.list", "half", {"half", "full"}) == "half";

  s.frame_interval = r.number("output.frame_interval", 0.05, positive, " s");
  s.series_interval = r.number("output.series_interval", 0.005, positive, " s");
  s.write_frames = r.boolean("output.frames", true);

  s.max_overlap_over_radius = r.number("stability.max_overlap", 0.5, Range{0, 1, true, false}, " (fraction of the radius)");
  s.max_speed = r.number("stability.max_speed", 50.0, positive, " m/s");
  s.check_interval = static_cast<int>(r.integer("stability.check_interval", 50, 1, 1'000'000));

  s.check_impact_speed = r.number("check.impact_speed", 1.0, positive, " m/s");
  s.simd = r.boolean("kernels.simd", true);
  s.float_laws = r.choice("kernels.pair_precision", "double", {"double", "float"}) == "float";
  if (s.float_laws && !s.simd)
    r.fail(
        "kernels.pair_precision = \"float\" needs kernels.simd = true (the float laws are a SIMD kernel; the "
        "scalar references are double)");
  if (s.float_laws && !kFloatPairLaws)
    r.fail(
        fmt::format("kernels.pair_precision = \"float\" needs an AVX-512 build (VL and DQ); this build's kernels "
                    "are {}: use \"double\"",
                    NativeArch::name()));
  s.memory_limit = r.number("memory.limit", 0.0, non_negative, " bytes (0: the physical memory)");

  GasSpec& g = s.gas;
  g.enabled = r.boolean("gas.enabled", false);
  if (g.enabled || r.find("gas") != nullptr) {
    const auto cells = r.vec3("gas.cells", std::array<double, 3>{180, 1, 7}, Range{1, 4096, false, false});
    for (int a = 0; a < 3; ++a) {
      if (cells[a] != std::floor(cells[a]))
        r.fail(fmt::format("gas.cells[{}] = {:g} must be a whole number of cells in [1, 4096]", a, cells[a]));
      g.cells[a] = static_cast<int>(cells[a]);
    }
    g.density = r.number("gas.density", 1.205, positive, " kg/m^3");
    g.viscosity = r.number("gas.viscosity", 1.0e-5, positive, " Pa s");
    g.superficial_velocity = r.number("gas.superficial_velocity", 2.09, non_negative, " m/s");
    g.start_time = r.number("gas.start_time", 0.4, non_negative, " s");
    g.coupling_interval = static_cast<int>(r.integer("gas.coupling_interval", 1, 1, 100000));
    g.formulation = r.choice("gas.formulation", "I", {"I", "II", "III"});
    g.porosity = r.choice("gas.porosity", "spherical_cell", {"spherical_cell", "centroid"});
    g.interpolation = r.choice("gas.interpolation", "least_squares", {"least_squares", "nearest_cell"});
    g.measuring_diameter = r.number("gas.measuring_diameter", 3.0 * m.diameter, positive, " m");
    g.z_boundaries = r.choice("gas.z_boundaries", "wall", {"wall", "symmetry"});
    g.min_porosity = r.number("gas.min_porosity", 0.2, Range{0, 1, true, true});
    g.max_iterations = static_cast<int>(r.integer("gas.max_iterations", 200, 1, 100000));
    g.tolerance = r.number("gas.tolerance", 1e-6, Range{0, 1, true, true});
    g.solve = r.boolean("gas.solve", true);
    g.alpha_u = r.number("gas.alpha_u", 1.0, Range{0, 1, true, false});
    g.alpha_p = r.number("gas.alpha_p", 1.0, Range{0, 1, true, false});
    g.pressure_tolerance = r.number("gas.pressure_tolerance", 5e-2, Range{0, 1, true, true});
    g.momentum_tolerance = r.number("gas.momentum_tolerance", 1e-2, Range{0, 1, true, true});
    g.extrapolate_start = r.boolean("gas.extrapolate_start", true);
    g.factorization = r.choice("gas.factorization", "step", {"step", "iteration"});
    // 32 by default with "step" (measured: the slug step ~3 % faster on 1 and 2 threads, the pressure drop
    // within 4e-9 after 12 000 steps; PERFORMANCE.md, "SIP factors kept across steps"); "iteration" keeps none
    g.refactor_interval =
        static_cast<int>(r.integer("gas.refactor_interval", g.factorization == "step" ? 32 : 1, 1, 100000));
    if (g.refactor_interval > 1 && g.factorization != "step")
      r.fail(
          fmt::format("gas.refactor_interval = {} keeps a step's SIP factors for later steps, which needs "
                      "gas.factorization = \"step\" (it is \"{}\")",
                      g.refactor_interval, g.factorization));
    g.concurrent = r.boolean("gas.concurrent", true);
    if (g.enabled) {
      if (!s.periodic[0] || s.periodic[2])
        r.fail("gas.enabled = true needs domain.periodic = [true, *, false]: the gas solver is periodic along x "
               "and bounded in z (SPEC §3)");
      for (int a = 0; a < 3; ++a)
        if (s.domain_lo[a] != 0.0)
          r.fail(fmt::format("domain.lo[{}] = {:g}: with gas the domain must start at 0", a, s.domain_lo[a]));
      for (int a = 0; a < 3; ++a) {
        const double h = s.domain_length[a] / g.cells[a];
        if (h < m.diameter && !(a == 1 && g.cells[1] == 1))
          r.fail(fmt::format("gas.cells[{}] = {}: cell size {:g} m is below the particle diameter {:g} m; the "
                             "unresolved model needs cells of at least one diameter (allowed up to {} cells)",
                             a, g.cells[a], h, m.diameter, static_cast<int>(s.domain_length[a] / m.diameter)));
      }
      if (g.cells[0] < 3) r.fail(fmt::format("gas.cells[0] = {} must be >= 3 for the periodic x axis", g.cells[0]));
      // Bounded by the shortest domain side: a larger sphere would reach cells
      // through more periodic images than the stencil sums (the nearest and
      // the one beyond: kernels/measuring_stencil.hpp), and a huge one
      // overflows its cell-index range.
      const double shortest = *std::min_element(s.domain_length.begin(), s.domain_length.end());
      if (!(g.measuring_diameter <= shortest))
        r.fail(fmt::format("gas.measuring_diameter = {:g} m is outside (0, {:g}] m (up to the shortest domain side)",
                           g.measuring_diameter, shortest));
      // A measuring sphere smaller than a particle sees ε ≈ 1 or 0, not the bed (the paper's is 3 d).
      if (g.porosity == "spherical_cell" && !(g.measuring_diameter >= m.diameter))
        r.fail(
            fmt::format("gas.measuring_diameter = {:g} m is below the particle diameter {:g} m: the measuring "
                        "sphere would see one particle or none; allowed [{:g}, {:g}] m (the paper's is 3 d)",
                        g.measuring_diameter, m.diameter, m.diameter, shortest));
      // The spherical-cell porosity keeps each particle's cell range per axis
      // in fixed scratch (engine/coupling/porosity.hpp): refuse what exceeds it.
      if (g.porosity == "spherical_cell")
        for (int a = 0; a < 3; ++a) {
          const double h = s.domain_length[a] / g.cells[a];
          if (reach_span(0.5 * (g.measuring_diameter + m.diameter), h, g.cells[a]) > kMaxReachSpan)
            r.fail(fmt::format("gas.measuring_diameter = {:g} m: with the particles' diameter it spans more than {} "
                               "gas cells of {:g} m along {} (allowed below {:g} m, or coarser gas.cells)",
                               g.measuring_diameter, kMaxReachSpan, h, "xyz"[a], kMaxReachSpan * h - m.diameter));
        }
    }
  }

  read_checkpoint_section(r, s.checkpoint);
  r.reject_unknown_keys();

  // ---- cross-key checks ------------------------------------------------------
  // Far from the origin a double cannot resolve a contact overlap (~1e-5 d):
  // at 1e6 m its spacing is 1.2e-10 m, beyond that it quickly grows past it.
  for (int a = 0; a < 3; ++a)
    if (!(std::abs(s.domain_lo[a]) + s.domain_length[a] <= 1e6))
      r.fail(fmt::format("domain.lo[{0}] = {1:g} m, domain.length[{0}] = {2:g} m: the domain must lie within "
                         "[-1e6, 1e6] m of the origin", a, s.domain_lo[a], s.domain_length[a]));
  // Cell indices are ints (neighbour grid, insertion, gas lattice): a side of
  // more than 2^30 diameters would overflow them before any cap applies.
  for (int a = 0; a < 3; ++a)
    if (!(s.domain_length[a] / m.diameter <= 1073741824.0))
      r.fail(fmt::format("material.diameter = {:g} m: domain.length[{}] = {:g} m is {:.3g} diameters; allowed up to "
                         "2^30 = 1073741824", m.diameter, a, s.domain_length[a], s.domain_length[a] / m.diameter));
  // Step counts are 64-bit integers (run.cpp rounds interval / dt); 1e15 steps
  // is far beyond any run and well inside their range.
  constexpr double max_steps = 1e15;
  for (const auto& [key, t] : {std::pair{"time.end", s.end_time}, std::pair{"output.frame_interval", s.frame_interval},
                               std::pair{"output.series_interval", s.series_interval},
                               std::pair{"checkpoint.interval", s.checkpoint.interval}})
    if (t / s.dt > max_steps)
      r.fail(fmt::format("{} = {:g} s is {:.3g} steps of time.dt = {:g} s; allowed up to {:g} steps", key, t,
                         t / s.dt, s.dt, max_steps));
  const double t_ray = rayleigh_time_step(m);
  if (s.dt > s.max_rayleigh_fraction * t_ray && !s.allow_unsafe_dt)
    r.fail(fmt::format("time.dt = {:g} s is {:.1f} % of the Rayleigh time step {:.4g} s; allowed up to "
                       "time.max_rayleigh_fraction = {:g} (set time.allow_unsafe_dt = true to run anyway)",
                       s.dt, 100.0 * s.dt / t_ray, t_ray, s.max_rayleigh_fraction));
  // Outputs come at most once per step (run.cpp rounds interval / dt, at least 1):
  // a shorter interval silently meant every step (a review found 1e-12 s accepted).
  for (const auto& [key, t] :
       {std::pair{"output.frame_interval", s.frame_interval}, std::pair{"output.series_interval", s.series_interval},
        std::pair{"checkpoint.interval", s.checkpoint.interval}})
    if (t > 0 && t < s.dt)
      r.fail(
          fmt::format("{} = {:g} s is shorter than time.dt = {:g} s (outputs come at most once per step); "
                      "allowed [{:g}, inf) s{}",
                      key, t, s.dt, s.dt, std::string_view(key) == "checkpoint.interval" ? ", or 0 (off)" : ""));
  const double cutoff = m.diameter + s.skin;
  for (int a = 0; a < 3; ++a)
    if (s.periodic[a] && cutoff >= 0.5 * s.domain_length[a])
      r.fail(fmt::format("neighbor.skin = {:g} m: the cutoff d + skin = {:g} m must stay below half the periodic length "
                         "domain.length[{}]/2 = {:g} m (minimum image), i.e. skin < {:g} m",
                         s.skin, cutoff, a, 0.5 * s.domain_length[a], 0.5 * s.domain_length[a] - m.diameter));
  const double vp = particle_mass(m) / m.density;
  for (std::size_t k = 0; k < s.inserts.size(); ++k) {
    const auto& reg = s.inserts[k];
    // Centres stay a radius inside every face that does not span a periodic
    // axis (engine/insertion.cpp), so what counts is the volume the centres can
    // reach. Random sequential addition jams at φ ≈ 0.384 (Zhang & Torquato
    // 2013) and runs out of attempts before; refuse what it cannot meet, before
    // spending the attempts, measured against that centre volume so that
    // `check` and `run` agree.
    // per axis: whether the region spans a periodic axis whole (its centres
    // wrap), and the extent its centres can reach
    bool wraps[3];
    double centre_extent[3];
    double centre_volume = 1;
    for (int a = 0; a < 3; ++a) {
      wraps[a] = s.periodic[a] && reg.lo[a] <= s.domain_lo[a] && reg.hi[a] >= s.domain_lo[a] + s.domain_length[a];
      const double extent = centre_extent[a] = reg.hi[a] - reg.lo[a] - (wraps[a] ? 0.0 : m.diameter);
      if (extent < 0)
        r.fail(fmt::format("insert[{}] is {:g} m thick along {}, thinner than one particle diameter {:g} m", k,
                           reg.hi[a] - reg.lo[a], "xyz"[a], m.diameter));
      centre_volume *= extent;
    }
    // The particles of earlier regions stay put as obstacles (engine/insertion.cpp):
    // their share of this region (spread evenly over their own) counts against
    // the same limits (a review found two identical layers accepted, whose
    // second one would then spend its whole attempt budget).
    const double region_volume = (reg.hi[0] - reg.lo[0]) * (reg.hi[1] - reg.lo[1]) * (reg.hi[2] - reg.lo[2]);
    double earlier_solid = 0;
    std::string overlapping;
    for (std::size_t q = 0; q < k; ++q) {
      const auto& o = s.inserts[q];
      double shared = 1, own = 1;
      for (int a = 0; a < 3; ++a) {
        shared *= std::max(0.0, std::min(o.hi[a], reg.hi[a]) - std::max(o.lo[a], reg.lo[a]));
        own *= o.hi[a] - o.lo[a];
      }
      if (shared > 0) {
        earlier_solid += static_cast<double>(o.count) * vp * shared / own;
        overlapping += fmt::format("{}insert[{}]", overlapping.empty() ? "" : ", ", q);
      }
    }
    if (reg.lattice && earlier_solid > 0)
      r.fail(
          fmt::format("insert[{}] (fill = \"lattice\") overlaps {}: their particles would block the lattice's "
                      "sites; give the regions disjoint volumes",
                      k, overlapping));
    auto earlier_note = [&](double volume) {
      return earlier_solid > 0
                 ? fmt::format(", {:.3f} of it from the particles of {} inside it", earlier_solid / volume, overlapping)
                 : std::string();
    };
    auto allowed = [&](double limit, double volume) {
      return static_cast<std::int64_t>(std::max(0.0, limit * volume - earlier_solid) / vp);
    };
    const double phi = (static_cast<double>(reg.count) * vp + earlier_solid) / centre_volume;
    if (reg.packed) {
      // Pushing random centres apart reaches random close packing (0.64) only
      // asymptotically; above 0.62 of the region it stalls.
      const double phi_region = (static_cast<double>(reg.count) * vp + earlier_solid) / region_volume;
      if (phi_region > 0.62)
        r.fail(
            fmt::format("insert[{}].count = {} fills {:.3f} of the region{}; fill = \"packed\" reaches at most "
                        "0.62 (allowed count <= {})",
                        k, reg.count, phi_region, earlier_note(region_volume), allowed(0.62, region_volume)));
      // A region under two diameters thick along a bounded axis holds about one
      // buckled layer: centres that differ by at most f = t − d across it sit at
      // least √(d² − f²) apart along it, at most 2 / (√3 (d² − f²)) per unit area
      // (hexagonal at that spacing), whatever the volume fraction says (a review
      // found 2011 accepted in a 1.2 d block this bound caps at 1759).
      for (int a = 0; a < 3; ++a) {
        const double f = centre_extent[a];
        if (wraps[a] || f >= m.diameter) continue;
        const double area = region_volume / (reg.hi[a] - reg.lo[a]);
        const double layer = 2.0 * area / (std::sqrt(3.0) * (m.diameter * m.diameter - f * f));
        if (static_cast<double>(reg.count) > layer)
          r.fail(
              fmt::format("insert[{}].count = {}: the region is {:g} m thick along {}, under two diameters, and "
                          "holds one layer of at most {:.0f} particles (allowed count <= {:.0f})",
                          k, reg.count, reg.hi[a] - reg.lo[a], "xyz"[a], layer, std::floor(layer)));
      }
      continue;
    }
    if (reg.lattice) {
      // At most as many sites as engine/insertion.cpp lays out (it skips some
      // shifted sites at a bounded x end): spacing d (1 + gap) in x and y,
      // √3/2 of it in z, a whole number of sites along a periodic axis spanned.
      const double s0 = m.diameter * (1 + reg.lattice_gap);
      double n[3];
      for (int a = 0; a < 3; ++a) {
        const double want = a == 2 ? s0 * std::sqrt(3.0) / 2 : s0;
        n[a] = wraps[a] ? std::max(1.0, std::floor(centre_extent[a] / want)) : std::floor(centre_extent[a] / want) + 1;
      }
      // the shifted (odd) rows lose the sites past a bounded x end (a review
      // found the bound 180 where insertion lays out 172)
      const double odd_row =
          wraps[0] ? n[0] : std::min(n[0], std::max(0.0, std::floor(centre_extent[0] / s0 - 0.5) + 1));
      const double sites = n[1] * (std::ceil(0.5 * n[2]) * n[0] + std::floor(0.5 * n[2]) * odd_row);
      if (static_cast<double>(reg.count) > sites)
        r.fail(fmt::format("insert[{}].count = {}: the lattice (spacing d (1 + insert[{}].lattice_gap = {:g})) has at "
                           "most {:.0f} sites in this region (allowed count <= {:.0f})",
                           k, reg.count, k, reg.lattice_gap, sites, sites));
    }
    if (!reg.lattice && phi > 0.38)
      r.fail(
          fmt::format("insert[{}].count = {} is {:.3f} particle volumes per volume reachable by the centres{}; "
                      "random insertion reaches at most 0.38 (allowed count <= {})",
                      k, reg.count, phi, earlier_note(centre_volume), allowed(0.38, centre_volume)));
  }
  // Particle indices are 32-bit (the neighbour list, insertion, the gas CSR).
  if (s.particle_count() > std::numeric_limits<std::int32_t>::max())
    r.fail(fmt::format("the insert regions hold {} particles in all; allowed up to {} (particle indices are 32-bit)",
                       s.particle_count(), std::numeric_limits<std::int32_t>::max()));
  // Every wall faces into the domain, with the insert regions on its particles' side
  // (a review found a wall facing out, or through a layer, accepted: the run then
  // stopped on a heavy overlap blamed on the time step).
  for (std::size_t w = 0; w < s.walls.size(); ++w) {
    const Wall& wall = s.walls[w];
    const int a = wall.axis;
    const double lo = s.domain_lo[a], hi = lo + s.domain_length[a];
    const double room = wall.normal > 0 ? hi - wall.position : wall.position - lo;
    if (room < m.diameter)
      r.fail(
          fmt::format("walls[{}]: position = {:g} m, normal = {:+g} leaves {:g} m of the domain [{:g}, {:g}] m on "
                      "the particles' side, less than one diameter {:g} m (the normal points to the particles' side)",
                      w, wall.position, wall.normal, room, lo, hi, m.diameter));
    for (std::size_t k = 0; k < s.inserts.size(); ++k) {
      const auto& reg = s.inserts[k];
      const bool beyond = wall.normal > 0 ? reg.lo[a] < wall.position : reg.hi[a] > wall.position;
      if (beyond)
        r.fail(
            fmt::format("insert[{}] spans {} = [{:g}, {:g}] m, across walls[{}] at {:g} m, whose particles are at "
                        "{} {} {:g} m (normal = {:+g})",
                        k, "xyz"[a], reg.lo[a], reg.hi[a], w, wall.position, "xyz"[a],
                        wall.normal > 0 ? ">=" : "<=", wall.position, wall.normal));
    }
  }
  // Refused before anything is allocated (issue 6): the estimate against
  // memory.limit, by default the machine's physical memory.
  const MemoryEstimate mem = estimate_memory(s);
  const double limit = s.memory_limit > 0 ? s.memory_limit : physical_memory_bytes();
  if (limit > 0 && !(mem.total() <= limit))
    r.fail(fmt::format(
        "the scene needs an estimated {:.3g} bytes ({:.3g} GB): {} particles x {:.0f} bytes = {:.3g} B, "
        "insertion grid {:.3g} B, neighbour cells {:.3g} B, gas {:.3g} B, coupling cells {:.3g} B; allowed up to "
        "memory.limit = {:.3g} bytes{} (lower insert[].count, coarsen gas.cells or shrink the domain)",
        mem.total(), mem.total() / 1e9, s.particle_count(), mem.per_particle, mem.particle_bytes,
        mem.insertion_grid_bytes, mem.neighbor_grid_bytes, mem.gas_bytes, mem.coupling_grid_bytes, limit,
        s.memory_limit > 0 ? "" : " (the physical memory)"));
  s.resolved = root;
  return s;
}

// toml++ 3.3 (Debian 12) reaches __builtin_unreachable (undefined behaviour)
// when it asks whether certain non-ASCII code points (U+00A1-U+0499,
// U+2C6E-U+3067, U+FB46-U+FEFE: Latin-1, Greek, Cyrillic, ...) are whitespace:
// in a key, right after a value, after a backslash in a multi-line string
// (impl/unicode_autogenerated.h, is_non_ascii_horizontal_whitespace; found by
// fuzz/fuzz_scene). Every key and value slugflow reads is ASCII, so non-ASCII
// text is refused before the parser sees it, except in comments, which toml++
// reads without that question. The lexer knows only comments and the four
// string kinds: enough to tell a '#' in a string from a comment.
void refuse_non_ascii(const std::string& text, const std::string& source) {
  enum class St { code, comment, basic, literal, ml_basic, ml_literal } st = St::code;
  bool escaped = false;
  std::size_t line = 1, col = 0;
  const std::size_t start = text.rfind("\xEF\xBB\xBF", 0) == 0 ? 3 : 0;  // a UTF-8 byte-order mark
  // Three quotes open a multi-line string; a run of 3 to 5 closes it (up to 2
  // belong to the string). Moves i to the last quote taken.
  auto triple = [&](std::size_t& i, char q, std::size_t most) {
    if (text.compare(i, 3, std::string(3, q)) != 0) return false;
    std::size_t k = 3;
    while (k < most && i + k < text.size() && text[i + k] == q) ++k;
    i += k - 1;
    col += k - 1;
    return true;
  };
  for (std::size_t i = start; i < text.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    ++col;
    if (c >= 0x80 && st != St::comment)
      throw SceneError(fmt::format("{}: TOML error at line {}, column {}: non-ASCII byte 0x{:02X} outside a comment "
                                   "(scene keys and values are ASCII)",
                                   source, line, col, c));
    if (c == '\n') {
      ++line;
      col = 0;
      if (st == St::comment || st == St::basic || st == St::literal) st = St::code;  // toml++ reports an open string
      escaped = false;
      continue;
    }
    switch (st) {
      case St::code:
        if (c == '#') st = St::comment;
        else if (c == '"') st = triple(i, '"', 3) ? St::ml_basic : St::basic;
        else if (c == '\'') st = triple(i, '\'', 3) ? St::ml_literal : St::literal;
        break;
      case St::comment:
        break;
      case St::basic:
      case St::ml_basic:
        if (escaped) escaped = false;
        else if (c == '\\') escaped = true;
        else if (st == St::basic && c == '"') st = St::code;
        else if (st == St::ml_basic && triple(i, '"', 5)) st = St::code;
        break;
      case St::literal:
        if (c == '\'') st = St::code;
        break;
      case St::ml_literal:
        if (triple(i, '\'', 5)) st = St::code;
        break;
    }
  }
}

toml::table parse_or_throw(const std::string& text, const std::string& source) {
  refuse_non_ascii(text, source);
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    throw SceneError(fmt::format("{}: TOML error at line {}, column {}: {}", source, e.source().begin.line,
                                 e.source().begin.column, e.description()));
  }
}

}  // namespace

std::int64_t Scene::particle_count() const {
  std::int64_t n = 0;
  for (const auto& r : inserts) n += r.count;
  return n;
}

double physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  return pages > 0 && page > 0 ? static_cast<double>(pages) * static_cast<double>(page) : 0.0;
}

// Doubles throughout: a hostile scene's cell counts overflow any integer type.
MemoryEstimate estimate_memory(const Scene& s) {
  MemoryEstimate e;
  const double d = s.material.diameter, rc = d + s.skin;
  double store = 0;
#define SLUGFLOW_FIELD_BYTES(type, name, doc) store += sizeof(type);
  SLUGFLOW_PARTICLE_FIELDS(SLUGFLOW_FIELD_BYTES)
#undef SLUGFLOW_FIELD_BYTES
  store += 3.0 * sizeof(double) * static_cast<double>(s.walls.size());  // wall history
  store += sizeof(std::int32_t);                                          // index_of_id
  store += sizeof(double) + sizeof(std::int32_t) + sizeof(std::int64_t);  // permute scratch, one per type
  if (s.float_laws) store += 8 * sizeof(float);                           // float copies of v, ω, 1/m, 1/I
  // centres within rc of a centre at φ = 0.64: φ (rc / r)^3 (full list: both
  // directions; the half list holds each pair once)
  e.neighbor_entries = 0.64 * std::pow(rc / (0.5 * d), 3) * (s.half_list ? 0.5 : 1.0);
  // entry: partner index, owner index + 3 history doubles; builder's copy:
  // partner id + 3 doubles; half list: the entry's crossing slot and, as a
  // bound (every entry crossing a chunk), a crossing entry's entry, partner
  // and 64-byte reaction line
  const double entry = 2 * sizeof(std::int32_t) + 3 * sizeof(double) + sizeof(std::int64_t) + 3 * sizeof(double) +
                       (s.half_list ? sizeof(PairReaction) + 3 * sizeof(std::int32_t) : 0.0);
  // offsets, rank, order, old index, cell lists (+ the crossing offsets)
  const double per_particle_scratch = (s.half_list ? 8 : 7) * sizeof(std::int32_t);
  double coupling = 0;
  if (s.gas.enabled) {
    // fluid force, 8 weights (cell, weight, lens; a bound: the paper's grid has
    // 2.1 per particle) and an offset, twice (the porosity field and the one the
    // gas task computes ahead for the next step), and compute_porosity's fixed
    // slots: one cell index, one volume and one weight per cell the reach can span
    double slots = 1;
    for (int a = 0; a < 3; ++a)
      slots *= reach_span(0.5 * (s.gas.measuring_diameter + d), s.domain_length[a] / s.gas.cells[a], s.gas.cells[a]);
    coupling = 3 * sizeof(double) + 2 * (8 * (sizeof(std::int32_t) + 2 * sizeof(double)) + sizeof(std::int32_t)) +
               slots * (sizeof(std::int32_t) + 2 * sizeof(double));
  }
  // near list (neighbor.near_skin): the entries within d + near_skin, each
  // with its partner, owner, Verlet entry, crossing slot and 3 history
  // doubles; per particle an offset and the 3 reference positions, and (with
  // walls) a (begin, end) slot of the wall runs per group of 8; the build's
  // flag per Verlet entry
  double near = 0;
  if (s.near_skin > 0)
    near = 0.64 * std::pow((d + s.near_skin) / (0.5 * d), 3) * (s.half_list ? 0.5 : 1.0) *
               (4 * sizeof(std::int32_t) + 3 * sizeof(double)) +
           sizeof(std::int32_t) + 3 * sizeof(double) + (s.walls.empty() ? 0.0 : 2.0 * sizeof(std::int32_t) / 8) +
           e.neighbor_entries * sizeof(std::uint8_t);
  e.per_particle = store + e.neighbor_entries * entry + per_particle_scratch + near + coupling;
  e.particle_bytes = static_cast<double>(s.particle_count()) * e.per_particle;
  double hash_cells = 1, list_cells = 1;
  for (int a = 0; a < 3; ++a) {
    hash_cells *= std::clamp(std::floor(s.domain_length[a] / d), 1.0, 1024.0);  // as engine/insertion.cpp
    list_cells *= std::clamp(std::floor(s.domain_length[a] / rc), 1.0, 1024.0);
  }
  e.insertion_grid_bytes = hash_cells * sizeof(std::vector<std::int32_t>);
  for (const auto& reg : s.inserts)  // lattice fill: every site of the region, 3 doubles each
    if (reg.lattice) {
      const double a = d * (1 + reg.lattice_gap);
      double sites = 1;
      for (int k = 0; k < 3; ++k) sites *= (reg.hi[k] - reg.lo[k]) / (k == 2 ? a * std::sqrt(3.0) / 2 : a) + 1;
      e.insertion_grid_bytes += sites * 3 * sizeof(double);
    }
  // Morton rank, code, inverse, stencil offset and up to 27 stencil entries, cell start and fill
  e.neighbor_grid_bytes = list_cells * (4 + 8 + 4 + 4 + 27 * 4 + 4 + 4);
  // velocity, pressure, porosity, old values, face fluxes, 7-point coefficients, and
  // SIP factors (7 arrays and 2 work vectors each) for the pressure correction and
  // each of the 3 momentum components (gas.factorization = "step" keeps them apart),
  // the momentum assembly's two per-cell sums and its zero source, and on a grid of
  // one y cell the SIP lane sweeps' copies of the factors
  // The coupling's per-cell fields: ε, porosity, solid and measuring volumes
  // (twice: also those computed ahead), the solid volumes' four partial sums,
  // the spread force (3), the five gradients (15), and the least-squares
  // gradient stencil (its offset and up to 6 neighbours with a 3-vector
  // coefficient each), and the AVX-512 drag phase's 16-double rows.
  if (s.gas.enabled) {
    const double cells = static_cast<double>(s.gas.cells[0]) * s.gas.cells[1] * s.gas.cells[2];
    e.gas_bytes = cells * 85 * sizeof(double);
    if (s.gas.cells[1] == 1) {  // the SIP lane sweeps' layout (engine/gas/sip.cpp): 5 factors and δ per
      // slot of (nx + 7) steps × the z lines rounded up to groups of 8, for the pressure and the two
      // momentum components a grid of one y cell solves (u, w)
      const double slots = (s.gas.cells[0] + 7.0) * std::ceil(s.gas.cells[2] / 8.0) * 8.0;
      e.gas_bytes += 3 * 6 * slots * sizeof(double);
    }
    e.coupling_grid_bytes =
        cells * (46 * sizeof(double) + sizeof(std::int32_t) + 6 * (sizeof(std::int32_t) + 3 * sizeof(double)));
  }
  return e;
}

std::vector<std::string> builtin_scene_names() {
  std::vector<std::string> out;
  for (const auto& b : builtin_scenes) out.emplace_back(b.name);
  return out;
}

Scene load_scene_from_string(const std::string& text, const std::string& source,
                             const std::vector<std::string>& overrides) {
  toml::table root = parse_or_throw(text, source);
  for (const auto& o : overrides) apply_override(root, o, source);
  return read_scene(root, source);
}

namespace {
// The first key, in a's order, at which two parsed scenes differ ("" if none):
// tables key by key, arrays entry by entry, values by type and value, floats
// bit for bit (so 0.0 and -0.0 differ, as the runs they set up may).
struct SceneLabels {
  const std::string &a, &b;
};
std::string first_difference(const toml::node& a, const toml::node& b, const std::string& path, const SceneLabels& in) {
  const auto at = [&path](std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
  };
  if (a.is_table() && b.is_table()) {
    const toml::table &ta = *a.as_table(), &tb = *b.as_table();
    for (auto&& [key, value] : ta) {
      const toml::node* other = tb.get(key.str());
      if (other == nullptr) return at(key.str()) + " only in " + in.a;
      if (std::string d = first_difference(value, *other, at(key.str()), in); !d.empty()) return d;
    }
    for (auto&& [key, value] : tb)
      if (!ta.contains(key.str())) return at(key.str()) + " only in " + in.b;
    return "";
  }
  if (a.is_array() && b.is_array()) {
    const toml::array &xa = *a.as_array(), &xb = *b.as_array();
    for (std::size_t i = 0; i < std::min(xa.size(), xb.size()); ++i)
      if (std::string d = first_difference(xa[i], xb[i], fmt::format("{}[{}]", path, i), in); !d.empty()) return d;
    if (xa.size() != xb.size())
      return fmt::format("{} has {} entries in {}, {} in {}", path, xa.size(), in.a, xb.size(), in.b);
    return "";
  }
  bool same = a.type() == b.type();
  if (same && a.is_floating_point())
    same = std::bit_cast<std::uint64_t>(*a.value<double>()) == std::bit_cast<std::uint64_t>(*b.value<double>());
  else if (same)  // (two tables or two arrays were compared above)
    same = describe(a) == describe(b);
  // (floats in their shortest exact form: 1e-06, not toml++'s 17 digits)
  auto shown = [](const toml::node& n) {
    return n.is_floating_point() ? fmt::format("{}", *n.value<double>()) : describe(n);
  };
  return same ? "" : fmt::format("{} = {} in {}, {} in {}", path, shown(a), in.a, shown(b), in.b);
}
}  // namespace

std::string scene_difference_but_end_time(const std::string& a, const std::string& b, const std::string& a_name,
                                          const std::string& b_name) {
  toml::table ta, tb;
  try {  // (parse_or_throw refuses non-ASCII text, which toml++ 3.3 does not handle safely)
    ta = parse_or_throw(a, a_name);
    tb = parse_or_throw(b, b_name);
  } catch (const SceneError& e) {
    return std::string("(") + e.what() + ")";
  }
  for (toml::table* t : {&ta, &tb})
    if (toml::table* time = (*t)["time"].as_table()) time->erase("end");
  return first_difference(ta, tb, "", SceneLabels{a_name, b_name});
}

Scene load_scene(const std::string& path, const std::vector<std::string>& overrides) {
  if (path.empty() || path.rfind("builtin:", 0) == 0) {
    const std::string name = path.empty() ? std::string(builtin_scenes[0].name) : path.substr(8);
    for (const auto& b : builtin_scenes)
      if (b.name == name) return load_scene_from_string(std::string(b.text), fmt::format("<built-in {}>", name), overrides);
    std::string list;
    for (const auto& b : builtin_scenes) list += (list.empty() ? "" : ", ") + std::string(b.name);
    throw SceneError(fmt::format("no built-in scene '{}' (built in: {})", name, list));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError(fmt::format("{}: cannot open scene file", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return load_scene_from_string(ss.str(), path, overrides);
}

}  // namespace slugflow
