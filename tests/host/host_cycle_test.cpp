#include <chrono>
#include <cmath>
#include <memory>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "allocation_counter.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/demo.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/lockstep_channel.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"
#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::host {
namespace {

using namespace std::chrono_literals;

// Host, pass-through plugin and two virtual axes on the in-process bus, in simulated time.
struct Bench : InProcessLockstep {
  // axis1_settings: more of axis 1's plugin configuration (JSON members, with a leading comma).
  explicit Bench(const std::string& host_settings = "{}", const char* plugin_path = FAKE_PLUGIN_PASSTHROUGH,
                 const std::string& axis1_settings = "")
      : config(parse_host_config(R"({"host":)" + host_settings + R"(,"axes":[{"node_id":1,"counts_per_unit":1000)" +
                                 axis1_settings + R"(},{"node_id":2,"counts_per_unit":1000}]})")),
        lib(plugin_path) {}
  HostConfig config;
  PluginLibrary lib;
  PluginInstance plugin{lib, config.plugin_config_json};
  VirtualAxis a1{make_axis(1, 4.0)}, a2{make_axis(2, 11.0)};
  VirtualAxisRunner drives{drive_ch, {&a1, &a2}};
  HostCycle host{config, host_ch, &plugin};
  std::chrono::nanoseconds now{0};

  static VirtualAxisOptions make_axis(std::uint8_t node, double hz) {
    VirtualAxisOptions o;
    o.node = node;
    o.plant.modes = {sim::ModeSpec{hz, 0.02, 1.0}};
    o.encoder.counts_per_unit = 1000;
    return o;
  }
  // Activates the plugin at 1 ms, powers the drives on and brings them up (check all_enabled).
  void activate_and_bring_up() {
    plugin.activate(0.001);
    drives.power_on(now);
    host.bring_up(now);
    for (int k = 0; k < 5000 && !host.master().all_enabled(); ++k) turn();
  }
  void turn(bool count_host_allocations = false, std::size_t* allocations = nullptr) {
    clock->set(now);
    std::error_code ec;
    if (count_host_allocations) {
      testing::AllocationScope scope;
      host.cycle(now);
      *allocations += scope.count();
    } else {
      host.cycle(now);
    }
    host_ch.send_marker(ec);
    ASSERT_TRUE(drive_ch.wait_for_peer(1000ms, ec));
    drives.poll(now);
    drive_ch.send_marker(ec);
    ASSERT_TRUE(host_ch.wait_for_peer(1000ms, ec));
    now += 1ms;
  }
};

TEST(HostCycle, BringsUpDrivesRunsAProgramAndAllocatesNothingPerCycle) {
  Bench b;
  b.activate_and_bring_up();
  ASSERT_TRUE(b.host.master().all_enabled()) << b.host.master().bring_up_error(0);
  const MoveProgram program = parse_program(R"({"start_delay_s":0.1,"axes":[
      {"node_id":1,"moves":[{"to":10,"velocity":100,"acceleration":1000,"dwell_s":0.5}]},
      {"node_id":2,"moves":[{"to":-5,"profile":"s-curve","velocity":100,"acceleration":1000,"jerk":20000,"dwell_s":0.5}]}]})");
  b.host.start_program(program);
  std::size_t allocations = 0;
  while (!b.host.program_finished()) b.turn(true, &allocations);
  EXPECT_EQ(allocations, 0u);
  // The drives followed: their set-points are where the program ends.
  EXPECT_DOUBLE_EQ(b.a1.plant().target(), 10.0);
  EXPECT_DOUBLE_EQ(b.a2.plant().target(), -5.0);
  EXPECT_EQ(b.host.axis(0).sent_counts, 10000);
  EXPECT_EQ(b.host.axis(1).sent_counts, -5000);
  EXPECT_EQ(b.host.axis(0).plugin_errors, 0u);
  // Pass-through: the shaped target steps exactly as the target does.
  EXPECT_DOUBLE_EQ(b.host.axis(0).max_shaped_step_counts, b.host.axis(0).max_target_step_counts);
  EXPECT_GT(b.host.axis(0).max_target_step_counts, 50.0);
  EXPECT_LE(b.host.axis(0).max_target_step_counts, 100.0 * 1000 * 0.001 + 1e-6);  // v·T in counts
}

// A host that stalls (its cycle thread wakes 25 periods late, as the host command does after
// a stall: it skips the missed SYNC slots) must not make the set-point jump by the motion of
// the missed periods: program time advances one period per cycle, so the program is delayed.
TEST(HostCycle, AStalledCycleDelaysTheProgramInsteadOfJumpingTheSetPoint) {
  Bench b;
  b.activate_and_bring_up();
  ASSERT_TRUE(b.host.master().all_enabled()) << b.host.master().bring_up_error(0);
  const MoveProgram program = parse_program(R"({"start_delay_s":0,"axes":[
      {"node_id":1,"moves":[{"to":50,"velocity":100,"acceleration":1000,"dwell_s":0.05}]}]})");
  b.host.start_program(program);
  for (int k = 0; k < 200; ++k) b.turn();  // mid-move: 100 counts per cycle at full speed
  const double before = b.host.axis(0).target_counts;
  ASSERT_GT(before, 1000.0);
  ASSERT_LT(before, 45000.0);
  b.now += 25ms;  // the stall: 25 SYNC slots without a cycle
  b.turn();
  EXPECT_NEAR(b.host.axis(0).target_counts - before, 100.0, 1e-6);
  EXPECT_NEAR(b.host.program_time_s(), 201 * 0.001, 1e-12);
  int cycles = 201;
  while (!b.host.program_finished() && cycles < 5000) {
    b.turn();
    ++cycles;
  }
  EXPECT_LE(b.host.axis(0).max_target_step_counts, 100.0 * 1000 * 0.001 + 1e-6);  // v·T in counts
  EXPECT_EQ(b.host.axis(0).sent_counts, 50000);
  // The whole program took its planned number of cycles (the stall added none to them).
  EXPECT_NEAR(cycles * 0.001, b.host.player()->end_s(), 0.0015);
}

// Issue 16: an ABI 1.0 plugin takes one measurement per cycle. With the drives' TPDO1s 3-7 ms
// late and bunched, the host queues the rest and hands every one over, each with its own
// SYNC time (strictly increasing), and allocates nothing doing it.
TEST(HostCycle, BunchedRepliesReachAnOldPluginOneACycleWithTheirSyncTimes) {
  Bench b(R"({"max_reply_latency_s": 0.01, "max_missing_cycles": 20})");
  ASSERT_FALSE(b.plugin.takes_several_measurements());
  b.activate_and_bring_up();
  ASSERT_TRUE(b.host.master().all_enabled()) << b.host.master().bring_up_error(0);
  can_io::FaultPlan late;
  late.applies_to = can_io::standard_id_mask(0x180, 0x780);  // TPDO1
  late.delay = 3ms;
  late.jitter = 4ms;
  late.keep_order = true;
  b.bus.set_faults(b.drive_end, late);
  const MoveProgram program = parse_program(R"({"start_delay_s":0.1,"axes":[
      {"node_id":1,"moves":[{"to":10,"velocity":100,"acceleration":1000,"dwell_s":0.5}]}]})");
  b.host.start_program(program);
  std::size_t allocations = 0;
  for (int k = 0; k < 200; ++k) b.turn();  // the delay sets in
  while (!b.host.program_finished()) b.turn(true, &allocations);
  EXPECT_EQ(allocations, 0u);
  EXPECT_GE(b.host.axis(0).max_measurements_per_cycle, 3u) << "bunched";
  EXPECT_LE(b.host.axis(0).measurements_queued_max, 8u);
  EXPECT_EQ(b.host.axis(0).measurements_dropped, 0u);
  EXPECT_LE(b.host.axis(0).missing_feedback_share(), 0.01);
  const auto status = nlohmann::json::parse(b.plugin.status_json());
  EXPECT_EQ(status["out_of_order"], 0u) << status.dump();
  // Every position the master matched went to the plugin, but for the few still queued.
  EXPECT_GE(status["fresh"].get<std::uint64_t>() + 8, b.host.axis(0).measurements);
  EXPECT_TRUE(b.host.master().all_enabled());
}

// The same with the real plugin (ABI 1.1): every position of the cycle in one call
// (process_measurements); the host's cycle, the master's matching and the plugin's real-time
// path allocate nothing (the worker thread does, on its own thread).
TEST(HostCycle, BunchedRepliesReachThePluginInOneCallWithoutAllocating) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin (plugin/CMakeLists.txt) is not part of this build";
#else
  Bench b(R"({"max_reply_latency_s": 0.01, "max_missing_cycles": 20})", AUTOSHAPER_REAL_PLUGIN);
  ASSERT_TRUE(b.plugin.takes_several_measurements());
  b.activate_and_bring_up();
  ASSERT_TRUE(b.host.master().all_enabled()) << b.host.master().bring_up_error(0);
  can_io::FaultPlan late;
  late.applies_to = can_io::standard_id_mask(0x180, 0x780);  // TPDO1
  late.delay = 3ms;
  late.jitter = 4ms;
  late.keep_order = true;
  b.bus.set_faults(b.drive_end, late);
  const MoveProgram program = parse_program(R"({"start_delay_s":0.1,"axes":[
      {"node_id":1,"moves":[{"to":10,"velocity":100,"acceleration":1000,"dwell_s":0.5}]},
      {"node_id":2,"moves":[{"to":-5,"velocity":100,"acceleration":1000,"dwell_s":0.5}]}]})");
  b.host.start_program(program);
  for (int k = 0; k < 200; ++k) b.turn();  // the delay sets in
  std::size_t allocations = 0;
  while (!b.host.program_finished()) b.turn(true, &allocations);
  EXPECT_EQ(allocations, 0u);
  EXPECT_GE(b.host.axis(0).max_measurements_per_cycle, 3u) << "bunched";
  EXPECT_EQ(b.host.axis(0).plugin_errors, 0u);
  EXPECT_LE(b.host.axis(0).missing_feedback_share(), 0.01);
  const auto status = nlohmann::json::parse(b.plugin.status_json());
  EXPECT_EQ(status["axes"][0]["ring_overflows"], 0u) << status.dump();
#endif
}

TEST(HostCycle, RefusesAPluginWithAnotherAxisCount) {
  Bench b;
  const HostConfig three = parse_host_config(R"({"axes":[{"node_id":1},{"node_id":2},{"node_id":3}]})");
  EXPECT_THROW(HostCycle(three, b.host_ch, &b.plugin), HostError);
}

TEST(HostCycle, ProgramForAnUnconfiguredNodeIsRefused) {
  Bench b;
  const MoveProgram program = parse_program(R"({"axes":[{"node_id":9,"moves":[{"to":1}]}]})");
  try {
    b.host.start_program(program);
    FAIL();
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("node 9 is not in the configuration"), std::string::npos);
  }
}

TEST(Demo, WithAPassThroughPluginTheAutoshaperColumnIsTheUnshapedOne) {
  DemoOptions o;
  o.moves = 3;
  o.payload_change_move = 2;
  o.plugin_path = FAKE_PLUGIN_PASSTHROUGH;
  const DemoResult r = run_demo(o);
  ASSERT_EQ(r.moves.size(), 6u);
  for (const DemoMove& m : r.moves) {
    EXPECT_NEAR(m.residual_vibration_percent, 100.0, 3.0) << "axis " << m.axis << " move " << m.move;
    EXPECT_GT(m.unshaped_residual_rms_units, 0.005);
    EXPECT_EQ(m.shaper, "none");
  }
  // The fixed ZVD is tuned for the plant as it starts...
  EXPECT_LT(r.moves[0].fixed_zvd_residual_vibration_percent, 3.0);
  // ... and after the payload change (axis 1, 4 Hz -> 2.8 Hz) it is about 20 % off.
  EXPECT_NEAR(r.moves[1].true_frequency_hz, 2.8, 1e-9);
  EXPECT_GT(r.moves[1].fixed_zvd_residual_vibration_percent, 12.0);
  EXPECT_LT(r.moves[1].fixed_zvd_residual_vibration_percent, 30.0);
  EXPECT_LT(r.moves[4].fixed_zvd_residual_vibration_percent, 3.0);  // axis 2 unchanged
  const std::string j = demo_json(r);
  EXPECT_NE(j.find("\"payload_change_move\": 2"), std::string::npos);
  EXPECT_NE(j.find("\"fixed_zvd_residual_vibration_percent\""), std::string::npos);
}

// The virtual axis's measure of each move's residual vibration, which the vcan late-bus test
// (tests/vcan/host-faults/late-bus) compares two runs of one program by. Axis 1 (4 Hz, ζ 0.02)
// makes three 10 mm moves 1.75 s apart, so each inherits ringing from the one before.
std::vector<MoveResidual> three_moves(Bench& b) {
  b.activate_and_bring_up();
  EXPECT_TRUE(b.host.master().all_enabled()) << b.host.master().bring_up_error(0);
  const MoveProgram program = parse_program(R"({"start_delay_s":0.1,"axes":[
      {"node_id":1,"moves":[{"to":10,"velocity":100,"acceleration":2000,"dwell_s":1.6},
                            {"to":0,"velocity":100,"acceleration":2000,"dwell_s":1.6},
                            {"to":10,"velocity":100,"acceleration":2000,"dwell_s":1.6}]}]})");
  b.host.start_program(program);
  std::vector<MoveResidual> out;
  for (int k = 0; k < 8000 && !b.host.program_finished(); ++k) {
    b.turn();
    if (auto r = b.a1.take_move_residual()) out.push_back(*r);
  }
  for (int k = 0; k < 2000 && out.size() < 3; ++k) {
    b.turn();
    if (auto r = b.a1.take_move_residual()) out.push_back(*r);
  }
  return out;
}

TEST(VirtualAxis, MeasuresWhatEachMoveCausesNotWhatItInherited) {
  Bench b;  // pass-through: every move unshaped
  const auto r = three_moves(b);
  ASSERT_EQ(r.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(r[static_cast<std::size_t>(k)].move, k + 1);
    EXPECT_EQ(r[static_cast<std::size_t>(k)].vibration.samples, 1000u);  // 1 s at 1 ms
  }
  // A 10 mm trapezoid (50 ms ramps) at 4 Hz rings with millimetres; the moves are alike, so
  // with the inherited ringing taken out their residuals agree. Move 2's window still holds
  // move 1's ringing at e^(-ζω·1.75 s) = 42 % of its start: without the copy, it would differ.
  EXPECT_GT(r[0].vibration.rms, 0.1);
  EXPECT_NEAR(r[1].vibration.rms / r[0].vibration.rms, 1.0, 0.01);
  EXPECT_NEAR(r[2].vibration.rms / r[0].vibration.rms, 1.0, 0.01);
}

#ifdef AUTOSHAPER_REAL_PLUGIN
TEST(VirtualAxis, AShapedRunOverAnUnshapedOneIsTheShapersVibrationAtTheTrueMode) {
  Bench unshaped;
  const auto u = three_moves(unshaped);
  // A ZV designed 10 % above the true mode, fixed (no identification): its V at the true mode
  // (the seed's (12), closed form) is what the measure must give, move by move.
  Bench shaped("{}", AUTOSHAPER_REAL_PLUGIN,
               R"(,"mode":"fixed","initial_shaper":{"type":"zv","frequency_hz":4.4,"damping_ratio":0.02})");
  const auto s = three_moves(shaped);
  ASSERT_EQ(u.size(), 3u);
  ASSERT_EQ(s.size(), 3u);
  const auto design = shaping::Mode::from_hz(4.4, 0.02);
  shaping::DiscretizationOptions on_cycle;
  on_cycle.design_modes = {design};
  const shaping::Shaper zv = shaping::discretize(shaping::zv_shaper(design), 0.001, on_cycle);
  const shaping::Mode plant = shaping::Mode::from_hz(4.0, 0.02);
  // V compares with an impulse's ringing at the last impulse t_N; both runs are measured at
  // the same instants, which is V·e^(ζω t_N). The RMS of a decaying sinusoid over a window
  // depends a little on its phase (of the order of ζ): 3 %.
  const double v = shaping::residual_vibration(zv, plant) *
                   std::exp(plant.damping_ratio * plant.natural_frequency_rad_s * zv.duration_s());
  ASSERT_GT(v, 0.1);
  for (std::size_t k = 0; k < 3; ++k)
    EXPECT_NEAR(s[k].vibration.rms / u[k].vibration.rms, v, 0.03 * v) << "move " << k + 1;
}
#endif

}  // namespace
}  // namespace autoshaper::host
