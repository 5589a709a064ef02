// The Di Felice coefficients β over SoA arrays, 11 000 particles: the scalar
// reference di_felice_beta (BM_DragBeta/0) vs the xsimd batch kernel
// (BM_DragBeta/1) on the same data (the paper's radius, a porosity 0.36–1 and
// slip speeds from 0 to 30 m/s), one thread. The whole coupled step and the
// porosity kernel are in bench_coupled and bench_kernels' sweep.
// Run: bench_coupling --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "kernels/drag.hpp"
#include "kernels/drag_simd.hpp"

namespace {

using namespace slugflow;

void BM_DragBeta(benchmark::State& state) {
  const bool simd = state.range(0) != 0;
  const std::size_t n = 11000;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> e(0.36, 1.0), w(0.0, 30.0);
  std::vector<double> radius(n, 0.002), eps(n), slip(n), beta(n);
  for (std::size_t i = 0; i < n; ++i) {
    eps[i] = e(rng);
    slip[i] = w(rng);
  }
  const DragParams prm{1.205, 1.0e-5};
  for (auto _ : state) {
    if (simd) {
      di_felice_beta_batch<DragArch>(prm, radius.data(), eps.data(), slip.data(), beta.data(), n);
    } else {
      for (std::size_t i = 0; i < n; ++i) beta[i] = di_felice_beta(prm, radius[i], eps[i], slip[i]);
    }
    benchmark::DoNotOptimize(beta.data());
    benchmark::ClobberMemory();
  }
  state.counters["particles_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(simd ? DragArch::name() : "scalar");
}
BENCHMARK(BM_DragBeta)->Arg(0)->Arg(1)->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
