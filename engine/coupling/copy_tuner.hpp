#pragma once
// Chooses, while a run goes, whether the overlapped coupling step hands data
// between its two threads through streamed copies (CoupledSystem::step). The
// two ways compute the same bits; which one is faster depends on what a line
// moved between the two cores costs, and on the reference machine (a VM of
// 2 cores) that changed within one session: with the copies the 2-thread
// coupled step measured 4 % faster at one time and 5 % slower 20 minutes later,
// when the plain step's kick-drift of the other thread's blocks had become
// cheap (PERFORMANCE.md, "The gas task's thread reads streamed copies").
//
// The schedule, in the steps the caller records: `period` steps with the
// current choice, of which the last `trial` are timed, then `trial` + 1 steps
// with the other choice, of which all but the first are timed (its caches
// hold the other way's lines, as do the first step's of the next period);
// the faster mean keeps the next period. The first period is short, so that a
// run decides early. The caller records only steps of the same kind (the
// coupling leaves out those with a neighbour rebuild or without the porosity
// computed ahead: a rebuild alone is ~5 steps' time, which would decide a
// 16-step mean).
#include <cstdint>
#include <stdexcept>

namespace slugflow {

class CopyTuner {
 public:
  CopyTuner(int period = 400, int trial = 16, int first_period = 48)
      : period_(period), trial_(trial), left_(first_period) {
    if (!(trial > 0 && period > trial && first_period > trial))
      throw std::invalid_argument("CopyTuner: needs trial > 0 and period, first_period > trial");
  }

  // Whether the next step uses the copies.
  bool copies() const { return trial_running_ ? !choice_ : choice_; }

  // Records the wall time of a step taken with copies() as it was, and
  // advances the schedule.
  void record(double seconds) {
    const bool timed = !skip_next_;
    skip_next_ = false;
    if (!trial_running_) {
      if (timed && left_ <= trial_) {
        kept_sum_ += seconds;
        ++kept_n_;
      }
      if (--left_ > 0) return;
      trial_running_ = true;  // now the other choice
      left_ = trial_ + 1;
      skip_next_ = true;
      trial_sum_ = 0;
      trial_n_ = 0;
      return;
    }
    if (timed) {
      trial_sum_ += seconds;
      ++trial_n_;
    }
    if (--left_ > 0) return;
    // the trial is over: the faster mean wins
    if (trial_n_ > 0 && kept_n_ > 0 && trial_sum_ / trial_n_ < kept_sum_ / kept_n_) {
      choice_ = !choice_;
      ++switches_;
    }
    trial_running_ = false;
    skip_next_ = true;
    left_ = period_;
    kept_sum_ = 0;
    kept_n_ = 0;
    ++trials_;
  }

  std::int64_t trials() const { return trials_; }
  std::int64_t switches() const { return switches_; }

 private:
  int period_, trial_, left_;
  bool choice_ = true, trial_running_ = false, skip_next_ = true;
  double kept_sum_ = 0, trial_sum_ = 0;
  int kept_n_ = 0, trial_n_ = 0;
  std::int64_t trials_ = 0, switches_ = 0;
};

}  // namespace slugflow
