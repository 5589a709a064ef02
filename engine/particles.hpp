#pragma once
// Particle store in structure-of-arrays form.
//
// Every per-particle field is declared exactly once, in SLUGFLOW_PARTICLE_FIELDS.
// resize(), permute() and the checkpoint/serialisation code iterate that list,
// so a field added later cannot be forgotten by the Morton re-sort (STYLE §7).
// Per-particle wall-contact history has one 3-vector per wall; those arrays are
// visited by for_each_field too. Pair-contact history lives in the neighbour
// list and is carried across a re-sort by global id (engine/neighbor.cpp).
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "engine/aligned.hpp"
#include "kernels/particle_view.hpp"

namespace slugflow {

// X(type, name, what it is)
#define SLUGFLOW_PARTICLE_FIELDS(X)                                          \
  X(double, x, "position x [m]")                                             \
  X(double, y, "position y [m]")                                             \
  X(double, z, "position z [m]")                                             \
  X(double, vx, "velocity x [m/s]")                                          \
  X(double, vy, "velocity y [m/s]")                                          \
  X(double, vz, "velocity z [m/s]")                                          \
  X(double, wx, "angular velocity x [1/s]")                                  \
  X(double, wy, "angular velocity y [1/s]")                                  \
  X(double, wz, "angular velocity z [1/s]")                                  \
  X(double, fx, "force x [N]")                                               \
  X(double, fy, "force y [N]")                                               \
  X(double, fz, "force z [N]")                                               \
  X(double, tx, "torque x [N m]")                                            \
  X(double, ty, "torque y [N m]")                                            \
  X(double, tz, "torque z [N m]")                                            \
  X(double, fluid_fx, "particle-fluid force x [N], held between gas solves") \
  X(double, fluid_fy, "particle-fluid force y [N]")                          \
  X(double, fluid_fz, "particle-fluid force z [N]")                          \
  X(double, radius, "radius [m]")                                            \
  X(double, mass, "mass [kg]")                                               \
  X(double, inv_mass, "1/mass [1/kg]; 0 for a particle held fixed")          \
  X(double, inv_inertia, "1/I [1/(kg m^2)]; 0 for a particle held fixed")    \
  X(double, x_build, "x at the last neighbour build [m]")                    \
  X(double, y_build, "y at the last neighbour build [m]")                    \
  X(double, z_build, "z at the last neighbour build [m]")                    \
  X(std::int32_t, image_x, "periodic crossings along x (unwrapped = x + image_x Lx)") \
  X(std::int32_t, image_y, "periodic crossings along y")                     \
  X(std::int32_t, image_z, "periodic crossings along z")                     \
  X(std::int32_t, material, "material index")                                \
  X(std::int64_t, id, "global id, stable for the life of the particle")

class ParticleStore {
 public:
#define SLUGFLOW_DECLARE_FIELD(type, name, doc) aligned_vector<type> name;
  SLUGFLOW_PARTICLE_FIELDS(SLUGFLOW_DECLARE_FIELD)
#undef SLUGFLOW_DECLARE_FIELD

  // wall_history[3*w + c]: component c of the tangential displacement at wall w.
  std::vector<aligned_vector<double>> wall_history;

  // index_of_id[id] = current index; ids are dense 0..size()-1.
  std::vector<std::int32_t> index_of_id;

  std::size_t size() const { return x.size(); }

  void set_wall_count(std::size_t walls);
  std::size_t wall_count() const { return wall_history.size() / 3; }

  // Appends a particle at rest; returns its index.
  std::size_t add(double px, double py, double pz, double r, double density, std::int32_t mat = 0);

  // Applies one permutation to every field: new[i] = old[order[i]].
  void permute(std::span<const std::int32_t> order);

  // Calls f(vector&) for every per-particle field, wall history included.
  template <class F>
  void for_each_field(F&& f) {
#define SLUGFLOW_VISIT_FIELD(type, name, doc) f(name);
    SLUGFLOW_PARTICLE_FIELDS(SLUGFLOW_VISIT_FIELD)
#undef SLUGFLOW_VISIT_FIELD
    for (auto& h : wall_history) f(h);
  }

  // Checkpoints (engine/checkpoint.hpp): every field, wall history, id map.
  template <class Ar>
  void serialize(Ar& ar) {
#define SLUGFLOW_SERIALIZE_FIELD(type, name, doc) ar(name);
    SLUGFLOW_PARTICLE_FIELDS(SLUGFLOW_SERIALIZE_FIELD)
#undef SLUGFLOW_SERIALIZE_FIELD
    ar(wall_history);
    ar(index_of_id);
    if constexpr (requires { ar.fail(std::string()); })  // a reader: the parts must fit together
      if (const std::string why = inconsistency(); !why.empty()) ar.fail("particles: " + why);
  }
  // "" when every field, every wall history and index_of_id have size() entries
  // and index_of_id inverts id; else what does not fit (a checkpoint's store is
  // checked before anything runs on it).
  std::string inconsistency() const;

  ParticleView view();
  void rebuild_id_map();

  // Holds particle i fixed: infinite mass and inertia, zero velocity.
  void fix(std::size_t i);

 private:
  void resize(std::size_t n);
  aligned_vector<double>& scratch_for(const aligned_vector<double>&) { return scratch_double_; }
  aligned_vector<std::int32_t>& scratch_for(const aligned_vector<std::int32_t>&) { return scratch_int32_; }
  aligned_vector<std::int64_t>& scratch_for(const aligned_vector<std::int64_t>&) { return scratch_int64_; }
  aligned_vector<double> scratch_double_;
  aligned_vector<std::int32_t> scratch_int32_;
  aligned_vector<std::int64_t> scratch_int64_;
};

}  // namespace slugflow
