#pragma once
// Measurements on a particle configuration, exact for spheres.
#include <vector>

#include "engine/particles.hpp"

namespace slugflow {

// Volume of the sphere (centre c, radius r) lying in the slab lo ≤ s ≤ hi along
// one axis: differences of spherical caps, V_cap(t) = π t² (3r − t) / 3.
double sphere_slab_volume(double c, double r, double lo, double hi);

// Solid volume fraction of the slab lo ≤ x_axis ≤ hi of cross-section `area`
// (the box's extent in the two other axes), summing exact sphere–slab volumes.
double slab_solid_fraction(const ParticleStore& p, int axis, double lo, double hi, double area);

// Height below which the given fraction of the particles' centres lie.
double centre_height_quantile(const ParticleStore& p, int axis, double quantile);

}  // namespace slugflow
