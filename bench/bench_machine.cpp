// The machine's own limits, measured: what PERFORMANCE.md compares the kernels
// against, instead of data-sheet figures (Google Benchmark reports the VM's
// nominal 2.1 GHz; the FMA peak below says what the core actually sustains).
//
//   BM_FmaPeak<Arch>       double FMA throughput: 16 independent chains
//                          acc = acc·a + b (a, b runtime values, so nothing
//                          folds); counter gflops = 2 W 16 per iteration.
//   BM_AddPeak<Arch>       the same with acc = acc + b (the add pipes).
//   BM_SqrtThroughput<Arch>, BM_DivThroughput<Arch>
//                          16 independent chains x = √(x + 2) (fixed point 2)
//                          and x = 6 / (x + 1) (fixed point 2); the chains'
//                          add is off the divider. Counter ns_per_op: per
//                          instruction (one batch of W lanes).
//   BM_SqrtDivMix<Arch>    half the chains of each, interleaved.
//   BM_Gather<Arch>, BM_Scatter<Arch>
//                          W-lane gathers / scatters of doubles (the pair
//                          kernel's simd_detail::gather/scatter) at random,
//                          distinct indices of a 4 KiB (L1) array; ns_per_op
//                          per instruction.
//   BM_ReadBandwidth/KiB   a sum over an array of KiB kilobytes (L1, L2, L3,
//                          memory), 8 independent AVX-512 or AVX2 accumulators;
//                          bytes_per_second. Threads(2): both cores at once,
//                          each over its own array (the aggregate rate).
//
// The chains are independent, so each loop measures a throughput, not a
// latency; 16 chains cover the FMA's 4-cycle latency on 2 pipes and the
// divider's. Run: bench_machine --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstdint>
#include <numeric>
#include <random>
#include <vector>

#include "engine/aligned.hpp"
#include "kernels/contact_forces_simd.hpp"  // the pair kernel's gather and scatter
#include "kernels/simd_arch.hpp"

namespace {

constexpr int kChains = 16;
constexpr int kInner = 64;  // chain steps per timed iteration

template <class Arch>
using B = xsimd::batch<double, Arch>;

// Keeps every chain live after the loop so the compiler keeps every step.
template <class Arch>
void keep(const B<Arch> (&acc)[kChains]) {
  B<Arch> sum = acc[0];
  for (int c = 1; c < kChains; ++c) sum += acc[c];
  double out = xsimd::hadd(sum);
  benchmark::DoNotOptimize(out);
}

// flops_per_lane_op = 0 (gathers, scatters): the time per instruction only.
template <class Arch>
void set_rate(benchmark::State& state, double flops_per_lane_op) {
  constexpr double W = B<Arch>::size;
  const double ops = static_cast<double>(state.iterations()) * kInner * kChains;
  if (flops_per_lane_op > 0)
    state.counters["gflops"] = benchmark::Counter(ops * W * flops_per_lane_op * 1e-9, benchmark::Counter::kIsRate);
  state.counters["ns_per_op"] =
      benchmark::Counter(ops * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

template <class Arch>
void BM_FmaPeak(benchmark::State& state) {
  double a_value = 0.999999, b_value = 1e-7;
  benchmark::DoNotOptimize(a_value), benchmark::DoNotOptimize(b_value);
  const B<Arch> a(a_value), b(b_value);
  B<Arch> acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = B<Arch>(1.0 + c);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c) acc[c] = xsimd::fma(acc[c], a, b);
    benchmark::ClobberMemory();
  }
  keep(acc);
  set_rate<Arch>(state, 2.0);
}

template <class Arch>
void BM_AddPeak(benchmark::State& state) {
  double b_value = 1e-7;
  benchmark::DoNotOptimize(b_value);
  const B<Arch> b(b_value);
  B<Arch> acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = B<Arch>(1.0 + c);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c) acc[c] = acc[c] + b;
    benchmark::ClobberMemory();
  }
  keep(acc);
  set_rate<Arch>(state, 1.0);
}

template <class Arch>
void BM_SqrtThroughput(benchmark::State& state) {
  double two = 2.0;
  benchmark::DoNotOptimize(two);
  const B<Arch> shift(two);
  B<Arch> x[kChains];
  for (int c = 0; c < kChains; ++c) x[c] = B<Arch>(1.0 + 0.1 * c);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c) x[c] = xsimd::sqrt(x[c] + shift);
    benchmark::ClobberMemory();
  }
  keep(x);
  set_rate<Arch>(state, 1.0);
}

template <class Arch>
void BM_DivThroughput(benchmark::State& state) {
  double six = 6.0, one = 1.0;
  benchmark::DoNotOptimize(six), benchmark::DoNotOptimize(one);
  const B<Arch> numerator(six), shift(one);
  B<Arch> x[kChains];
  for (int c = 0; c < kChains; ++c) x[c] = B<Arch>(1.0 + 0.1 * c);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c) x[c] = numerator / (x[c] + shift);
    benchmark::ClobberMemory();
  }
  keep(x);
  set_rate<Arch>(state, 1.0);
}

// Half the chains of each: whether square roots and divisions share a unit
// (then ns_per_op stays that of either alone; separate units would halve it).
template <class Arch>
void BM_SqrtDivMix(benchmark::State& state) {
  double two = 2.0, six = 6.0, one = 1.0;
  benchmark::DoNotOptimize(two), benchmark::DoNotOptimize(six), benchmark::DoNotOptimize(one);
  const B<Arch> shift(two), numerator(six), shift_div(one);
  B<Arch> x[kChains];
  for (int c = 0; c < kChains; ++c) x[c] = B<Arch>(1.0 + 0.1 * c);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; c += 2) {
        x[c] = xsimd::sqrt(x[c] + shift);
        x[c + 1] = numerator / (x[c + 1] + shift_div);
      }
    benchmark::ClobberMemory();
  }
  keep(x);
  set_rate<Arch>(state, 1.0);
}

// kInner·kChains index batches of W distinct random indices into a 512-double array.
template <class Arch>
slugflow::aligned_vector<std::int64_t> random_indices() {
  constexpr std::size_t W = B<Arch>::size;
  std::mt19937_64 rng(42);
  std::vector<std::int64_t> pool(512);
  std::iota(pool.begin(), pool.end(), 0);
  slugflow::aligned_vector<std::int64_t> index;
  for (int n = 0; n < kInner * kChains; ++n) {
    std::shuffle(pool.begin(), pool.end(), rng);
    index.insert(index.end(), pool.begin(), pool.begin() + W);
  }
  return index;
}

template <class Arch>
void BM_Gather(benchmark::State& state) {
  using I = xsimd::batch<std::int64_t, Arch>;
  constexpr std::size_t W = B<Arch>::size;
  slugflow::aligned_vector<double> table(512);
  std::iota(table.begin(), table.end(), 1.0);
  const auto index = random_indices<Arch>();
  B<Arch> acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = B<Arch>(0.0);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c)
        acc[c] +=
            slugflow::simd_detail::gather<Arch>(table.data(), I::load_aligned(index.data() + (i * kChains + c) * W));
    benchmark::ClobberMemory();
  }
  keep(acc);
  set_rate<Arch>(state, 0.0);
}

template <class Arch>
void BM_Scatter(benchmark::State& state) {
  using I = xsimd::batch<std::int64_t, Arch>;
  constexpr std::size_t W = B<Arch>::size;
  slugflow::aligned_vector<double> table(512, 0.0);
  const auto index = random_indices<Arch>();
  B<Arch> value(1.0);
  const B<Arch> step(1e-9);
  for (auto _ : state) {
    for (int i = 0; i < kInner; ++i)
      for (int c = 0; c < kChains; ++c) {
        slugflow::simd_detail::scatter<Arch>(value, table.data(),
                                             I::load_aligned(index.data() + (i * kChains + c) * W));
        value += step;
      }
    benchmark::ClobberMemory();
  }
  benchmark::DoNotOptimize(table.data());
  set_rate<Arch>(state, 0.0);
}

void BM_ReadBandwidth(benchmark::State& state) {
  using A = slugflow::NativeArch;
  constexpr std::size_t W = B<A>::size;
  const std::size_t count = static_cast<std::size_t>(state.range(0)) * 1024 / sizeof(double);
  slugflow::aligned_vector<double> data(count, 1.0);
  for (auto _ : state) {
    B<A> acc[8];
    for (auto& a : acc) a = B<A>(0.0);
    for (std::size_t i = 0; i + 8 * W <= count; i += 8 * W)
      for (std::size_t c = 0; c < 8; ++c) acc[c] += B<A>::load_aligned(data.data() + i + c * W);
    B<A> sum = acc[0];
    for (std::size_t c = 1; c < 8; ++c) sum += acc[c];
    double out = xsimd::hadd(sum);
    benchmark::DoNotOptimize(out);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * count * sizeof(double)));
}

#define SLUGFLOW_MACHINE_BENCH(A)                                          \
  BENCHMARK_TEMPLATE(BM_FmaPeak, A)->Unit(benchmark::kMicrosecond);        \
  BENCHMARK_TEMPLATE(BM_AddPeak, A)->Unit(benchmark::kMicrosecond);        \
  BENCHMARK_TEMPLATE(BM_SqrtThroughput, A)->Unit(benchmark::kMicrosecond); \
  BENCHMARK_TEMPLATE(BM_DivThroughput, A)->Unit(benchmark::kMicrosecond);  \
  BENCHMARK_TEMPLATE(BM_SqrtDivMix, A)->Unit(benchmark::kMicrosecond);     \
  BENCHMARK_TEMPLATE(BM_Gather, A)->Unit(benchmark::kMicrosecond);         \
  BENCHMARK_TEMPLATE(BM_Scatter, A)->Unit(benchmark::kMicrosecond);

#if XSIMD_WITH_AVX512F
SLUGFLOW_MACHINE_BENCH(xsimd::avx512f)
#endif
#if XSIMD_WITH_AVX2
SLUGFLOW_MACHINE_BENCH(xsimd::avx2)
#endif
// L1 (16 KiB), L2 (256 KiB), L3 (4 MiB, 16 MiB), memory (256 MiB); one and two cores
BENCHMARK(BM_ReadBandwidth)
    ->Arg(16)
    ->Arg(256)
    ->Arg(4 << 10)
    ->Arg(16 << 10)
    ->Arg(256 << 10)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ReadBandwidth)->Arg(4 << 10)->Arg(256 << 10)->Threads(2)->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
