#include "engine/gas/grid.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace slugflow::gas {

namespace {
[[noreturn]] void fail(const std::string& key, const std::string& value, const std::string& range) {
  throw std::invalid_argument(key + " = " + value + " is outside " + range);
}
std::string str(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}
const char* face_name(int d, int s) {
  static const char* names[3][2] = {{"xmin", "xmax"}, {"ymin", "ymax"}, {"zmin", "zmax"}};
  return names[d][s];
}
}  // namespace

std::string to_string(BcType t) {
  switch (t) {
    case BcType::Wall: return "wall";
    case BcType::Symmetry: return "symmetry";
    case BcType::Periodic: return "periodic";
    case BcType::Inlet: return "inlet";
    case BcType::Outlet: return "outlet";
  }
  return "?";
}

void Grid::validate() const {
  if (nx < 1) fail("gas.grid.nx", std::to_string(nx), "[1, inf)");
  if (ny < 1) fail("gas.grid.ny", std::to_string(ny), "[1, inf)");
  if (nz < 1) fail("gas.grid.nz", std::to_string(nz), "[1, inf)");
  if (!(lx > 0) || !std::isfinite(lx)) fail("gas.grid.lx", str(lx), "(0, inf) m");
  if (!(ly > 0) || !std::isfinite(ly)) fail("gas.grid.ly", str(ly), "(0, inf) m");
  if (!(lz > 0) || !std::isfinite(lz)) fail("gas.grid.lz", str(lz), "(0, inf) m");
}

bool Boundaries::has_outlet() const {
  for (const auto& f : faces)
    for (const auto& s : f)
      if (s.type == BcType::Outlet) return true;
  return false;
}

void Boundaries::validate(const Grid& g) const {
  const bool px0 = faces[0][0].type == BcType::Periodic, px1 = faces[0][1].type == BcType::Periodic;
  if (px0 != px1)
    fail("gas.boundaries.xmax", to_string(faces[0][1].type), "{periodic} when xmin is periodic (and vice versa)");
  if (px0 && g.nx < 3) fail("gas.grid.nx", std::to_string(g.nx), "[3, inf) for periodic x");
  for (int d = 1; d < 3; ++d)
    for (int s = 0; s < 2; ++s) {
      const BcType t = faces[d][s].type;
      const std::string key = std::string("gas.boundaries.") + face_name(d, s);
      if (t == BcType::Periodic) fail(key, "periodic", "{wall, symmetry} (periodic only along x)");
      if (t == BcType::Inlet || t == BcType::Outlet) fail(key, to_string(t), "{wall, symmetry} (inlet/outlet only on x faces)");
      if (d == 1 && g.ny == 1 && t != BcType::Symmetry)
        fail(key, to_string(t), "{symmetry} when gas.grid.ny = 1 (the 2D case)");
    }
  if (faces[0][1].type == BcType::Inlet) fail("gas.boundaries.xmax", "inlet", "{wall, symmetry, periodic, outlet}");
  if (faces[0][0].type == BcType::Outlet) fail("gas.boundaries.xmin", "outlet", "{wall, symmetry, periodic, inlet}");
}

Boundaries Boundaries::periodic_channel() {
  Boundaries b;
  b.faces[0][0].type = b.faces[0][1].type = BcType::Periodic;
  b.faces[1][0].type = b.faces[1][1].type = BcType::Symmetry;
  b.faces[2][0].type = b.faces[2][1].type = BcType::Wall;
  return b;
}

}  // namespace slugflow::gas
