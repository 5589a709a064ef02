#include "engine/trace.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <stdexcept>

namespace slugflow {

namespace {
constexpr std::size_t events_per_step = 16;  // a step has ~8: 1-2 integration (1 on a coupling step), contacts, walls,
                                             // [neighbor], [other], [output], 3 coupling
constexpr const char* phase_names[11] = {"neighbor", "contacts", "walls", "integration", "porosity", "drag",
                                         "gas",      "output",   "other", "step",        "end"};
}  // namespace

void record_phase(PhaseTrace& trace, const double* slot, std::chrono::steady_clock::time_point begin,
                  std::chrono::steady_clock::time_point end) {
  trace.record(slot, begin, end);
}

void record_concurrent_phase(PhaseTrace& trace, const double* slot, std::chrono::steady_clock::time_point begin,
                             std::chrono::steady_clock::time_point end) {
  trace.record(slot, begin, end, 2);
}

PhaseTrace::PhaseTrace(const PhaseTimes& t, std::int64_t max_steps)
    : slots_{&t.neighbor, &t.contacts, &t.walls, &t.integration, &t.porosity, &t.drag, &t.gas, &t.output, &t.other},
      max_steps_(max_steps),
      origin_(std::chrono::steady_clock::now()) {
  if (max_steps < 0) throw std::invalid_argument("PhaseTrace: max_steps must be >= 0");
  events_.reserve(static_cast<std::size_t>(max_steps + 1) * events_per_step);
}

PhaseTrace::~PhaseTrace() {
  if (active_phase_trace == this) active_phase_trace = nullptr;
}

void PhaseTrace::push(std::int32_t phase, std::int64_t begin_ns, std::int64_t end_ns, std::int32_t track) {
  if (events_.size() == events_.capacity()) {  // never grow inside the time loop
    ++dropped_;
    return;
  }
  events_.push_back({begin_ns, end_ns, phase, static_cast<std::int32_t>(current_step_), track});
}

void PhaseTrace::record(const double* slot, time_point begin, time_point end, std::int32_t track) {
  for (std::int32_t k = 0; k < 9; ++k)
    if (slots_[k] == slot) {
      push(k, ns(begin), ns(end), track);
      return;
    }
  // a phase of some other PhaseTimes (another system): not this trace's
}

PhaseTrace::Step::Step(PhaseTrace* trace, std::int64_t step, Kind kind) {
  if (!trace) return;
  if (trace->first_step_ < 0) trace->first_step_ = step;
  if (step - trace->first_step_ > trace->max_steps_) return;
  trace_ = trace;
  kind_ = kind;
  begin_ = std::chrono::steady_clock::now();
  trace->current_step_ = step;
  active_phase_trace = trace;
}

PhaseTrace::Step::~Step() {
  if (!trace_) return;
  const time_point end = std::chrono::steady_clock::now();
  active_phase_trace = nullptr;
  trace_->push(kind_ == Kind::end ? end_phase : step_phase, trace_->ns(begin_), trace_->ns(end));
}

std::string PhaseTrace::json() const {
  std::string s;
  s.reserve(events_.size() * 96 + 512);
  s += "{\"displayTimeUnit\":\"ms\",\"otherData\":{\"producer\":\"slugflow\",";
  s += fmt::format("\"first_step\":{},\"traced_steps\":{},\"dropped_events\":{}}},\n\"traceEvents\":[\n",
                   std::max<std::int64_t>(first_step_, 0), max_steps_, dropped_);
  s += "{\"name\":\"process_name\",\"ph\":\"M\",\"pid\":1,\"tid\":1,\"args\":{\"name\":\"slugflow run\"}},\n";
  s += "{\"name\":\"thread_name\",\"ph\":\"M\",\"pid\":1,\"tid\":1,\"args\":{\"name\":\"time loop\"}},\n";
  s += "{\"name\":\"thread_name\",\"ph\":\"M\",\"pid\":1,\"tid\":2,\"args\":{\"name\":\"gas solve (concurrent)\"}}";
  // ns as µs with three decimals: exact, since both are integers of ns
  auto us = [](std::int64_t v) { return fmt::format("{}.{:03d}", v / 1000, static_cast<int>(v % 1000)); };
  for (const Event& e : events_) {
    s += fmt::format(",\n{{\"name\":\"{}\",\"cat\":\"{}\",\"ph\":\"X\",\"ts\":{},\"dur\":{},\"pid\":1,\"tid\":{},"
                     "\"args\":{{\"step\":{}}}}}",
                     phase_names[e.phase], e.phase >= step_phase ? "step" : "phase", us(e.begin_ns),
                     us(e.end_ns - e.begin_ns), e.track, e.step);
  }
  s += "\n]}\n";
  return s;
}

}  // namespace slugflow
