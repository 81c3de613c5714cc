// A pass-through plugin for bench_latency: loaded by the host like the real plugin (dlopen,
// the same ABI), it loads the real one and forwards every call, timing process() on
// CLOCK_MONOTONIC. The bench points it at the real plugin with
// autoshaper_timing_shim_load() before the host opens it, and reads the times of the calls
// made since the last autoshaper_timing_shim_take() (cycle thread only: no atomics needed).
#include <dlfcn.h>
#include <time.h>

#include <cstdint>
#include <cstdio>

#include "autoshaper/plugin.h"

struct autoshaper_timing_shim_state {
  std::uint32_t count;       // calls recorded since the last take (at most 64 kept)
  std::uint32_t ns[64];      // their durations
};

namespace {

const autoshaper_plugin_api* g_real = nullptr;
autoshaper_plugin_api g_table{};
autoshaper_timing_shim_state g_state{};

inline std::int64_t now_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

int timed_process(autoshaper_instance* instance, uint32_t axis, int64_t cycle_time_ns,
                  double target, const autoshaper_measurement* measurement,
                  double* shaped_target) noexcept {
  const std::int64_t a = now_ns();
  const int r = g_real->process(instance, axis, cycle_time_ns, target, measurement, shaped_target);
  const std::int64_t b = now_ns();
  if (g_state.count < 64) g_state.ns[g_state.count] = static_cast<std::uint32_t>(b - a);
  ++g_state.count;
  return r;
}

}  // namespace

extern "C" {

// Loads the real plugin; false with a message on stderr when it cannot.
__attribute__((visibility("default"))) bool autoshaper_timing_shim_load(const char* path) {
  void* h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    std::fprintf(stderr, "timing shim: %s\n", dlerror());
    return false;
  }
  auto entry = reinterpret_cast<autoshaper_plugin_entry_fn>(dlsym(h, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
  g_real = entry ? entry(AUTOSHAPER_ABI_MAJOR) : nullptr;
  if (!g_real) {
    std::fprintf(stderr, "timing shim: %s: no ABI %u entry\n", path, AUTOSHAPER_ABI_MAJOR);
    return false;
  }
  g_table = *g_real;
  g_table.process = timed_process;
  return true;
}

__attribute__((visibility("default"))) autoshaper_timing_shim_state* autoshaper_timing_shim_take() {
  return &g_state;
}

__attribute__((visibility("default"))) const autoshaper_plugin_api* autoshaper_plugin_entry(
    uint32_t host_abi_major) {
  return g_real && host_abi_major == AUTOSHAPER_ABI_MAJOR ? &g_table : nullptr;
}

}  // extern "C"
