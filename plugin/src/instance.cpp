#include "autoshaper/plugin/instance.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <exception>

namespace autoshaper::plugin {

Instance::Instance(PluginConfig config)
    : config_(std::move(config)),
      events_(config_.event_capacity),
      axis_count_(static_cast<std::uint32_t>(config_.axes.size())) {
  for (std::size_t i = 0; i < config_.axes.size(); ++i)
    tuners_.push_back(std::make_unique<AxisTuner>(config_.axes[i], i, events_));
  rt_.resize(config_.axes.size());
  refresh_snapshot();
}

Instance::~Instance() { deactivate(); }

Result Instance::activate(double cycle_period_s, std::string* error, bool start_worker) {
  auto fail = [&](Result r, std::string why) {
    if (error) *error = std::move(why);
    return r;
  };
  if (active()) return fail(Result::wrong_state, "already active");
  if (!(cycle_period_s >= 1e-5 && cycle_period_s <= 0.1))
    return fail(Result::invalid_argument,
                fmt::format("cycle_period_s: must be in [1e-5, 0.1] s, got {}", cycle_period_s));
  for (std::size_t i = 0; i < config_.axes.size(); ++i)
    if (config_.axes[i].bounds.frequency_min_hz >= 0.45 / cycle_period_s)
      return fail(Result::invalid_argument,
                  fmt::format("axes[{}].bounds.frequency_min_hz: {} Hz is above 0.45 × the "
                              "cycle rate ({} Hz)", i, config_.axes[i].bounds.frequency_min_hz,
                              1.0 / cycle_period_s));
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisConfig& a = config_.axes[i];
    const double nyquist_hz = 0.5 / cycle_period_s;
    for (const shaping::Mode& m : a.initial_shaper_modes)
      if (m.frequency_hz() >= nyquist_hz)
        return fail(Result::invalid_argument,
                    fmt::format("axes[{}].initial_shaper.frequency_hz: {} Hz is at or above the "
                                "Nyquist frequency of the {} s cycle ({} Hz)",
                                i, m.frequency_hz(), cycle_period_s, nyquist_hz));
  }
  // What activate reserves, counted before anything is allocated: the identification window
  // (two doubles a cycle), the ring and the shaper history of every axis.
  double reserved_bytes = 0.0, largest_window_bytes = 0.0;
  std::size_t largest_window_axis = 0;
  for (std::size_t i = 0; i < config_.axes.size(); ++i) {
    const AxisConfig& a = config_.axes[i];
    const double window = (a.identification.window_s / cycle_period_s + 64.0) * 2.0 * sizeof(double);
    const double history = (a.bounds.duration_max_s / cycle_period_s + 4.0) * 2.0 * sizeof(double);
    reserved_bytes += window + history + static_cast<double>(config_.ring_capacity) * sizeof(Sample);
    if (window > largest_window_bytes) {
      largest_window_bytes = window;
      largest_window_axis = i;
    }
  }
  if (reserved_bytes > kMaxReservedBytes)
    return fail(Result::invalid_argument,
                fmt::format("axes[{}].identification.window_s: {} axes at a {} s cycle would "
                            "reserve {:.0f} MiB (this axis's window alone {:.0f} MiB), more than "
                            "the {:.0f} MiB limit; shorten window_s or ring_capacity, or use "
                            "fewer axes",
                            largest_window_axis, config_.axes.size(), cycle_period_s,
                            reserved_bytes / 1048576.0, largest_window_bytes / 1048576.0,
                            kMaxReservedBytes / 1048576.0));
  {
    std::lock_guard lock(tuner_mutex_);
    std::vector<std::unique_ptr<AxisRt>> fresh(tuners_.size());
    try {
      for (std::size_t i = 0; i < tuners_.size(); ++i)
        fresh[i] = tuners_[i]->make_rt(cycle_period_s, config_.ring_capacity);
    } catch (const std::exception& e) {
      for (auto& t : tuners_) t->detach();  // before `fresh` goes
      return fail(Result::invalid_argument, e.what());
    }
    {
      std::lock_guard status_lock(status_mutex_);
      rt_ = std::move(fresh);
      cycle_period_s_ = cycle_period_s;  // status_json() reads it from any thread
    }
    refresh_snapshot();
  }
  active_.store(true, std::memory_order_release);
  if (start_worker) {
    stop_ = false;
    worker_ = std::thread([this] { worker_loop(); });
  }
  return Result::ok;
}

void Instance::stop_worker() {
  if (!worker_.joinable()) return;
  {
    std::lock_guard lock(wake_mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  worker_.join();
}

Result Instance::deactivate() {
  if (!active()) return Result::wrong_state;
  active_.store(false, std::memory_order_release);
  stop_worker();
  std::lock_guard lock(tuner_mutex_);
  for (auto& t : tuners_) t->detach();
  refresh_snapshot();
  return Result::ok;
}

void Instance::worker_loop() {
  const auto period = std::chrono::duration<double>(config_.worker_period_s);
  std::unique_lock wake(wake_mutex_);
  while (!stop_) {
    wake.unlock();
    run_worker_once();
    wake.lock();
    wake_.wait_for(wake, period, [this] { return stop_; });
  }
}

void Instance::run_worker_once() {
  std::lock_guard lock(tuner_mutex_);
  for (auto& t : tuners_) {
    try {
      t->poll();
    } catch (const std::exception& e) {
      events_.log({{"event", "error"}, {"detail", e.what()}});
    }
  }
  refresh_snapshot();
}

void Instance::refresh_snapshot() {
  std::vector<nlohmann::json> s;
  for (const auto& t : tuners_) s.push_back(t->status());
  std::lock_guard lock(status_mutex_);
  snapshot_ = std::move(s);
}

Result Instance::command(std::uint32_t axis, TunerCommand command, const std::string& argument,
                         std::string* error) {
  if (axis >= axis_count_) {
    if (error) *error = fmt::format("axis {}: no such axis ({} configured)", axis, axis_count_);
    return Result::no_such_axis;
  }
  std::lock_guard lock(tuner_mutex_);
  const bool ok = tuners_[axis]->command(command, argument, error);
  refresh_snapshot();
  if (ok) return Result::ok;
  const bool inactive = (command == TunerCommand::roll_back || command == TunerCommand::reset) &&
                        !active();
  return inactive ? Result::wrong_state : Result::invalid_argument;
}

std::string Instance::status_json() const {
  nlohmann::json axes = nlohmann::json::array();
  std::lock_guard lock(status_mutex_);
  for (std::size_t i = 0; i < snapshot_.size(); ++i) {
    nlohmann::json a = snapshot_[i];
    if (rt_[i]) {
      const RtCounters& c = rt_[i]->counters();
      a["cycles"] = c.cycles.load(std::memory_order_relaxed);
      a["nan_targets_ignored"] = c.bad_targets.load(std::memory_order_relaxed);
      a["nan_measurements_ignored"] = c.bad_measurements.load(std::memory_order_relaxed);
      a["ring_overflows"] = c.ring_overflows.load(std::memory_order_relaxed);
      a["swaps_at_rest"] = c.swaps_at_rest.load(std::memory_order_relaxed);
      a["swaps_crossfade"] = c.swaps_crossfade.load(std::memory_order_relaxed);
      a["history_samples"] = rt_[i]->history_samples();
    }
    axes.push_back(std::move(a));
  }
  nlohmann::json j = {{"plugin", "autoshaper"},
                      {"active", active()},
                      {"cycle_period_s", cycle_period_s_},
                      {"events_dropped", events_.dropped()},
                      {"axes", axes}};
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace autoshaper::plugin
