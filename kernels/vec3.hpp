#pragma once
// Minimal 3-vector used inside kernels. It is templated on the scalar so the
// same expressions serve the scalar reference path (double) and the xsimd
// batches of the SIMD path (kernels/contact_forces_simd.hpp): every law is
// written once.
//
// The few operations where a scalar and a batch differ are spelled so that one
// unqualified call works for both:
//   select(m, a, b)  a where m holds, else b; m is a bool for double and an
//                    xsimd::batch_bool for a batch (found by ADL in xsimd)
//   any(m), all(m)   whether m holds in some / every lane (a bool: itself)
//   sqrt, abs        `using std::sqrt;` in the caller: std:: for double, ADL
//                    finds xsimd::sqrt / xsimd::abs for a batch
// A branch of a law is then written `if (any(m)) x = select(m, value, x);`:
// the scalar path keeps its plain branch, a batch evaluates the branch only when
// some lane takes it and blends it into the lanes that do.
#include <cmath>
#include <type_traits>

namespace slugflow {

// ---- scalar forms of the lane operations -------------------------------------
inline constexpr bool any(bool m) { return m; }
inline constexpr bool all(bool m) { return m; }
template <class T>
  requires std::is_arithmetic_v<T>
inline constexpr T select(bool m, T a, T b) {
  return m ? a : b;
}

template <class T>
struct Vec3 {
  T x, y, z;
};

// The scalar factor of a product is not deduced (std::type_identity_t), so a
// double multiplies a Vec3 of batches (broadcast) as well as a Vec3 of doubles.
template <class T> inline Vec3<T> operator+(Vec3<T> a, Vec3<T> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class T> inline Vec3<T> operator-(Vec3<T> a, Vec3<T> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class T> inline Vec3<T> operator-(Vec3<T> a) { return {-a.x, -a.y, -a.z}; }
template <class T> inline Vec3<T> operator*(std::type_identity_t<T> s, Vec3<T> a) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T> inline Vec3<T> operator*(Vec3<T> a, std::type_identity_t<T> s) {
  return {s * a.x, s * a.y, s * a.z};
}
template <class T> inline Vec3<T>& operator+=(Vec3<T>& a, Vec3<T> b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }
template <class T> inline Vec3<T>& operator-=(Vec3<T>& a, Vec3<T> b) { a.x -= b.x; a.y -= b.y; a.z -= b.z; return a; }
// a·b + c rounded once, for the scalar types; kernels/contact_forces_simd.hpp
// specialises it for xsimd batches (xsimd 8's own fma for AVX-512 is x*y + z,
// which the compiler may contract either way).
template <class T>
struct FusedMultiplyAdd {
  static T apply(T a, T b, T c) { return std::fma(a, b, c); }
};

// a·b + c as the kernels spell it: fused where the target has fused
// multiply-adds (FP_FAST_FMA, e.g. -march=native), else a product and a sum
// (xsimd's batch fma is the latter on such targets), so that a scalar
// reference and its batch kernel round alike on every build.
template <class T> inline T mul_add(T a, T b, T c) {
#ifdef FP_FAST_FMA
  return FusedMultiplyAdd<T>::apply(a, b, c);
#else
  return a * b + c;
#endif
}

// The dot product is spelled with explicit fused multiply-adds where the target
// has them (FP_FAST_FMA, e.g. -march=native), so the scalar and the batch
// instantiations round it identically whatever contraction the compiler
// chooses elsewhere. That matters for |d|² of a pair: δn = R_i + R_j − |d|
// cancels ~3 decimal digits in a settled pile, so one ulp of |d| becomes
// ~1e-13 of δn (and of f_cn).
template <class T> inline T dot(Vec3<T> a, Vec3<T> b) {
#ifdef FP_FAST_FMA
  return FusedMultiplyAdd<T>::apply(a.z, b.z, FusedMultiplyAdd<T>::apply(a.y, b.y, a.x * b.x));
#else
  return a.x * b.x + a.y * b.y + a.z * b.z;
#endif
}
template <class T> inline Vec3<T> cross(Vec3<T> a, Vec3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T> inline T norm2(Vec3<T> a) { return dot(a, a); }

// Component-wise select with one mask for the three components.
template <class M, class T>
inline Vec3<T> select(const M& m, Vec3<T> a, Vec3<T> b) {
  return {select(m, a.x, b.x), select(m, a.y, b.y), select(m, a.z, b.z)};
}

using Vec3d = Vec3<double>;

}  // namespace slugflow
