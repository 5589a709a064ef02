// The SIMD pair contact kernel (kernels/contact_forces_simd.hpp) against its
// scalar reference pair_contact_forces (kernels/contact_forces.hpp), particle by
// particle and entry by entry (STYLE §9), for each instruction set built, all
// four Tangential × Rolling combinations and both lists (full, and half with
// the reactions added in the chunk or by add_external_reactions); and the half list against the
// full one on a settled heap (an independent evaluation: the full list
// computes every contact a second time from the partner's side).
//
// Tolerances (the two differ only by rounding: FMA contraction and evaluation
// order inside expressions): f and τ within 1e-13 of the particle's largest
// single contact force (τ: that force times its radius), history within 1e-13
// of the entry's δt,max; contact counts, zeroed histories, and the split
// invariance of the SIMD kernel itself are exact.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>
#include <random>
#include <vector>

#include "engine/aligned.hpp"
#include "engine/contact_model.hpp"
#include "kernels/contact_forces.hpp"
#include "kernels/contact_forces_simd.hpp"
#include "simd_test_archs.hpp"
#include "test_support.hpp"

namespace slugflow {
namespace {

// Owning copies of everything the kernels read and write.
// The chunks a half list is evaluated over (as the engine's fixed blocks, of
// 37 particles here: most chunks have pairs leaving them and pairs inside them).
constexpr std::size_t kChunk = 37;

struct KernelData {
  std::size_t n = 0;
  std::vector<double> x, y, z, vx, vy, vz, wx, wy, wz, fx, fy, fz, tx, ty, tz, radius, mass, inv_mass, inv_inertia;
  std::vector<std::int32_t> offsets, neighbor, owner;
  std::vector<double> hist_x, hist_y, hist_z;
  std::vector<std::int32_t> contacts;
  std::vector<double> max_overlap;
  Box box;
  // half list: the crossing entries for chunks of kChunk and the reactions
  // (they start as garbage)
  bool half = false;
  std::vector<std::int32_t> crossing_offsets, crossing_entry, crossing_partner, crossing_slot;
  aligned_vector<PairReaction> react;
  // the float laws' copies of v, ω, 1/m, 1/I (ParticleView::f32), made by fill_f32
  std::vector<float> f32;
  void fill_f32() {
    f32.resize(8 * n);
    const std::vector<double>* from[8] = {&vx, &vy, &vz, &wx, &wy, &wz, &inv_mass, &inv_inertia};
    for (std::size_t f = 0; f < 8; ++f)
      for (std::size_t i = 0; i < n; ++i) f32[f * n + i] = static_cast<float>((*from[f])[i]);
  }

  // The entries' owners, from offsets (the SIMD kernel walks the entries flat).
  void index_owners() {
    owner.resize(neighbor.size());
    fill_owners(offsets.data(), n, owner.data());
  }
  // Makes this a half list of its own entries: crossing entries and reactions.
  void make_half() {
    half = true;
    NeighborList l;
    l.offsets = offsets, l.neighbor = neighbor, l.owner = owner;
    l.chunk = kChunk;
    l.index_partners(n);
    crossing_offsets = l.crossing_offsets, crossing_entry = l.crossing_entry, crossing_partner = l.crossing_partner;
    crossing_slot = l.crossing_slot;
    const double junk = 12345.0;  // stamp included: a stale line of another evaluation
    react.assign(crossing_entry.size(), PairReaction{junk, junk, junk, junk, junk, junk, junk, junk});
  }

  void resize(std::size_t count) {
    n = count;
    for (auto* v : {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty, &tz, &radius, &mass, &inv_mass,
                    &inv_inertia, &max_overlap})
      v->assign(n, 0.0);
    contacts.assign(n, -1);
    // outputs start as garbage: the kernels must overwrite them
    for (auto* v : {&fx, &fy, &fz, &tx, &ty, &tz, &max_overlap}) std::fill(v->begin(), v->end(), 12345.0);
  }
  ParticleView view() {
    return {n,
            x.data(),
            y.data(),
            z.data(),
            vx.data(),
            vy.data(),
            vz.data(),
            wx.data(),
            wy.data(),
            wz.data(),
            fx.data(),
            fy.data(),
            fz.data(),
            tx.data(),
            ty.data(),
            tz.data(),
            radius.data(),
            mass.data(),
            inv_mass.data(),
            inv_inertia.data(),
            f32.empty() ? nullptr : f32.data(),
            n};
  }
  NeighborView list() {
    NeighborView v{offsets.data(), neighbor.data(), owner.data(), hist_x.data(), hist_y.data(), hist_z.data()};
    if (half)
      v.reactions = {react.data(),
                     crossing_offsets.data(),
                     crossing_entry.data(),
                     crossing_partner.data(),
                     crossing_slot.data(),
                     kChunk,
                     stamp};
    return v;
  }
  double stamp = 1.0;  // the evaluation's reaction stamp (PairReactionView)
  ContactDiagnosticsView diag() { return {contacts.data(), max_overlap.data()}; }

  Vec3d separation(std::size_t i, std::size_t j) const {
    return box.min_image(Vec3d{x[j] - x[i], y[j] - y[i], z[j] - z[i]});
  }
  double overlap(std::size_t i, std::size_t k) const {
    const std::size_t j = static_cast<std::size_t>(neighbor[k]);
    return radius[i] + radius[j] - std::sqrt(norm2(separation(i, j)));
  }
};

using PairKernel = void (*)(ParticleView, NeighborView, const Box&, const ContactParams&, std::size_t, std::size_t,
                            ContactDiagnosticsView);

// The largest single contact force on each particle: the scalar kernel over
// one list entry at a time (offsets edited around i), on a copy of the history;
// for a half list also at the entry's partner.
template <class Tangential, class Rolling>
std::vector<double> largest_contact_force(const KernelData& in, const ContactParams& cp) {
  KernelData d = in;
  d.half = false;
  std::vector<double> out(d.n, 0.0);
  for (std::size_t i = 0; i < d.n; ++i) {
    for (std::int32_t k = in.offsets[i]; k < in.offsets[i + 1]; ++k) {
      d.offsets[i] = k;
      d.offsets[i + 1] = k + 1;
      pair_contact_forces<Tangential, Rolling>(d.view(), d.list(), d.box, cp, i, i + 1, d.diag());
      const double f = std::sqrt(d.fx[i] * d.fx[i] + d.fy[i] * d.fy[i] + d.fz[i] * d.fz[i]);
      out[i] = std::max(out[i], f);
      if (in.half)
        out[static_cast<std::size_t>(in.neighbor[k])] = std::max(out[static_cast<std::size_t>(in.neighbor[k])], f);
      d.hist_x[k] = in.hist_x[k], d.hist_y[k] = in.hist_y[k], d.hist_z[k] = in.hist_z[k];
    }
    d.offsets[i] = in.offsets[i];
    d.offsets[i + 1] = in.offsets[i + 1];
  }
  return out;
}

// A half list is evaluated as the engine does (engine/dem.cpp): the pair kernel
// over chunks of kChunk particles, then add_external_reactions over the same
// chunks; `reverse` runs the chunks of both passes in the opposite order.
template <class Kernel>
void half_list_forces(KernelData& d, Kernel kernel, bool reverse = false) {
  constexpr std::size_t chunk = kChunk;
  const std::size_t chunks = (d.n + chunk - 1) / chunk;
  auto range = [&](std::size_t c) {
    const std::size_t at = reverse ? chunks - 1 - c : c;
    return std::pair{at * chunk, std::min(d.n, (at + 1) * chunk)};
  };
  for (std::size_t c = 0; c < chunks; ++c) kernel(range(c).first, range(c).second);
  for (std::size_t c = 0; c < chunks; ++c)
    add_external_reactions(d.view(), d.list(), range(c).first, range(c).second, d.diag());
}
template <class Tangential, class Rolling>
void scalar_forces(KernelData& d, const ContactParams& cp) {
  if (d.half)
    half_list_forces(d, [&](std::size_t b, std::size_t e) {
      pair_contact_forces<Tangential, Rolling, HalfList>(d.view(), d.list(), d.box, cp, b, e, d.diag());
    });
  else
    pair_contact_forces<Tangential, Rolling, FullList>(d.view(), d.list(), d.box, cp, 0, d.n, d.diag());
}
// A full list over [begin, end) in one call; a half list over all chunks.
// Laws: the scalar of the law pass (float: kernels.pair_precision = "float").
// LawBatches: the double law pass's batches per step (kernels/twin_batch.hpp).
// Sizes: PerParticleSizes, or OneSize (every particle of particle 0's size).
template <class Arch, class Tangential, class Rolling, class Laws = double,
          std::size_t LawBatches = simd_detail::kLawBatches, class Sizes = PerParticleSizes>
void simd_forces(KernelData& d, const ContactParams& cp, std::size_t begin, std::size_t end, bool reverse = false) {
  if constexpr (std::is_same_v<Laws, float>) d.fill_f32();
  if (d.half)
    half_list_forces(
        d,
        [&](std::size_t b, std::size_t e) {
          pair_contact_forces_simd<Arch, Tangential, Rolling, HalfList, Laws, LawBatches, Sizes>(
              d.view(), d.list(), d.box, cp, b, e, d.diag());
        },
        reverse);
  else
    pair_contact_forces_simd<Arch, Tangential, Rolling, FullList, Laws, LawBatches, Sizes>(d.view(), d.list(), d.box,
                                                                                           cp, begin, end, d.diag());
}

// One particle's contact count, largest overlap (1e-13 relative), force and
// torque (within tol_f, tol_t) of `got` against `want`.
void expect_particle_matches(const KernelData& got, const KernelData& want, std::size_t i, double tol_f,
                             double tol_t) {
  EXPECT_EQ(got.contacts[i], want.contacts[i]) << "particle " << i;
  EXPECT_NEAR(got.max_overlap[i], want.max_overlap[i], 1e-13 * want.max_overlap[i]) << "particle " << i;
  EXPECT_NEAR(got.fx[i], want.fx[i], tol_f) << "particle " << i;
  EXPECT_NEAR(got.fy[i], want.fy[i], tol_f) << "particle " << i;
  EXPECT_NEAR(got.fz[i], want.fz[i], tol_f) << "particle " << i;
  EXPECT_NEAR(got.tx[i], want.tx[i], tol_t) << "particle " << i;
  EXPECT_NEAR(got.ty[i], want.ty[i], tol_t) << "particle " << i;
  EXPECT_NEAR(got.tz[i], want.tz[i], tol_t) << "particle " << i;
}

// Scalar reference vs the SIMD kernel on copies of `in`, particle by particle
// (and for a half list the stored reactions entry by entry); f and τ within
// `rel` of their scales (above), the history within `rel_history` (default:
// rel) of δt,max, the overlaps within 1e-13 (computed in double by both).
template <class Arch, class Tangential, class Rolling, class Laws = double>
void expect_matches_reference(const KernelData& in, const ContactParams& cp, const char* what, double rel = 1e-13,
                              double rel_history = 0) {
  if (rel_history == 0) rel_history = rel;
  SCOPED_TRACE(what);
  SCOPED_TRACE(in.half ? "half list" : "full list");
  KernelData ref = in, simd = in;
  scalar_forces<Tangential, Rolling>(ref, cp);
  simd_forces<Arch, Tangential, Rolling, Laws>(simd, cp, 0, simd.n);
  const std::vector<double> scale = largest_contact_force<Tangential, Rolling>(in, cp);
  std::int64_t touching = 0;
  int failures = 0;
  double worst_force = 0, worst_history = 0;  // float laws: the largest errors, relative to their tolerances' scales
  for (std::size_t i = 0; i < in.n && failures < 20; ++i) {
    // float laws: each of the particle's contacts rounds on its own, so the sum's bound grows with their count
    const double sum_of = std::is_same_v<Laws, float> ? std::max(1, static_cast<int>(ref.contacts[i])) : 1.0;
    const double tol_f = rel * sum_of * scale[i], tol_t = rel * sum_of * scale[i] * in.radius[i];
    if constexpr (std::is_same_v<Laws, float>)
      for (const auto& [a, b] : {std::pair{simd.fx[i], ref.fx[i]}, {simd.fy[i], ref.fy[i]}, {simd.fz[i], ref.fz[i]}})
        worst_force = std::max(worst_force, std::abs(a - b) / (sum_of * scale[i]));
    const int before = ::testing::Test::HasFailure() ? 1 : 0;
    ASSERT_EQ(simd.contacts[i], ref.contacts[i]) << "particle " << i;
    touching += ref.contacts[i];
    expect_particle_matches(simd, ref, i, tol_f, tol_t);
    for (std::int32_t k = in.offsets[i]; k < in.offsets[i + 1]; ++k) {
      const double ov = in.overlap(i, static_cast<std::size_t>(k));
      if (ov <= 0) {  // apart: zeroed by both (Mindlin), untouched by both (no history)
        EXPECT_EQ(simd.hist_x[k], ref.hist_x[k]) << "entry " << k;
        EXPECT_EQ(simd.hist_y[k], ref.hist_y[k]) << "entry " << k;
        EXPECT_EQ(simd.hist_z[k], ref.hist_z[k]) << "entry " << k;
        if (Tangential::uses_history) {
          EXPECT_EQ(ref.hist_x[k], 0.0);
        }
        continue;
      }
      const double tol_h = rel_history * cp.slip_ratio * ov;
      if constexpr (std::is_same_v<Laws, float>)
        worst_history = std::max({worst_history, std::abs(simd.hist_x[k] - ref.hist_x[k]) / (cp.slip_ratio * ov),
                                  std::abs(simd.hist_y[k] - ref.hist_y[k]) / (cp.slip_ratio * ov),
                                  std::abs(simd.hist_z[k] - ref.hist_z[k]) / (cp.slip_ratio * ov)});
      EXPECT_NEAR(simd.hist_x[k], ref.hist_x[k], tol_h) << "entry " << k;
      EXPECT_NEAR(simd.hist_y[k], ref.hist_y[k], tol_h) << "entry " << k;
      EXPECT_NEAR(simd.hist_z[k], ref.hist_z[k], tol_h) << "entry " << k;
    }
    if (in.half)  // the stored reactions: the entries whose partner leaves the owner's chunk
      for (std::int32_t k = in.offsets[i]; k < in.offsets[i + 1]; ++k) {
        const double ov = in.overlap(i, static_cast<std::size_t>(k));
        const std::size_t j = static_cast<std::size_t>(in.neighbor[k]);
        const std::int32_t slot = in.crossing_slot[k];
        if (j / kChunk == i / kChunk) {  // inside: no line
          EXPECT_EQ(slot, -1) << "entry " << k;
          continue;
        }
        ASSERT_GE(slot, 0) << "entry " << k;
        const PairReaction &s = simd.react[slot], &r = ref.react[slot];
        if (ov <= 0) {  // apart: the line untouched by both (the junk of `in`, whose stamp is not this one)
          EXPECT_EQ(r.stamp, 12345.0) << "entry " << k;
          EXPECT_EQ(std::memcmp(&s, &r, sizeof s), 0) << "entry " << k;
          continue;
        }
        EXPECT_EQ(r.stamp, 1.0) << "entry " << k;  // the evaluation's stamp (PairReactionView's default)
        EXPECT_EQ(s.stamp, 1.0) << "entry " << k;
        const double tol_tj = rel * scale[i] * in.radius[static_cast<std::size_t>(in.neighbor[k])];
        EXPECT_NEAR(s.overlap, r.overlap, 1e-13 * r.overlap) << "entry " << k;
        EXPECT_NEAR(s.fx, r.fx, tol_f) << "entry " << k;
        EXPECT_NEAR(s.fy, r.fy, tol_f) << "entry " << k;
        EXPECT_NEAR(s.fz, r.fz, tol_f) << "entry " << k;
        EXPECT_NEAR(s.tx, r.tx, tol_tj) << "entry " << k;
        EXPECT_NEAR(s.ty, r.ty, tol_tj) << "entry " << k;
        EXPECT_NEAR(s.tz, r.tz, tol_tj) << "entry " << k;
      }
    if (::testing::Test::HasFailure() && !before) ++failures;
  }
  EXPECT_GT(touching, 0);
  if constexpr (std::is_same_v<Laws, float>)
    std::printf("float laws, %s: largest force error %.3g, history error %.3g (relative)\n",
                in.half ? "half list" : "full list", worst_force, worst_history);
}

// Full list: the SIMD kernel over [0, n) in one call and split at random
// points. Half list: the chunks (whose bounds set the order of the sums, as
// in the engine) run forwards and backwards. Bitwise equal either way.
template <class Arch, class Tangential, class Rolling, class Laws = double>
void expect_split_invariant(const KernelData& in, const ContactParams& cp, std::mt19937_64& rng) {
  KernelData whole = in, split = in;
  simd_forces<Arch, Tangential, Rolling, Laws>(whole, cp, 0, whole.n);
  if (in.half) {
    simd_forces<Arch, Tangential, Rolling, Laws>(split, cp, 0, split.n, true);
  } else {
    std::vector<std::size_t> cuts{0, in.n};
    std::uniform_int_distribution<std::size_t> u(0, in.n);
    for (int c = 0; c < 7; ++c) cuts.push_back(u(rng));
    std::sort(cuts.begin(), cuts.end());
    for (std::size_t c = 0; c + 1 < cuts.size(); ++c)  // any order of the pieces
      simd_forces<Arch, Tangential, Rolling, Laws>(split, cp, cuts[cuts.size() - 2 - c], cuts[cuts.size() - 1 - c]);
  }
  auto same = [](const std::vector<double>& a, const std::vector<double>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
  };
  EXPECT_TRUE(same(whole.fx, split.fx) && same(whole.fy, split.fy) && same(whole.fz, split.fz));
  EXPECT_TRUE(same(whole.tx, split.tx) && same(whole.ty, split.ty) && same(whole.tz, split.tz));
  EXPECT_TRUE(same(whole.hist_x, split.hist_x) && same(whole.hist_y, split.hist_y) &&
              same(whole.hist_z, split.hist_z));
  EXPECT_TRUE(same(whole.max_overlap, split.max_overlap));
  EXPECT_TRUE(whole.contacts == split.contacts);
  EXPECT_TRUE(whole.react.size() == split.react.size() &&
              (whole.react.empty() ||  // (memcmp of a null pointer is undefined even for 0 bytes)
               std::memcmp(whole.react.data(), split.react.data(), whole.react.size() * sizeof(PairReaction)) == 0));
}

// ---- (a) random configurations built by hand -----------------------------------
// 160 paper particles (radius ± 10 %) uniformly in a periodic 2 cm box, so ~5
// partners touch each and the minimum image is exercised. Lists: the nearest
// partners mixed with random far ones, in random order, with lengths 0, 1,
// W−1, W, W+1, 2W±1, 15, ... and one list longer than the SIMD kernel's buffer.
// A fifth of the particles are at rest (zero relative velocity and spin: the
// zero-length guards), two are held fixed (m_ij and inertia guards; with
// `one_size`, every particle has the same radius and none is fixed). History:
// random directions (off the tangent plane) of length 0 to 2 δt,max (sliding),
// some exactly along n̂ (nothing left after the rotation).
KernelData random_configuration(std::size_t width, const ContactParams& cp, std::mt19937_64& rng,
                                bool one_size = false) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  KernelData d;
  const std::size_t n = 160;
  d.resize(n);
  const double len = 0.02, lo[3] = {-0.01, 0.0, 0.01}, lens[3] = {len, len, len};
  const bool per[3] = {true, true, true};
  d.box = make_box(lo, lens, per);
  const double r0 = 2e-3, rho = 922.0;
  for (std::size_t i = 0; i < n; ++i) {
    d.x[i] = lo[0] + len * u01(rng);
    d.y[i] = lo[1] + len * u01(rng);
    d.z[i] = lo[2] + len * u01(rng);
    d.radius[i] = r0 * (1.0 + (one_size ? 0.0 : 0.1) * u(rng));
    d.mass[i] = rho * 4.0 / 3.0 * M_PI * std::pow(d.radius[i], 3);
    d.inv_mass[i] = 1.0 / d.mass[i];
    d.inv_inertia[i] = 1.0 / (0.4 * d.mass[i] * d.radius[i] * d.radius[i]);
    if (i % 5 != 0) {  // else at rest
      d.vx[i] = u(rng), d.vy[i] = u(rng), d.vz[i] = u(rng);
      d.wx[i] = 200 * u(rng), d.wy[i] = 200 * u(rng), d.wz[i] = 200 * u(rng);
    }
  }
  for (std::size_t i : {7u, 8u}) {  // held fixed
    if (one_size) break;
    d.inv_mass[i] = d.inv_inertia[i] = 0.0;
    d.vx[i] = d.vy[i] = d.vz[i] = d.wx[i] = d.wy[i] = d.wz[i] = 0.0;
  }
  // and touching (1/m_i + 1/m_j = 0: m_ij falls back to m_i)
  d.x[8] = d.x[7] + 0.9 * (d.radius[7] + d.radius[8]), d.y[8] = d.y[7], d.z[8] = d.z[7];
  if (d.x[8] >= lo[0] + len) d.x[8] -= len;
  const std::size_t W = width;
  const std::size_t lengths[] = {0, 1, W - 1, W, W + 1, 2 * W - 1, 2 * W, 2 * W + 1, 15, 3, 12, 2};
  d.offsets.assign(1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<std::size_t> others;
    for (std::size_t j = 0; j < n; ++j)
      if (j != i) others.push_back(j);
    std::sort(others.begin(), others.end(), [&](std::size_t a, std::size_t b) {
      return norm2(d.separation(i, a)) < norm2(d.separation(i, b));
    });
    std::vector<std::size_t> list;
    if (i == 3) {  // longer than the kernel's buffer (192 contacts): repeats partners
      for (std::size_t m = 0; m < 5 * 192 + 5; ++m) list.push_back(others[m % 12]);  // ~400 touch
    } else {
      const std::size_t count = lengths[i % std::size(lengths)];
      const std::size_t near = (count * 2) / 3;
      for (std::size_t m = 0; m < near; ++m) list.push_back(others[m]);
      std::uniform_int_distribution<std::size_t> pick(near, others.size() - 1);
      while (list.size() < count) list.push_back(others[pick(rng)]);
      std::shuffle(list.begin(), list.end(), rng);
    }
    if (i == 7 && std::find(list.begin(), list.end(), 8u) == list.end()) list.push_back(8);  // fixed–fixed
    for (std::size_t j : list) {
      d.neighbor.push_back(static_cast<std::int32_t>(j));
      const Vec3d sep = d.separation(i, j);
      const double ov = d.radius[i] + d.radius[j] - std::sqrt(norm2(sep));
      const double dt_max = cp.slip_ratio * std::max(ov, 1e-6);
      Vec3d h{u(rng), u(rng), u(rng)};
      const double kind = u01(rng);
      if (kind < 0.15) {
        h = {0, 0, 0};
      } else if (kind < 0.25) {
        h = sep;  // along n̂
      }
      const double hl = std::sqrt(norm2(h));
      const double target = 2.0 * dt_max * u01(rng);
      if (hl > 0) h = (target / hl) * h;
      d.hist_x.push_back(h.x), d.hist_y.push_back(h.y), d.hist_z.push_back(h.z);
    }
    d.offsets.push_back(static_cast<std::int32_t>(d.neighbor.size()));
  }
  d.index_owners();
  return d;
}

// ---- (b) a settled heap produced by the engine -----------------------------------
// 600 paper particles poured into a 0.1 m × 0.013 m section between z walls,
// settled at Δt = 1e-5 s for 0.15 s (made once per process).
const KernelData& settled_heap() {
  static const KernelData heap = [] {
    const Scene scene =
        test::test_scene({"domain.length=[0.1, 0.013, 0.06]", "domain.periodic=[true, true, false]",
                          "walls[1].position=0.06", "physics.gravity=true", "time.dt=1e-5"},
                         test::z_walls + "[[insert]]\nregion = \"layer\"\nheight = 0.06\ncount = 600\n");
    Scene full = scene;
    full.half_list = false;  // each pair from both sides: half_of() below derives the half list
    DemSystem dem(full);
    dem.run_steps(15000);
    KernelData d;
    const ParticleStore& p = dem.particles();
    d.resize(p.size());
    auto copy = [](std::vector<double>& to, const auto& from) { to.assign(from.begin(), from.end()); };
    copy(d.x, p.x), copy(d.y, p.y), copy(d.z, p.z), copy(d.vx, p.vx), copy(d.vy, p.vy), copy(d.vz, p.vz);
    copy(d.wx, p.wx), copy(d.wy, p.wy), copy(d.wz, p.wz);
    copy(d.radius, p.radius), copy(d.mass, p.mass), copy(d.inv_mass, p.inv_mass), copy(d.inv_inertia, p.inv_inertia);
    const NeighborList& nl = dem.neighbor_list();
    d.offsets = nl.offsets, d.neighbor = nl.neighbor, d.owner = nl.owner;
    copy(d.hist_x, nl.hist_x), copy(d.hist_y, nl.hist_y), copy(d.hist_z, nl.hist_z);
    d.box = dem.box();
    return d;
  }();
  return heap;
}

// The half list of a full one: the entries with j > i, with their history.
KernelData half_of(const KernelData& full) {
  KernelData h = full;
  h.neighbor.clear(), h.hist_x.clear(), h.hist_y.clear(), h.hist_z.clear();
  h.offsets.assign(1, 0);
  for (std::size_t i = 0; i < full.n; ++i) {
    for (std::int32_t k = full.offsets[i]; k < full.offsets[i + 1]; ++k) {
      if (static_cast<std::size_t>(full.neighbor[k]) <= i) continue;
      h.neighbor.push_back(full.neighbor[k]);
      h.hist_x.push_back(full.hist_x[k]), h.hist_y.push_back(full.hist_y[k]), h.hist_z.push_back(full.hist_z[k]);
    }
    h.offsets.push_back(static_cast<std::int32_t>(h.neighbor.size()));
  }
  h.index_owners();
  h.make_half();
  return h;
}

ContactParams paper_params() { return derive_contact_params(Material{}, 2.5e-6); }

template <class Arch>
class ContactSimd : public ::testing::Test {};

using Archs = test::BuiltArchs;
TYPED_TEST_SUITE(ContactSimd, Archs);

template <class Arch, class Tangential, class Rolling, class Laws = double>
void check_random(std::uint64_t seed, const char* what, double rel = 1e-13) {
  std::mt19937_64 rng(seed);
  const ContactParams cp = paper_params();
  for (int trial = 0; trial < 4; ++trial) {
    KernelData d = random_configuration(xsimd::batch<double, Arch>::size, cp, rng);
    expect_matches_reference<Arch, Tangential, Rolling, Laws>(d, cp, what, rel, 10 * rel);
    expect_split_invariant<Arch, Tangential, Rolling, Laws>(d, cp, rng);
    d.make_half();  // the same entries as pairs evaluated once, reactions to the partner
    expect_matches_reference<Arch, Tangential, Rolling, Laws>(d, cp, what, rel, 10 * rel);
    expect_split_invariant<Arch, Tangential, Rolling, Laws>(d, cp, rng);
  }
}

TYPED_TEST(ContactSimd, RandomMindlinRolling) {
  check_random<TypeParam, MindlinTangential, ConstantTorqueRolling>(11, "Mindlin + rolling");
}
TYPED_TEST(ContactSimd, RandomMindlinNoRolling) {
  check_random<TypeParam, MindlinTangential, NoRolling>(12, "Mindlin, no rolling");
}
TYPED_TEST(ContactSimd, RandomNoHistoryRolling) {
  check_random<TypeParam, NoHistoryTangential, ConstantTorqueRolling>(13, "no history + rolling");
}
TYPED_TEST(ContactSimd, RandomNoHistoryNoRolling) {
  check_random<TypeParam, NoHistoryTangential, NoRolling>(14, "no history, no rolling");
}

// The random configuration with only the first entry of every third
// particle: W consecutive entries, and the contacts among them, belong to
// owners more than W apart, so the kernel reads the owners' fields by gather
// (OwnerRows' fallback) instead of one row of W particles.
template <class Arch, class Tangential, class Rolling, class Laws = double>
void check_sparse(std::uint64_t seed, const char* what, double rel = 1e-13) {
  constexpr std::size_t W = xsimd::batch<double, Arch>::size;
  std::mt19937_64 rng(seed);
  const ContactParams cp = paper_params();
  const KernelData dense = random_configuration(W, cp, rng);
  KernelData d = dense;
  d.neighbor.clear(), d.hist_x.clear(), d.hist_y.clear(), d.hist_z.clear();
  d.offsets.assign(1, 0);
  for (std::size_t i = 0; i < dense.n; ++i) {
    const std::int32_t k = dense.offsets[i];
    if (i % 3 == 0 && k < dense.offsets[i + 1]) {
      d.neighbor.push_back(dense.neighbor[k]);
      d.hist_x.push_back(dense.hist_x[k]), d.hist_y.push_back(dense.hist_y[k]), d.hist_z.push_back(dense.hist_z[k]);
    }
    d.offsets.push_back(static_cast<std::int32_t>(d.neighbor.size()));
  }
  d.index_owners();
  ASSERT_GT(d.neighbor.size(), 3 * W);
  expect_matches_reference<Arch, Tangential, Rolling, Laws>(d, cp, what, rel, 10 * rel);
  expect_split_invariant<Arch, Tangential, Rolling, Laws>(d, cp, rng);
  d.make_half();
  expect_matches_reference<Arch, Tangential, Rolling, Laws>(d, cp, what, rel, 10 * rel);
  expect_split_invariant<Arch, Tangential, Rolling, Laws>(d, cp, rng);
}

TYPED_TEST(ContactSimd, SparseListMindlinRolling) {
  check_sparse<TypeParam, MindlinTangential, ConstantTorqueRolling>(15, "sparse, Mindlin + rolling");
}

template <class Arch, class Tangential, class Rolling, class Laws = double>
void check_heap(const char* what, double rel = 1e-13) {
  const ContactParams cp = paper_params();
  const KernelData& d = settled_heap();
  expect_matches_reference<Arch, Tangential, Rolling, Laws>(d, cp, what, rel, 10 * rel);
  std::mt19937_64 rng(5);
  expect_split_invariant<Arch, Tangential, Rolling, Laws>(d, cp, rng);
  const KernelData h = half_of(d);
  expect_matches_reference<Arch, Tangential, Rolling, Laws>(h, cp, what, rel, 10 * rel);
  expect_split_invariant<Arch, Tangential, Rolling, Laws>(h, cp, rng);
}

// The half list against the full list on the settled heap, scalar kernels: the
// full list evaluates each contact again from the partner's side, with the
// partner's own history (the engine integrated it separately: −δt of i's to
// rounding), so f_j = −f_i and the torques hold only to rounding. Tolerance
// 1e-12 of the particle's largest single contact force (τ: times its radius).
template <class Tangential, class Rolling>
void expect_half_equals_full(const KernelData& in, const char* what) {
  SCOPED_TRACE(what);
  const ContactParams cp = paper_params();
  KernelData full = in, half = half_of(in);
  ASSERT_GT(half.neighbor.size(), 0u);
  ASSERT_EQ(2 * half.neighbor.size(), full.neighbor.size()) << "the full list must be symmetric";
  scalar_forces<Tangential, Rolling>(full, cp);
  scalar_forces<Tangential, Rolling>(half, cp);
  const std::vector<double> scale = largest_contact_force<Tangential, Rolling>(in, cp);
  std::int64_t touching = 0;
  for (std::size_t i = 0; i < full.n; ++i) {
    const double tol_f = 1e-12 * scale[i], tol_t = tol_f * full.radius[i];
    ASSERT_EQ(half.contacts[i], full.contacts[i]) << "particle " << i;
    touching += full.contacts[i];
    expect_particle_matches(half, full, i, tol_f, tol_t);
  }
  EXPECT_GT(touching, static_cast<std::int64_t>(3 * full.n));  // ~4.6 (heap), ~5 (random) contacts each
}

// The random configuration's particles (radii ± 10 %: unequal lever arms and
// rolling diameters, which a monodisperse heap cannot tell apart) with a
// symmetric full list: every pair within R_i + R_j + 0.5 mm at both particles,
// the mirror entry holding exactly −δt.
KernelData polydisperse_symmetric(std::mt19937_64& rng) {
  const ContactParams cp = paper_params();
  KernelData d = random_configuration(8, cp, rng);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::map<std::pair<std::size_t, std::size_t>, Vec3d> history;
  d.neighbor.clear(), d.hist_x.clear(), d.hist_y.clear(), d.hist_z.clear();
  d.offsets.assign(1, 0);
  for (std::size_t i = 0; i < d.n; ++i) {
    for (std::size_t j = 0; j < d.n; ++j) {
      const double cut = d.radius[i] + d.radius[j] + 5e-4;
      if (j == i || norm2(d.separation(i, j)) >= cut * cut) continue;
      Vec3d h;
      if (i < j) {
        // up to ~1 % of a typical δt,max here (δn ~ 0.8 mm): sticking, with
        // sliding only in grazing contacts; the random list covers sliding
        h = 1e-6 * Vec3d{u(rng), u(rng), u(rng)};
        history[{i, j}] = h;
      } else {
        h = -1.0 * history.at({j, i});
      }
      d.neighbor.push_back(static_cast<std::int32_t>(j));
      d.hist_x.push_back(h.x), d.hist_y.push_back(h.y), d.hist_z.push_back(h.z);
    }
    d.offsets.push_back(static_cast<std::int32_t>(d.neighbor.size()));
  }
  d.index_owners();
  return d;
}

TEST(ContactHalfList, EqualsFullList) {
  std::mt19937_64 rng(21);
  const KernelData random = polydisperse_symmetric(rng);
  for (const KernelData* d : {&settled_heap(), &random}) {
    SCOPED_TRACE(d == &random ? "polydisperse random" : "settled heap");
    expect_half_equals_full<MindlinTangential, ConstantTorqueRolling>(*d, "Mindlin + rolling");
    expect_half_equals_full<MindlinTangential, NoRolling>(*d, "Mindlin, no rolling");
    expect_half_equals_full<NoHistoryTangential, ConstantTorqueRolling>(*d, "no history + rolling");
  }
}

// A crossing pair that separates leaves its reaction line, with the stamp of
// the evaluation that wrote it; the next evaluation (the next stamp) must add
// nothing for it. The random half list is evaluated (stamp 1), every radius
// shrinks by a quarter of the median crossing overlap (so that about half of
// the touching crossing pairs separate), and the next evaluation (stamp 2) on
// those stale lines must give the bits of an evaluation on fresh lines; for
// the scalar reference and the SIMD kernel.
TYPED_TEST(ContactSimd, HalfListSkipsTheReactionLinesOfEarlierEvaluations) {
  if (!test::cpu_runs<TypeParam>()) GTEST_SKIP() << "this CPU lacks the instruction set";
  std::mt19937_64 rng(41);
  const ContactParams cp = paper_params();
  KernelData first = random_configuration(xsimd::batch<double, TypeParam>::size, cp, rng);
  first.make_half();
  std::vector<double> crossing_overlaps;
  for (std::size_t i = 0; i < first.n; ++i)
    for (std::int32_t k = first.offsets[i]; k < first.offsets[i + 1]; ++k)
      if (first.crossing_slot[k] >= 0 && first.overlap(i, static_cast<std::size_t>(k)) > 0)
        crossing_overlaps.push_back(first.overlap(i, static_cast<std::size_t>(k)));
  ASSERT_GT(crossing_overlaps.size(), 20u);
  std::nth_element(crossing_overlaps.begin(), crossing_overlaps.begin() + crossing_overlaps.size() / 2,
                   crossing_overlaps.end());
  const double shrink = 0.25 * crossing_overlaps[crossing_overlaps.size() / 2];
  for (const bool simd : {false, true}) {
    SCOPED_TRACE(simd ? "SIMD" : "scalar");
    auto evaluate = [&](KernelData& d) {
      if (simd)
        simd_forces<TypeParam, MindlinTangential, ConstantTorqueRolling>(d, cp, 0, d.n);
      else
        scalar_forces<MindlinTangential, ConstantTorqueRolling>(d, cp);
    };
    KernelData reused = first;
    evaluate(reused);  // stamp 1: lines for the touching crossing pairs
    for (double& r : reused.radius) r -= shrink;
    KernelData fresh = reused;  // the same state, with the junk lines of make_half
    fresh.react = first.react;
    std::size_t separated = 0;
    for (std::size_t i = 0; i < first.n; ++i)
      for (std::int32_t k = first.offsets[i]; k < first.offsets[i + 1]; ++k)
        separated += first.crossing_slot[k] >= 0 && first.overlap(i, static_cast<std::size_t>(k)) > 0 &&
                     reused.overlap(i, static_cast<std::size_t>(k)) <= 0;
    ASSERT_GT(separated, 5u) << "no stale line to skip";
    reused.stamp = fresh.stamp = 2.0;
    evaluate(reused);
    evaluate(fresh);
    for (std::size_t i = 0; i < first.n; ++i) {
      ASSERT_EQ(reused.contacts[i], fresh.contacts[i]) << "particle " << i;
      EXPECT_EQ(reused.max_overlap[i], fresh.max_overlap[i]) << "particle " << i;
      EXPECT_EQ(reused.fx[i], fresh.fx[i]) << "particle " << i;
      EXPECT_EQ(reused.fy[i], fresh.fy[i]) << "particle " << i;
      EXPECT_EQ(reused.fz[i], fresh.fz[i]) << "particle " << i;
      EXPECT_EQ(reused.tx[i], fresh.tx[i]) << "particle " << i;
      EXPECT_EQ(reused.ty[i], fresh.ty[i]) << "particle " << i;
      EXPECT_EQ(reused.tz[i], fresh.tz[i]) << "particle " << i;
    }
  }
}

TYPED_TEST(ContactSimd, SettledHeapMindlinRolling) {
  check_heap<TypeParam, MindlinTangential, ConstantTorqueRolling>("Mindlin + rolling");
}
TYPED_TEST(ContactSimd, SettledHeapMindlinNoRolling) {
  check_heap<TypeParam, MindlinTangential, NoRolling>("Mindlin, no rolling");
}
TYPED_TEST(ContactSimd, SettledHeapNoHistoryRolling) {
  check_heap<TypeParam, NoHistoryTangential, ConstantTorqueRolling>("no history + rolling");
}
TYPED_TEST(ContactSimd, SettledHeapNoHistoryNoRolling) {
  check_heap<TypeParam, NoHistoryTangential, NoRolling>("no history, no rolling");
}

// The law pass over two interleaved batches per step (Twin, the default)
// against one batch per step: the same operations lane by lane, so the same
// bits in every output (forces, torques, counts, overlaps, histories; a half
// list's reactions are in the forces) on the random configurations (odd
// contact counts: the padded tail of 2W) and the settled heap (full buffers),
// full and half lists.
// Every output of two evaluations the same bits (a half list's reactions are in the forces).
void expect_outputs_bitwise_equal(const KernelData& one, const KernelData& other) {
  auto fields = [](const KernelData& d) {
    return std::array{&d.fx, &d.fy, &d.fz, &d.tx, &d.ty, &d.tz, &d.hist_x, &d.hist_y, &d.hist_z, &d.max_overlap};
  };
  constexpr const char* names[] = {"fx", "fy", "fz", "tx", "ty", "tz", "hist_x", "hist_y", "hist_z", "max_overlap"};
  for (std::size_t q = 0; q < std::size(names); ++q) {
    const std::vector<double>& a = *fields(one)[q];
    const std::vector<double>& b = *fields(other)[q];
    ASSERT_EQ(a.size(), b.size()) << names[q];
    EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(double))) << names[q];
  }
  EXPECT_EQ(one.contacts, other.contacts);
}
template <class Arch, class Tangential, class Rolling>
void expect_law_batches_agree(const KernelData& in, const char* what) {
  SCOPED_TRACE(what);
  SCOPED_TRACE(in.half ? "half list" : "full list");
  const ContactParams cp = paper_params();
  KernelData one = in, twin = in;
  simd_forces<Arch, Tangential, Rolling, double, 1>(one, cp, 0, one.n);
  simd_forces<Arch, Tangential, Rolling, double, 2>(twin, cp, 0, twin.n);
  expect_outputs_bitwise_equal(one, twin);
}
// check(d) on 4 random configurations (full list, then half) and the settled heap (full, half).
template <class Arch, class Check>
void on_random_and_heap(std::uint64_t seed, bool one_size, Check check) {
  std::mt19937_64 rng(seed);
  const ContactParams cp = paper_params();
  for (int trial = 0; trial < 4; ++trial) {
    KernelData d = random_configuration(xsimd::batch<double, Arch>::size, cp, rng, one_size);
    check(d);
    d.make_half();
    check(d);
  }
  check(settled_heap());
  check(half_of(settled_heap()));
}
template <class Arch, class Tangential, class Rolling>
void check_law_batches(std::uint64_t seed, const char* what) {
  on_random_and_heap<Arch>(seed, false,
                           [&](const KernelData& d) { expect_law_batches_agree<Arch, Tangential, Rolling>(d, what); });
}
TYPED_TEST(ContactSimd, TwinLawBatchesBitwiseEqualToOne) {
  check_law_batches<TypeParam, MindlinTangential, ConstantTorqueRolling>(21, "Mindlin + rolling");
  check_law_batches<TypeParam, MindlinTangential, NoRolling>(22, "Mindlin, no rolling");
  check_law_batches<TypeParam, NoHistoryTangential, ConstantTorqueRolling>(23, "no history + rolling");
  check_law_batches<TypeParam, NoHistoryTangential, NoRolling>(24, "no history, no rolling");
}

// OneSize (the particles' sizes as constants, kernels/contact_forces.hpp)
// against PerParticleSizes: the same bits in every output, on random
// configurations of one size (partners repeated, odd contact counts, sliding
// and zero histories, contacts at rest) and the engine's settled heap, full and
// half lists, all four law combinations. The per-particle kernel is the one
// tested against the scalar reference above.
template <class Arch, class Tangential, class Rolling, class Laws = double>
void expect_one_size_agrees(const KernelData& in, const char* what) {
  SCOPED_TRACE(what);
  SCOPED_TRACE(in.half ? "half list" : "full list");
  for (std::size_t i = 1; i < in.n; ++i)
    ASSERT_TRUE(in.radius[i] == in.radius[0] && in.inv_mass[i] == in.inv_mass[0] && in.inv_mass[i] > 0 &&
                in.inv_inertia[i] == in.inv_inertia[0])
        << "particle " << i << " is not of particle 0's size";
  const ContactParams cp = paper_params();
  KernelData each = in, one = in;
  simd_forces<Arch, Tangential, Rolling, Laws, simd_detail::kLawBatches, PerParticleSizes>(each, cp, 0, each.n);
  simd_forces<Arch, Tangential, Rolling, Laws, simd_detail::kLawBatches, OneSize>(one, cp, 0, one.n);
  EXPECT_GT(std::accumulate(each.contacts.begin(), each.contacts.end(), 0), 0);
  expect_outputs_bitwise_equal(each, one);
}
template <class Arch, class Tangential, class Rolling, class Laws = double>
void check_one_size(std::uint64_t seed, const char* what) {
  on_random_and_heap<Arch>(
      seed, true, [&](const KernelData& d) { expect_one_size_agrees<Arch, Tangential, Rolling, Laws>(d, what); });
}
TYPED_TEST(ContactSimd, OneSizeBitwiseEqualToPerParticleSizes) {
  check_one_size<TypeParam, MindlinTangential, ConstantTorqueRolling>(31, "Mindlin + rolling");
  check_one_size<TypeParam, MindlinTangential, NoRolling>(32, "Mindlin, no rolling");
  check_one_size<TypeParam, NoHistoryTangential, ConstantTorqueRolling>(33, "no history + rolling");
  check_one_size<TypeParam, NoHistoryTangential, NoRolling>(34, "no history, no rolling");
}

#if SLUGFLOW_FLOAT_PAIR_LAWS
// The pair kernel with its laws in single precision (kernels.pair_precision =
// "float", AVX-512 builds) against the same double scalar reference, on the
// same configurations. Exact as for double (the geometry stays double):
// contact counts, zeroed histories, overlaps and split invariance. Within
// kFloatLaws: f and τ, of the particle's largest single contact force times
// its number of contacts (each rounds on its own; τ: times the radius), and,
// within 10 kFloatLaws, the history, of δt,max. Float rounds to 2^-24 = 6e-8;
// a law has ~50 roundings, and the random configurations' histories stand far
// from the tangent plane, whose projection and rescale amplify them. Largest
// measured here (printed by each check): forces 4.5e-7, histories 2.9e-6.
constexpr double kFloatLaws = 2e-6;
class ContactSimdFloatLaws : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!test::float_pair_laws_run()) GTEST_SKIP() << "this CPU lacks AVX-512";
  }
};
TEST_F(ContactSimdFloatLaws, RandomMindlinRolling) {
  check_random<xsimd::avx512f, MindlinTangential, ConstantTorqueRolling, float>(11, "Mindlin + rolling", kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, RandomMindlinNoRolling) {
  check_random<xsimd::avx512f, MindlinTangential, NoRolling, float>(12, "Mindlin, no rolling", kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, RandomNoHistoryRolling) {
  check_random<xsimd::avx512f, NoHistoryTangential, ConstantTorqueRolling, float>(13, "no history + rolling",
                                                                                  kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, RandomNoHistoryNoRolling) {
  check_random<xsimd::avx512f, NoHistoryTangential, NoRolling, float>(14, "no history, no rolling", kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, SparseListMindlinRolling) {  // the owners by gather (OwnerRowsF32's fallback)
  check_sparse<xsimd::avx512f, MindlinTangential, ConstantTorqueRolling, float>(15, "sparse, Mindlin + rolling",
                                                                                kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, SettledHeapMindlinRolling) {
  check_heap<xsimd::avx512f, MindlinTangential, ConstantTorqueRolling, float>("Mindlin + rolling", kFloatLaws);
}
TEST_F(ContactSimdFloatLaws, SettledHeapNoHistoryNoRolling) {
  check_heap<xsimd::avx512f, NoHistoryTangential, NoRolling, float>("no history, no rolling", kFloatLaws);
}
// OneSize with the float laws: the same bits as their per-particle path (the
// constants rounded to float as the copies and the buffer's radii are).
TEST_F(ContactSimdFloatLaws, OneSizeBitwiseEqualToPerParticleSizes) {
  check_one_size<xsimd::avx512f, MindlinTangential, ConstantTorqueRolling, float>(41, "Mindlin + rolling");
  check_one_size<xsimd::avx512f, MindlinTangential, NoRolling, float>(42, "Mindlin, no rolling");
  check_one_size<xsimd::avx512f, NoHistoryTangential, ConstantTorqueRolling, float>(43, "no history + rolling");
  check_one_size<xsimd::avx512f, NoHistoryTangential, NoRolling, float>(44, "no history, no rolling");
}
#endif

}  // namespace
}  // namespace slugflow
