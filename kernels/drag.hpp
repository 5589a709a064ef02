#pragma once
// Di Felice (1994) drag on a sphere in a suspension (SPEC §4):
//   f_d = ½ c_d0 ρf π R² ε² |u − v| (u − v) ε^{−χ}
//   c_d0 = (0.63 + 4.8/√Re_p)²,  Re_p = 2 ρf R ε |u − v| / η
//   χ = 3.7 − 0.65 exp(−(1.5 − log10 Re_p)² / 2)
// with u the interstitial gas velocity at the particle.
//
// The product c_d0 |u − v| has a removable singularity at Re_p → 0. With
// w = |u − v| and a = 2 ρf R ε / η (so Re_p = a w):
//   c_d0 w = (0.63 + 4.8/√(a w))² w = (0.63 √w + 4.8/√a)²,
// which is finite and smooth at w = 0, so
//   f_d = ½ ρf π R² ε^{2−χ} (0.63 √w + 4.8/√a)² (u − v).
// As w → 0, log10 Re_p → −∞ and χ → 3.7 continuously (exp(−∞) = 0 in IEEE), and
// f_d → 5.76 π η R ε^{1−χ} (u − v): the Stokes-like limit (Stokes: 6 π η R).
// This form is exact everywhere else (same algebra, no approximation).
#include <cmath>

#include "kernels/vec3.hpp"

namespace slugflow {

struct DragParams {
  double gas_density = 1.205;     // ρf [kg/m³]
  double gas_viscosity = 1.0e-5;  // η [Pa s]
};

// Drag exponent χ(Re_p); Re_p = 0 gives 3.7.
inline double di_felice_chi(double re_p) {
  const double l = 1.5 - std::log10(re_p);
  return 3.7 - 0.65 * std::exp(-0.5 * l * l);
}

// Scalar drag coefficient β such that f_d = β (u − v) [kg/s], finite for w ≥ 0.
inline double di_felice_beta(const DragParams& p, double radius, double porosity, double slip_speed) {
  const double a = 2.0 * p.gas_density * radius * porosity / p.gas_viscosity;  // Re_p = a w
  const double re_p = a * slip_speed;
  const double root = 0.63 * std::sqrt(slip_speed) + 4.8 / std::sqrt(a);
  const double chi = di_felice_chi(re_p);
  return 0.5 * p.gas_density * M_PI * radius * radius * std::pow(porosity, 2.0 - chi) * root * root;
}

inline Vec3d di_felice_drag(const DragParams& p, double radius, double porosity, Vec3d gas_velocity,
                            Vec3d particle_velocity) {
  const Vec3d slip = gas_velocity - particle_velocity;
  return di_felice_beta(p, radius, porosity, std::sqrt(norm2(slip))) * slip;
}

}  // namespace slugflow
