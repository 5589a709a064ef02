#include "engine/analysis.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace slugflow {

namespace {
double below(double c, double r, double h) {  // volume of the sphere with s ≤ h
  const double t = h - (c - r);
  if (t <= 0) return 0;
  if (t >= 2 * r) return 4.0 / 3.0 * std::numbers::pi * r * r * r;
  return std::numbers::pi * t * t * (3 * r - t) / 3.0;
}
}  // namespace

double sphere_slab_volume(double c, double r, double lo, double hi) { return below(c, r, hi) - below(c, r, lo); }

double slab_solid_fraction(const ParticleStore& p, int axis, double lo, double hi, double area) {
  const auto& pos = axis == 0 ? p.x : axis == 1 ? p.y : p.z;
  double v = 0;
  for (std::size_t i = 0; i < p.size(); ++i) v += sphere_slab_volume(pos[i], p.radius[i], lo, hi);
  return v / ((hi - lo) * area);
}

double centre_height_quantile(const ParticleStore& p, int axis, double quantile) {
  const auto& pos = axis == 0 ? p.x : axis == 1 ? p.y : p.z;
  std::vector<double> h(pos.begin(), pos.end());
  if (h.empty()) return 0;
  const std::size_t k = std::min(h.size() - 1, static_cast<std::size_t>(quantile * static_cast<double>(h.size())));
  std::nth_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(k), h.end());
  return h[k];
}

}  // namespace slugflow
