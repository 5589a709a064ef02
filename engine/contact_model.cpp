#include "engine/contact_model.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace slugflow {

ContactParams derive_contact_params(const Material& m, double dt) {
  ContactParams p;
  const double nu = m.poisson_ratio;
  p.e_star = m.youngs_modulus / (2.0 * (1.0 - nu * nu));
  p.mu_s = m.sliding_friction;
  p.mu_r = m.rolling_friction;
  p.gamma_n = m.damping;
  p.gamma_t = m.damping;
  p.slip_ratio = m.sliding_friction * (2.0 - nu) / (2.0 * (1.0 - nu));
  p.dt = dt;
  return p;
}

double particle_mass(const Material& m) {
  const double r = 0.5 * m.diameter;
  return m.density * 4.0 / 3.0 * std::numbers::pi * r * r * r;
}

double rayleigh_time_step(const Material& m) {
  const double g = m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
  return std::numbers::pi * 0.5 * m.diameter * std::sqrt(m.density / g) / (0.1631 * m.poisson_ratio + 0.8766);
}

HertzImpact hertz_impact(double e_star, double r_eff, double m_eff, double speed) {
  const double k = 4.0 / 3.0 * e_star * std::sqrt(r_eff);
  const double dmax = std::pow(5.0 * m_eff * speed * speed / (4.0 * k), 0.4);
  // ∫₀¹ (1 − s^a)^{-1/2} ds = Γ(1/a) Γ(1/2) / (a Γ(1/a + 1/2)), a = 5/2
  const double integral = std::tgamma(0.4) * std::tgamma(0.5) / (2.5 * std::tgamma(0.9));
  return {2.0 * integral * dmax / speed, dmax};
}

double restitution_from_damping(double gamma) {
  if (!(gamma >= 0.0)) throw std::invalid_argument("damping must be >= 0");
  const double c = std::sqrt(4.5) * gamma;
  auto acc = [c](double s, double v) {
    const double sp = s > 0.0 ? s : 0.0;
    return -sp * std::sqrt(sp) - c * std::sqrt(std::sqrt(sp)) * v;
  };
  double s = 0.0, v = 1.0;
  const double h = 2.0e-5;  // the undamped contact lasts τ ≈ 3.2
  for (int it = 0; it < 10'000'000; ++it) {
    const double k1s = v, k1v = acc(s, v);
    const double k2s = v + 0.5 * h * k1v, k2v = acc(s + 0.5 * h * k1s, v + 0.5 * h * k1v);
    const double k3s = v + 0.5 * h * k2v, k3v = acc(s + 0.5 * h * k2s, v + 0.5 * h * k2v);
    const double k4s = v + h * k3v, k4v = acc(s + h * k3s, v + h * k3v);
    const double s_new = s + h / 6.0 * (k1s + 2 * k2s + 2 * k3s + k4s);
    const double v_new = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (s_new <= 0.0 && it > 0) {
      // linear interpolation of v to the crossing s = 0
      const double frac = s / (s - s_new);
      return -(v + frac * (v_new - v));
    }
    if (v_new >= 0.0 && s_new < 1e-12 && it > 10) return 0.0;  // overdamped: never separates
    s = s_new;
    v = v_new;
  }
  return 0.0;
}

double damping_from_restitution(double e) {
  if (!(e > 0.0 && e <= 1.0)) throw std::invalid_argument("restitution must be in (0, 1]");
  if (e == 1.0) return 0.0;
  double lo = 0.0, hi = 1.0;
  while (restitution_from_damping(hi) > e) {
    hi *= 2.0;
    if (hi > 64.0) throw std::invalid_argument("restitution too small to reach with the paper's damping law");
  }
  for (int it = 0; it < 60 && hi - lo > 1e-12; ++it) {
    const double mid = 0.5 * (lo + hi);
    (restitution_from_damping(mid) > e ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace slugflow
