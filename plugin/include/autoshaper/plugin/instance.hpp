// One plugin instance: the configured axes, each a real-time half (AxisRt) and a worker half
// (AxisTuner), the worker thread and the event log. The C ABI (plugin.h) is a thin layer over
// this class; tests use it directly too (with the worker thread or driving it by hand).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "autoshaper/plugin/axis_rt.hpp"
#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/event_log.hpp"
#include "autoshaper/plugin/tuner.hpp"

namespace autoshaper::plugin {

enum class Result { ok = 0, invalid_argument = 1, no_such_axis = 2, wrong_state = 3,
                    buffer_too_small = 4, internal_error = 5 };

class Instance {
 public:
  explicit Instance(PluginConfig config);
  ~Instance();

  // [ctl] start_worker = false: the caller drives the worker with run_worker_once().
  Result activate(double cycle_period_s, std::string* error, bool start_worker = true);
  Result deactivate();
  bool active() const noexcept { return active_.load(std::memory_order_acquire); }

  // [rt]
  Result process(std::uint32_t axis, std::int64_t cycle_time_ns, double target,
                 const RtMeasurement* measurement, double* shaped_target) noexcept {
    if (axis >= axis_count_) return Result::no_such_axis;
    if (!shaped_target) return Result::invalid_argument;
    if (!active_.load(std::memory_order_acquire)) return Result::wrong_state;
    const double y = rt_[axis]->process(cycle_time_ns, target, measurement);
    // No finite target yet: there is no previous shaped target to hold (0 would be a jump).
    if (!rt_[axis]->primed()) return Result::invalid_argument;
    *shaped_target = y;
    return Result::ok;
  }
  // [rt] With `count` measurements (oldest first), at most kMaxMeasurementsPerCycle.
  static constexpr std::size_t kMaxMeasurementsPerCycle = 64;
  Result process(std::uint32_t axis, std::int64_t cycle_time_ns, double target,
                 const RtMeasurement* measurements, std::size_t count,
                 double* shaped_target) noexcept {
    if (axis >= axis_count_) return Result::no_such_axis;
    if (!shaped_target || (count > 0 && !measurements) || count > kMaxMeasurementsPerCycle)
      return Result::invalid_argument;
    if (!active_.load(std::memory_order_acquire)) return Result::wrong_state;
    const double y = rt_[axis]->process(cycle_time_ns, target, measurements, count);
    if (!rt_[axis]->primed()) return Result::invalid_argument;
    *shaped_target = y;
    return Result::ok;
  }

  // [ctl] One pass of the worker over all axes (what the worker thread does periodically).
  void run_worker_once();

  Result command(std::uint32_t axis, TunerCommand command, const std::string& argument,
                 std::string* error);
  // [any]
  std::string status_json() const;
  EventLog& events() { return events_; }
  std::uint32_t axis_count() const noexcept { return axis_count_; }

  // Tests: the halves of one axis (valid while active / for the instance's lifetime).
  AxisRt& rt(std::uint32_t axis) { return *rt_[axis]; }
  AxisTuner& tuner(std::uint32_t axis) { return *tuners_[axis]; }

 private:
  void worker_loop();
  void stop_worker();
  void refresh_snapshot();  // under tuner_mutex_

  PluginConfig config_;
  EventLog events_;
  std::vector<std::unique_ptr<AxisTuner>> tuners_;

  // What process() reads on every call, on a cache line of its own: beside the event log and
  // the mutexes (written by the worker on every pass) each pass cost the cycle a coherence miss.
  alignas(64) std::atomic<bool> active_{false};
  std::uint32_t axis_count_;
  std::vector<std::unique_ptr<AxisRt>> rt_;  // replaced by activate() only (under both locks)

  alignas(64) double cycle_period_s_ = 0.0;  // written under status_mutex_ (status_json reads)
  mutable std::mutex tuner_mutex_;  // tuners_ and rt_ ownership (never taken by the RT path)
  mutable std::mutex status_mutex_;
  std::vector<nlohmann::json> snapshot_;

  std::thread worker_;
  std::mutex wake_mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
};

}  // namespace autoshaper::plugin
