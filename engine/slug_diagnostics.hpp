#pragma once
// Slug diagnostics of SPEC §5 / issue 4 item 8, from the particles alone.
//
// Cross-sections: the period [0, Lx) is cut into `bins` slabs along x (the gas
// columns by default); each slab's solid concentration is the exact solid
// volume of the spheres inside it (sphere–slab volumes, periodic images
// included) over the slab volume. A slug is a maximal run of consecutive slabs
// (periodic) whose concentration exceeds the threshold (0.4 in the paper); its
// front is the downstream (+x) end, its tail the upstream end.
// The tracker follows the largest slug's front across the period (unwrapped),
// and counts the particles crossing the plane x = x_count in either direction
// between two samples (unwrapped positions, so every crossing counts once).
#include <cstdint>
#include <vector>

#include "engine/particles.hpp"

namespace slugflow {

struct Slug {
  double front = 0;          // [m], in [0, Lx)
  double tail = 0;           // [m]
  double length = 0;         // [m]
  double concentration = 0;  // mean solid concentration over its slabs
  double mean_particle_velocity = 0;  // mean axial velocity of the particles whose centre is inside [m/s]
  std::int64_t particles = 0;
};

struct SlugSample {
  std::vector<Slug> slugs;             // largest first
  double front_unwrapped = 0;          // largest slug's front, followed across the period [m]
  double slug_velocity = 0;            // d(front_unwrapped)/dt since the previous sample [m/s]
  double solid_flowrate = 0;           // mass crossing x_count per second since the previous sample [kg/s]
  double max_concentration = 0;
};

// Mean axial forces on the particles of a slug over their weight (the paper's
// eqs. 17–19): particle–fluid, particle–wall, particle–particle, and their sum.
struct SlugForces {
  double fluid = 0, wall = 0, particle = 0, total = 0;
};
SlugForces slug_axial_forces(const ParticleStore& p, const Slug& slug, double length_x,
                             const std::vector<double>& wall_force_x, double gravity);

class SlugTracker {
 public:
  SlugTracker(double length_x, double area_yz, int bins, double threshold = 0.4, double x_count = 1.0);

  // Analyses the current particles at time t.
  SlugSample sample(const ParticleStore& p, double t);

  const std::vector<double>& concentration() const { return conc_; }

  template <class Ar>
  void serialize(Ar& ar) {  // checkpoints: what the next sample's rates depend on
    ar(conc_);
    ar(have_previous_);
    ar(prev_time_);
    ar(prev_front_);
    ar(front_unwrapped_);
    ar(crossings_by_id_);
  }

 private:
  double lx_, area_;
  int bins_;
  double threshold_, x_count_;
  std::vector<double> conc_;
  bool have_previous_ = false;
  double prev_time_ = 0, prev_front_ = 0, front_unwrapped_ = 0;
  std::vector<std::int64_t> crossings_by_id_;  // floor((x_unwrapped − x_count)/Lx) per particle id
};

}  // namespace slugflow
