#include "engine/particles.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace slugflow {

void ParticleStore::resize(std::size_t n) {
  for_each_field([n](auto& field) { field.resize(n); });
}

void ParticleStore::set_wall_count(std::size_t walls) {
  wall_history.assign(3 * walls, aligned_vector<double>(size(), 0.0));
}

std::size_t ParticleStore::add(double px, double py, double pz, double r, double density, std::int32_t mat) {
  const std::size_t i = size();
  resize(i + 1);
  x[i] = px;
  y[i] = py;
  z[i] = pz;
  x_build[i] = px;
  y_build[i] = py;
  z_build[i] = pz;
  vx[i] = vy[i] = vz[i] = wx[i] = wy[i] = wz[i] = 0.0;
  fx[i] = fy[i] = fz[i] = tx[i] = ty[i] = tz[i] = 0.0;
  fluid_fx[i] = fluid_fy[i] = fluid_fz[i] = 0.0;
  image_x[i] = image_y[i] = image_z[i] = 0;
  radius[i] = r;
  mass[i] = density * (4.0 / 3.0) * std::numbers::pi * r * r * r;
  inv_mass[i] = 1.0 / mass[i];
  inv_inertia[i] = 1.0 / (0.4 * mass[i] * r * r);  // solid sphere I = (2/5) m r²
  material[i] = mat;
  id[i] = static_cast<std::int64_t>(i);
  for (auto& h : wall_history) h[i] = 0.0;
  index_of_id.push_back(static_cast<std::int32_t>(i));
  return i;
}

void ParticleStore::fix(std::size_t i) {
  inv_mass[i] = 0.0;
  inv_inertia[i] = 0.0;
  vx[i] = vy[i] = vz[i] = wx[i] = wy[i] = wz[i] = 0.0;
}

void ParticleStore::permute(std::span<const std::int32_t> order) {
  if (order.size() != size()) throw std::logic_error("ParticleStore::permute: order has the wrong length");
  // Each field is gathered into a scratch vector of its type, then swapped in;
  // the scratch keeps the old storage for the next field of that type, so a
  // re-sort allocates nothing once the scratch has grown to the store's size.
  for_each_field([this, order](auto& field) {
    auto& moved = scratch_for(field);
    moved.resize(field.size());
    for (std::size_t i = 0; i < order.size(); ++i) moved[i] = field[static_cast<std::size_t>(order[i])];
    field.swap(moved);
  });
  rebuild_id_map();
}

std::string ParticleStore::inconsistency() const {
  const std::size_t n = size();
  std::string why;
#define SLUGFLOW_CHECK_FIELD(type, name, doc)                                                                \
  if (why.empty() && name.size() != n)                                                                       \
    why = std::string(#name) + " has " + std::to_string(name.size()) + " entries for " + std::to_string(n) + \
          " particles";
  SLUGFLOW_PARTICLE_FIELDS(SLUGFLOW_CHECK_FIELD)
#undef SLUGFLOW_CHECK_FIELD
  if (!why.empty()) return why;
  for (std::size_t w = 0; w < wall_history.size(); ++w)
    if (wall_history[w].size() != n)
      return "wall history " + std::to_string(w) + " has " + std::to_string(wall_history[w].size()) + " entries";
  if (index_of_id.size() != n) return "index_of_id has " + std::to_string(index_of_id.size()) + " entries";
  for (std::size_t i = 0; i < n; ++i)
    if (id[i] < 0 || static_cast<std::size_t>(id[i]) >= n ||
        index_of_id[static_cast<std::size_t>(id[i])] != static_cast<std::int32_t>(i))
      return "index_of_id does not invert id at particle " + std::to_string(i);
  return {};
}

void ParticleStore::rebuild_id_map() {
  index_of_id.assign(size(), -1);
  for (std::size_t i = 0; i < size(); ++i) index_of_id[static_cast<std::size_t>(id[i])] = static_cast<std::int32_t>(i);
}

ParticleView ParticleStore::view() {
  return {size(), x.data(), y.data(), z.data(), vx.data(), vy.data(), vz.data(), wx.data(), wy.data(), wz.data(),
          fx.data(), fy.data(), fz.data(), tx.data(), ty.data(), tz.data(), radius.data(), mass.data(),
          inv_mass.data(), inv_inertia.data()};
}

}  // namespace slugflow
