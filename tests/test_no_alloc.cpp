// No allocation inside the time loop (issue 5): this binary replaces the global
// operator new / delete with counting versions, runs a DEM scene and a small
// coupled scene through warm-up steps (the neighbour list, the porosity weights
// and the solver's scratch reach their sizes), then counts the allocations over
// the next steps: DemSystem::step and CoupledSystem::step, output excluded (the
// series and frames are built as strings and do allocate, outside the step).
//
// To see where counted allocations come from: SLUGFLOW_ALLOC_BACKTRACE=1 prints a
// raw backtrace of each to stderr (resolve with addr2line -Cfe test_no_alloc ADDR).
//
// What is counted: every C++ allocation, i.e. every std::vector / aligned_vector
// / string in slugflow (AlignedAllocator uses the aligned operator new), on every
// thread. What is not: malloc called directly by oneTBB for its own task
// storage (it pools it) — the engine has no direct malloc.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <execinfo.h>
#include <unistd.h>

#include <new>

#include "engine/coupling/coupled.hpp"
#include "engine/dem.hpp"
#include "engine/scene.hpp"
#include "test_support.hpp"

namespace {
std::atomic<bool> counting{false};
std::atomic<std::int64_t> allocations{0};
const bool print_backtraces = std::getenv("SLUGFLOW_ALLOC_BACKTRACE") != nullptr;

void* counted_alloc(std::size_t n, std::size_t align) {
  if (counting.load(std::memory_order_relaxed)) {
    allocations.fetch_add(1, std::memory_order_relaxed);
    if (print_backtraces) {  // backtrace_symbols_fd writes without allocating
      void* frames[16];
      const int k = backtrace(frames, 16);
      backtrace_symbols_fd(frames, k, STDERR_FILENO);
      (void)!write(STDERR_FILENO, "--\n", 3);
    }
  }
  if (n == 0) n = 1;
  void* p = align <= alignof(std::max_align_t) ? std::malloc(n) : std::aligned_alloc(align, (n + align - 1) / align * align);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n, 0); }
void* operator new[](std::size_t n) { return counted_alloc(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return counted_alloc(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_alloc(n, static_cast<std::size_t>(a)); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n, 0);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }

namespace slugflow {
namespace {

// Allocations made by f().
template <class F>
std::int64_t allocations_in(F&& f) {
  allocations = 0;
  counting = true;
  f();
  counting = false;
  return allocations.load();
}

TEST(NoAlloc, CountingOperatorNewSeesVectorAllocations) {
  // the instrument itself: a vector growing from empty must be seen, a reused one must not
  std::vector<double> v;
  EXPECT_GE(allocations_in([&] { v.resize(1000); }), 1);
  EXPECT_EQ(allocations_in([&] { v.assign(1000, 1.0); }), 0);
  aligned_vector<double> a;
  EXPECT_GE(allocations_in([&] { a.resize(100); }), 1);
}

// A 0.2 m section of the paper's pile (1222 particles), settled for 0.1 s at
// Δt = 1e-5 s, then stepped at the paper's Δt with the Morton re-sort at every
// build; two threads, so the parallel paths (tbb::parallel_for/reduce) run too.
TEST(NoAlloc, DemStepAllocatesNothingAfterWarmUp) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  // and with the pair kernel's float laws (their float copies of the kinematics), where built
  std::vector<std::string> precisions{"double"};
  if (test::float_pair_laws_run()) precisions.push_back("float");
  for (const std::string& precision : precisions) {
    SCOPED_TRACE("kernels.pair_precision = " + precision);
    auto scene_at = [&](double dt) {
      return load_scene("builtin:pile",
                        {"domain.length=[0.2, 0.013, 0.05]", "insert[0].count=1222", "time.dt=" + std::to_string(dt),
                         "kernels.pair_precision=\"" + precision + "\""});
    };
    DemSystem settle(scene_at(1e-5));
    settle.run_steps(10000);
    DemSystem dem(scene_at(2.5e-6), settle.particles());
    // warm-up: steps and forced rebuilds (each rebuild re-sorts: sort_interval = 1)
    for (int b = 0; b < 4; ++b) {
      dem.run_steps(100);
      dem.rebuild_neighbors();
    }
    const std::int64_t builds0 = dem.neighbor_builds();
    const std::int64_t n = allocations_in([&] {
      for (int b = 0; b < 4; ++b) {
        dem.run_steps(100);
        dem.rebuild_neighbors();  // the rebuild path (bin, sort, permute, CSR fill, history carry-over)
      }
    });
    std::printf("  DEM (%s laws): %lld allocations over 400 steps and %lld neighbour builds\n", precision.c_str(),
                static_cast<long long>(n), static_cast<long long>(dem.neighbor_builds() - builds0));
    EXPECT_GE(dem.neighbor_builds() - builds0, 4);
    EXPECT_EQ(n, 0);
  }
}

// The paper's slug scene shortened to a 0.2 m period (the same 0.01 m gas cells,
// 20 x 1 x 7), gas on from the start and solved every DEM step.
TEST(NoAlloc, CoupledStepAllocatesNothingAfterWarmUp) {
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 2);
  const Scene scene = load_scene(
      "builtin:slug", test::small_slug_overrides());
  DemSystem dem(scene);
  CoupledSystem coupled(dem, scene);
  coupled.run_steps(200);
  dem.rebuild_neighbors();
  coupled.run_steps(50);
  const std::int64_t gas0 = coupled.stats().gas_steps;
  const std::int64_t n = allocations_in([&] {
    coupled.run_steps(50);
    dem.rebuild_neighbors();  // the rebuild path of the coupled run
    coupled.run_steps(50);
  });
  std::printf("  coupled: %lld allocations over 100 coupled steps (%lld gas steps)\n", static_cast<long long>(n),
              static_cast<long long>(coupled.stats().gas_steps - gas0));
  EXPECT_EQ(coupled.stats().gas_steps - gas0, 100);
  EXPECT_EQ(n, 0);
}

}  // namespace
}  // namespace slugflow
