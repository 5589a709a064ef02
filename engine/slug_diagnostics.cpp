#include "engine/slug_diagnostics.hpp"

#include <algorithm>
#include <cmath>

#include "engine/analysis.hpp"

namespace slugflow {

SlugTracker::SlugTracker(double length_x, double area_yz, int bins, double threshold, double x_count)
    : lx_(length_x), area_(area_yz), bins_(bins), threshold_(threshold), x_count_(x_count), conc_(bins, 0.0) {}

SlugForces slug_axial_forces(const ParticleStore& p, const Slug& slug, double lx, const std::vector<double>& wall_fx,
                             double gravity) {
  SlugForces f;
  std::int64_t n = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double x = p.x[i] - lx * std::floor(p.x[i] / lx);
    const double rel = std::fmod(x - slug.tail + lx, lx);
    if (!(rel < slug.length || slug.length >= lx)) continue;
    const double weight = p.mass[i] * gravity;
    const double wall = i < wall_fx.size() ? wall_fx[i] : 0.0;
    f.fluid += p.fluid_fx[i] / weight;
    f.wall += wall / weight;
    f.particle += (p.fx[i] - wall) / weight;
    ++n;
  }
  if (n > 0) {
    f.fluid /= static_cast<double>(n);
    f.wall /= static_cast<double>(n);
    f.particle /= static_cast<double>(n);
  }
  f.total = f.fluid + f.wall + f.particle;
  return f;
}

SlugSample SlugTracker::sample(const ParticleStore& p, double t) {
  const double h = lx_ / bins_;
  std::fill(conc_.begin(), conc_.end(), 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double r = p.radius[i];
    const double x = p.x[i] - lx_ * std::floor(p.x[i] / lx_);
    const int first = static_cast<int>(std::floor((x - r) / h)), last = static_cast<int>(std::floor((x + r) / h));
    for (int b = first; b <= last; ++b) {
      const double lo = b * h;
      const int wrapped = ((b % bins_) + bins_) % bins_;
      conc_[wrapped] += sphere_slab_volume(x, r, lo, lo + h);
    }
  }
  SlugSample out;
  for (double& c : conc_) {
    c /= h * area_;
    out.max_concentration = std::max(out.max_concentration, c);
  }
  // Runs of dense slabs on the ring of bins.
  std::vector<char> dense(bins_);
  for (int b = 0; b < bins_; ++b) dense[b] = conc_[b] > threshold_;
  int start = -1;  // a light bin to start from, so no run is split at the seam
  for (int b = 0; b < bins_; ++b)
    if (!dense[b]) {
      start = b;
      break;
    }
  if (start < 0) {  // the whole period is one dense plug: no front to track
    Slug s;
    s.length = lx_;
    for (double c : conc_) s.concentration += c / bins_;
    out.slugs.push_back(s);
  } else {
    for (int k = 1; k <= bins_; ++k) {
      const int b = (start + k) % bins_;
      if (!dense[b]) continue;
      int n = 0;
      double sum = 0;
      while (dense[(b + n) % bins_] && n < bins_) {
        sum += conc_[(b + n) % bins_];
        ++n;
      }
      Slug s;
      s.tail = b * h;
      s.front = std::fmod((b + n) * h, lx_);
      s.length = n * h;
      s.concentration = sum / n;
      out.slugs.push_back(s);
      k += n - 1;
    }
  }
  // Particles inside each slug: the mean of their speeds |v_p| (eq. 16, "the
  // magnitude of particle velocity", whose ratio to the slug velocity the paper
  // plots; a review found the axial velocity taken instead).
  for (Slug& s : out.slugs) {
    double vsum = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double x = p.x[i] - lx_ * std::floor(p.x[i] / lx_);
      const double rel = std::fmod(x - s.tail + lx_, lx_);
      if (rel < s.length || s.length >= lx_) {
        vsum += std::sqrt(p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]);
        ++s.particles;
      }
    }
    s.mean_particle_velocity = s.particles > 0 ? vsum / static_cast<double>(s.particles) : 0.0;
  }
  std::sort(out.slugs.begin(), out.slugs.end(), [](const Slug& a, const Slug& b) { return a.length > b.length; });

  // Front of the largest slug, unwrapped: the step between samples is taken as
  // the shortest way round the period (a slug moves far less than Lx/2 between samples).
  const bool have_front = !out.slugs.empty() && out.slugs[0].length < lx_;
  // Crossings of x_count by unwrapped particle positions.
  double mass = 0;
  if (crossings_by_id_.size() != p.size()) crossings_by_id_.assign(p.size(), 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double xu = p.x[i] + lx_ * p.image_x[i];
    const auto k = static_cast<std::int64_t>(std::floor((xu - x_count_) / lx_));
    const auto id = static_cast<std::size_t>(p.id[i]);
    if (have_previous_) {
      mass += static_cast<double>(k - crossings_by_id_[id]) * p.mass[i];
    }
    crossings_by_id_[id] = k;
  }
  if (have_previous_ && t > prev_time_) {
    out.solid_flowrate = mass / (t - prev_time_);
    if (have_front) {
      double step = out.slugs[0].front - prev_front_;
      step -= lx_ * std::round(step / lx_);
      front_unwrapped_ += step;
      out.slug_velocity = step / (t - prev_time_);
    }
  } else if (have_front) {
    front_unwrapped_ = out.slugs[0].front;
  }
  if (have_front) prev_front_ = out.slugs[0].front;
  out.front_unwrapped = front_unwrapped_;
  prev_time_ = t;
  have_previous_ = true;
  return out;
}

}  // namespace slugflow
