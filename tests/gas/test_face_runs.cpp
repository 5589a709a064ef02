// The assembly passes' vectorised fast-cell runs (engine/gas/face_runs.hpp)
// against per-cell references written from the formulas of gas_solver.cpp's
// interior() bodies: random fields, run lengths 0 … 33 (vector tails), the
// strides of an x pass (1) and of a z pass (a line of 9), each run starting
// inside a longer array so that the neighbours q ∓ st are read. Tolerance 1e-14
// relative: the same expressions, but GCC may contract a vectorised loop into
// FMAs differently from a scalar one; an offset or a swapped neighbour shows
// as an O(1) difference.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "engine/gas/face_runs.hpp"

namespace slugflow::gas {
namespace {

struct Fields {
  std::mt19937_64 rng{2026};
  std::vector<double> make(std::size_t n, double lo, double hi) {
    std::uniform_real_distribution<double> u(lo, hi);
    std::vector<double> v(n);
    for (double& x : v) x = u(rng);
    return v;
  }
};

void expect_close(const std::vector<double>& ref, const std::vector<double>& got, const char* what) {
  ASSERT_EQ(ref.size(), got.size());
  for (std::size_t i = 0; i < ref.size(); ++i)
    ASSERT_NEAR(got[i], ref[i], 1e-14 * std::max(1.0, std::abs(ref[i]))) << what << " at " << i;
}

constexpr std::size_t kStrides[] = {1, 9};
constexpr std::size_t kLengths[] = {0, 1, 7, 8, 9, 16, 17, 33};

TEST(FaceRuns, GradientEqualsTheWeightedFaceValues) {
  Fields f;
  for (std::size_t st : kStrides)
    for (std::size_t m : kLengths) {
      const std::size_t n = m + 2 * st + 4, c0 = st + 2;  // cells c0 … c0 + m − 1, both neighbours inside
      const std::vector<double> p = f.make(n, -5, 5);
      std::vector<double> w = f.make(n, 0, 2);
      for (std::size_t c = 0; c < n; c += 3) w[c] = 0.0;  // both weights 0 on some faces: the mean
      for (std::size_t c = 0; c < n; c += 6) w[c + 1 < n ? c + 1 : c] = 0.0;
      std::vector<double> ref(n, -1.0), got(n, -1.0);
      auto face = [&](std::size_t c, std::size_t nb) {
        const double wc = w[c], wn = w[nb];
        if (wc + wn > 0.0) return (wc * p[c] + wn * p[nb]) / (wc + wn);
        return 0.5 * (p[c] + p[nb]);
      };
      const double inv_h = 1.0 / 0.01;
      for (std::size_t c = c0; c < c0 + m; ++c) ref[c] = (face(c, c + st) - face(c, c - st)) * inv_h;
      runs::gradient_run(m, st, inv_h, p.data() + c0 - st, w.data() + c0 - st, got.data() + c0 - st);
      expect_close(ref, got, "gradient");
    }
}

TEST(FaceRuns, MomentumFacesAreDiffusionPlusUpwindInflow) {
  Fields f;
  for (std::size_t st : kStrides)
    for (std::size_t m : kLengths) {
      const std::size_t n = m + 2 * st + 4, c0 = st + 2;
      const std::vector<double> eps = f.make(n, 0.3, 1.0), flux = f.make(n + st, -1e-3, 1e-3);
      const double fd = 1.0e-5 * 1.3e-3 / 0.01;  // μ A / h
      std::vector<double> lo_ref(n, -1), hi_ref(n, -1), lo(n, -1), hi(n, -1);
      std::vector<double> sum_ref = f.make(n, 0, 10), sum = sum_ref;
      for (std::size_t c = c0; c < c0 + m; ++c) {  // the cell's low face is face c, its high face c + st
        const double a_lo = fd * 0.5 * (eps[c] + eps[c - st]) + std::max(flux[c], 0.0);
        const double a_hi = fd * 0.5 * (eps[c] + eps[c + st]) + std::max(-flux[c + st], 0.0);
        lo_ref[c] = a_lo, hi_ref[c] = a_hi, sum_ref[c] += a_lo + a_hi;
      }
      const double* e = eps.data() + c0;
      runs::momentum_faces_run(m, fd, e, e - st, e + st, flux.data() + c0, flux.data() + c0 + st, lo.data() + c0,
                               hi.data() + c0, sum.data() + c0);
      expect_close(lo_ref, lo, "a_low");
      expect_close(hi_ref, hi, "a_high");
      expect_close(sum_ref, sum, "a_P");
    }
}

TEST(FaceRuns, PressureCorrectionRowsHoldTheFaceCoefficientsImbalanceAndWrapColumn) {
  Fields f;
  for (bool wrap : {false, true})
    for (std::size_t st : kStrides)
      for (std::size_t m : kLengths) {
        const std::size_t n = m + st + 2;
        const std::vector<double> flux = f.make(n + st, -1e-3, 1e-3), pcoef = f.make(n + st, 0, 2e-4);
        const double hx = 0.01;
        std::vector<double> aP_ref = f.make(n, 0, 1), b0_ref = f.make(n, -1, 1), b1_ref = f.make(n, -1, 1);
        std::vector<double> aP = aP_ref, b0 = b0_ref, b1 = b1_ref, lo(n, -1), hi(n, -1), lo_ref(n, -1), hi_ref(n, -1);
        for (std::size_t c = 0; c < m; ++c) {  // low face c, high face c + st
          aP_ref[c] += pcoef[c] + pcoef[c + st];
          b0_ref[c] += flux[c + st] - flux[c];  // the outward fluxes
          if (wrap) b1_ref[c] += hx * pcoef[c] - hx * pcoef[c + st];
          lo_ref[c] = pcoef[c], hi_ref[c] = pcoef[c + st];
        }
        runs::pressure_faces_run(m, st, wrap, hx, flux.data(), pcoef.data(), aP.data(), b0.data(), b1.data(), lo.data(),
                                 hi.data());
        expect_close(aP_ref, aP, "a_P");
        expect_close(b0_ref, b0, "imbalance");
        expect_close(b1_ref, b1, "b1");
        expect_close(lo_ref, lo, "a_low");
        expect_close(hi_ref, hi, "a_high");
      }
}

TEST(FaceRuns, CorrectionAddsTheFaceCoefficientTimesThePressureCorrectionDrop) {
  Fields f;
  for (bool wrap : {false, true})
    for (std::size_t st : kStrides)
      for (std::size_t m : kLengths) {
        const std::size_t n = m + st + 2;
        const std::vector<double> pp = f.make(n, -3, 3), pcoef = f.make(n, 0, 2e-4);
        std::vector<double> ref = f.make(n, -1e-3, 1e-3), got = ref;
        const double hx = 0.01, Gp = 37.0;
        for (std::size_t c = 0; c < m; ++c)  // the cell's high face, here at index c
          ref[c] += pcoef[c] * (pp[c] - pp[c + st]) + (wrap ? pcoef[c] * hx * Gp : 0.0);
        runs::correct_run(m, st, wrap, hx, Gp, pp.data(), pcoef.data(), got.data());
        expect_close(ref, got, "flux");
      }
}

TEST(FaceRuns, RhieChowFluxIsTheInterpolatedFluxWithThePressureBracketAndHistory) {
  Fields f;
  for (bool history : {false, true})
    for (std::size_t st : kStrides)
      for (std::size_t m : kLengths) {
        const std::size_t n = m + st + 2;
        const auto eps = f.make(n, 0.3, 1), u = f.make(n, -1, 3), dc = f.make(n, 0, 1e-6), gp = f.make(n, -1e4, 1e4);
        const auto p = f.make(n, -100, 100), v0 = f.make(n, -1, 3), vk = f.make(n, -1, 3), e0 = f.make(n, 0.3, 1);
        const auto r0 = f.make(n, 0.5, 1), fn = f.make(n, -1e-3, 1e-3);
        std::vector<double> flux_ref = f.make(n, -1e-3, 1e-3), flux = flux_ref, coef_ref(n, -1), coef(n, -1);
        const double rA = 1.205 * 1.3e-3, inv_h = 100.0, relax = 0.3;
        for (std::size_t c = 0; c < m; ++c) {  // the face between c and c + st, stored at c
          const double ed = 0.5 * (eps[c] * dc[c] + eps[c + st] * dc[c + st]);
          double F = rA * 0.5 * (eps[c] * u[c] + eps[c + st] * u[c + st]) -
                     rA * ed * ((p[c + st] - p[c]) * inv_h - 0.5 * (gp[c] + gp[c + st]));
          if (history) {
            const double Fbar_n = rA * 0.5 * (e0[c] * v0[c] + e0[c + st] * v0[c + st]);
            const double Fbar_k = rA * 0.5 * (eps[c] * vk[c] + eps[c + st] * vk[c + st]);
            F += 0.5 * (r0[c] + r0[c + st]) * (fn[c] - Fbar_n) + relax * (flux_ref[c] - Fbar_k);
          }
          flux_ref[c] = F;
          coef_ref[c] = rA * ed * inv_h;
        }
        runs::rhie_chow_run(m, st, rA, inv_h, relax, history, eps.data(), u.data(), dc.data(), gp.data(), p.data(),
                            v0.data(), vk.data(), e0.data(), r0.data(), fn.data(), flux.data(), coef.data());
        // the flux sums terms of different sizes: compare at the flux scale
        for (std::size_t c = 0; c < n; ++c) ASSERT_NEAR(flux[c], flux_ref[c], 1e-13 * 1e-2) << c;
        expect_close(coef_ref, coef, "coefficient");
      }
}

// deferred_quick's x-line faces 1 … n − 3 as the scalar face loop made them:
// face q between cells q and q + 1, upwind by the sign of F, b[q] −= C and
// b[q + 1] += C in face order.
TEST(FaceRuns, QuickCorrectionsSumLikeTheFaceLoop) {
  Fields f;
  for (std::size_t n : {4, 5, 9, 12, 13, 20, 37}) {
    const std::vector<double> phi = f.make(n, -2, 3), flux = f.make(n + 1, -1e-3, 1e-3);
    std::vector<double> ref = f.make(n, -1, 1), got = ref, C(n, 0.0);
    for (std::size_t q = 1; q + 2 < n; ++q) {  // face q has flux[q + 1] (the line's face numbering)
      const double F = flux[q + 1];
      const std::size_t U = F >= 0.0 ? q : q + 1, D = F >= 0.0 ? q + 1 : q, UU = F >= 0.0 ? q - 1 : q + 2;
      const double c = F * (0.75 * phi[U] + 0.375 * phi[D] - 0.125 * phi[UU] - phi[U]);
      ref[q] -= c;
      ref[q + 1] += c;
    }
    runs::quick_corrections_run(n - 3, phi.data() + 1, flux.data() + 2, C.data());
    runs::quick_sums_run(n - 3, C.data(), got.data() + 1);
    for (std::size_t c = 0; c < n; ++c) ASSERT_NEAR(got[c], ref[c], 1e-15) << "n " << n << " cell " << c;
  }
}

}  // namespace
}  // namespace slugflow::gas
