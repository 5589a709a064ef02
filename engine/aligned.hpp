#pragma once
// 64-byte aligned storage for SoA fields: one cache line, one AVX-512 register.
#include <cstddef>
#include <new>
#include <vector>

namespace slugflow {

inline constexpr std::size_t simd_alignment = 64;

template <class T>
struct AlignedAllocator {
  using value_type = T;
  AlignedAllocator() noexcept = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t{simd_alignment}));
  }
  void deallocate(T* p, std::size_t) noexcept { ::operator delete(p, std::align_val_t{simd_alignment}); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const noexcept { return true; }
};

template <class T>
using aligned_vector = std::vector<T, AlignedAllocator<T>>;

// Bytes the vectors hold (their capacities), for the memory report.
template <class... V>
std::size_t capacity_bytes(const V&... v) {
  return (std::size_t{0} + ... + (v.capacity() * sizeof(typename V::value_type)));
}

// Capacity for `count` elements with 1/8 slack when it must grow: a settling or
// settled packing's pair count creeps up by a few pairs per build, and growing
// to exactly the new size would reallocate at every new high, inside the time
// loop (tests/test_no_alloc.cpp).
template <class V>
void reserve_with_slack(V& v, std::size_t count) {
  if (count > v.capacity()) v.reserve(count + count / 8);
}

}  // namespace slugflow
