#include "autoshaper/plugin/axis_rt.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace autoshaper::plugin {
namespace {

// Single writer: a plain load + store is enough and avoids a locked instruction.
inline void bump(std::atomic<std::uint64_t>& c) noexcept {
  c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
}

}  // namespace

AxisRt::AxisRt(std::size_t history_samples, std::size_t ring_capacity, double cycle_period_s,
               const SwapOptions& swap, std::unique_ptr<PublishedShaper> initial)
    : streaming_(std::max<std::size_t>(history_samples, 2)),
      samples_(ring_capacity),
      retired_(16),
      cycle_period_s_(cycle_period_s),
      rest_tolerance_(swap.rest_tolerance),
      max_wait_cycles_(static_cast<std::uint64_t>(std::llround(swap.max_wait_s / cycle_period_s))),
      fade_per_cycle_(1.0 / std::max(1.0, std::round(swap.crossfade_s / cycle_period_s))) {
  assert(initial);
  current_ = initial.release();
  const bool fits = streaming_.set_shaper(&current_->discrete);
  assert(fits);
  (void)fits;
  active_id_.store(current_->id, std::memory_order_release);
}

AxisRt::~AxisRt() {
  reclaim();
  delete current_;
  delete next_;
  delete pending_.load();
}

bool AxisRt::publish(std::unique_ptr<PublishedShaper> shaper) {
  if (!shaper || shaper->discrete.length_samples() > streaming_.history().capacity()) return false;
  PublishedShaper* old = pending_.exchange(shaper.release(), std::memory_order_acq_rel);
  delete old;  // never taken by the RT side
  return true;
}

void AxisRt::reclaim() {
  PublishedShaper* p = nullptr;
  while (retired_.try_pop(p)) delete p;
}

void AxisRt::complete_swap() noexcept {
  PublishedShaper* old = current_;
  current_ = next_;
  next_ = nullptr;
  streaming_.set_shaper(&current_->discrete);  // fits: checked by publish()
  retired_.try_push(old);                      // space reserved when next_ was taken
  fading_ = false;
  fade_ = 0.0;
  active_id_.store(current_->id, std::memory_order_release);
  adopting_.store(false, std::memory_order_release);
}

void AxisRt::take_measurement(const RtMeasurement& m, Sample& s) noexcept {
  if (std::isfinite(m.position)) {
    s.measured = m.position;
    s.measured_time_ns = m.timestamp_ns;
    s.flags |= Sample::kMeasured | (m.fresh ? Sample::kFresh : 0u);
  } else {
    bump(counters_.bad_measurements);
    s.flags |= Sample::kNonFinite;
  }
}

double AxisRt::process(std::int64_t cycle_time_ns, double target,
                       const RtMeasurement* measurements, std::size_t count) noexcept {
  bump(counters_.cycles);
  if (!measurements) count = 0;
  // All but the newest measurement go first, each a sample of its own, so that none is lost
  // when replies arrive bunched (the worker orders nothing: they come oldest first).
  for (std::size_t k = 0; k + 1 < count; ++k) {
    Sample extra;
    extra.time_ns = cycle_time_ns;
    extra.flags = Sample::kMeasurementOnly;
    take_measurement(measurements[k], extra);
    extra.target = last_target_;
    extra.shaped = last_shaped_;
    extra.shaper_id = current_->id;
    if (!samples_.try_push(extra)) bump(counters_.ring_overflows);
  }
  Sample s;
  s.time_ns = cycle_time_ns;
  if (count > 0) take_measurement(measurements[count - 1], s);
  if (!std::isfinite(target)) {
    bump(counters_.bad_targets);
    return last_shaped_;  // the history does not advance on a bad target
  }
  if (!primed_) {
    streaming_.reset(target);  // an axis starts at rest where it is: no jump from 0
    last_target_ = target;
    last_shaped_ = target;
    primed_ = true;
  }
  const double step = std::abs(target - last_target_);
  max_step_ = std::max(max_step_, step);
  rest_run_ = step <= rest_tolerance_ ? rest_run_ + 1 : 0;
  last_target_ = target;

  double y = streaming_.step(target);

  // A plain load first: the exchange (a locked instruction) only when there is something.
  if (!next_ && pending_.load(std::memory_order_relaxed) != nullptr &&
      retired_.free_slots() > 0) {
    // adopting_ first: a reader of swap_pending() that sees pending_ empty (after the
    // exchange) then sees adopting_ set; the other way round there was a moment where a shaper
    // was in flight and swap_pending() said false.
    adopting_.store(true, std::memory_order_relaxed);
    next_ = pending_.exchange(nullptr, std::memory_order_acq_rel);
    if (!next_) {
      adopting_.store(false, std::memory_order_release);  // cannot happen: only we empty it
    } else {
      wait_cycles_ = 0;
      fading_ = false;
      fade_ = 0.0;
    }
  }
  if (next_) {
    const std::size_t span =
        std::max(current_->discrete.length_samples(), next_->discrete.length_samples());
    if (rest_run_ + 1 >= span && streaming_.history().at_rest(span, rest_tolerance_)) {
      // Quiescent: both shapers give the rest position (Σ a = 1); swap outright.
      y = streaming_.output_with(&next_->discrete);
      complete_swap();
      bump(counters_.swaps_at_rest);
    } else if (fading_ || wait_cycles_ >= max_wait_cycles_) {
      if (!fading_) {
        fading_ = true;
        bump(counters_.crossfades_started);
      }
      // y(a) = y_old + a (y_new - y_old). The step from the last output may not exceed the
      // largest target step: take the largest a in [fade_, fade_ + 1/N] that keeps it there.
      // a = fade_ always qualifies for positive shapers (a convex mix of two steps each
      // bounded by the largest target step), so the fade only ever slows down.
      const double y_old = y;
      const double y_new = streaming_.output_with(&next_->discrete);
      const double d = y_new - y_old;
      double a = std::min(1.0, fade_ + fade_per_cycle_);
      if (d != 0.0) {
        const double lo = (last_shaped_ - max_step_ - y_old) / d;
        const double hi = (last_shaped_ + max_step_ - y_old) / d;
        a = std::min(a, std::max(lo, hi));
        a = std::max(a, fade_);
      }
      fade_ = a;
      y = y_old + a * d;
      s.flags |= Sample::kCrossfade;
      if (fade_ >= 1.0) {
        y = y_new;
        complete_swap();
        bump(counters_.swaps_crossfade);
      }
    } else {
      ++wait_cycles_;
    }
  }
  if (!std::isfinite(y)) y = last_shaped_;  // cannot happen with finite inputs; belt and braces
  last_shaped_ = y;

  s.target = target;
  s.shaped = y;
  s.shaper_id = next_ && fading_ ? next_->id : current_->id;
  if (!samples_.try_push(s)) bump(counters_.ring_overflows);
  return y;
}

}  // namespace autoshaper::plugin
