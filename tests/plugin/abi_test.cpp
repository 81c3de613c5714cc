// The shared library as a host sees it: its exported symbols, the ABI check, and one instance
// driven through the function table after dlopen.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cstddef>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "autoshaper/plugin.h"
#include "autoshaper/tools/process.hpp"

#ifndef AUTOSHAPER_PLUGIN_PATH
#error "AUTOSHAPER_PLUGIN_PATH must name libautoshaper_plugin.so"
#endif

namespace {

struct Library {
  // RTLD_NODELETE: unloading would leave LeakSanitizer the never-freed singletons of the
  // statically linked dependencies (reachable while loaded) as "leaks".
  Library() : handle(dlopen(AUTOSHAPER_PLUGIN_PATH, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE)) {}
  ~Library() {
    if (handle) dlclose(handle);
  }
  autoshaper_plugin_entry_fn entry() const {
    return reinterpret_cast<autoshaper_plugin_entry_fn>(
        dlsym(handle, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
  }
  void* handle;
};

TEST(PluginAbi, ExportsExactlyTheEntrySymbol) {
  const std::string out = autoshaper::tools::run_process({"nm", "-D", "--defined-only", AUTOSHAPER_PLUGIN_PATH}).out;
  std::istringstream lines(out);
  std::set<std::string> names;
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream fields(line);
    std::string a, b, c;
    fields >> a >> b >> c;
    names.insert(c.empty() ? b : c);
  }
  EXPECT_EQ(names, std::set<std::string>{"autoshaper_plugin_entry"}) << out;
}

TEST(PluginAbi, EntryReturnsNullOnAnAbiMajorMismatch) {
  Library lib;
  ASSERT_NE(lib.handle, nullptr) << dlerror();
  ASSERT_NE(lib.entry(), nullptr);
  EXPECT_EQ(lib.entry()(AUTOSHAPER_ABI_MAJOR + 1), nullptr);
  EXPECT_EQ(lib.entry()(0), nullptr);
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  EXPECT_EQ(api->abi_major, AUTOSHAPER_ABI_MAJOR);
  EXPECT_EQ(api->abi_minor, AUTOSHAPER_ABI_MINOR);
  EXPECT_EQ(api->struct_size, sizeof(autoshaper_plugin_api));
  EXPECT_STREQ(api->name, "autoshaper");
}

TEST(PluginAbi, CreateRefusesABadConfigurationWithAMessageNamingTheField) {
  Library lib;
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  char error[256] = "";
  EXPECT_EQ(api->create(R"({"axes": [{"node_id": 1, "tolerance": -1}]})", error, sizeof error),
            nullptr);
  EXPECT_NE(std::string(error).find("axes[0].tolerance"), std::string::npos) << error;
  EXPECT_EQ(api->create(nullptr, error, sizeof error), nullptr);
  EXPECT_EQ(api->create("{", error, 4), nullptr);  // a short error buffer is still terminated
  EXPECT_EQ(std::string(error).size(), 3u);
}

// ABI 1.1 (issue 16): process_measurements appended to the table; the 1.0 entries unchanged.
TEST(PluginAbi, TakesSeveralMeasurementsPerCycleThroughTheTable) {
  Library lib;
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  EXPECT_EQ(api->abi_minor, 1u);
  ASSERT_GE(api->struct_size,
            offsetof(autoshaper_plugin_api, process_measurements) + sizeof(void*));
  ASSERT_NE(api->process_measurements, nullptr);
  char error[512] = "";
  autoshaper_instance* inst = api->create(R"({"axes": [{"node_id": 1}]})", error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, 1e-3, error, sizeof error), AUTOSHAPER_OK) << error;
  autoshaper_measurement m[AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE + 1] = {};
  for (std::uint32_t k = 0; k <= AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE; ++k) {
    m[k].position = 1.0;
    m[k].timestamp_ns = k;
    m[k].flags = AUTOSHAPER_MEASUREMENT_FRESH;
  }
  double y = 0.0;
  EXPECT_EQ(api->process_measurements(inst, 0, 10, 1.0, m, 3, &y), AUTOSHAPER_OK);
  EXPECT_EQ(y, 1.0);
  EXPECT_EQ(api->process_measurements(inst, 0, 11, 1.0, nullptr, 0, &y), AUTOSHAPER_OK);
  EXPECT_EQ(api->process_measurements(inst, 0, 12, 1.0, m, AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE, &y),
            AUTOSHAPER_OK);
  EXPECT_EQ(api->process_measurements(inst, 0, 13, 1.0, m, AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE + 1, &y),
            AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_EQ(api->process_measurements(inst, 0, 13, 1.0, nullptr, 2, &y), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_EQ(api->process_measurements(inst, 1, 13, 1.0, m, 1, &y), AUTOSHAPER_NO_SUCH_AXIS);
  EXPECT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  EXPECT_EQ(api->process_measurements(inst, 0, 14, 1.0, m, 1, &y), AUTOSHAPER_WRONG_STATE);
  api->destroy(inst);
}

TEST(PluginAbi, RunsAnInstanceThroughTheTable) {
  Library lib;
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  char error[512] = "";
  autoshaper_instance* inst = api->create(
      R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zvd", "frequency_hz": 5}},
                   {"node_id": 2}]})",
      error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  EXPECT_EQ(api->axis_count(inst), 2u);
  double y = 0.0;
  EXPECT_EQ(api->process(inst, 0, 0, 1.0, nullptr, &y), AUTOSHAPER_WRONG_STATE);
  EXPECT_EQ(api->activate(inst, 0.0, error, sizeof error), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_NE(std::string(error).find("cycle_period_s"), std::string::npos) << error;
  EXPECT_EQ(api->activate(inst, 1e-3, error, sizeof error), AUTOSHAPER_OK) << error;
  EXPECT_EQ(api->activate(inst, 1e-3, error, sizeof error), AUTOSHAPER_WRONG_STATE);
  autoshaper_measurement m{0.0, 0, AUTOSHAPER_MEASUREMENT_FRESH, 0};
  for (int k = 0; k < 2000; ++k) {
    const double target = k < 500 ? 0.0 : (k < 1000 ? 10.0 * (k - 500) : 5000.0);
    m.timestamp_ns = k * 1'000'000;
    ASSERT_EQ(api->process(inst, 0, m.timestamp_ns, target, &m, &y), AUTOSHAPER_OK);
    ASSERT_EQ(api->process(inst, 1, m.timestamp_ns, target, nullptr, &y), AUTOSHAPER_OK);
    m.position = y;
  }
  EXPECT_EQ(api->process(inst, 2, 0, 1.0, nullptr, &y), AUTOSHAPER_NO_SUCH_AXIS);
  EXPECT_EQ(api->process(inst, 0, 0, 1.0, nullptr, nullptr), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_EQ(api->process(inst, 0, 0, std::numeric_limits<double>::quiet_NaN(), nullptr, &y),
            AUTOSHAPER_OK);
  EXPECT_TRUE(std::isfinite(y));

  size_t needed = 0;
  char tiny[8];
  EXPECT_EQ(api->status_json(inst, tiny, sizeof tiny, &needed), AUTOSHAPER_BUFFER_TOO_SMALL);
  ASSERT_GT(needed, sizeof tiny);
  std::vector<char> status(needed);
  ASSERT_EQ(api->status_json(inst, status.data(), status.size(), &needed), AUTOSHAPER_OK);
  const std::string s(status.data());
  EXPECT_NE(s.find("\"nan_targets_ignored\":1"), std::string::npos) << s;
  EXPECT_NE(s.find("\"node_id\":2"), std::string::npos) << s;

  EXPECT_EQ(api->command(inst, 0, AUTOSHAPER_COMMAND_SET_MODE, "recommend", error, sizeof error),
            AUTOSHAPER_OK);
  EXPECT_EQ(api->command(inst, 0, AUTOSHAPER_COMMAND_SET_MODE, "sometimes", error, sizeof error),
            AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_NE(std::string(error).find("sometimes"), std::string::npos);
  EXPECT_EQ(api->command(inst, 0, 99, nullptr, error, sizeof error), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_EQ(api->command(inst, 5, AUTOSHAPER_COMMAND_FREEZE, "on", error, sizeof error),
            AUTOSHAPER_NO_SUCH_AXIS);
  EXPECT_EQ(api->command(inst, 1, AUTOSHAPER_COMMAND_FREEZE, "on", error, sizeof error),
            AUTOSHAPER_OK);

  std::vector<char> events(1 << 16);
  size_t written = 0;
  EXPECT_EQ(api->take_events(inst, events.data(), events.size(), &written), AUTOSHAPER_OK);
  EXPECT_GT(written, 0u);
  EXPECT_EQ(events[written - 1], '\n');
  EXPECT_NE(std::string(events.data()).find("\"event\":\"activated\""), std::string::npos);

  EXPECT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  EXPECT_EQ(api->process(inst, 0, 0, 1.0, nullptr, &y), AUTOSHAPER_WRONG_STATE);
  api->destroy(inst);
  api->destroy(nullptr);
}

}  // namespace

// Issue 15 row 4: a NaN target before any finite one has no previous shaped target to hold
// (the plugin answered OK with 0, a jump to position 0), and stamps far apart overflowed
// `ns - t0` in the tuner (UB; events said time_s -9.2e9).
TEST(PluginAbi, RefusesANanFirstTargetAndTimesEventsFromStampsFarApart) {
  Library lib;
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  char error[512] = "";
  autoshaper_instance* inst = api->create(R"({"axes": [{"node_id": 1}]})", error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, 1e-3, error, sizeof error), AUTOSHAPER_OK) << error;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::int64_t lo = std::numeric_limits<std::int64_t>::min();
  const std::int64_t hi = std::numeric_limits<std::int64_t>::max();
  double y = 1234.0;
  EXPECT_EQ(api->process(inst, 0, lo, nan, nullptr, &y), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_EQ(y, 1234.0);
  autoshaper_measurement m{5.0, lo, AUTOSHAPER_MEASUREMENT_FRESH, 0};
  EXPECT_EQ(api->process(inst, 0, lo, 5.0, &m, &y), AUTOSHAPER_OK);
  EXPECT_EQ(y, 5.0);
  EXPECT_EQ(api->process(inst, 0, lo + 1, nan, &m, &y), AUTOSHAPER_OK);  // holds 5 now
  EXPECT_EQ(y, 5.0);
  for (int k = 0; k < 50; ++k) {
    m.timestamp_ns = hi - 50 + k;
    ASSERT_EQ(api->process(inst, 0, m.timestamp_ns, 5.0 + k, &m, &y), AUTOSHAPER_OK);
    EXPECT_TRUE(std::isfinite(y));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the worker polls
  EXPECT_EQ(api->command(inst, 0, AUTOSHAPER_COMMAND_FREEZE, "on", error, sizeof error),
            AUTOSHAPER_OK);
  std::vector<char> events(1 << 16);
  size_t written = 0;
  ASSERT_EQ(api->take_events(inst, events.data(), events.size(), &written), AUTOSHAPER_OK);
  std::istringstream lines(std::string(events.data(), written));
  int timed = 0;
  for (std::string line; std::getline(lines, line);) {
    const auto at = line.find("\"time_s\":");
    if (at == std::string::npos) continue;
    const double t = std::strtod(line.c_str() + at + 9, nullptr);
    EXPECT_TRUE(std::isfinite(t) && t >= 0.0) << line;
    ++timed;
  }
  EXPECT_GT(timed, 0);
  EXPECT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  api->destroy(inst);
}

// Issue 15 row 13: a shaper above the cycle's Nyquist frequency, and identification windows
// that would reserve 12 GB (a bare "std::bad_alloc" before), are refused at activate with a
// message naming the field and the size.
TEST(PluginAbi, ActivateRefusesAnAboveNyquistShaperAndAHugeReservationNamingTheField) {
  Library lib;
  const autoshaper_plugin_api* api = lib.entry()(AUTOSHAPER_ABI_MAJOR);
  ASSERT_NE(api, nullptr);
  char error[512] = "";
  autoshaper_instance* inst = api->create(
      R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zv", "frequency_hz": 5000},
                    "bounds": {"frequency_max_hz": 10000}}]})",
      error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  EXPECT_EQ(api->activate(inst, 1e-3, error, sizeof error), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_NE(std::string(error).find("axes[0].initial_shaper.frequency_hz: 5000 Hz is at or above "
                                    "the Nyquist frequency"),
            std::string::npos)
      << error;
  api->destroy(inst);

  std::string axes;
  for (int n = 1; n <= 127; ++n)
    axes += fmt::format("{}{{\"node_id\": {}, \"identification\": {{\"window_s\": 60}}}}",
                        n > 1 ? ", " : "", n);
  inst = api->create(("{\"axes\": [" + axes + "], \"ring_capacity\": 64}").c_str(), error,
                     sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  EXPECT_EQ(api->activate(inst, 1e-5, error, sizeof error), AUTOSHAPER_INVALID_ARGUMENT);
  EXPECT_NE(std::string(error).find("identification.window_s: 127 axes at a 1e-05 s cycle would "
                                    "reserve 118"),
            std::string::npos)
      << error;
  EXPECT_NE(std::string(error).find("more than the 1024 MiB limit"), std::string::npos) << error;
  api->destroy(inst);

  // One axis, a 6 s window at 10 µs (600,000 samples, 4.6 MB) with a 2 s minimum run: the
  // identification's own cap on a streamed window (100,000 samples) does not apply to the
  // tuner's windows, sized and bounded here.
  inst = api->create(
      R"({"axes": [{"node_id": 1, "identification": {"window_s": 6, "min_window_s": 2, "min_run_s": 2}}]})",
      error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  EXPECT_EQ(api->activate(inst, 1e-5, error, sizeof error), AUTOSHAPER_OK) << error;
  EXPECT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  api->destroy(inst);
}
