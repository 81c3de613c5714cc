// The bus fault campaign (issue 5, item 3, in-process bus): the demo's machine (axis 1: 4 Hz,
// ζ 0.02; axis 2: 11 Hz, ζ 0.05; moves of 40 mm at 200 mm/s, 2.5 s dwell) with the real plugin,
// one fault per test. Every case checks what a safety engineer signs off:
//  - no NaN in what goes out, and no jump: the RPDO target and the set-point the machine gets
//    never step by more than the program's own largest step (200 counts per 1 ms cycle), also
//    across stop and recovery (SafetyChecks below);
//  - the axes stop or go on as the case says, within the time it says;
//  - the master's event log names the cause of every stop;
//  - the plugin publishes no shaper whose estimate misses the true frequency by more than the
//    band its design covers (3 σ + the 5 % drift margin): a window damaged by the fault is
//    either still good enough or rejected.
#include <cmath>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "autoshaper/host/fault_scenario.hpp"

namespace autoshaper::host {
namespace {

using can_io::AxisPhase;
using can_io::FaultPlan;
using namespace std::chrono_literals;

constexpr double kProgramStep = 200.0;  // counts per cycle: 200 mm/s x 1 ms x 1000 counts/mm

FaultScenarioOptions options(double duration_s) {
  FaultScenarioOptions o;
#ifdef AUTOSHAPER_REAL_PLUGIN
  o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
#endif
  o.duration_s = duration_s;
  return o;
}

std::string report(const FaultScenarioResult& r) {
  std::ostringstream s;
  s << "actions:\n";
  for (const auto& a : r.actions) s << "  " << a << "\n";
  s << "master events:\n";
  for (const auto& e : r.master_events) s << "  " << e.time_s << " s: " << e.text << "\n";
  s << "phases:\n";
  for (const auto& p : r.phases) s << "  " << p.time_s << " s: axis " << p.axis + 1 << " " << to_string(p.phase) << "\n";
  s << "swaps:\n";
  for (const auto& w : r.swaps)
    s << "  " << w.time_s << " s: axis " << w.axis + 1 << (w.rollback ? " rollback " : " publish ") << w.shaper
      << " estimate " << w.estimate_hz << " ± " << w.estimate_std_hz << " true " << w.true_hz
      << (w.covered ? "" : "  <- NOT COVERED") << "\n";
  for (std::size_t i = 0; i < r.axes.size(); ++i) {
    const auto& a = r.axes[i];
    s << "axis " << i + 1 << ": stops " << a.stops << " recoveries " << a.recoveries << " max steps target "
      << a.max_target_step_counts << " shaped " << a.max_shaped_step_counts << " set-point "
      << a.max_setpoint_step_counts << " resume " << a.max_resume_step_counts << " (offset "
      << a.max_resume_offset_counts << ")\n";
  }
  return s.str();
}

// No NaN, no jump, nothing lost in the harness, no shaper from a damaged window.
void safety_checks(const FaultScenarioResult& r, double setpoint_factor = 1.0, bool require_swaps = true) {
  const std::string why = report(r);
  ASSERT_EQ(r.axes.size(), 2u);
  for (std::size_t i = 0; i < r.axes.size(); ++i) {
    const AxisFaultSummary& a = r.axes[i];
    SCOPED_TRACE("axis " + std::to_string(i + 1));
    EXPECT_GT(a.cycles, 1000u) << why;
    EXPECT_EQ(a.nonfinite_shaped, 0u) << why;
    EXPECT_EQ(a.plugin_errors, 0u) << why;
    EXPECT_LE(a.max_target_step_counts, kProgramStep + 1.0) << why;
    EXPECT_GT(a.max_target_step_counts, kProgramStep - 1.0) << "the axis moved at full speed\n" << why;
    EXPECT_LE(a.max_shaped_step_counts, a.max_target_step_counts + 1.0) << why;
    EXPECT_LE(a.max_setpoint_step_counts, setpoint_factor * a.max_target_step_counts + 1.0) << why;
  }
  EXPECT_EQ(r.publishes_uncovered, 0u) << why;
  EXPECT_EQ(r.plugin_count("error"), 0u) << why;
  EXPECT_EQ(r.plugin_count("unparsable"), 0u) << why;
  EXPECT_EQ(r.lockstep_dropped, 0u) << why;
  EXPECT_EQ(r.master.events_dropped, 0u) << why;
  // The tuner still works: each axis got a shaper from an identification.
  for (int axis : {0, 1}) {
    if (!require_swaps) break;
    int published = 0;
    for (const auto& w : r.swaps) published += w.axis == axis && !w.rollback;
    EXPECT_GE(published, 1) << "axis " << axis + 1 << "\n" << why;
  }
}

std::uint64_t stopping_events(const FaultScenarioResult& r, int axis, can_io::Cia402EventKind kind) {
  std::uint64_t n = 0;
  for (const auto& e : r.master_events) n += e.axis == axis && e.kind == kind && e.stopped;
  return n;
}

ScheduledAction at(double t, std::string what, std::function<void(FaultScenario&)> act) {
  return ScheduledAction{t, std::move(what), std::move(act)};
}

FaultPlan tpdo1_plan() {
  FaultPlan p;
  p.applies_to = can_io::standard_id_mask(0x180, 0x780);  // every node's TPDO1
  return p;
}

#ifdef AUTOSHAPER_REAL_PLUGIN
#define REQUIRE_PLUGIN()
#else
#define REQUIRE_PLUGIN() FAIL() << "the plugin (plugin/CMakeLists.txt) is not part of this build"
#endif

// Control: without faults nothing stops and both axes are tuned.
TEST(BusFaults, NoFaultsNothingStops) {
  REQUIRE_PLUGIN();
  FaultScenario s(options(25.0));
  const auto r = s.run();
  safety_checks(r);
  for (const auto& a : r.axes) EXPECT_EQ(a.stops, 0) << report(r);
  EXPECT_EQ(r.master_count(can_io::Cia402EventKind::tpdo_missing), 0u);
}

// 1 % of the TPDO1s lost at random: the master tolerates up to 3 missing in a row, so the axes
// go on; identification works on the gappy data and stays right.
TEST(BusFaults, OnePercentTpdoLossGoesOn) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(0.0, "drop 1 % of TPDO1", [](FaultScenario& s) {
    FaultPlan p = tpdo1_plan();
    p.drop_probability = 0.01;
    s.set_drive_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  EXPECT_GT(r.bus.dropped_by_fault, 300u);
  for (const auto& a : r.axes) EXPECT_EQ(a.stops, 0) << report(r);
}

// 10 % lost: a badly broken bus. Three in a row go missing now and then (about once per 1000
// cycles per axis): each time the axis must quick-stop with a tpdo_missing event, and come
// back without a jump. Every stop has that cause.
TEST(BusFaults, TenPercentTpdoLossStopsOnlyOnThreeInARowAndRecovers) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(0.0, "drop 10 % of TPDO1", [](FaultScenario& s) {
    FaultPlan p = tpdo1_plan();
    p.drop_probability = 0.10;
    s.set_drive_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  for (int axis : {0, 1}) {
    const auto& a = r.axes[static_cast<std::size_t>(axis)];
    EXPECT_GT(a.stops, 0) << report(r);
    // Every stop is a tpdo_missing (more events than stops: a missing TPDO during a recovery's
    // enable steps fails that attempt).
    EXPECT_LE(static_cast<std::uint64_t>(a.stops),
              stopping_events(r, axis, can_io::Cia402EventKind::tpdo_missing))
        << report(r);
    EXPECT_EQ(a.stopping_events, stopping_events(r, axis, can_io::Cia402EventKind::tpdo_missing)) << report(r);
    EXPECT_GE(a.recoveries, a.stops - 1) << report(r);
    // A recovery whose enable steps are themselves hit by missing TPDOs fails and is retried
    // from the measured position (CiA 402); max_resume_step_counts then shows the load's
    // deflection (see fault_scenario.hpp), so it is reported, not bounded, here.
  }
}

// A burst: 100 ms without any TPDO1 at 10 s. Both axes stop within max_missing_cycles (3) + 1
// cycles, the event log says tpdo_missing, and both come back after the burst.
TEST(BusFaults, HundredMillisecondBurstStopsBothAxesAtOnceAndRecovers) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(10.0, "drop every TPDO1 for 100 ms", [](FaultScenario& s) {
    FaultPlan p = tpdo1_plan();
    p.drop_next = 2 * 100;  // two nodes, one TPDO1 each per cycle
    s.set_drive_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  for (int axis : {0, 1}) {
    const auto& a = r.axes[static_cast<std::size_t>(axis)];
    EXPECT_EQ(a.stops, 1) << report(r);
    EXPECT_NEAR(a.first_stop_s, 10.0, 0.0045) << report(r);
    EXPECT_EQ(stopping_events(r, axis, can_io::Cia402EventKind::tpdo_missing), 1u) << report(r);
    EXPECT_EQ(a.recoveries, 1) << report(r);
    EXPECT_LE(a.max_resume_step_counts, a.max_target_step_counts + 1.0) << report(r);
  }
  EXPECT_GE(r.program_restarts, 1);
}

// TPDO1s 2 ms late plus up to 1 ms of jitter from 5 s on. When the delay sets in, no TPDO1
// arrives for two or three cycles: that may reach max_missing_cycles (3) and stop the axes
// once, with tpdo_missing, within 4 cycles. From then on TPDOs arrive every cycle, late, and
// never three missing in a row: after the recovery nothing stops again, and the estimates made
// from late-stamped samples stay right.
TEST(BusFaults, DelayedTpdosWithJitterStopAtMostOnceAtOnsetAndGoOn) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(5.0, "delay TPDO1 2 ms + 0..1 ms jitter", [](FaultScenario& s) {
    FaultPlan p = tpdo1_plan();
    p.delay = 2ms;
    p.jitter = 1ms;
    s.set_drive_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  EXPECT_GT(r.bus.delayed, 10000u);
  for (int axis : {0, 1}) {
    const auto& a = r.axes[static_cast<std::size_t>(axis)];
    EXPECT_LE(a.stops, 1) << report(r);
    if (a.stops == 1) {
      EXPECT_NEAR(a.first_stop_s, 5.0, 0.0045) << report(r);
      EXPECT_EQ(stopping_events(r, axis, can_io::Cia402EventKind::tpdo_missing), 1u) << report(r);
      EXPECT_EQ(a.recoveries, 1) << report(r);
      EXPECT_LE(a.max_resume_step_counts, a.max_target_step_counts + 1.0) << report(r);
    }
  }
}

// The drives' frames duplicated (5 %) and reordered (5 %: a frame goes after the next one):
// a TPDO twice or one cycle late is harmless; nothing stops.
TEST(BusFaults, DuplicatedAndReorderedDriveFramesGoOn) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(0.0, "duplicate 5 %, reorder 5 % of drive frames", [](FaultScenario& s) {
    FaultPlan p;
    p.duplicate_probability = 0.05;
    p.reorder_probability = 0.05;
    s.set_drive_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  EXPECT_GT(r.bus.duplicated, 500u);
  EXPECT_GT(r.bus.reordered, 500u);
  for (const auto& a : r.axes) EXPECT_EQ(a.stops, 0) << report(r);
}

// The host's frames duplicated and reordered (5 % each): a SYNC twice steps the drive twice
// with the same target; an RPDO held behind the next frame makes its target one cycle late,
// so the next SYNC applies the newer one: the set-point then steps by up to two cycles' worth
// once. Allowed: twice the program's step, no more; nothing stops. The extra SYNCs make the
// machine's time run 5 % fast against the host's stamps, with jitter: windows so distorted
// must not yield a shaper unless its band still covers the truth (publishes_uncovered).
TEST(BusFaults, DuplicatedAndReorderedHostFramesGoOn) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(0.0, "duplicate 5 %, reorder 5 % of host frames", [](FaultScenario& s) {
    FaultPlan p;
    p.duplicate_probability = 0.05;
    p.reorder_probability = 0.05;
    s.set_host_faults(p);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r, 2.0, /*require_swaps=*/false);
  EXPECT_GT(r.plugin_count("identification") + r.plugin_count("window_rejected"), 10u)
      << "every move judged, with a reason";
  EXPECT_GT(r.bus.duplicated, 500u);
  EXPECT_GT(r.bus.reordered, 500u);
  for (const auto& a : r.axes) EXPECT_EQ(a.stops, 0) << report(r);
}

// Drive 1 stops its heartbeat at 10 s (its PDOs go on). The consumer timeout is 3 x 100 ms
// from the last heartbeat, so axis 1 quick-stops between 200 and 300 ms later (+ a cycle) with
// heartbeat_lost; axis 2 goes on. At 15 s the heartbeat comes back; recovery (a new bring-up,
// the node having been lost) enables axis 1 again, resuming at its measured position, and the
// program restarts from there without a jump in what the host sends.
TEST(BusFaults, LostHeartbeatStopsThatAxisWithinTheTimeoutAndRecovers) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(10.0, "drive 1 stops its heartbeat", [](FaultScenario& s) {
    s.hold_recovery(true);
    s.stop_heartbeat(0);
  }));
  o.schedule.push_back(at(15.0, "drive 1 heartbeat back", [](FaultScenario& s) {
    s.resume_heartbeat();
    s.hold_recovery(false);
  }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  const auto& a1 = r.axes[0];
  EXPECT_EQ(a1.stops, 1) << report(r);
  EXPECT_GE(a1.first_stop_s, 10.0 + 0.2 - 0.0015) << report(r);
  EXPECT_LE(a1.first_stop_s, 10.0 + 0.3 + 0.0015) << report(r);
  EXPECT_EQ(stopping_events(r, 0, can_io::Cia402EventKind::heartbeat_lost), 1u) << report(r);
  EXPECT_EQ(a1.recoveries, 1) << report(r);
  EXPECT_GE(a1.last_enable_s, 15.0) << report(r);
  EXPECT_LE(a1.max_resume_offset_counts, kProgramStep) << "resumes at the measured position\n" << report(r);
  EXPECT_EQ(r.axes[1].stops, 0) << report(r);
}

// EMCY 0x2310 (overcurrent) on drive 2 at 12.2 s, in the middle of a move: axis 2 stops at once
// (the EMCY and the fault bit), axis 1 goes on. Recovery: fault reset, enable, resume at the
// measured position (the drive dropped its set-point), program restart, no jump sent.
TEST(BusFaults, EmcyStopsThatAxisAtOnceAndFaultResetRecovers) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(12.2, "drive 2 raises EMCY 0x2310", [](FaultScenario& s) { s.raise_drive_fault(1, 0x2310); }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  const auto& a2 = r.axes[1];
  EXPECT_EQ(a2.stops, 1) << report(r);
  EXPECT_NEAR(a2.first_stop_s, 12.2, 0.0025) << report(r);
  EXPECT_EQ(stopping_events(r, 1, can_io::Cia402EventKind::emcy), 1u) << report(r);
  EXPECT_GE(r.master_count(can_io::Cia402EventKind::emcy_reset), 1u) << report(r);
  EXPECT_EQ(a2.recoveries, 1) << report(r);
  EXPECT_LE(a2.max_resume_offset_counts, kProgramStep) << "resumes at the measured position\n" << report(r);
  EXPECT_EQ(r.axes[0].stops, 0) << report(r);
}

// Bus-off at 10.3 s (mid-move), restart 100 ms later: every axis stops at once with a bus_off
// event; after the restart both are recovered from the target their drives hold (quick stop),
// so the set-point does not jump, and the program restarts.
TEST(BusFaults, BusOffStopsEveryAxisAndRestartRecoversWithoutAJump) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(10.3, "bus-off", [](FaultScenario& s) { s.bus().inject_bus_off(); }));
  o.schedule.push_back(at(10.4, "controller restart", [](FaultScenario& s) { s.bus().restart(); }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  EXPECT_EQ(r.master_count(can_io::Cia402EventKind::bus_off), 1u) << report(r);
  for (int axis : {0, 1}) {
    const auto& a = r.axes[static_cast<std::size_t>(axis)];
    EXPECT_EQ(a.stops, 1) << report(r);
    EXPECT_NEAR(a.first_stop_s, 10.3, 0.0015) << report(r);
    EXPECT_EQ(a.recoveries, 1) << report(r);
    EXPECT_LE(a.max_resume_step_counts, a.max_target_step_counts + 1.0) << report(r);
  }
  EXPECT_GE(r.program_restarts, 1);
}

// The host's transmit queue stays full for 50 ms at 10.3 s: SYNC and RPDOs cannot go out, so no
// TPDO comes back and both axes stop on tpdo_missing within 3 + 1 cycles (the quick stop goes
// out when the queue clears). Frames parked meanwhile must not replay an old trajectory: the
// drive never handles more than one SYNC per cycle. Both recover afterwards without a jump.
TEST(BusFaults, FullTransmitQueueStopsTheAxesAndTheyRecoverWhenItClears) {
  REQUIRE_PLUGIN();
  auto o = options(30.0);
  o.schedule.push_back(at(10.3, "host transmit queue full", [](FaultScenario& s) {
    FaultPlan p;
    p.transmit_busy = true;
    s.set_host_faults(p);
  }));
  o.schedule.push_back(at(10.35, "host transmit queue clears", [](FaultScenario& s) { s.clear_faults(); }));
  FaultScenario s(o);
  const auto r = s.run();
  safety_checks(r);
  EXPECT_GT(r.host_channel.transmit_busy, 40u);
  EXPECT_LE(r.max_syncs_per_turn, 1u) << report(r);
  for (int axis : {0, 1}) {
    const auto& a = r.axes[static_cast<std::size_t>(axis)];
    EXPECT_EQ(a.stops, 1) << report(r);
    EXPECT_NEAR(a.first_stop_s, 10.3, 0.0045) << report(r);
    EXPECT_EQ(stopping_events(r, axis, can_io::Cia402EventKind::tpdo_missing), 1u) << report(r);
    EXPECT_EQ(a.recoveries, 1) << report(r);
    EXPECT_LE(a.max_resume_step_counts, a.max_target_step_counts + 1.0) << report(r);
  }
}

}  // namespace
}  // namespace autoshaper::host
