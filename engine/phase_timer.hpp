#pragma once
// Wall time per phase of the step, accumulated over a run; optionally also a
// per-step trace of every phase interval (engine/trace.hpp).
#include <array>
#include <chrono>
#include <utility>

namespace slugflow {

struct PhaseTimes {
  double neighbor = 0;     // wrap, bin, re-sort, Verlet build
  double contacts = 0;     // particle–particle forces
  double walls = 0;        // particle–wall forces
  double integration = 0;  // kicks, drift, displacement test (a coupling step's first kick and drift: in drag,
                           // but for the blocks the other thread's drag left, with the gas overlapped)
  double porosity = 0;     // porosity and particle→cell weights (coupling)
  double drag = 0;         // gas properties at particles, particle–fluid forces, spreading; on a coupling
                           // step also the first half-kick and drift, fused into its particle loop
                           // (overlapped: on the time loop's thread only)
  double gas = 0;          // gas solve (SIMPLE with SIP)
  double output = 0;       // frames, series, summary
  double other = 0;        // stability checks, reductions
  double total() const { return neighbor + contacts + walls + integration + porosity + drag + gas + output + other; }
  // (name, seconds) for reports, in a fixed order.
  std::array<std::pair<const char*, double>, 9> rows() const {
    return {{{"neighbor", neighbor}, {"contacts", contacts}, {"walls", walls}, {"integration", integration},
             {"porosity", porosity}, {"drag", drag}, {"gas", gas}, {"output", output}, {"other", other}}};
  }
};

class PhaseTrace;  // engine/trace.hpp
// The trace ScopedPhase records into, or null (the default: no tracing). Set
// only by PhaseTrace::Step on the thread that runs the time loop, which is the
// thread every ScopedPhase runs on (the kernels' worker threads run inside a
// phase, never around one), so a plain pointer suffices.
inline PhaseTrace* active_phase_trace = nullptr;
// Appends [begin, end) of the phase `slot` to the trace (engine/trace.cpp);
// out of line so the inlined destructor below stays a load, a test and a branch.
void record_phase(PhaseTrace& trace, const double* slot, std::chrono::steady_clock::time_point begin,
                  std::chrono::steady_clock::time_point end);
// The same for a phase that ran on another thread alongside the time loop's
// phases (the concurrent gas solve): recorded on a track of its own. Call it on
// the time loop's thread, after the phase has ended.
void record_concurrent_phase(PhaseTrace& trace, const double* slot, std::chrono::steady_clock::time_point begin,
                             std::chrono::steady_clock::time_point end);

// Adds the time between construction and destruction to `slot` and, while a
// trace is active, records the interval. Tracing off costs one load of
// active_phase_trace and a branch predicted not taken per phase (~10 phases per
// step against ≥ 10 µs per step): not measurable.
class ScopedPhase {
 public:
  explicit ScopedPhase(double& slot) : slot_(slot), start_(std::chrono::steady_clock::now()) {}
  ~ScopedPhase() {
    const auto end = std::chrono::steady_clock::now();
    slot_ += std::chrono::duration<double>(end - start_).count();
    if (PhaseTrace* t = active_phase_trace) [[unlikely]]
      record_phase(*t, &slot_, start_, end);
  }
  ScopedPhase(const ScopedPhase&) = delete;
  ScopedPhase& operator=(const ScopedPhase&) = delete;

 private:
  double& slot_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace slugflow
