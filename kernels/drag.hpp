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
#include <cstddef>
#include <cstdint>
#include <numbers>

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

// The particle–fluid force and its reaction on the gas from the drag f_d =
// β (u − v), in the coupling's formulation (SPEC §4; Zhou et al. 2010 sets):
//   I:   f = f_d − V_p ∇P,  reaction = f
//   II:  f = f_d − V_p ∇P,  reaction = f_d (the gas's ε∇p carries the rest)
//   III: f = f_d / ε − ρf V_p g,  reaction = f_d / ε
// with ∇P = ∇p* + ρf g − G x̂ (p* the periodic part of the pressure, G its mean
// gradient along x: eq. 8). A fixed particle (1/m = 0) feels nothing but still
// resists the gas: f = 0, the reaction kept.
struct FluidForceParams {
  int formulation = 1;            // 1, 2 or 3
  double gas_density = 1.205;     // ρf [kg/m³]
  double gravity[3] = {0, 0, 0};  // g [m/s²] (zero when the scene has no gravity)
  double mean_gradient = 0;       // G [Pa/m]
};

template <class T>
struct FluidForceT {
  Vec3<T> on_particle, reaction;
};

// One particle (T = double) or a batch of them (T = xsimd::batch): the same
// expressions in the same order for both.
template <class T>
inline FluidForceT<T> fluid_force(const FluidForceParams& fp, T radius, T eps, T beta, Vec3<T> slip,
                                  Vec3<T> grad_p_star) {
  const Vec3<T> fd = beta * slip;
  const T vp = T(4.0 / 3.0 * std::numbers::pi) * radius * radius * radius;
  const double rho = fp.gas_density;
  const double* g = fp.gravity;
  if (fp.formulation == 3) {
    const Vec3<T> f_eps = (T(1.0) / eps) * fd;
    const T rho_vp = T(rho) * vp;
    return {f_eps - Vec3<T>{rho_vp * T(g[0]), rho_vp * T(g[1]), rho_vp * T(g[2])}, f_eps};
  }
  const Vec3<T> grad_p = grad_p_star + Vec3<T>{T(rho * g[0] - fp.mean_gradient), T(rho * g[1]), T(rho * g[2])};
  const Vec3<T> f = fd - vp * grad_p;
  return {f, fp.formulation == 1 ? f : fd};
}

// fluid_force for particles l < count: ε, β and the slip (sx, sy, sz) per
// particle, ∇p* of its cell from grad_p (3 doubles per cell); f into (fx, fy,
// fz), the reaction into (rx, ry, rz). The scalar reference of fluid_forces_batch.
inline void fluid_forces(const FluidForceParams& fp, const double* radius, const double* eps, const double* beta,
                         const double* sx, const double* sy, const double* sz, const std::int32_t* cell,
                         const double* grad_p, const double* inv_mass, std::size_t count, double* fx, double* fy,
                         double* fz, double* rx, double* ry, double* rz) {
  for (std::size_t l = 0; l < count; ++l) {
    const double* gp = grad_p + 3 * static_cast<std::size_t>(cell[l]);
    const FluidForceT<double> r =
        fluid_force<double>(fp, radius[l], eps[l], beta[l], {sx[l], sy[l], sz[l]}, {gp[0], gp[1], gp[2]});
    const bool fixed = inv_mass[l] == 0.0;
    fx[l] = fixed ? 0.0 : r.on_particle.x;
    fy[l] = fixed ? 0.0 : r.on_particle.y;
    fz[l] = fixed ? 0.0 : r.on_particle.z;
    rx[l] = r.reaction.x, ry[l] = r.reaction.y, rz[l] = r.reaction.z;
  }
}

}  // namespace slugflow
