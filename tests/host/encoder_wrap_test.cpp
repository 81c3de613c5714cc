// Fault campaign, an encoder that wraps (issue 5, item 3): the drive's INTEGER32 position
// (0x6064) crossing INT32_MAX -> INT32_MIN, at HostCycle level with the real plugin and a
// virtual axis over the in-process bus; and a program whose set-points leave the int32 range.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/lockstep_channel.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"

#ifndef AUTOSHAPER_REAL_PLUGIN
#error "AUTOSHAPER_REAL_PLUGIN must name libautoshaper_plugin.so"
#endif

namespace autoshaper::host {
namespace {

using namespace std::chrono_literals;
constexpr double kCountsPerUnit = 1000.0;

// One axis (4 Hz mode, ζ 0.02) starting at `start_counts`, with an encoder that wraps.
struct WrapBench : InProcessLockstep {
  explicit WrapBench(double start_counts) : a1(make_axis(start_counts)) {}

  HostConfig config = parse_host_config(
      R"({"axes":[{"node_id":1,"counts_per_unit":1000}],"worker_period_s":0.001})");
  PluginLibrary lib{AUTOSHAPER_REAL_PLUGIN};
  PluginInstance plugin{lib, config.plugin_config_json};
  VirtualAxis a1;
  VirtualAxisRunner drives{drive_ch, {&a1}};
  HostCycle host{config, host_ch, &plugin};
  std::chrono::nanoseconds now{0};

  static VirtualAxisOptions make_axis(double start_counts) {
    VirtualAxisOptions o;
    o.node = 1;
    o.plant.modes = {sim::ModeSpec{4.0, 0.02, 1.0}};
    o.plant.initial_position = start_counts / kCountsPerUnit;
    o.encoder.counts_per_unit = kCountsPerUnit;
    o.encoder.noise_counts = 0.5;
    o.encoder.seed = 7;
    o.encoder.wrap = true;
    return o;
  }
  void turn() {
    clock->set(now);
    std::error_code ec;
    host.cycle(now);
    host_ch.send_marker(ec);
    ASSERT_TRUE(drive_ch.wait_for_peer(1000ms, ec));
    drives.poll(now);
    drive_ch.send_marker(ec);
    ASSERT_TRUE(host_ch.wait_for_peer(1000ms, ec));
    now += 1ms;
  }
  void bring_up() {
    plugin.activate(0.001);
    drives.power_on(now);
    host.bring_up(now);
    for (int k = 0; k < 5000 && !host.master().all_enabled(); ++k) turn();
    ASSERT_TRUE(host.master().all_enabled()) << host.master().bring_up_error(0);
  }
  // Moves of +4 and -4 units from where the axis is, 2.5 s dwell each.
  MoveProgram program(int moves) const {
    const double start = std::round(a1.plant().position() * kCountsPerUnit) / kCountsPerUnit;
    std::string list;
    for (int k = 0; k < moves; ++k)
      list += fmt::format("{}{{\"to\":{},\"velocity\":100,\"acceleration\":1000,\"dwell_s\":2.5}}",
                          k ? "," : "", k % 2 ? start : start + 4.0);
    return parse_program(
        fmt::format(R"({{"start_delay_s":0.2,"axes":[{{"node_id":1,"moves":[{}]}}]}})", list));
  }
};

struct Trace {
  std::vector<double> shaped, measured;  // relative to the start
  bool wrapped = false;                  // the raw TPDO value went past INT32_MAX
  double max_measured_step = 0.0;
  std::vector<nlohmann::json> identifications;
  std::size_t rejected_windows = 0;
  std::uint64_t swaps = 0;
};

Trace run(double start_counts) {
  WrapBench b(start_counts);
  Trace t;
  b.bring_up();
  const double start = std::round(b.a1.plant().position() * kCountsPerUnit);
  b.host.start_program(b.program(5));
  double last_measured = std::numeric_limits<double>::quiet_NaN();
  while (!b.host.program_finished()) {
    b.turn();
    const AxisCycleData& d = b.host.axis(0);
    if (std::isnan(last_measured)) last_measured = d.measured_counts;
    // The plugin's worker runs on its own thread in real time: let it keep up with the
    // simulated time (its pace is the OS's; the checks below do not depend on it).
    if (t.shaped.size() % 100 == 99) std::this_thread::sleep_for(1ms);
    t.shaped.push_back(d.shaped_counts - start);
    t.measured.push_back(d.measured_counts - start);
    t.max_measured_step = std::max(t.max_measured_step, std::abs(d.measured_counts - last_measured));
    last_measured = d.measured_counts;
    if (b.host.master().axis(0).position_counts < 0 && start_counts > 0) t.wrapped = true;
    EXPECT_TRUE(std::isfinite(d.shaped_counts));
  }
  const AxisCycleData& d = b.host.axis(0);
  EXPECT_EQ(d.plugin_errors, 0u);
  EXPECT_LE(d.max_shaped_step_counts, d.max_target_step_counts + 1e-6);
  // The worker logs in its own time (slower under the sanitizers): the events of the last
  // moves may come after the program; wait for them, up to 5 s, until a swap is among them.
  std::string events = b.plugin.take_events();
  for (int k = 0; k < 100 && events.find("adopted") == std::string::npos; ++k) {
    std::this_thread::sleep_for(50ms);
    events += b.plugin.take_events();
  }
  std::size_t s = 0;
  for (std::size_t e = events.find('\n'); e != std::string::npos; s = e + 1, e = events.find('\n', s)) {
    auto j = nlohmann::json::parse(events.substr(s, e - s));
    if (std::getenv("AUTOSHAPER_TEST_EVENTS")) std::printf("%s\n", j.dump().c_str());
    if (j["event"] == "window_rejected") ++t.rejected_windows;
    if (j["event"] == "adopted") ++t.swaps;  // (the status's count is a snapshot, maybe older)
    if (j["event"] == "identification") t.identifications.push_back(std::move(j));
  }
  b.plugin.deactivate();
  return t;
}

// The first move ends 1000 counts below INT32_MAX and rings past it: the drive's counter
// wraps to INT32_MIN. The host unwraps (modular difference of consecutive TPDO values), so
// the plugin sees a continuous position: the measurement never steps by 2^32, the window with
// the wrap is identified as in a run far from the wrap (and nothing is rejected), and the
// shaped target is the same as there until the first swap (whose cycle depends on the
// worker thread's pace) and never steps more than the target.
TEST(EncoderWrap, AWrapOfTheDrivesInt32PositionIsInvisibleToThePlugin) {
  const double near_max = static_cast<double>(std::numeric_limits<std::int32_t>::max()) - 5000.0;
  const Trace far = run(0.0);
  const Trace wrap = run(near_max);
  EXPECT_TRUE(wrap.wrapped) << "the test must cross INT32_MAX";
  EXPECT_LT(wrap.max_measured_step, 1000.0);
  EXPECT_EQ(wrap.rejected_windows, 0u);
  ASSERT_EQ(far.shaped.size(), wrap.shaped.size());
  // Move 1 and its window (the program starts after 0.2 s; the window closes 2 s after rest).
  double max_diff = 0.0;
  for (std::size_t k = 0; k < 2300 && k < far.shaped.size(); ++k)
    max_diff = std::max(max_diff, std::abs(far.shaped[k] - wrap.shaped[k]));
  EXPECT_LE(max_diff, 1e-3) << "shaped targets differ by up to " << max_diff << " counts";
  ASSERT_FALSE(far.identifications.empty());
  ASSERT_FALSE(wrap.identifications.empty());
  const auto& a = far.identifications[0];
  const auto& b = wrap.identifications[0];
  ASSERT_EQ(a["move"], 1);
  ASSERT_EQ(b["move"], 1);
  ASSERT_TRUE(a["confident"].get<bool>()) << a.dump();
  ASSERT_TRUE(b["confident"].get<bool>()) << b.dump();
  const double fa = a["measured"][0]["frequency_hz"], fb = b["measured"][0]["frequency_hz"];
  const double sa = a["measured"][0]["frequency_std_hz"];
  EXPECT_NEAR(fb, fa, 5.0 * sa + 1e-6);
  EXPECT_NEAR(fb, 4.0, 0.01);
  for (const auto& e : wrap.identifications) {
    if (!e["confident"].get<bool>()) continue;
    EXPECT_NEAR(e["measured"][0]["frequency_hz"].get<double>(), 4.0, 0.01) << e.dump();
  }
  EXPECT_GE(wrap.swaps, 1u);
}

// A program whose set-points leave the int32 range is refused at start_program, with a
// message naming the axis, the move and the range; nothing is played.
TEST(EncoderWrap, AProgramBeyondTheInt32RangeIsRefusedAtStart) {
  WrapBench b(0.0);
  b.bring_up();
  const MoveProgram program = parse_program(R"({"axes":[{"node_id":1,"moves":[
      {"to":10,"velocity":100,"acceleration":1000},
      {"to":2200000,"velocity":100,"acceleration":1000}]}]})");
  try {
    b.host.start_program(program);
    FAIL() << "accepted";
  } catch (const HostError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("axes[0]"), std::string::npos) << what;
    EXPECT_NE(what.find("move 2"), std::string::npos) << what;
    EXPECT_NE(what.find("INTEGER32"), std::string::npos) << what;
  }
  EXPECT_EQ(b.host.player(), nullptr);
  // A program inside the range is accepted afterwards.
  EXPECT_NO_THROW(b.host.start_program(parse_program(
      R"({"axes":[{"node_id":1,"moves":[{"to":2000000,"velocity":100,"acceleration":1000}]}]})")));
  b.plugin.deactivate();
}

}  // namespace
}  // namespace autoshaper::host
