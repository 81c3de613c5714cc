// Test doubles of the plugin, one shared library per variant (FAKE_VARIANT):
//   1 pass-through: a well-behaved ABI 1.0 plugin whose shaped target is the target; it counts
//     the fresh measurements it gets (axis 0) and those whose time is not after the previous;
//   2 wrong ABI: the entry answers only ABI major 2 (NULL for this host);
//   3 lying table: the entry answers, but its table says major 2;
//   4 no entry: a library without autoshaper_plugin_entry.
// The pass-through refuses a configuration whose axis has a tolerance outside (0, 0.5].
#define AUTOSHAPER_BUILDING_PLUGIN
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <new>
#include <string>

#include <nlohmann/json.hpp>

#include "autoshaper/plugin.h"

struct autoshaper_instance {
  std::uint32_t axes = 0;
  bool active = false;
  double last[64] = {};
  std::uint64_t calls = 0;
  std::uint64_t fresh = 0;         // fresh measurements of axis 0
  std::uint64_t out_of_order = 0;  // ... whose timestamp was not after the previous one
  std::int64_t last_time_ns = 0;
  bool event_pending = true;
};

namespace {

void put(char* error, std::size_t size, const std::string& m) {
  if (error && size > 0) std::snprintf(error, size, "%s", m.c_str());
}

autoshaper_instance* create(const char* config, char* error, std::size_t size) {
  const auto j = nlohmann::json::parse(config ? config : "", nullptr, false);
  if (j.is_discarded() || !j.is_object()) return put(error, size, "not a JSON object"), nullptr;
  if (!j.contains("axes") || !j["axes"].is_array() || j["axes"].empty() || j["axes"].size() > 64)
    return put(error, size, "axes: must be an array of 1 to 64 axes"), nullptr;
  for (std::size_t i = 0; i < j["axes"].size(); ++i) {
    const auto& a = j["axes"][i];
    if (a.contains("tolerance")) {
      const double t = a["tolerance"].is_number() ? a["tolerance"].get<double>() : -1.0;
      if (!(t > 0.0 && t <= 0.5)) {
        put(error, size, "axes[" + std::to_string(i) + "].tolerance: must be in (0, 0.5]");
        return nullptr;
      }
    }
  }
  auto* inst = new (std::nothrow) autoshaper_instance;
  if (inst) inst->axes = static_cast<std::uint32_t>(j["axes"].size());
  return inst;
}
void destroy(autoshaper_instance* i) { delete i; }
int activate(autoshaper_instance* i, double period, char* error, std::size_t size) {
  if (!(period > 0.0)) return put(error, size, "cycle period must be > 0"), AUTOSHAPER_INVALID_ARGUMENT;
  i->active = true;
  return AUTOSHAPER_OK;
}
int deactivate(autoshaper_instance* i) {
  i->active = false;
  return AUTOSHAPER_OK;
}
int process(autoshaper_instance* i, std::uint32_t axis, std::int64_t, double target,
            const autoshaper_measurement* m, double* shaped) {
  if (!i || !shaped) return AUTOSHAPER_INVALID_ARGUMENT;
  if (axis >= i->axes) return AUTOSHAPER_NO_SUCH_AXIS;
  if (!i->active) return AUTOSHAPER_WRONG_STATE;
  if (axis == 0 && m && (m->flags & AUTOSHAPER_MEASUREMENT_FRESH)) {
    if (i->fresh > 0 && m->timestamp_ns <= i->last_time_ns) ++i->out_of_order;
    i->last_time_ns = m->timestamp_ns;
    ++i->fresh;
  }
  if (std::isfinite(target)) i->last[axis] = target;
  *shaped = i->last[axis];
  ++i->calls;
  return AUTOSHAPER_OK;
}
int status_json(autoshaper_instance* i, char* buffer, std::size_t size, std::size_t* needed) {
  const std::string s = "{\"plugin\":\"fake\",\"calls\":" + std::to_string(i->calls) +
                        ",\"fresh\":" + std::to_string(i->fresh) +
                        ",\"out_of_order\":" + std::to_string(i->out_of_order) + "}";
  if (needed) *needed = s.size() + 1;
  if (size < s.size() + 1) return AUTOSHAPER_BUFFER_TOO_SMALL;
  std::memcpy(buffer, s.c_str(), s.size() + 1);
  return AUTOSHAPER_OK;
}
int take_events(autoshaper_instance* i, char* buffer, std::size_t size, std::size_t* written) {
  const std::string s = i->event_pending ? "{\"event\":\"fake\"}\n" : "";
  *written = 0;
  if (size < s.size() + 1) return AUTOSHAPER_BUFFER_TOO_SMALL;
  std::memcpy(buffer, s.c_str(), s.size() + 1);
  *written = s.size();
  i->event_pending = false;
  return AUTOSHAPER_OK;
}
int command(autoshaper_instance*, std::uint32_t, int, const char*, char* error, std::size_t size) {
  put(error, size, "the fake plugin takes no commands");
  return AUTOSHAPER_INVALID_ARGUMENT;
}
std::uint32_t axis_count(const autoshaper_instance* i) { return i->axes; }

[[maybe_unused]] autoshaper_plugin_api make_table(std::uint32_t major) {
  autoshaper_plugin_api t{};
  t.abi_major = major;
  // A plugin built against ABI 1.0: its table ends at axis_count (no process_measurements),
  // so the host must hand it one measurement per cycle (the older hosts' way).
  t.abi_minor = 0;
  t.struct_size = static_cast<std::uint32_t>(offsetof(autoshaper_plugin_api, process_measurements));
  t.name = "fake";
  t.version = "0.0.1";
  t.create = create;
  t.destroy = destroy;
  t.activate = activate;
  t.deactivate = deactivate;
  t.process = process;
  t.status_json = status_json;
  t.take_events = take_events;
  t.command = command;
  t.axis_count = axis_count;
  return t;
}

}  // namespace

#if FAKE_VARIANT == 4
extern "C" AUTOSHAPER_EXPORT int not_an_autoshaper_plugin(void) { return 0; }
#else
extern "C" AUTOSHAPER_EXPORT const autoshaper_plugin_api* autoshaper_plugin_entry(std::uint32_t major) {
#if FAKE_VARIANT == 1
  static const autoshaper_plugin_api table = make_table(AUTOSHAPER_ABI_MAJOR);
  return major == AUTOSHAPER_ABI_MAJOR ? &table : nullptr;
#elif FAKE_VARIANT == 2
  static const autoshaper_plugin_api table = make_table(2);
  return major == 2 ? &table : nullptr;
#else
  static const autoshaper_plugin_api table = make_table(2);
  (void)major;
  return &table;
#endif
}
#endif
