#pragma once
// Per-step phase trace in the Chrome trace-event JSON format, which
// ui.perfetto.dev and chrome://tracing load:
//   {"traceEvents":[{"name":"contacts","ph":"X","ts":12.345,"dur":6.789,"pid":1,"tid":1,
//                    "args":{"step":3}}, ...]}
// ts and dur in µs (to the ns), ts from the trace's start. Each time-loop step is one
// event "step" (args.step = the step it produces; step 0 is the output of the initial
// state) and every phase timed by ScopedPhase inside it is an event of its own,
// named as in PhaseTimes::rows(): the viewer shows the phases nested under their step.
// The output after the last step (the final checkpoint) is an event "end" with
// args.step = last step + 1, recorded when that is within the traced steps.
//
// Recording appends to a buffer sized at construction (16 events per step are
// reserved; a step has ~8), so tracing allocates nothing in the time loop; events
// beyond the buffer are counted as dropped. Only the first `max_steps` steps are
// traced, which bounds the file (~100 bytes per event). The intervals are the very
// clock readings ScopedPhase adds to PhaseTimes, so per phase the traced durations
// sum to the phase table's seconds (test_trace checks this).
// The coupling's porosity and drag phases are ScopedPhases on the same
// PhaseTimes, so they are events like the others. The gas solve, when it runs
// concurrently with the DEM step (gas.concurrent), is an event on a second
// track (tid 2, "gas solve (concurrent)") inside the same step, and so is the
// next step's porosity when that task computes it ahead (engine/coupling/coupled.cpp).
#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "engine/phase_timer.hpp"

namespace slugflow {

class PhaseTrace {
 public:
  using time_point = std::chrono::steady_clock::time_point;

  // Traces the phases whose slots are the members of `times` (the DemSystem's
  // PhaseTimes, which run_scene's own ScopedPhases also add to), for the steps
  // first..first + max_steps, `first` being the first Step made (0 for a new run,
  // the step after the checkpoint for a resumed one).
  PhaseTrace(const PhaseTimes& times, std::int64_t max_steps);
  ~PhaseTrace();
  PhaseTrace(const PhaseTrace&) = delete;
  PhaseTrace& operator=(const PhaseTrace&) = delete;

  // One time-loop step: while it lives (and `step` is within the traced
  // range), ScopedPhase records into `trace`; its lifetime is the step event.
  // A null trace makes it a no-op.
  class Step {
   public:
    enum class Kind { step, end };
    Step(PhaseTrace* trace, std::int64_t step, Kind kind = Kind::step);
    ~Step();
    Step(const Step&) = delete;
    Step& operator=(const Step&) = delete;

   private:
    PhaseTrace* trace_ = nullptr;  // null when not recording
    Kind kind_ = Kind::step;
    time_point begin_;
  };

  void record(const double* slot, time_point begin, time_point end, std::int32_t track = 1);

  std::size_t events() const { return events_.size(); }
  std::size_t dropped() const { return dropped_; }
  std::int64_t max_steps() const { return max_steps_; }
  // The trace as Chrome trace-event JSON.
  std::string json() const;

 private:
  struct Event {
    std::int64_t begin_ns, end_ns;  // from origin_
    std::int32_t phase;             // index into PhaseTimes::rows(), or step_phase
    std::int32_t step;
    std::int32_t track;             // the event's tid: 1 the time loop, 2 the concurrent gas solve
  };
  static constexpr std::int32_t step_phase = 9, end_phase = 10;
  void push(std::int32_t phase, std::int64_t begin_ns, std::int64_t end_ns, std::int32_t track = 1);
  std::int64_t ns(time_point t) const { return std::chrono::duration_cast<std::chrono::nanoseconds>(t - origin_).count(); }

  std::array<const double*, 9> slots_;
  std::int64_t max_steps_;
  time_point origin_;
  std::vector<Event> events_;  // capacity fixed at construction
  std::size_t dropped_ = 0;
  std::int64_t first_step_ = -1;  // set by the first Step
  std::int64_t current_step_ = 0;
};

}  // namespace slugflow
