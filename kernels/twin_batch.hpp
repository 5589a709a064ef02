#pragma once
// Two independent xsimd batches that the laws of kernels/contact_laws.hpp take
// as one scalar type T: every operation is the same operation on both halves,
// issued one after the other. Each lane still computes exactly what it computes
// in a single batch (the same operations in the same order), so a law pass over
// Twin<B> gives the same bits as two passes over B.
//
// Why: one batch of the pair laws is a chain of ~5 square roots and ~4
// divisions in sequence (|d| → n̂ → the history rescale → |δt| → √(1 − δt/δt,max)
// → c_t), and one batch's several hundred instructions fill much of the core's
// reorder window, so the next batch's independent chain starts late. With two
// batches interleaved in program order the two chains overlap inside the
// window. (That is the reading; what is measured is the result: the kernel
// 0.945x, PERFORMANCE.md, "Twin batches".)
//
// A branch of a law (`if (any(m)) x = select(m, value, x)`) runs when a lane of
// either half takes it; the other lanes discard its values, as they do in one
// batch.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <xsimd/xsimd.hpp>
#pragma GCC diagnostic pop

#include "kernels/vec3.hpp"

namespace slugflow {

template <class M>
struct TwinMask {
  M lo, hi;
  friend TwinMask operator!(const TwinMask& m) { return {!m.lo, !m.hi}; }
  friend bool any(const TwinMask& m) { return xsimd::any(m.lo | m.hi); }
  friend bool all(const TwinMask& m) { return xsimd::all(m.lo & m.hi); }
};

template <class B>
struct Twin {
  using value_type = typename B::value_type;
  using mask_type = TwinMask<typename B::batch_bool_type>;
  B lo, hi;

  Twin() = default;
  Twin(value_type v) : lo(v), hi(v) {}  // NOLINT: broadcasts implicitly, as a batch does
  Twin(const B& l, const B& h) : lo(l), hi(h) {}

  // Hidden friends, so that a double converts on either side (1.0 / len).
  friend Twin operator+(const Twin& a, const Twin& b) { return {a.lo + b.lo, a.hi + b.hi}; }
  friend Twin operator-(const Twin& a, const Twin& b) { return {a.lo - b.lo, a.hi - b.hi}; }
  friend Twin operator*(const Twin& a, const Twin& b) { return {a.lo * b.lo, a.hi * b.hi}; }
  friend Twin operator/(const Twin& a, const Twin& b) { return {a.lo / b.lo, a.hi / b.hi}; }
  friend Twin operator-(const Twin& a) { return {-a.lo, -a.hi}; }
  Twin& operator+=(const Twin& b) { return *this = *this + b; }
  Twin& operator-=(const Twin& b) { return *this = *this - b; }

  friend mask_type operator<(const Twin& a, const Twin& b) { return {a.lo < b.lo, a.hi < b.hi}; }
  friend mask_type operator>(const Twin& a, const Twin& b) { return {a.lo > b.lo, a.hi > b.hi}; }
  friend mask_type operator>=(const Twin& a, const Twin& b) { return {a.lo >= b.lo, a.hi >= b.hi}; }
  friend mask_type operator==(const Twin& a, const Twin& b) { return {a.lo == b.lo, a.hi == b.hi}; }

  friend Twin sqrt(const Twin& a) { return {xsimd::sqrt(a.lo), xsimd::sqrt(a.hi)}; }
  friend Twin abs(const Twin& a) { return {xsimd::abs(a.lo), xsimd::abs(a.hi)}; }
  friend Twin select(const mask_type& m, const Twin& a, const Twin& b) {
    return {xsimd::select(m.lo, a.lo, b.lo), xsimd::select(m.hi, a.hi, b.hi)};
  }
};

// The fused multiply-add of each half (dot() rounds as for one batch).
template <class B>
struct FusedMultiplyAdd<Twin<B>> {
  static Twin<B> apply(const Twin<B>& a, const Twin<B>& b, const Twin<B>& c) {
    return {FusedMultiplyAdd<B>::apply(a.lo, b.lo, c.lo), FusedMultiplyAdd<B>::apply(a.hi, b.hi, c.hi)};
  }
};

}  // namespace slugflow
