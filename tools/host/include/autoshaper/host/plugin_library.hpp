// Loading the autoshaper plugin (plugin/include/autoshaper/plugin.h) with dlopen, refusing
// what does not speak this host's ABI, and an owning handle for one plugin instance.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "autoshaper/plugin.h"

namespace autoshaper::host {

// Anything the host refuses to run with: a missing or foreign plugin, an ABI mismatch, a
// configuration the host or the plugin rejects. The message says what and where.
class HostError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class PluginLibrary {
 public:
  // dlopen(RTLD_NOW | RTLD_LOCAL), look up autoshaper_plugin_entry, ask for ABI major
  // AUTOSHAPER_ABI_MAJOR and check the table (major, struct_size, function pointers). Throws
  // HostError naming the path and the reason.
  explicit PluginLibrary(const std::string& path);
  ~PluginLibrary();
  PluginLibrary(const PluginLibrary&) = delete;
  PluginLibrary& operator=(const PluginLibrary&) = delete;

  const autoshaper_plugin_api& api() const noexcept { return *api_; }
  const std::string& path() const noexcept { return path_; }
  // "autoshaper 0.1.0, ABI 1.0"
  std::string describe() const;

 private:
  std::string path_;
  void* handle_ = nullptr;
  const autoshaper_plugin_api* api_ = nullptr;
};

// One instance, destroyed (after deactivate) with the handle. The library must outlive it.
class PluginInstance {
 public:
  // Throws HostError("plugin refused the configuration: <plugin's message>").
  PluginInstance(const PluginLibrary& library, const std::string& config_json);
  ~PluginInstance();
  PluginInstance(const PluginInstance&) = delete;
  PluginInstance& operator=(const PluginInstance&) = delete;

  void activate(double cycle_period_s);  // throws HostError with the plugin's message
  void deactivate() noexcept;
  bool active() const noexcept { return active_; }

  // [rt] straight through to the table.
  int process(std::uint32_t axis, std::int64_t cycle_time_ns, double target,
              const autoshaper_measurement* measurement, double* shaped_target) noexcept {
    return api_->process(instance_, axis, cycle_time_ns, target, measurement, shaped_target);
  }

  // True when the plugin's table has process_measurements (ABI >= 1.1).
  bool takes_several_measurements() const noexcept {
    return api_->struct_size >= offsetof(autoshaper_plugin_api, process_measurements) +
                                    sizeof(api_->process_measurements) &&
           api_->process_measurements != nullptr;
  }
  // [rt] ABI 1.1: every measurement of the cycle (count <= AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE).
  // Only when takes_several_measurements().
  int process_measurements(std::uint32_t axis, std::int64_t cycle_time_ns, double target,
                           const autoshaper_measurement* measurements, std::uint32_t count,
                           double* shaped_target) noexcept {
    return api_->process_measurements(instance_, axis, cycle_time_ns, target, measurements, count,
                                      shaped_target);
  }

  std::uint32_t axis_count() const noexcept { return api_->axis_count(instance_); }
  std::string status_json() const;
  // Events since the last call, JSON lines (possibly empty).
  std::string take_events();
  // Throws HostError with the plugin's message when refused.
  void command(std::uint32_t axis, int command, const char* argument = nullptr);

 private:
  const autoshaper_plugin_api* api_;
  autoshaper_instance* instance_ = nullptr;
  bool active_ = false;
};

}  // namespace autoshaper::host
