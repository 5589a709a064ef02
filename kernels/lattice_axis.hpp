#pragma once
// One axis of a uniform gas lattice as the coupling kernels see it
// (kernels/measuring_stencil*.hpp, kernels/gas_sample*.hpp): origin, cell size
// and its reciprocal, the period n h, and whether the axis is periodic, with
// the centre, cell and minimum-image arithmetic both kernels and their scalar
// references share. engine/coupling/porosity.hpp's CellLattice::axis() builds it.
#include <algorithm>
#include <cmath>

#include "kernels/vec3.hpp"  // mul_add

namespace slugflow {

struct LatticeAxis {
  double lo = 0.0;      // lattice origin
  double h = 1.0;       // cell size
  double inv_h = 1.0;   // 1 / h
  double period = 1.0;  // n h
  int n = 1;            // cells along the axis
  bool periodic = false;

  // Cell c's centre, rounded alike in the references and the batch kernels.
  double centre(int c) const { return mul_add(c + 0.5, h, lo); }
  // The cell along the axis of a coordinate: wrapped on a periodic axis (one
  // shift almost always: positions drift less than a skin past the period
  // between neighbour builds; a modulo otherwise), clamped on a bounded one.
  int cell(double x) const {
    int c = static_cast<int>(std::floor((x - lo) * inv_h));
    if (!periodic) return std::clamp(c, 0, n - 1);
    if (c < 0) c += n;
    else if (c >= n) c -= n;
    if (c < 0 || c >= n) c = ((c % n) + n) % n;
    return c;
  }
  // The minimum image of a separation along the axis (d itself when bounded).
  double min_image(double d) const {
    if (!periodic) return d;
    return d > 0.5 * period ? d - period : (d < -0.5 * period ? d + period : d);
  }
};

inline LatticeAxis lattice_axis(double lo, double h, int n, bool periodic) {
  return {lo, h, 1.0 / h, n * h, n, periodic};
}

}  // namespace slugflow
