#pragma once
// Parameters of the paper's contact model derived from the material, and the
// numbers `slugflow check` prints: Rayleigh step, Hertz contact time, and the
// restitution coefficient that a damping γ gives (and back).
#include "kernels/contact_laws.hpp"

namespace slugflow {

struct Material {
  double diameter = 0.004;         // d [m]
  double density = 922.0;          // ρp [kg/m³]
  double youngs_modulus = 1.0e7;   // E [Pa]
  double poisson_ratio = 0.33;     // ν
  double sliding_friction = 0.3;   // µs
  double rolling_friction = 0.01;  // µr
  double damping = 0.1;            // γ (normal and tangential)
};

ContactParams derive_contact_params(const Material& m, double dt);

double particle_mass(const Material& m);
// Rayleigh wave step π r √(ρ/G) / (0.1631 ν + 0.8766), G = E / (2(1 + ν)).
double rayleigh_time_step(const Material& m);

struct HertzImpact {
  double contact_time;  // [s]
  double max_overlap;   // [m]
};
// Undamped Hertz impact of reduced mass m_eff and radius r_eff at speed v:
//   δmax = (15 m v² / (16 E* √R*))^{2/5},
//   t_c  = 2 (δmax / v) ∫₀¹ (1 − s^{5/2})^{-1/2} ds = 2.9432 δmax / v.
HertzImpact hertz_impact(double e_star, double r_eff, double m_eff, double speed);

// The paper's damping gives a speed-independent restitution e(γ). In units of
// δ₀ = (m v₀²/k)^{2/5}, t₀ = δ₀/v₀ (k = (4/3) E* √R*) the normal ODE is
//   s'' = −s^{3/2} − β γ s^{1/4} s',   β = √(6 E* √R* / k) = √(9/2),
// s(0) = 0, s'(0) = 1, and e = −s'(τ) where s returns to 0. Integrated with
// classical RK4 on a fine step (error < 1e-6 in e).
double restitution_from_damping(double gamma);
// Inverse of the above by bisection on γ ∈ [0, 20] (e from 1 down to ~0.0).
double damping_from_restitution(double restitution);

}  // namespace slugflow
