#pragma once
#include "engine/particles.hpp"
#include "engine/scene.hpp"

namespace slugflow {

// Random sequential insertion, region by region: candidate centres drawn
// uniformly (std::mt19937_64 seeded per region), kept when they overlap no
// particle placed so far (periodic images included) and lie at least a radius
// inside the region's bounded faces. Throws SceneError naming the region when
// it cannot place its count within its attempt budget.
ParticleStore insert_particles(const Scene& scene);

}  // namespace slugflow
