#pragma once
// The paper's contact laws (Kuang et al. 2008, Table 1; SPEC §2) as stateless
// functions. Everything here is arithmetic: parameters come in a struct that
// engine/contact_model.cpp derives once at scene load, the caller supplies the
// contact geometry and kinematics, and the only state is the tangential
// displacement history that the caller owns per contact.
//
// Sign conventions (the flattened paper text lost them; these follow from
// "every dissipative term removes energy"):
//   n̂       unit normal from i towards j (towards the wall for a wall contact)
//   v_ij    = v_j − v_i + ω_j × R_j − ω_i × R_i, the velocity of j's contact
//             point relative to i's, with R_i = |R_i| n̂ and R_j = −|R_j| n̂
//   δt      = ∫ v_t dt, rotated into the current tangent plane every step
// The force on i is then
//   F_i = (−|f_cn| + c_n v_n) n̂ + F_t,   F_t ∥ +δt (stick) and c_t v_t
// so that the elastic parts derive from a potential (|f_cn| = dU/dδn) and the
// damping parts have power −c v² ≤ 0 summed over the pair (the pair loop
// evaluates the mirror contact j→i with the same expressions, giving −F_i).
#include <algorithm>
#include <cmath>

#include "kernels/vec3.hpp"

namespace slugflow {

// Derived once at scene load from the material (engine/contact_model.cpp).
struct ContactParams {
  double e_star = 0;      // E* = E / (2(1 − ν²)), both bodies of the same material
  double mu_s = 0;        // sliding friction µs
  double mu_r = 0;        // rolling friction µr (dimensionless, torque = µr d |f_n|)
  double gamma_n = 0;     // normal damping γn
  double gamma_t = 0;     // tangential damping γt
  double slip_ratio = 0;  // δt,max / δn = µs (2 − ν) / (2 (1 − ν))
  double dt = 0;          // DEM time step: history increment and rolling cap
};

// What the loop knows about one contact before any force is computed.
struct ContactGeometry {
  Vec3d n;                 // unit normal from i to j (or to the wall)
  double overlap;          // δn > 0
  double r_eff;            // R*: 1/R* = 1/R_i + 1/R_j (R_i for a wall)
  double m_eff;            // m_ij: 1/m_ij = 1/m_i + 1/m_j (m_i for a wall)
  double arm_i;            // |R_i|: centre of i to the contact point
  double arm_j;            // |R_j| (0 for a wall)
  double diameter_i;       // d_i in the rolling torque
  double inv_inertia_sum;  // 1/I_i + 1/I_j (1/I_i for a wall): rolling cap
};

struct ContactKinematics {
  Vec3d v_i, v_j, w_i, w_j;
};

struct ContactResult {
  Vec3d force_on_i;
  Vec3d torque_on_i;
};

// ---- normal: Hertz elasticity with the paper's non-linear damping ---------
// |f_cn| = (4/3) E* √R* δn^{3/2} = −dU/dδn with U = (8/15) E* √R* δn^{5/2}.
inline double hertz_normal_force(double e_star, double sqrt_r_delta, double overlap) {
  return (4.0 / 3.0) * e_star * sqrt_r_delta * overlap;
}
// c_n = γn (6 m_ij E* √(R* δn))^{1/2}; with the δn^{1/4} growth of c_n the
// restitution coefficient is independent of impact speed (SPEC §2).
inline double normal_damping_coefficient(double gamma_n, double m_eff, double e_star, double sqrt_r_delta) {
  return gamma_n * std::sqrt(6.0 * m_eff * e_star * sqrt_r_delta);
}

// ---- tangential policies ---------------------------------------------------
// Mindlin–Deresiewicz with δt,max (the paper's law). The history is rotated into
// the current tangent plane keeping its length (as LAMMPS/LIGGGHTS do), then
// incremented by v_t dt; at |δt| ≥ δt,max the contact slides and δt is held at
// δt,max so that the spring never stores more than the Coulomb limit.
struct MindlinTangential {
  static constexpr bool uses_history = true;
  static Vec3d force(const ContactParams& p, double f_cn, double m_eff, double overlap, Vec3d n, Vec3d v_t,
                     Vec3d& history) {
    Vec3d h = history;
    const double len2_old = norm2(h);
    h -= dot(h, n) * n;
    const double len2_proj = norm2(h);
    if (len2_proj > 0.0) h = std::sqrt(len2_old / len2_proj) * h;
    h += p.dt * v_t;

    const double dt_max = p.slip_ratio * overlap;
    const double len = std::sqrt(norm2(h));
    if (len >= dt_max) {  // sliding: |f_t| = µs |f_cn| along δt, δt held at δt,max
      if (len == 0.0) {  // δn = 0 and no tangential motion: nothing to transmit
        history = h;
        return {0.0, 0.0, 0.0};
      }
      const Vec3d unit = (1.0 / len) * h;
      history = dt_max * unit;
      return (p.mu_s * f_cn) * unit;
    }
    history = h;
    const double s = std::sqrt(1.0 - len / dt_max);  // √(1 − δt/δt,max)
    const double elastic = p.mu_s * f_cn * (1.0 - s * s * s);
    const double c_t = p.gamma_t * std::sqrt(6.0 * p.mu_s * m_eff * f_cn * s / dt_max);
    Vec3d f = c_t * v_t;
    if (len > 0.0) f += (elastic / len) * h;
    return f;
  }
};

// Without history: only the tangential damping (its δt = 0 value) capped by Coulomb.
struct NoHistoryTangential {
  static constexpr bool uses_history = false;
  static Vec3d force(const ContactParams& p, double f_cn, double m_eff, double overlap, Vec3d /*n*/, Vec3d v_t,
                     Vec3d& /*history*/) {
    const double dt_max = p.slip_ratio * overlap;
    if (!(dt_max > 0.0)) return {0.0, 0.0, 0.0};  // µs = 0: frictionless
    const double c_t = p.gamma_t * std::sqrt(6.0 * p.mu_s * m_eff * f_cn / dt_max);
    Vec3d f = c_t * v_t;
    const double len = std::sqrt(norm2(f));
    const double limit = p.mu_s * f_cn;
    if (len > limit) f = (limit / len) * f;
    return f;
  }
};

// ---- rolling policies --------------------------------------------------------
// The paper's constant rolling torque µr d_i |f_n| against ω̂ = ω_ij/|ω_ij|,
// ω_ij = ω_i − ω_j. ω̂ jumps when ω_ij passes zero, so an explicit step would make
// the torque overshoot and chatter: cap it so that this contact alone at most
// brings ω_ij to zero within one step, |M| ≤ |ω_ij| / (Δt (1/I_i + 1/I_j)).
struct ConstantTorqueRolling {
  static constexpr bool needs_spin = true;
  static Vec3d torque(const ContactParams& p, double f_n_abs, const ContactGeometry& g, Vec3d w_rel) {
    const double w = std::sqrt(norm2(w_rel));
    if (w == 0.0) return {0.0, 0.0, 0.0};
    const double law = p.mu_r * g.diameter_i * f_n_abs;
    const double cap = w / (p.dt * g.inv_inertia_sum);
    return (-std::min(law, cap) / w) * w_rel;
  }
};

struct NoRolling {
  static constexpr bool needs_spin = false;
  static Vec3d torque(const ContactParams&, double, const ContactGeometry&, Vec3d) { return {0.0, 0.0, 0.0}; }
};

// ---- one contact -------------------------------------------------------------
template <class Tangential, class Rolling>
inline ContactResult contact_on_i(const ContactParams& p, const ContactGeometry& g, const ContactKinematics& k,
                                  Vec3d& history) {
  const Vec3d n = g.n;
  // v_ij = v_j − v_i − (|R_i| ω_i + |R_j| ω_j) × n̂
  const Vec3d v_ij = (k.v_j - k.v_i) - cross(g.arm_i * k.w_i + g.arm_j * k.w_j, n);
  const double v_n = dot(v_ij, n);
  const Vec3d v_t = v_ij - v_n * n;

  const double sqrt_rd = std::sqrt(g.r_eff * g.overlap);
  const double f_cn = hertz_normal_force(p.e_star, sqrt_rd, g.overlap);
  const double c_n = normal_damping_coefficient(p.gamma_n, g.m_eff, p.e_star, sqrt_rd);
  const double f_n = -f_cn + c_n * v_n;  // along n̂, on i

  const Vec3d f_t = Tangential::force(p, f_cn, g.m_eff, g.overlap, n, v_t, history);
  ContactResult r;
  r.force_on_i = f_n * n + f_t;
  r.torque_on_i = cross(g.arm_i * n, f_t) + Rolling::torque(p, std::abs(f_n), g, k.w_i - k.w_j);
  return r;
}

}  // namespace slugflow
