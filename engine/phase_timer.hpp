#pragma once
// Wall time per phase of the step, accumulated over a run.
#include <array>
#include <chrono>
#include <utility>

namespace slugflow {

struct PhaseTimes {
  double neighbor = 0;     // wrap, bin, re-sort, Verlet build
  double contacts = 0;     // particle–particle forces
  double walls = 0;        // particle–wall forces
  double integration = 0;  // kicks, drift, displacement test
  double porosity = 0;     // porosity and particle→cell weights (coupling)
  double drag = 0;         // gas properties at particles, particle–fluid forces, spreading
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

// Adds the time between construction and destruction to `slot`.
class ScopedPhase {
 public:
  explicit ScopedPhase(double& slot) : slot_(slot), start_(std::chrono::steady_clock::now()) {}
  ~ScopedPhase() { slot_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }
  ScopedPhase(const ScopedPhase&) = delete;
  ScopedPhase& operator=(const ScopedPhase&) = delete;

 private:
  double& slot_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace slugflow
