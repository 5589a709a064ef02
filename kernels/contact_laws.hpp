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
//
// Every law is a template on the scalar T: double for the reference kernels
// (kernels/contact_forces.hpp) and xsimd::batch<double, Arch> for the SIMD one
// (kernels/contact_forces_simd.hpp), one lane per contact. A branch is written
// `if (any(m)) x = select(m, value, x)` (kernels/vec3.hpp): for double that is
// the plain branch; for a batch the branch runs when some lane takes it and is
// blended into those lanes. Values computed for the lanes that do not take a
// branch may be inf or NaN (0/0 at a zero length) and are discarded by select.
#include <algorithm>  // engine files reach std::clamp/std::min through this header
#include <cmath>
#include <type_traits>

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
template <class T>
struct ContactGeometryT {
  Vec3<T> n;           // unit normal from i to j (or to the wall)
  T overlap;           // δn > 0
  T r_eff;             // R*: 1/R* = 1/R_i + 1/R_j (R_i for a wall)
  T m_eff;             // m_ij: 1/m_ij = 1/m_i + 1/m_j (m_i for a wall)
  T arm_i;             // |R_i|: centre of i to the contact point
  T arm_j;             // |R_j| (0 for a wall)
  T diameter_i;        // d_i in the rolling torque on i
  T inv_inertia_sum;   // 1/I_i + 1/I_j (1/I_i for a wall): rolling cap
  T diameter_j{};      // d_j in the rolling torque on j (read by the half list only)
};

template <class T>
struct ContactKinematicsT {
  Vec3<T> v_i, v_j, w_i, w_j;
};

// The force on j is −force_on_i. torque_on_j is what the half neighbour list
// applies to j; the full list evaluates the mirror contact instead and never
// reads it (the compiler drops its arithmetic there).
template <class T>
struct ContactResultT {
  Vec3<T> force_on_i;
  Vec3<T> torque_on_i;
  Vec3<T> torque_on_j;
};

using ContactGeometry = ContactGeometryT<double>;
using ContactKinematics = ContactKinematicsT<double>;
using ContactResult = ContactResultT<double>;

// ---- normal: Hertz elasticity with the paper's non-linear damping ---------
// |f_cn| = (4/3) E* √R* δn^{3/2} = −dU/dδn with U = (8/15) E* √R* δn^{5/2}.
template <class T>
inline T hertz_normal_force(double e_star, T sqrt_r_delta, T overlap) {
  return (4.0 / 3.0) * e_star * sqrt_r_delta * overlap;
}
// c_n = γn (6 m_ij E* √(R* δn))^{1/2}; with the δn^{1/4} growth of c_n the
// restitution coefficient is independent of impact speed (SPEC §2).
template <class T>
inline T normal_damping_coefficient(double gamma_n, T m_eff, double e_star, T sqrt_r_delta) {
  using std::sqrt;
  return gamma_n * sqrt(6.0 * m_eff * e_star * sqrt_r_delta);
}

// The squared length ratio below which a projected history counts as the
// rounding of one along n̂ (MindlinTangential): far above the rounding of
// h − (h·n̂) n̂, ~1e-16 |h| in double and ~1e-7 |h| in single precision.
template <class T>
struct ScalarOf {
  using type = T;
};
template <class T>
requires requires { typename T::value_type; }
struct ScalarOf<T> {
  using type = typename T::value_type;
};
template <class T>
inline constexpr double tilt_floor2 = std::is_same_v<typename ScalarOf<T>::type, float> ? 1e-10 : 1e-20;

// ---- tangential policies ---------------------------------------------------
// Mindlin–Deresiewicz with δt,max (the paper's law). The history is rotated into
// the current tangent plane keeping its length (as LAMMPS/LIGGGHTS do), then
// incremented by v_t dt; at |δt| ≥ δt,max the contact slides and δt is held at
// δt,max so that the spring never stores more than the Coulomb limit.
struct MindlinTangential {
  static constexpr bool uses_history = true;
  template <class T>
  [[gnu::always_inline]] static Vec3<T> force(const ContactParams& p, T f_cn, T m_eff, T overlap, Vec3<T> n,
                                              Vec3<T> v_t, Vec3<T>& history) {
    using std::sqrt;
    Vec3<T> h = history;
    const T len2_old = norm2(h);
    h -= dot(h, n) * n;
    const T len2_proj = norm2(h);
    // Rescale only a projection that is more than rounding: for a history along
    // n̂ the projection is the rounding of h − (h·n̂) n̂ (~1e-16 |h|, its direction
    // set by how the compiler contracts the products), and stretching it back
    // to |h| would turn that noise into a full-length history in an arbitrary
    // direction (seen: the SIMD kernel and the scalar reference, built with
    // -fsanitize=undefined, then differed by 0.3 % of a force). Below 1e-10 |h|
    // the history keeps its (negligible) projection instead.
    // (in single precision the rounding is ~1e-7 |h|: the floor is 1e-5 |h|)
    const auto tilted = len2_proj > tilt_floor2<T> * len2_old;  // else h is 0 or along n̂: nothing to rescale
    if (any(tilted)) h = select(tilted, sqrt(len2_old / len2_proj) * h, h);
    h += p.dt * v_t;

    const T dt_max = p.slip_ratio * overlap;
    const T len = sqrt(norm2(h));
    const auto sliding = len >= dt_max;
    Vec3<T> f{T(0.0), T(0.0), T(0.0)};
    Vec3<T> h_new = h;
    if (any(sliding)) {  // sliding: |f_t| = µs |f_cn| along δt, δt held at δt,max
      // len = 0 (δn = 0 and no tangential motion): nothing to transmit; h is 0,
      // so dividing by 1 instead leaves f = 0 and δt = 0.
      const T safe_len = select(len == 0.0, T(1.0), len);
      const Vec3<T> unit = (1.0 / safe_len) * h;
      h_new = select(sliding, dt_max * unit, h_new);
      f = select(sliding, (p.mu_s * f_cn) * unit, f);
    }
    if (!all(sliding)) {  // sticking: len < δt,max, so δt,max > 0
      const T s = sqrt(1.0 - len / dt_max);  // √(1 − δt/δt,max)
      const T elastic = p.mu_s * f_cn * (1.0 - s * s * s);
      const T c_t = p.gamma_t * sqrt(6.0 * p.mu_s * m_eff * f_cn * s / dt_max);
      // at len = 0 the elastic part is 0 (s = 1): divide by 1 instead
      const T spring = elastic / select(len > 0.0, len, T(1.0));
      f = select(sliding, f, c_t * v_t + spring * h);
    }
    history = h_new;
    return f;
  }
};

// Without history: only the tangential damping (its δt = 0 value) capped by Coulomb.
struct NoHistoryTangential {
  static constexpr bool uses_history = false;
  template <class T>
  [[gnu::always_inline]] static Vec3<T> force(const ContactParams& p, T f_cn, T m_eff, T overlap, Vec3<T> /*n*/,
                                              Vec3<T> v_t, Vec3<T>& /*history*/) {
    using std::sqrt;
    const T dt_max = p.slip_ratio * overlap;
    const auto frictionless = !(dt_max > 0.0);  // µs = 0 (or δn = 0): no tangential force
    const T c_t = p.gamma_t * sqrt(6.0 * p.mu_s * m_eff * f_cn / select(frictionless, T(1.0), dt_max));
    Vec3<T> f = c_t * v_t;
    const T len = sqrt(norm2(f));
    const T limit = p.mu_s * f_cn;
    const auto capped = len > limit;
    if (any(capped)) f = select(capped, (limit / len) * f, f);
    return select(frictionless, Vec3<T>{T(0.0), T(0.0), T(0.0)}, f);
  }
};

// ---- rolling policies --------------------------------------------------------
// The paper's constant rolling torque µr d_i |f_n| against ω̂ = ω_ij/|ω_ij|,
// ω_ij = ω_i − ω_j. ω̂ jumps when ω_ij passes zero, so an explicit step would make
// the torque overshoot and chatter: cap it so that this contact alone at most
// brings ω_ij to zero within one step, |M| ≤ |ω_ij| / (Δt (1/I_i + 1/I_j)).
template <class T>
struct RollingTorques {
  Vec3<T> on_i, on_j;
};

struct ConstantTorqueRolling {
  static constexpr bool needs_spin = true;
  // On j the law is µr d_j |f_n| against ω_ji = −ω_ij, under the same cap (the
  // cap is symmetric in i and j): for equal diameters exactly −(torque on i).
  template <class T>
  [[gnu::always_inline]] static RollingTorques<T> torques(const ContactParams& p, T f_n_abs,
                                                          const ContactGeometryT<T>& g, Vec3<T> w_rel) {
    using std::sqrt;
    const T w = sqrt(norm2(w_rel));
    const T cap = w / (p.dt * g.inv_inertia_sum);
    const T law_i = p.mu_r * g.diameter_i * f_n_abs;
    const T law_j = p.mu_r * g.diameter_j * f_n_abs;
    // ω_ij = 0: the cap is 0, so dividing by 1 instead gives a zero torque
    const T safe_w = select(w == 0.0, T(1.0), w);
    return {(-select(cap < law_i, cap, law_i) / safe_w) * w_rel, (select(cap < law_j, cap, law_j) / safe_w) * w_rel};
  }
};

struct NoRolling {
  static constexpr bool needs_spin = false;
  template <class T>
  static RollingTorques<T> torques(const ContactParams&, T, const ContactGeometryT<T>&, Vec3<T>) {
    return {{T(0.0), T(0.0), T(0.0)}, {T(0.0), T(0.0), T(0.0)}};
  }
};

// ---- one contact -------------------------------------------------------------
// always_inline: GCC 12 kept the batch instantiation out of line, passing its
// ~30 batch arguments and results through memory (bench_kernels
// BM_PairHalfSimd, minima of 7 in alternating runs: 72.3 -> 71.1, 73.1 -> 71.3 ns).
// The policies' force and torques are always_inline for the same reason: with
// two batches per step (kernels/twin_batch.hpp) GCC 12 kept
// MindlinTangential::force out of line (perf: 18 % of the kernel's samples in
// it, its Twin arguments through memory).
template <class Tangential, class Rolling, class T>
[[gnu::always_inline]] inline ContactResultT<T> contact_on_i(const ContactParams& p, const ContactGeometryT<T>& g,
                                                             const ContactKinematicsT<T>& k, Vec3<T>& history) {
  using std::abs;
  using std::sqrt;
  const Vec3<T> n = g.n;
  // v_ij = v_j − v_i − (|R_i| ω_i + |R_j| ω_j) × n̂
  const Vec3<T> v_ij = (k.v_j - k.v_i) - cross(g.arm_i * k.w_i + g.arm_j * k.w_j, n);
  const T v_n = dot(v_ij, n);
  const Vec3<T> v_t = v_ij - v_n * n;

  const T sqrt_rd = sqrt(g.r_eff * g.overlap);
  const T f_cn = hertz_normal_force(p.e_star, sqrt_rd, g.overlap);
  const T c_n = normal_damping_coefficient(p.gamma_n, g.m_eff, p.e_star, sqrt_rd);
  const T f_n = -f_cn + c_n * v_n;  // along n̂, on i

  const Vec3<T> f_t = Tangential::force(p, f_cn, g.m_eff, g.overlap, n, v_t, history);
  const RollingTorques<T> rolling = Rolling::torques(p, abs(f_n), g, k.w_i - k.w_j);
  ContactResultT<T> r;
  r.force_on_i = f_n * n + f_t;
  r.torque_on_i = cross(g.arm_i * n, f_t) + rolling.on_i;
  // −f_t acts on j at −|R_j| n̂ from its centre: (−|R_j| n̂) × (−f_t)
  r.torque_on_j = cross(g.arm_j * n, f_t) + rolling.on_j;
  return r;
}

}  // namespace slugflow
