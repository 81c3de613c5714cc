// Fault campaign, a configuration that changes while running (issue 5, item 3): commands from
// a control thread at random cycles, mid-move included, and a host that reloads the
// configuration (destroy + create with another one). Through the C ABI, as a host uses it.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "autoshaper/plugin.h"
#include "autoshaper/sim/plant.hpp"
#include "autoshaper/sim/profile.hpp"

#ifndef AUTOSHAPER_PLUGIN_PATH
#error "AUTOSHAPER_PLUGIN_PATH must name libautoshaper_plugin.so"
#endif

namespace {

namespace sim = autoshaper::sim;

struct Library {
  Library() : handle(dlopen(AUTOSHAPER_PLUGIN_PATH, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE)) {}
  ~Library() {
    if (handle) dlclose(handle);
  }
  const autoshaper_plugin_api* api() const {
    auto entry = reinterpret_cast<autoshaper_plugin_entry_fn>(
        dlsym(handle, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
    return entry ? entry(AUTOSHAPER_ABI_MAJOR) : nullptr;
  }
  void* handle;
};

nlohmann::json status_of(const autoshaper_plugin_api* api, autoshaper_instance* inst) {
  std::size_t needed = 0;
  std::vector<char> buffer(1 << 14);
  if (api->status_json(inst, buffer.data(), buffer.size(), &needed) ==
      AUTOSHAPER_BUFFER_TOO_SMALL) {
    buffer.resize(needed);
    api->status_json(inst, buffer.data(), buffer.size(), &needed);
  }
  return nlohmann::json::parse(buffer.data());
}

std::vector<nlohmann::json> take_events(const autoshaper_plugin_api* api,
                                        autoshaper_instance* inst) {
  std::vector<nlohmann::json> out;
  std::vector<char> buffer(1 << 16);
  std::size_t written = 0;
  while (api->take_events(inst, buffer.data(), buffer.size(), &written) == AUTOSHAPER_OK &&
         written > 0) {
    const std::string all(buffer.data(), written);
    std::size_t start = 0;
    for (std::size_t end = all.find('\n'); end != std::string::npos;
         start = end + 1, end = all.find('\n', start))
      out.push_back(nlohmann::json::parse(all.substr(start, end - start)));
  }
  return out;
}

// The real-time side: trapezoid moves of 20000 counts on a 4 Hz plant, every cycle checked.
struct Axis {
  static constexpr double kPeriodS = 1e-3;
  sim::FlexiblePlant plant{[] {
    sim::PlantOptions o;
    o.modes = {sim::ModeSpec{4.0, 0.02, 1.0}};
    return o;
  }()};
  std::int64_t now_ns = 1'000'000'000;
  double position = 0.0;
  bool have_last = false;
  double last_target = 0.0, last_shaped = 0.0;
  double max_target_step = 0.0, max_shaped_step = 0.0;
  std::uint64_t non_finite = 0, errors = 0;
  std::atomic<std::uint64_t> cycles{0};
  std::atomic<bool> moving{false};  // the target or the shaped target is not at rest
  // Rendezvous with the control thread, so that its commands land at the cycles it drew
  // however the OS schedules the two threads: after cycle `command_at` the cycle waits
  // (bounded) until the control thread is about to issue its command (`command_started`);
  // the command then runs while the cycles go on.
  static constexpr std::uint64_t kNoCommand = ~std::uint64_t{0};
  std::atomic<std::uint64_t> command_at{kNoCommand};
  std::atomic<std::uint64_t> command_started{kNoCommand};

  bool step_moved(double target, double shaped) const {
    return std::abs(target - previous_target_) > 0.0 || std::abs(shaped - target) > 1e-6;
  }
  double previous_target_ = 0.0;
  void cycle(const autoshaper_plugin_api* api, autoshaper_instance* inst, double target) {
    autoshaper_measurement m{std::round(plant.position()), now_ns, AUTOSHAPER_MEASUREMENT_FRESH, 0};
    double shaped = 0.0;
    if (api->process(inst, 0, now_ns, target, &m, &shaped) != AUTOSHAPER_OK) ++errors;
    if (!std::isfinite(shaped)) ++non_finite;
    previous_target_ = have_last ? last_target : target;
    if (have_last) {
      max_target_step = std::max(max_target_step, std::abs(target - last_target));
      max_shaped_step = std::max(max_shaped_step, std::abs(shaped - last_shaped));
    }
    have_last = true;
    last_target = target;
    last_shaped = shaped;
    moving.store(step_moved(target, shaped), std::memory_order_release);
    plant.step(shaped);
    now_ns += 1'000'000;
    const std::uint64_t done_cycles = cycles.fetch_add(1, std::memory_order_acq_rel) + 1;
    if (done_cycles == command_at.load(std::memory_order_acquire)) {
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (command_started.load(std::memory_order_acquire) != done_cycles &&
             std::chrono::steady_clock::now() < deadline)
        std::this_thread::yield();
    }
  }
  // One move and its rest; pauses now and then so that the worker keeps up (its pace is the
  // OS's; only outcomes are checked).
  void move(const autoshaper_plugin_api* api, autoshaper_instance* inst, double distance,
            double rest_s = 2.0) {
    sim::MoveLimits limits;
    limits.velocity = std::abs(distance) / 0.3;
    limits.acceleration = limits.velocity / 0.1;
    const sim::PointToPointMove p(position, position + distance, sim::ProfileKind::trapezoid,
                                  limits);
    const auto n = static_cast<std::int64_t>((p.duration_s() + rest_s) / kPeriodS);
    for (std::int64_t k = 0; k < n; ++k) {
      cycle(api, inst, std::round(p.position(static_cast<double>(k) * kPeriodS)));
      if (k % 100 == 99) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    position += distance;
  }
};

struct Issued {
  int command;
  std::string argument;
  int result;
  bool mid_move;
};

// Commands at random cycles (mid-move included) from a control thread while the cycle runs:
// the shaped target never jumps (no step above the target's own largest step) and is always
// finite, every command that was accepted is in the event log, and the status shows the mode
// and frozen state last asked for, right after each command and at the end.
TEST(ConfigChange, CommandsFromAnotherThreadAtRandomCyclesNeverMakeTheTargetJump) {
  Library lib;
  const autoshaper_plugin_api* api = lib.api();
  ASSERT_NE(api, nullptr) << dlerror();
  char error[512] = "";
  autoshaper_instance* inst =
      api->create(R"({"axes": [{"node_id": 1}], "worker_period_s": 0.001})", error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, Axis::kPeriodS, error, sizeof error), AUTOSHAPER_OK) << error;

  Axis axis;
  std::atomic<bool> done{false};
  std::vector<Issued> issued;
  std::vector<nlohmann::json> events;
  std::vector<std::string> mismatches;
  std::mt19937 rng(12345);
  std::uniform_int_distribution<std::uint64_t> gap(200, 2500);  // cycles between commands
  axis.command_at.store(gap(rng), std::memory_order_release);
  std::thread control([&] {
    std::uniform_int_distribution<int> pick(0, 7);
    std::string mode = "auto";
    bool frozen = false;
    while (!done.load(std::memory_order_acquire)) {
      const std::uint64_t at = axis.command_at.load(std::memory_order_acquire);
      if (axis.cycles.load(std::memory_order_acquire) < at) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        continue;
      }
      int command = 0;
      std::string argument;
      switch (pick(rng)) {
        case 0: command = AUTOSHAPER_COMMAND_RESET; break;
        case 1: command = AUTOSHAPER_COMMAND_ROLL_BACK; break;
        case 2: command = AUTOSHAPER_COMMAND_FREEZE; argument = "on"; break;
        case 3: command = AUTOSHAPER_COMMAND_FREEZE; argument = "off"; break;
        case 4: command = AUTOSHAPER_COMMAND_SET_MODE; argument = "auto"; break;
        case 5: command = AUTOSHAPER_COMMAND_SET_MODE; argument = "recommend"; break;
        case 6: command = AUTOSHAPER_COMMAND_SET_MODE; argument = "fixed"; break;
        default: command = AUTOSHAPER_COMMAND_REIDENTIFY; break;
      }
      char why[256] = "";
      const bool mid_move = axis.moving.load(std::memory_order_acquire);
      axis.command_at.store(at + gap(rng), std::memory_order_release);
      axis.command_started.store(at, std::memory_order_release);
      const int r = api->command(inst, 0, command, argument.c_str(), why, sizeof why);
      issued.push_back({command, argument, r, mid_move});
      if (r == AUTOSHAPER_OK && command == AUTOSHAPER_COMMAND_SET_MODE) mode = argument;
      if (r == AUTOSHAPER_OK && command == AUTOSHAPER_COMMAND_FREEZE) frozen = argument == "on";
      if (r != AUTOSHAPER_OK && std::string(why).empty())
        mismatches.push_back("a refused command without a reason");
      const auto s = status_of(api, inst)["axes"][0];
      if (s["mode"] != mode || s["frozen"] != frozen)
        mismatches.push_back(s.dump());
      for (auto& e : take_events(api, inst)) events.push_back(std::move(e));
    }
  });
  double distance = 20000.0;
  for (int k = 0; k < 24; ++k) {
    axis.move(api, inst, distance);
    distance = -distance;
  }
  done.store(true, std::memory_order_release);
  control.join();
  for (auto& e : take_events(api, inst)) events.push_back(std::move(e));

  EXPECT_EQ(axis.non_finite, 0u);
  EXPECT_EQ(axis.errors, 0u);
  EXPECT_LE(axis.max_shaped_step, axis.max_target_step + 1e-6);
  EXPECT_TRUE(mismatches.empty()) << mismatches.front();
  ASSERT_GE(issued.size(), 10u);
  std::size_t accepted = 0, mid_move = 0;
  for (const Issued& c : issued) {
    accepted += c.result == AUTOSHAPER_OK;
    mid_move += c.mid_move;
  }
  EXPECT_GE(mid_move, 3u) << "commands must also land mid-move";
  std::size_t logged = 0;
  for (const auto& e : events)
    if (e["event"] == "command" || (e["event"] == "rollback" && e["reason"] == "command"))
      ++logged;
  EXPECT_EQ(logged, accepted);
  const auto status = status_of(api, inst);
  EXPECT_EQ(status["events_dropped"], 0u);
  EXPECT_EQ(status["axes"][0]["ring_overflows"], 0u);
  std::printf("%zu commands (%zu accepted, %zu mid-move), %llu swaps, max step %.1f of %.1f\n", issued.size(),
              accepted, mid_move, static_cast<unsigned long long>(status["axes"][0]["swaps"].get<std::uint64_t>()),
              axis.max_shaped_step, axis.max_target_step);
  ASSERT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  api->destroy(inst);
}

// The host reloads the configuration at rest: destroy the instance, create one with another
// configuration (a fixed ZVD), activate and go on. At rest the shaped target is the target,
// so the first cycles of the new instance continue without a jump, and the next move is shaped.
TEST(ConfigChange, ReloadingTheConfigurationAtRestContinuesWithoutAJump) {
  Library lib;
  const autoshaper_plugin_api* api = lib.api();
  ASSERT_NE(api, nullptr) << dlerror();
  char error[512] = "";
  Axis axis;
  autoshaper_instance* inst = api->create(R"({"axes": [{"node_id": 1}]})", error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, Axis::kPeriodS, error, sizeof error), AUTOSHAPER_OK) << error;
  axis.move(api, inst, 20000.0);
  axis.move(api, inst, -15000.0);
  const double rest = axis.last_shaped;
  EXPECT_NEAR(rest, axis.position, 1e-6);  // at rest: shaped = target
  ASSERT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  api->destroy(inst);

  inst = api->create(R"({"axes": [{"node_id": 1, "mode": "fixed",
      "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02}}]})",
                     error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, Axis::kPeriodS, error, sizeof error), AUTOSHAPER_OK) << error;
  const double step_before = axis.max_shaped_step;
  axis.cycle(api, inst, axis.position);
  EXPECT_NEAR(axis.last_shaped, rest, 1e-6);  // the new instance starts where the old rested
  axis.move(api, inst, 12000.0);
  EXPECT_EQ(axis.non_finite, 0u);
  EXPECT_EQ(axis.errors, 0u);
  EXPECT_LE(axis.max_shaped_step, axis.max_target_step + 1e-6);
  EXPECT_LE(axis.max_shaped_step, std::max(step_before, axis.max_target_step));
  const auto s = status_of(api, inst)["axes"][0];
  EXPECT_EQ(s["mode"], "fixed");
  EXPECT_GT(s["shaper"]["duration_s"].get<double>(), 0.2);  // the ZVD at 4 Hz is in use
  ASSERT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  api->destroy(inst);
}

}  // namespace
