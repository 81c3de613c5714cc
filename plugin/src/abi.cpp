// The C ABI of plugin.h over Instance. No exception crosses it: every [ctl]/[any] function
// catches everything; process() is noexcept.
#include <algorithm>
#include <cstring>
#include <exception>
#include <new>
#include <string>

#include "autoshaper/plugin.h"
#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/instance.hpp"

static_assert(AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE ==
              autoshaper::plugin::Instance::kMaxMeasurementsPerCycle);

struct autoshaper_instance {
  explicit autoshaper_instance(autoshaper::plugin::PluginConfig config) : impl(std::move(config)) {}
  autoshaper::plugin::Instance impl;
};

namespace {

using autoshaper::plugin::Instance;
using autoshaper::plugin::Result;

void write_error(char* error, size_t size, const std::string& message) {
  if (!error || size == 0) return;
  const size_t n = std::min(size - 1, message.size());
  std::memcpy(error, message.data(), n);
  error[n] = '\0';
}

int code(Result r) { return static_cast<int>(r); }

autoshaper_instance* api_create(const char* config_json, char* error, size_t error_size) {
  try {
    if (!config_json) {
      write_error(error, error_size, "(root): configuration is NULL");
      return nullptr;
    }
    std::string why;
    auto config = autoshaper::plugin::parse_config(config_json, &why);
    if (!config) {
      write_error(error, error_size, why);
      return nullptr;
    }
    return new autoshaper_instance(std::move(*config));
  } catch (const std::exception& e) {
    write_error(error, error_size, std::string("create failed: ") + e.what());
  } catch (...) {
    write_error(error, error_size, "create failed");
  }
  return nullptr;
}

void api_destroy(autoshaper_instance* instance) {
  try {
    delete instance;
  } catch (...) {
  }
}

int api_activate(autoshaper_instance* instance, double cycle_period_s, char* error,
                 size_t error_size) {
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  try {
    std::string why;
    const Result r = instance->impl.activate(cycle_period_s, &why);
    if (r != Result::ok) write_error(error, error_size, why);
    return code(r);
  } catch (const std::exception& e) {
    write_error(error, error_size, e.what());
  } catch (...) {
  }
  return AUTOSHAPER_INTERNAL_ERROR;
}

int api_deactivate(autoshaper_instance* instance) {
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  try {
    return code(instance->impl.deactivate());
  } catch (...) {
  }
  return AUTOSHAPER_INTERNAL_ERROR;
}

int api_process(autoshaper_instance* instance, uint32_t axis, int64_t cycle_time_ns,
                double target, const autoshaper_measurement* measurement,
                double* shaped_target) noexcept {
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  autoshaper::plugin::RtMeasurement m;
  const autoshaper::plugin::RtMeasurement* mp = nullptr;
  if (measurement) {
    m.position = measurement->position;
    m.timestamp_ns = measurement->timestamp_ns;
    m.fresh = (measurement->flags & AUTOSHAPER_MEASUREMENT_FRESH) != 0;
    mp = &m;
  }
  return code(instance->impl.process(axis, cycle_time_ns, target, mp, shaped_target));
}

int api_process_measurements(autoshaper_instance* instance, uint32_t axis,
                             int64_t cycle_time_ns, double target,
                             const autoshaper_measurement* measurements, uint32_t count,
                             double* shaped_target) noexcept {
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  if (count > AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE || (count > 0 && !measurements))
    return AUTOSHAPER_INVALID_ARGUMENT;
  autoshaper::plugin::RtMeasurement m[AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE];
  for (uint32_t k = 0; k < count; ++k) {
    m[k].position = measurements[k].position;
    m[k].timestamp_ns = measurements[k].timestamp_ns;
    m[k].fresh = (measurements[k].flags & AUTOSHAPER_MEASUREMENT_FRESH) != 0;
  }
  return code(instance->impl.process(axis, cycle_time_ns, target, m, count, shaped_target));
}

int api_status_json(autoshaper_instance* instance, char* buffer, size_t size, size_t* needed) {
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  try {
    const std::string s = instance->impl.status_json();
    if (needed) *needed = s.size() + 1;
    if (!buffer || size < s.size() + 1) {
      if (buffer && size > 0) buffer[0] = '\0';
      return AUTOSHAPER_BUFFER_TOO_SMALL;
    }
    std::memcpy(buffer, s.c_str(), s.size() + 1);
    return AUTOSHAPER_OK;
  } catch (...) {
  }
  return AUTOSHAPER_INTERNAL_ERROR;
}

int api_take_events(autoshaper_instance* instance, char* buffer, size_t size, size_t* written) {
  if (!instance || !buffer || size == 0) return AUTOSHAPER_INVALID_ARGUMENT;
  try {
    size_t n = 0;
    const bool ok = instance->impl.events().take(buffer, size, &n);
    if (written) *written = n;
    return ok ? AUTOSHAPER_OK : AUTOSHAPER_BUFFER_TOO_SMALL;
  } catch (...) {
  }
  return AUTOSHAPER_INTERNAL_ERROR;
}

int api_command(autoshaper_instance* instance, uint32_t axis, int command, const char* argument,
                char* error, size_t error_size) {
  using autoshaper::plugin::TunerCommand;
  if (!instance) return AUTOSHAPER_INVALID_ARGUMENT;
  try {
    TunerCommand c{};
    switch (command) {
      case AUTOSHAPER_COMMAND_REIDENTIFY: c = TunerCommand::reidentify; break;
      case AUTOSHAPER_COMMAND_FREEZE: c = TunerCommand::freeze; break;
      case AUTOSHAPER_COMMAND_ROLL_BACK: c = TunerCommand::roll_back; break;
      case AUTOSHAPER_COMMAND_RESET: c = TunerCommand::reset; break;
      case AUTOSHAPER_COMMAND_SET_MODE: c = TunerCommand::set_mode; break;
      default:
        write_error(error, error_size, "command: unknown command " + std::to_string(command));
        return AUTOSHAPER_INVALID_ARGUMENT;
    }
    std::string why;
    const Result r = instance->impl.command(axis, c, argument ? argument : "", &why);
    if (r != Result::ok) write_error(error, error_size, why);
    return code(r);
  } catch (const std::exception& e) {
    write_error(error, error_size, e.what());
  } catch (...) {
  }
  return AUTOSHAPER_INTERNAL_ERROR;
}

uint32_t api_axis_count(const autoshaper_instance* instance) {
  return instance ? instance->impl.axis_count() : 0u;
}

const autoshaper_plugin_api kApi = {
    AUTOSHAPER_ABI_MAJOR, AUTOSHAPER_ABI_MINOR, sizeof(autoshaper_plugin_api), 0u,
    "autoshaper", AUTOSHAPER_PLUGIN_VERSION,
    api_create, api_destroy, api_activate, api_deactivate, api_process, api_status_json,
    api_take_events, api_command, api_axis_count, api_process_measurements};

}  // namespace

extern "C" AUTOSHAPER_EXPORT const autoshaper_plugin_api* autoshaper_plugin_entry(
    uint32_t host_abi_major) {
  return host_abi_major == AUTOSHAPER_ABI_MAJOR ? &kApi : nullptr;
}
