// The real-time half of one axis: the streaming shaper, the hand-off of new shapers from the
// worker (adopted at rest, or by a crossfade bounded by the moves' own largest step), and the
// ring of samples to the worker. Everything is allocated in the constructor; process() is
// noexcept, allocates nothing, locks nothing and makes no system call.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>

#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/spsc_ring.hpp"
#include "autoshaper/shaping/streaming.hpp"

namespace autoshaper::plugin {

// One cycle as the worker sees it.
struct Sample {
  enum : std::uint32_t {
    kMeasured = 0x1,   // `measured` holds a finite measurement
    kFresh = 0x2,      // ... received since the previous cycle
    kCrossfade = 0x4,  // the output was a crossfade between two shapers
    kNonFinite = 0x8,  // a measurement was given but was NaN or infinite (ignored)
    // One more measurement of the cycle that follows (several arrived in one cycle): only
    // `measured`, `measured_time_ns` and the flags above count; it is no cycle of its own.
    kMeasurementOnly = 0x10,
  };
  std::int64_t time_ns = 0;
  double target = 0.0;
  double shaped = 0.0;
  double measured = 0.0;
  std::int64_t measured_time_ns = 0;  // the measurement's own timestamp
  std::uint32_t flags = 0;
  std::uint32_t shaper_id = 0;  // the shaper in use (the new one once a crossfade started)
};

// An immutable shaper as published by the worker. Built and freed on the worker side only.
struct PublishedShaper {
  std::uint32_t id = 0;
  shaping::DiscreteShaper discrete;
};

// Written by the real-time thread only, read by anyone.
struct RtCounters {
  std::atomic<std::uint64_t> cycles{0};
  std::atomic<std::uint64_t> bad_targets{0};       // NaN / inf targets ignored
  std::atomic<std::uint64_t> bad_measurements{0};  // NaN / inf measurements ignored
  std::atomic<std::uint64_t> ring_overflows{0};    // samples the worker never saw
  std::atomic<std::uint64_t> swaps_at_rest{0};
  std::atomic<std::uint64_t> swaps_crossfade{0};
  std::atomic<std::uint64_t> crossfades_started{0};
};

struct RtMeasurement {
  double position = 0.0;
  std::int64_t timestamp_ns = 0;
  bool fresh = false;
};

class AxisRt {
 public:
  // history_samples: longest shaper in samples; `initial` becomes the shaper in use.
  AxisRt(std::size_t history_samples, std::size_t ring_capacity, double cycle_period_s,
         const SwapOptions& swap, std::unique_ptr<PublishedShaper> initial);
  ~AxisRt();
  AxisRt(const AxisRt&) = delete;
  AxisRt& operator=(const AxisRt&) = delete;

  // [rt] One cycle: returns the shaped target (always finite). `measurement` may be null.
  double process(std::int64_t cycle_time_ns, double target,
                 const RtMeasurement* measurement) noexcept {
    return process(cycle_time_ns, target, measurement, measurement ? 1u : 0u);
  }
  // [rt] False until the first finite target: process() has nothing to hold then.
  bool primed() const noexcept { return primed_; }
  // [rt] The same with `count` measurements (oldest first; the host's bunched replies, each
  // with its own sampling time): every one goes to the worker.
  double process(std::int64_t cycle_time_ns, double target, const RtMeasurement* measurements,
                 std::size_t count) noexcept;

  // [worker] Hands over a new shaper; one not yet taken by the RT side is replaced (and
  // freed). False when the shaper does not fit the history (nothing published).
  bool publish(std::unique_ptr<PublishedShaper> shaper);
  // [worker] Frees shapers the RT side has retired.
  void reclaim();
  // [worker] Next sample, false when none.
  bool pop_sample(Sample& out) noexcept { return samples_.try_pop(out); }

  // [any] The id of the shaper in use, and whether a published one is still to be adopted.
  std::uint32_t active_id() const noexcept { return active_id_.load(std::memory_order_acquire); }
  bool swap_pending() const noexcept {
    return pending_.load(std::memory_order_acquire) != nullptr ||
           adopting_.load(std::memory_order_acquire);
  }
  const RtCounters& counters() const noexcept { return counters_; }
  std::size_t history_samples() const noexcept { return streaming_.history().capacity(); }
  double cycle_period_s() const noexcept { return cycle_period_s_; }

 private:
  void complete_swap() noexcept;
  // Fills the measurement fields of `s` from `m` (counts a NaN / inf one).
  void take_measurement(const RtMeasurement& m, Sample& s) noexcept;

  shaping::StreamingShaper streaming_;
  SpscRing<Sample> samples_;
  SpscRing<PublishedShaper*> retired_;
  double cycle_period_s_;
  double rest_tolerance_;
  std::uint64_t max_wait_cycles_;
  double fade_per_cycle_;

  // RT-only state.
  PublishedShaper* current_ = nullptr;
  PublishedShaper* next_ = nullptr;
  bool primed_ = false;
  bool fading_ = false;
  double fade_ = 0.0;
  std::uint64_t wait_cycles_ = 0;
  std::size_t rest_run_ = 0;  // consecutive cycles with the target within tolerance
  double last_target_ = 0.0;
  double last_shaped_ = 0.0;
  double max_step_ = 0.0;  // largest |Δ target| seen: the bound of the shaped step at a swap

  // Written by the worker (publish), read by the cycle.
  alignas(64) std::atomic<PublishedShaper*> pending_{nullptr};
  std::atomic<bool> adopting_{false};
  std::atomic<std::uint32_t> active_id_{0};
  // Written by the cycle on every call: a line of their own, so that a worker polling
  // swap_pending() or publishing does not take the counters' line away from the cycle.
  alignas(64) RtCounters counters_;
};

}  // namespace autoshaper::plugin
