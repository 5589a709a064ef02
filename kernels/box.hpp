#pragma once
// The simulation box: [lo, lo + len) on each axis, periodic or bounded.
#include <cmath>

#include "kernels/vec3.hpp"

namespace slugflow {

struct Box {
  double lo[3] = {0, 0, 0};
  double len[3] = {1, 1, 1};
  double inv_len[3] = {1, 1, 1};
  bool periodic[3] = {false, false, false};

  // Minimum-image separation along one axis, for |d| < 1.5 L: positions are
  // wrapped at every neighbour build and move less than a skin, and less than
  // L/4, between builds (NeighborBuilder::rebuild_due).
  // The two compares are odd-symmetric, min_image(−d) == −min_image(d) exactly,
  // so the pair j→i sees −(i→j) and Newton's third law holds to the last bit.
  double min_image(double d, int axis) const {
    if (!periodic[axis]) return d;
    const double half = 0.5 * len[axis];
    return d > half ? d - len[axis] : (d < -half ? d + len[axis] : d);
  }
  Vec3d min_image(Vec3d d) const { return {min_image(d.x, 0), min_image(d.y, 1), min_image(d.z, 2)}; }
};

inline Box make_box(const double lo[3], const double len[3], const bool periodic[3]) {
  Box b;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = lo[a];
    b.len[a] = len[a];
    b.inv_len[a] = 1.0 / len[a];
    b.periodic[a] = periodic[a];
  }
  return b;
}

}  // namespace slugflow
