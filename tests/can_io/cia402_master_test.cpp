#include "autoshaper/can_io/cia402_master.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <stdexcept>

#include "cia402_harness.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;
using namespace cia402;
using testing::axes_for;
using testing::Harness;

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ---- configuration ----

TEST(Cia402MasterConfig, DefaultsWithOneAxisAreValid) {
  std::string error;
  EXPECT_TRUE(Cia402Master::validate({}, axes_for({1}), &error)) << error;
}

TEST(Cia402MasterConfig, RejectsADuplicateNode) {
  std::string error;
  EXPECT_FALSE(Cia402Master::validate({}, axes_for({4, 4}), &error));
  EXPECT_TRUE(contains(error, "node 4")) << error;
}

TEST(Cia402MasterConfig, RejectsNodeZero) {
  std::string error;
  EXPECT_FALSE(Cia402Master::validate({}, axes_for({0}), &error));
  EXPECT_TRUE(contains(error, "node id 0")) << error;
}

TEST(Cia402MasterConfig, RejectsAPeriodThatDoesNotFit60C2) {
  Cia402MasterOptions o;
  o.cycle_period = 1234567ns;
  std::string error;
  EXPECT_FALSE(Cia402Master::validate(o, axes_for({1}), &error));
  EXPECT_TRUE(contains(error, "cycle_period")) << error;
}

TEST(Cia402MasterConfig, RejectsAnRpdoWithoutTarget) {
  auto axes = axes_for({1});
  PdoMapping m = PdoMapping::default_for(1);
  m.rpdo1 = make_pdo(0x201, {{kControlword, 0, 16}});
  axes[0].mapping = m;
  std::string error;
  EXPECT_FALSE(Cia402Master::validate({}, axes, &error));
  EXPECT_TRUE(contains(error, "0x607A")) << error;
}

TEST(Cia402MasterConfig, RejectsACobIdUsedTwice) {
  auto axes = axes_for({1, 2});
  PdoMapping m = PdoMapping::default_for(2);
  m.tpdo1.cob_id = 0x181;  // node 1's TPDO1
  axes[1].mapping = m;
  std::string error;
  EXPECT_FALSE(Cia402Master::validate({}, axes, &error));
  EXPECT_TRUE(contains(error, "0x181")) << error;
}

TEST(Cia402MasterConfig, ConstructorThrowsWithTheMessage) {
  try {
    Cia402Master m({}, axes_for({200}));
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_TRUE(contains(e.what(), "node id 200")) << e.what();
  }
}

// ---- bring-up ----

TEST(Cia402MasterBringUp, EnablesOneDrive) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_EQ(h.drive(0).state(), Cia402State::operation_enabled);
  EXPECT_EQ(h.drive(0).nmt_state(), NmtState::operational);
  EXPECT_EQ(h.drive(0).mode(), 8);
  EXPECT_EQ(h.drive(0).heartbeat_ms(), 10);
  EXPECT_EQ(h.drive(0).interpolation_period().value, 1);
  EXPECT_EQ(h.drive(0).interpolation_period().index, -3);
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::axis_enabled));
}

TEST(Cia402MasterBringUp, EnablesThreeDrives) {
  Harness h({1, 2, 3});
  ASSERT_TRUE(h.bring_up());
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(h.drive(i).state(), Cia402State::operation_enabled) << i;
    EXPECT_TRUE(h.master.axis(i).enabled()) << i;
  }
  const auto ev = h.events();
  EXPECT_EQ(
      std::count_if(ev.begin(), ev.end(),
                    [](const Cia402Event& e) { return e.kind == Cia402EventKind::axis_enabled; }),
      3);
}

TEST(Cia402MasterBringUp, SetsTheTargetToTheActualPositionBeforeEnabling) {
  Harness h({1}, [](Cia402DriveOptions& d) { d.initial_position_counts = 12345; });
  ASSERT_TRUE(h.bring_up());
  EXPECT_EQ(h.master.axis(0).target_counts, 12345);
  EXPECT_EQ(h.drive(0).setpoint_counts(), 12345);
  EXPECT_EQ(h.drive(0).position_counts(), 12345);
}

TEST(Cia402MasterBringUp, StepsTheControlwordAndChecksEachState) {
  Harness h({1});
  h.record = true;
  ASSERT_TRUE(h.bring_up());
  std::vector<std::uint16_t> cws;
  for (const auto& f : h.bus_log) {
    if (f.id == 0x201 && (cws.empty() || cws.back() != get_le16(f.data.data()))) {
      cws.push_back(get_le16(f.data.data()));
    }
  }
  EXPECT_EQ(cws, (std::vector<std::uint16_t>{0x06, 0x07, 0x0F}));
}

TEST(Cia402MasterBringUp, SendsResetCommunicationThenStart) {
  Harness h({1});
  h.record = true;
  ASSERT_TRUE(h.bring_up());
  std::vector<std::uint8_t> nmt;
  for (const auto& f : h.bus_log) {
    if (f.id == 0x000) nmt.push_back(f.data[0]);
  }
  EXPECT_EQ(nmt, (std::vector<std::uint8_t>{0x82, 0x01}));
}

TEST(Cia402MasterBringUp, WritesAConfiguredPdoMapping) {
  auto axes = axes_for({1});
  PdoMapping m;
  m.rpdo1 = make_pdo(0x301, {{kControlword, 0, 16}, {kTargetPosition, 0, 32}});
  m.tpdo1 = make_pdo(0x1A1, {{kStatusword, 0, 16}, {kPositionActual, 0, 32}});
  m.tpdo2 = make_pdo(0x2A1, {{kFollowingError, 0, 32}, {kVelocityActual, 0, 32}});
  axes[0].mapping = m;
  Harness h({}, axes);
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_EQ(h.drive(0).mapping(), m);
  EXPECT_GT(h.master.axis(0).tpdo2_received, 0u);
}

TEST(Cia402MasterBringUp, ResetsAFaultWithARisingEdge) {
  Harness h({1});
  h.record = true;
  h.power_on();
  h.drive(0).raise_fault(0x3210, h.now, h.drive_out);
  h.deliver();
  h.master.bring_up_all(h.now);
  ASSERT_TRUE(h.run_until([&] { return !h.master.any_bringing_up(); }));
  ASSERT_TRUE(h.master.all_enabled()) << h.master.bring_up_error(0);
  std::vector<std::uint16_t> cws;
  for (const auto& f : h.bus_log) {
    if (f.id == 0x201 && (cws.empty() || cws.back() != get_le16(f.data.data()))) {
      cws.push_back(get_le16(f.data.data()));
    }
  }
  EXPECT_EQ(cws, (std::vector<std::uint16_t>{0x00, 0x80, 0x06, 0x07, 0x0F}));
}

TEST(Cia402MasterBringUp, FailsOnADriveStuckInFault) {
  Harness h({2});
  h.power_on();
  h.drive(0).raise_fault(0x4310, h.now, h.drive_out, true);
  h.deliver();
  h.master.bring_up_all(h.now);
  ASSERT_TRUE(h.run_until([&] { return !h.master.any_bringing_up(); }));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::failed);
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "node 2")) << e;
  EXPECT_TRUE(contains(e, "fault did not clear")) << e;
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::bring_up_failed));
}

TEST(Cia402MasterBringUp, FailsWithATimeoutOnADriveThatNeverAnswers) {
  Harness h({1, 5});
  h.dead.insert(5);
  ASSERT_FALSE(h.bring_up());
  EXPECT_TRUE(h.master.axis(0).enabled());
  EXPECT_EQ(h.master.axis(1).phase, AxisPhase::failed);
  const std::string e = h.master.bring_up_error(1);
  EXPECT_TRUE(contains(e, "node 5")) << e;
  EXPECT_TRUE(contains(e, "no boot-up message within 2000 ms")) << e;
}

// Issue 12: a drive that answers SDOs in 60 ms while the master resends after 50 ms. Each
// request goes out twice and is answered twice (`605#2B1710...` x2, `585#601710...` x2); the
// second answer arrives while the next transfer is pending. The master used to acknowledge()
// between steps, which forgot the owed answer: "SDO read 0x6061:00 answered for another
// object 0x1017:00" (or an earlier step), and the bring-up failed.
TEST(Cia402MasterBringUp, ALateAnswerToAResentSdoRequestIsNotTakenForTheNextOne) {
  Cia402MasterOptions o;
  o.sdo = {50ms, 2};
  Harness h(o, axes_for({5}));
  h.sdo_reply_delay = 60ms;
  h.record = true;
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  // The sequence of the candump happened: the 0x1017 write twice, two answers.
  int requests = 0, answers = 0;
  for (const auto& f : h.bus_log) {
    if (f.id == 0x605 && f.data[0] == 0x2B && f.data[1] == 0x17 && f.data[2] == 0x10) ++requests;
    if (f.id == 0x585 && f.data[0] == 0x60 && f.data[1] == 0x17 && f.data[2] == 0x10) ++answers;
  }
  EXPECT_EQ(requests, 2);
  EXPECT_EQ(answers, 2);
  EXPECT_GE(h.master.sdo(0).stray_replies(), 4u);
}

TEST(Cia402MasterBringUp, CanStartWithEnterPreOperationalInsteadOfAReset) {
  Cia402MasterOptions o;
  o.reset_communication = false;
  Harness h(o, axes_for({1, 2}));
  h.record = true;
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  std::vector<std::uint8_t> nmt;
  for (const auto& f : h.bus_log) {
    if (f.id == 0x000) nmt.push_back(f.data[0]);
  }
  EXPECT_EQ(nmt, (std::vector<std::uint8_t>{0x80, 0x80, 0x01, 0x01}));
}

TEST(Cia402MasterBringUp, NamesTheSdoStepWhenTheDriveStaysSilent) {
  Cia402MasterOptions o;
  o.reset_communication = false;
  Harness h(o, axes_for({5}));
  h.dead.insert(5);
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "node 5: step 'SDO read 0x1000:00 (device type: profile 402)'")) << e;
  EXPECT_TRUE(contains(e, "timed out")) << e;
}

TEST(Cia402MasterBringUp, ReportsAnSdoAbortWithItsMeaning) {
  Harness h({1});
  h.to_master_filter = [](CanFrame& f) {
    if (f.id == 0x581 && get_le16(f.data.data() + 1) == kProducerHeartbeat) {
      f.data[0] = 0x80;
      put_le32(f.data.data() + 4, sdo_abort::kInvalidValue);
    }
    return true;
  };
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "0x1017:00")) << e;
  EXPECT_TRUE(contains(e, "0x06090030 (invalid value for parameter)")) << e;
}

TEST(Cia402MasterBringUp, FailsWhenTheModeIsNotConfirmed) {
  Harness h({1}, [](Cia402DriveOptions& d) { d.confirm_mode = false; });
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "0x6061")) << e;
  EXPECT_TRUE(contains(e, "is 0, expected 8")) << e;
}

TEST(Cia402MasterBringUp, FailsWhenNoTpdoArrives) {
  Harness h({1});
  h.to_master_filter = [](CanFrame& f) { return f.id != 0x181; };
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "no TPDO1 (COB-ID 0x181)")) << e;
}

TEST(Cia402MasterBringUp, FailsWhenTheDriveDoesNotSwitchOn) {
  Harness h({1});
  // The drive never sees a controlword: it stays in switch on disabled.
  h.to_drive_filter = [](CanFrame& f) { return f.id != 0x201; };
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "controlword 0x06 (shutdown)")) << e;
  EXPECT_TRUE(contains(e, "did not reach 'ready to switch on' within 1000 ms")) << e;
  EXPECT_TRUE(contains(e, "statusword 0x0240: switch on disabled")) << e;
}

// ---- cycle ----

TEST(Cia402MasterCycle, SendsSyncThenOneRpdoPerAxis) {
  Harness h({1, 2});
  ASSERT_TRUE(h.bring_up());
  FrameOutbox out(16);
  h.master.cycle(h.now + 1ms, out);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out.frames()[0].id, 0x080u);
  EXPECT_EQ(out.frames()[0].len, 0);
  EXPECT_EQ(out.frames()[1].id, 0x201u);
  EXPECT_EQ(out.frames()[2].id, 0x202u);
  Rpdo1 r;
  ASSERT_TRUE(decode_rpdo1(out.frames()[1], 1, r));
  EXPECT_EQ(r.controlword, 0x0F);
}

TEST(Cia402MasterCycle, SendsTheSyncCounter) {
  Cia402MasterOptions o;
  o.sync_counter_overflow = 3;
  Cia402Master m(o, axes_for({1}));
  FrameOutbox out(16);
  std::vector<int> counters;
  for (int i = 0; i < 4; ++i) {
    out.clear();
    m.cycle(std::chrono::milliseconds(i), out);
    ASSERT_EQ(out.frames()[0].len, 1);
    counters.push_back(out.frames()[0].data[0]);
  }
  EXPECT_EQ(counters, (std::vector<int>{1, 2, 3, 1}));
}

TEST(Cia402MasterCycle, MovesTheDriveToTheHostTarget) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  ASSERT_TRUE(h.master.set_target(0, 4242));
  h.step();  // RPDO with 4242 goes out after SYNC k
  EXPECT_EQ(h.drive(0).position_counts(), 0);
  h.step();  // set-point at SYNC k+1
  EXPECT_EQ(h.drive(0).position_counts(), 4242);
  EXPECT_EQ(h.master.axis(0).position_counts, 4242);
}

TEST(Cia402MasterCycle, RecordsReceiveTimestamps) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.step();
  EXPECT_EQ(h.master.axis(0).position_time, h.now + 100us);
  EXPECT_EQ(h.master.axis(0).following_error_time, h.now + 100us);
  EXPECT_EQ(h.master.axis(0).position_age(h.now + 1ms), 900us);
}

// Issue 16: a synchronous TPDO's position was latched at its SYNC; it is stamped with that
// SYNC's time (plus the configured offset), not the TPDO's arrival, and replies to several
// SYNCs that arrive together each get their own.
TEST(Cia402MasterCycle, StampsEachPositionWithItsSyncTimeEvenWhenRepliesArriveBunched) {
  Cia402MasterOptions o;
  o.sample_offset = 50us;
  o.max_reply_latency = 15ms;
  o.max_missing_cycles = 0;
  Harness h(o, axes_for({1}));
  ASSERT_TRUE(h.bring_up());
  PositionSample p;
  while (h.master.pop_position(0, p)) {
  }
  std::vector<CanFrame> held;
  h.to_master_filter = [&](CanFrame& f) {
    if (f.id != 0x181) return true;
    held.push_back(f);
    return false;
  };
  std::vector<std::chrono::nanoseconds> sync_times;
  for (int k = 0; k < 6; ++k) {
    h.step();
    sync_times.push_back(h.now);
  }
  ASSERT_EQ(held.size(), 6u);
  EXPECT_FALSE(h.master.pop_position(0, p));
  // All six arrive in one cycle, 6.1 ms after the first SYNC.
  for (const CanFrame& f : held) {
    ReceivedFrame rx;
    rx.frame = f;
    rx.timestamp = h.now + 100us;
    h.master.on_frame(rx);
  }
  for (int k = 0; k < 6; ++k) {
    ASSERT_TRUE(h.master.pop_position(0, p)) << k;
    EXPECT_EQ(p.sample_time, sync_times[static_cast<std::size_t>(k)] + 50us) << k;
    EXPECT_EQ(p.receive_time, h.now + 100us);
  }
  EXPECT_FALSE(h.master.pop_position(0, p));
  EXPECT_EQ(h.master.axis(0).position_sample_time, sync_times.back() + 50us);
  EXPECT_EQ(h.master.axis(0).positions_dropped, 0u);
}

TEST(Cia402MasterCycle, ALostReplyDoesNotShiftTheTimesOfTheNextOnes) {
  Cia402MasterOptions o;
  o.max_missing_cycles = 0;
  Harness h(o, axes_for({1}));  // default latency: one cycle
  ASSERT_TRUE(h.bring_up());
  PositionSample p;
  while (h.master.pop_position(0, p)) {
  }
  int cycle = 0;
  h.to_master_filter = [&](CanFrame& f) { return !(f.id == 0x181 && (cycle == 3 || cycle == 4)); };
  for (cycle = 0; cycle < 8; ++cycle) {
    h.step();
    const bool lost = cycle == 3 || cycle == 4;
    ASSERT_EQ(h.master.pop_position(0, p), !lost) << cycle;
    if (!lost) {
      EXPECT_EQ(p.sample_time, h.now) << cycle;  // this cycle's SYNC, not a lost one's
    }
    EXPECT_FALSE(h.master.pop_position(0, p));
  }
}

TEST(Cia402MasterCycle, UsesTheSyncsTransmitConfirmationAsItsTime) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  PositionSample p;
  while (h.master.pop_position(0, p)) {
  }
  h.now += h.period;
  h.master.cycle(h.now, h.master_out);
  // The SYNC's echo (CAN_RAW_RECV_OWN_MSGS): it made it onto the bus 30 us after the cycle.
  ReceivedFrame echo;
  echo.frame = h.master_out.frames().front();
  ASSERT_EQ(echo.frame.id, 0x080u);
  echo.own = true;
  echo.timestamp = h.now + 30us;
  h.master.on_frame(echo);
  h.deliver();
  ASSERT_TRUE(h.master.pop_position(0, p));
  EXPECT_EQ(p.sample_time, h.now + 30us);
}

TEST(Cia402MasterCycle, SchedulesSyncAtTheCyclePeriodWithoutDrift) {
  Cia402Master m({}, axes_for({1}));
  FrameOutbox out(16);
  EXPECT_TRUE(m.cycle_due(10ms));
  m.cycle(10ms, out);
  EXPECT_FALSE(m.cycle_due(10ms + 999us));
  EXPECT_TRUE(m.cycle_due(11ms));
  m.cycle(11ms + 300us, out);  // late
  EXPECT_EQ(m.next_cycle_time(), 12ms);
  m.cycle(15ms, out);  // more than a period late: new schedule
  EXPECT_EQ(m.next_cycle_time(), 16ms);
  EXPECT_EQ(m.stats().cycle_overruns, 1u);
}

TEST(Cia402MasterCycle, LetsTheHostUseTheSdoClient) {
  Harness h({1}, [](Cia402DriveOptions& d) { d.initial_position_counts = -9; });
  ASSERT_TRUE(h.bring_up());
  ASSERT_TRUE(h.master.sdo(0).read(kPositionActual, 0, h.now, h.master_out));
  h.run_until([&] { return !h.master.sdo(0).busy(); }, 100);
  ASSERT_EQ(h.master.sdo(0).status(), SdoStatus::done);
  EXPECT_EQ(static_cast<std::int32_t>(h.master.sdo(0).result().value), -9);
}

TEST(Cia402MasterBringUp, CanDisableTpdo2) {
  auto axes = axes_for({1});
  PdoMapping m = PdoMapping::default_for(1);
  m.tpdo2.enabled = false;
  axes[0].mapping = m;
  Harness h({}, axes);
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  h.run(5);
  EXPECT_FALSE(h.drive(0).mapping().tpdo2.enabled);
  EXPECT_EQ(h.master.axis(0).tpdo2_received, 0u);
}

TEST(Cia402MasterBringUp, ExplainsAFailureEvent) {
  Harness h({1, 5});
  h.dead.insert(5);
  ASSERT_FALSE(h.bring_up());
  bool found = false;
  for (const auto& e : h.events()) {
    if (e.kind == Cia402EventKind::bring_up_failed) {
      found = true;
      EXPECT_TRUE(contains(h.master.explain(e), "node 5 (axis 1): bring-up failed"))
          << h.master.explain(e);
      EXPECT_TRUE(contains(h.master.explain(e), "no boot-up message")) << h.master.explain(e);
    }
  }
  EXPECT_TRUE(found);
}

TEST(Cia402MasterBringUp, AnEmcyAtBootDoesNotAbortTheBringUp) {
  Harness h({1});
  h.power_on();
  h.master.bring_up_all(h.now);
  h.step();  // reset communication, boot-up
  h.drive(0).raise_fault(0x3210, h.now, h.drive_out);
  h.deliver();
  ASSERT_TRUE(h.run_until([&] { return !h.master.any_bringing_up(); }));
  EXPECT_TRUE(h.master.all_enabled()) << h.master.bring_up_error(0);
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::emcy));
}

TEST(Cia402MasterCycle, RefusesTargetsWhenNotEnabled) {
  Cia402Master m({}, axes_for({1}));
  EXPECT_FALSE(m.set_target(0, 5));
}

TEST(Cia402MasterCycle, ReportsARefusingSink) {
  Cia402Master m({}, axes_for({1}));
  FrameOutbox out(0);
  EXPECT_EQ(m.cycle(1ms, out), CycleStatus::transmit_refused);
  EXPECT_EQ(m.stats().transmit_refused, 1u);
}

// ---- monitoring ----

void expect_quick_stop(Harness& h, std::size_t axis, std::int32_t held) {
  FrameOutbox out(16);
  h.master.cycle(h.now + 1ms, out);
  bool found = false;
  for (const auto& f : out.frames()) {
    Rpdo1 r;
    if (decode_rpdo1(f, h.master.axis(axis).node, r)) {
      found = true;
      EXPECT_EQ(r.controlword, kCwQuickStop);
      EXPECT_EQ(r.target_counts, held);
    }
  }
  EXPECT_TRUE(found);
}

TEST(Cia402MasterMonitoring, LostHeartbeatStopsTheAxisAndIsReported) {
  Harness h({1, 2});
  ASSERT_TRUE(h.bring_up());
  ASSERT_TRUE(h.master.set_target(1, 77));
  h.run(3);
  h.events();
  h.to_master_filter = [](CanFrame& f) { return f.id != 0x702; };
  h.run(40);  // timeout 3 x 10 ms
  const auto ev = h.events();
  ASSERT_TRUE(Harness::has(ev, Cia402EventKind::heartbeat_lost));
  for (const auto& e : ev) {
    if (e.kind == Cia402EventKind::heartbeat_lost) {
      EXPECT_EQ(e.node, 2);
      EXPECT_TRUE(e.stopped);
      EXPECT_EQ(describe(e), "node 2 (axis 1): heartbeat lost; axis quick-stopped");
    }
  }
  EXPECT_EQ(h.master.axis(1).phase, AxisPhase::stopped);
  EXPECT_TRUE(h.master.axis(0).enabled());
  EXPECT_FALSE(h.master.set_target(1, 1000));
  expect_quick_stop(h, 1, 77);
}

TEST(Cia402MasterMonitoring, EmcyStopsTheAxisAndIsReported) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  EmcyMessage m;
  m.node = 1;
  m.error_code = 0x7500;
  m.error_register = 0x11;
  h.drive_out.push(encode_emcy(m));  // an EMCY without a fault of the drive
  h.deliver();
  const auto ev = h.events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].kind, Cia402EventKind::emcy);
  EXPECT_EQ(ev[0].code, 0x7500);
  EXPECT_TRUE(ev[0].stopped);
  EXPECT_TRUE(contains(describe(ev[0]), "EMCY 0x7500 (additional modules), error register 0x11"));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  expect_quick_stop(h, 0, 0);
}

TEST(Cia402MasterMonitoring, EmcyErrorResetDoesNotStop) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  EmcyMessage m;
  m.node = 1;
  h.drive_out.push(encode_emcy(m));
  h.deliver();
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::emcy_reset));
  EXPECT_TRUE(h.master.axis(0).enabled());
}

TEST(Cia402MasterMonitoring, DriveFaultStopsTheAxis) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.drive(0).raise_fault(0x2310, h.now, h.drive_out);
  h.deliver();
  h.run(2);
  const auto ev = h.events();
  EXPECT_TRUE(Harness::has(ev, Cia402EventKind::emcy));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  EXPECT_EQ(h.master.axis(0).last_emcy_code, 0x2310);
}

TEST(Cia402MasterMonitoring, ATargetJumpThatFaultsTheDriveStopsTheAxis) {
  Harness h({1});
  h.drive(0) = Cia402Drive({.node = 1, .following_error_window_counts = 10},
                           [](std::int32_t target) { return target / 2; });  // lags behind
  ASSERT_TRUE(h.bring_up());
  h.events();
  ASSERT_TRUE(h.master.set_target(0, 1000));
  h.run(3);
  const auto ev = h.events();
  ASSERT_TRUE(Harness::has(ev, Cia402EventKind::emcy));
  EXPECT_EQ(ev[0].code, 0x8611);
  EXPECT_TRUE(contains(describe(ev[0]), "(following error)")) << describe(ev[0]);
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
}

TEST(Cia402MasterMonitoring, FaultBitAloneStopsTheAxis) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.to_master_filter = [](CanFrame& f) { return f.id != 0x081; };  // EMCY lost
  h.drive(0).raise_fault(0x2310, h.now, h.drive_out);
  h.deliver();
  h.run(2);
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::drive_fault));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
}

TEST(Cia402MasterMonitoring, RecoversAfterAFault) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.drive(0).raise_fault(0x2310, h.now, h.drive_out);
  h.deliver();
  h.run(2);
  ASSERT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  ASSERT_TRUE(h.master.recover(0, h.now));
  ASSERT_TRUE(h.run_until([&] { return h.master.axis(0).enabled(); }, 200));
  EXPECT_EQ(h.drive(0).state(), Cia402State::operation_enabled);
}

TEST(Cia402MasterMonitoring, RecoversFromAQuickStop) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.master.on_bus_off(h.now);
  h.run(3);
  ASSERT_EQ(h.drive(0).state(), Cia402State::quick_stop_active);
  ASSERT_TRUE(h.master.recover(0, h.now));
  ASSERT_TRUE(h.run_until([&] { return h.master.axis(0).enabled(); }, 200));
  EXPECT_EQ(h.drive(0).state(), Cia402State::operation_enabled);
}

// A quick-stopped drive holds the set-point it had; resuming at the measured position
// instead would step it by the following error (here a plant lagging 100 counts behind).
TEST(Cia402MasterMonitoring, RecoveryFromAQuickStopResumesFromTheHeldTarget) {
  Harness h({1});
  h.drive(0) = Cia402Drive({.node = 1}, [](std::int32_t target) { return target - 100; });
  ASSERT_TRUE(h.bring_up());
  ASSERT_TRUE(h.master.set_target(0, 5000));
  h.run(3);
  h.master.on_bus_off(h.now);
  h.run(3);
  ASSERT_EQ(h.drive(0).state(), Cia402State::quick_stop_active);
  EXPECT_EQ(h.drive(0).setpoint_counts(), 5000);
  EXPECT_EQ(h.master.axis(0).position_counts, 4900);
  ASSERT_TRUE(h.master.recover(0, h.now));
  ASSERT_TRUE(h.run_until([&] { return h.master.axis(0).enabled(); }, 200));
  EXPECT_EQ(h.master.axis(0).target_counts, 5000);
  h.run(1);
  EXPECT_EQ(h.drive(0).setpoint_counts(), 5000);
}

// After a fault the drive has let its set-point go: resume where the axis is.
TEST(Cia402MasterMonitoring, RecoveryFromAFaultResumesAtTheMeasuredPosition) {
  Harness h({1});
  h.drive(0) = Cia402Drive({.node = 1}, [](std::int32_t target) { return target - 100; });
  ASSERT_TRUE(h.bring_up());
  ASSERT_TRUE(h.master.set_target(0, 5000));
  h.run(3);
  h.drive(0).raise_fault(0x2310, h.now, h.drive_out);
  h.deliver();
  h.run(2);
  ASSERT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  ASSERT_TRUE(h.master.recover(0, h.now));
  ASSERT_TRUE(h.run_until([&] { return h.master.axis(0).enabled(); }, 200));
  // The measured position (this plant lags 100 counts, so it is 4800 once enabled), not 5000.
  EXPECT_EQ(h.master.axis(0).target_counts, h.master.axis(0).position_counts);
  EXPECT_NE(h.master.axis(0).target_counts, 5000);
}

TEST(Cia402MasterMonitoring, RecoversARebootedDriveWithAFullBringUp) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.drive(0).power_on(h.now, h.drive_out);
  h.deliver();
  ASSERT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  ASSERT_TRUE(h.master.recover(0, h.now));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::resetting);
  ASSERT_TRUE(h.run_until([&] { return h.master.axis(0).enabled(); }, 500));
  EXPECT_EQ(h.drive(0).mode(), 8);
}

TEST(Cia402MasterMonitoring, BusOffStopsAllAxes) {
  Harness h({1, 2, 3});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.master.on_bus_off(h.now);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(h.master.axis(i).phase, AxisPhase::stopped);
  const auto ev = h.events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].kind, Cia402EventKind::bus_off);
  EXPECT_EQ(describe(ev[0]), "bus: bus-off; all axes quick-stopped");
}

TEST(Cia402MasterMonitoring, BusOffErrorFrameStopsAllAxes) {
  Harness h({1, 2});
  ASSERT_TRUE(h.bring_up());
  ReceivedFrame rx;
  rx.frame.error = true;
  rx.frame.id = kErrorFlag | 0x40;
  rx.frame.len = 8;
  h.master.on_frame(rx);
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  EXPECT_EQ(h.master.axis(1).phase, AxisPhase::stopped);
  EXPECT_EQ(h.master.stats().error_frames, 1u);
}

TEST(Cia402MasterMonitoring, ChannelErrorStopsAllAxes) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.master.on_channel_error(std::make_error_code(std::errc::network_down), h.now);
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  const auto ev = h.events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].kind, Cia402EventKind::channel_error);
  EXPECT_TRUE(contains(describe(ev[0]), "channel error"));
}

TEST(Cia402MasterMonitoring, CountsAndReportsAWrongLengthTpdo) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.to_master_filter = [](CanFrame& f) {
    if (f.id == 0x181) f.len = 5;
    return true;
  };
  h.step();
  h.step();
  EXPECT_EQ(h.master.axis(0).wrong_length_pdos, 2u);
  EXPECT_EQ(h.master.stats().wrong_length_pdos, 2u);
  const auto ev = h.events();
  ASSERT_TRUE(Harness::has(ev, Cia402EventKind::wrong_length_pdo));
  for (const auto& e : ev) {
    if (e.kind == Cia402EventKind::wrong_length_pdo) {
      EXPECT_EQ(describe(e),
                "node 1 (axis 0): PDO COB-ID 0x181 with 5 bytes, mapping has 6 (1 so far)");
    }
  }
}

TEST(Cia402MasterMonitoring, StopsAfterTooManyMissingTpdos) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.to_master_filter = [](CanFrame& f) { return f.id != 0x181; };
  h.run(5);
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  EXPECT_GE(h.master.axis(0).missing_total, 3u);
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::tpdo_missing));
}

TEST(Cia402MasterMonitoring, CountsAndReportsUnknownCobIds) {
  Harness h({1});
  ReceivedFrame rx;
  rx.frame = make_canopen_frame(0x3F0, std::array<std::uint8_t, 2>{1, 2});
  h.master.on_frame(rx);
  h.master.on_frame(rx);
  EXPECT_EQ(h.master.stats().unknown_cob_ids, 2u);
  const auto ev = h.events();
  ASSERT_EQ(ev.size(), 1u);  // rate-limited
  EXPECT_EQ(ev[0].kind, Cia402EventKind::unknown_cob_id);
  EXPECT_EQ(ev[0].cob_id, 0x3F0u);
}

TEST(Cia402MasterMonitoring, IgnoresOwnFrames) {
  Harness h({1});
  ReceivedFrame rx;
  rx.frame = encode_sync({});
  rx.own = true;
  h.master.on_frame(rx);
  EXPECT_EQ(h.master.stats().unknown_cob_ids, 0u);
}

TEST(Cia402MasterMonitoring, MalformedEmcyStops) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  ReceivedFrame rx;
  rx.frame = make_canopen_frame(0x081, std::array<std::uint8_t, 3>{0x10, 0x23, 0x01});
  h.master.on_frame(rx);
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
  const auto ev = h.events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].kind, Cia402EventKind::malformed_frame);
  EXPECT_TRUE(ev[0].stopped);
  EXPECT_EQ(ev[0].cob_id, 0x081u);  // the event names the frame (it said 0x000 with 0 bytes)
  EXPECT_EQ(ev[0].length, 3u);
  EXPECT_EQ(ev[0].expected_length, 8u);
}

TEST(Cia402MasterMonitoring, DriveRebootIsReported) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.drive(0).power_on(h.now, h.drive_out);
  h.deliver();
  const auto ev = h.events();
  ASSERT_TRUE(Harness::has(ev, Cia402EventKind::nmt_state_changed));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::stopped);
}

TEST(Cia402MasterMonitoring, CountsDroppedEvents) {
  Cia402MasterOptions o;
  o.event_capacity = 1;
  Cia402Master m(o, axes_for({1}));
  m.on_bus_off(0ns);
  m.on_bus_off(1ns);
  EXPECT_EQ(m.pending_events(), 1u);
  EXPECT_EQ(m.stats().events_dropped, 1u);
}

TEST(Cia402MasterHost, RunsTwoBusesIndependently) {
  Harness a({1, 2});
  Harness b({1});
  ASSERT_TRUE(a.bring_up());
  ASSERT_TRUE(b.bring_up());
  a.master.on_bus_off(a.now);
  EXPECT_EQ(a.master.axis(0).phase, AxisPhase::stopped);
  EXPECT_TRUE(b.master.axis(0).enabled());
}


std::vector<std::uint16_t> controlwords(const std::vector<CanFrame>& log, std::uint32_t rpdo) {
  std::vector<std::uint16_t> v;
  for (const auto& f : log) {
    if (f.id != rpdo) continue;
    const auto cw = static_cast<std::uint16_t>(f.data[0] | f.data[1] << 8);
    if (v.empty() || v.back() != cw) v.push_back(cw);
  }
  return v;
}

// Issue 12 item 4: the end of a run leaves the drive de-energized, not in quick stop active.
TEST(Cia402MasterShutdown, TheOrderlyEndHaltsDisablesOperationAndShutsDown) {
  Harness h({1, 2});
  ASSERT_TRUE(h.bring_up());
  h.events();
  h.record = true;
  for (std::size_t i = 0; i < 2; ++i) h.master.shut_down(i, h.now);
  ASSERT_TRUE(h.run_until([&] { return h.master.all_off(); }));
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(h.drive(i).state(), Cia402State::ready_to_switch_on);
    EXPECT_EQ(h.master.axis(i).phase, AxisPhase::off);
    EXPECT_FALSE(h.master.shutdown_incomplete(i));
  }
  EXPECT_EQ(controlwords(h.bus_log, 0x201), (std::vector<std::uint16_t>{0x010F, 0x0007, 0x0006}));
  EXPECT_TRUE(h.events().empty());  // an orderly end is no event
}

TEST(Cia402MasterShutdown, AfterAFaultQuickStopThenDisableVoltage) {
  Harness h({1, 2});
  ASSERT_TRUE(h.bring_up());
  h.record = true;
  h.drive(1).raise_fault(0x2310, h.now, h.drive_out);
  h.run(5);
  EXPECT_EQ(h.master.axis(1).phase, AxisPhase::stopped);
  for (std::size_t i = 0; i < 2; ++i) h.master.disable(i, h.now);
  ASSERT_TRUE(h.run_until([&] { return h.master.all_off(); }));
  EXPECT_EQ(h.drive(0).state(), Cia402State::switch_on_disabled);
  EXPECT_EQ(h.drive(1).state(), Cia402State::fault);  // its power stage is off already
  EXPECT_EQ(controlwords(h.bus_log, 0x201), (std::vector<std::uint16_t>{0x000F, 0x0002, 0x0000}));
}

TEST(Cia402MasterShutdown, ADriveThatIgnoresTheStepsEndsWithDisableVoltageAndIsReported) {
  Harness h({1});
  ASSERT_TRUE(h.bring_up());
  h.to_drive_filter = [](CanFrame& f) { return f.id != 0x201; };  // RPDO1s lost from now on
  h.master.shut_down(0, h.now);
  ASSERT_TRUE(h.run_until([&] { return h.master.all_off(); }, 10000));
  EXPECT_TRUE(h.master.shutdown_incomplete(0));
  EXPECT_EQ(h.master.axis(0).phase, AxisPhase::off);
}

TEST(Cia402MasterShutdown, AnAxisThatNeverGotPastConfigurationIsOffAtOnce) {
  Harness h({1, 5});
  h.dead.insert(5);
  h.power_on();
  h.master.bring_up_all(h.now);
  h.run(5);
  h.master.disable(1, h.now);
  EXPECT_EQ(h.master.axis(1).phase, AxisPhase::off);
}

TEST(Cia402MasterTimeouts, AnAxisCanWaitLongerForOperationEnabled) {
  Cia402MasterOptions o;
  auto axes = axes_for({1});
  axes[0].timeouts = Cia402Timeouts{};
  axes[0].timeouts->enable_operation = 5s;
  Harness h(o, axes);
  EXPECT_EQ(h.master.timeouts(0).enable_operation, 5s);
  EXPECT_EQ(Cia402MasterOptions{}.timeouts.enable_operation, 2s);
  std::string error;
  axes[0].timeouts->halt = 0s;
  EXPECT_FALSE(Cia402Master::validate(o, axes, &error));
  EXPECT_EQ(error, "axis node 1: timeouts.halt must be positive, got 0 ns");
}

// ---- drives that are not the host's own (issue 12 item 5) ----

std::vector<Cia402AxisConfig> mapped_axes(std::initializer_list<std::uint8_t> nodes) {
  auto v = axes_for(nodes);
  for (auto& a : v) a.mapping = PdoMapping::default_for(a.node);
  return v;
}

TEST(Cia402MasterDrives, MapsTheDrivesPdosFromTheCia402DefaultMapping) {
  Harness h(Cia402MasterOptions{}, mapped_axes({3}),
            [](Cia402DriveOptions& d) { d.cia402_default_mapping = true; });
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_EQ(h.drive(0).mapping(), PdoMapping::default_for(3));
  h.run(20);
  EXPECT_TRUE(h.master.axis(0).enabled());
  EXPECT_GT(h.master.axis(0).tpdo2_received, 0u);
}

TEST(Cia402MasterDrives, WithoutItsOwnMappingTheCia402DefaultIsAWrongLengthTpdo) {
  // What the host did before it configured PDOs: "PDO COB-ID 0x183 with 2 bytes, mapping has 6".
  Harness h({3}, [](Cia402DriveOptions& d) { d.cia402_default_mapping = true; });
  EXPECT_FALSE(h.bring_up());
}

TEST(Cia402MasterDrives, SkipsAMissing60C2WithAWarning) {
  Harness h(Cia402MasterOptions{}, mapped_axes({3}),
            [](Cia402DriveOptions& d) { d.has_interpolation_period = false; });
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  int skipped = 0;
  for (const auto& e : h.events()) {
    if (e.kind != Cia402EventKind::configuration_skipped) continue;
    ++skipped;
    EXPECT_TRUE(contains(describe(e), "optional object 0x60C2:0")) << describe(e);
    EXPECT_TRUE(contains(describe(e), "abort 0x06020000")) << describe(e);
  }
  EXPECT_EQ(skipped, 2);
}

TEST(Cia402MasterDrives, RunsWithoutTpdo2WhenTheFollowingErrorCannotBeMapped) {
  Harness h(Cia402MasterOptions{}, mapped_axes({3}),
            [](Cia402DriveOptions& d) { d.following_error_mappable = false; });
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  const auto events = h.events();
  ASSERT_TRUE(Harness::has(events, Cia402EventKind::configuration_skipped));
  h.run(20);
  EXPECT_TRUE(h.master.axis(0).enabled());
  EXPECT_EQ(h.master.axis(0).tpdo2_received, 0u);
  EXPECT_FALSE(h.drive(0).mapping().tpdo2.enabled);
  EXPECT_EQ(h.master.stats().unknown_cob_ids, 0u);
}

TEST(Cia402MasterDrives, WaitsForADriveThatNeeds800msToEnable) {
  Harness h({3}, [](Cia402DriveOptions& d) { d.enable_delay = 800ms; });
  const auto start = h.now;
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_GE(h.now - start, 800ms);
}

TEST(Cia402MasterDrives, GivesUpOnEnableAfterTheAxissTimeout) {
  auto axes = axes_for({3});
  axes[0].timeouts = Cia402Timeouts{};
  axes[0].timeouts->enable_operation = 500ms;
  Harness h(Cia402MasterOptions{}, axes, [](Cia402DriveOptions& d) { d.enable_delay = 800ms; });
  ASSERT_FALSE(h.bring_up());
  EXPECT_TRUE(contains(h.master.bring_up_error(0), "within 500 ms")) << h.master.bring_up_error(0);
}

TEST(Cia402MasterDrives, BringsUpADriveThatAnswersSdosIn150ms) {
  Harness h(Cia402MasterOptions{}, mapped_axes({3}), [](Cia402DriveOptions& d) {
    d.sdo_latency = 150ms;
    d.cia402_default_mapping = true;
  });
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_EQ(h.master.sdo(0).result().attempts, 1u);  // no resend at the 500 ms default
}

TEST(Cia402MasterDrives, RefusesADriveWithAnotherProfile) {
  Harness h({3}, [](Cia402DriveOptions& d) { d.device_type = 0x00000191; });
  ASSERT_FALSE(h.bring_up());
  const std::string e = h.master.bring_up_error(0);
  EXPECT_TRUE(contains(e, "SDO read 0x1000:00 (device type: profile 402)': the drive has 0x191, "
                          "expected 0x192 (mask 0xFFFF): not a CiA 402 drive"))
      << e;
}

TEST(Cia402MasterDrives, ChecksTheIdentityWhenConfigured) {
  auto axes = axes_for({3});
  axes[0].vendor_id = 0x1234;
  Harness ok(Cia402MasterOptions{}, axes, [](Cia402DriveOptions& d) { d.vendor_id = 0x1234; });
  EXPECT_TRUE(ok.bring_up()) << ok.master.bring_up_error(0);
  Harness wrong(Cia402MasterOptions{}, axes, [](Cia402DriveOptions& d) { d.vendor_id = 0x99; });
  EXPECT_FALSE(wrong.bring_up());
  EXPECT_TRUE(contains(wrong.master.bring_up_error(0), "0x1018:01 (identity: vendor-ID)"));
}

// ---- the host's heartbeat (issue 12 item 2) ----

TEST(Cia402MasterHeartbeat, ProducesTheHostsHeartbeatAndSetsTheDrivesConsumer) {
  Cia402MasterOptions o;
  o.host_node_id = 0x7F;
  Harness h(o, axes_for({3}));
  h.record = true;
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_EQ(h.drive(0).heartbeat_consumer(), 0x7F012Cu);  // node 0x7F, 300 ms
  h.run(300);
  int beats = 0;
  for (const auto& f : h.bus_log)
    if (f.id == 0x77F && f.len == 1 && f.data[0] == 0x05) ++beats;
  EXPECT_GE(beats, 3);
}

TEST(Cia402MasterHeartbeat, ADriveWhoseHostFallsSilentFaults) {
  Cia402MasterOptions o;
  o.host_node_id = 0x7F;
  Harness h(o, axes_for({3}));
  ASSERT_TRUE(h.bring_up());
  h.run(200);
  h.to_drive_filter = [](CanFrame& f) { return f.id != 0x77F; };  // the host's heartbeat lost
  h.run(400);
  EXPECT_EQ(h.drive(0).state(), Cia402State::fault);
  EXPECT_EQ(h.drive(0).error_code(), 0x8130);
}

TEST(Cia402MasterHeartbeat, SkipsTheConsumerOnADriveWithout1016) {
  Cia402MasterOptions o;
  o.host_node_id = 0x7F;
  Harness h(o, axes_for({3}), [](Cia402DriveOptions& d) { d.has_heartbeat_consumer = false; });
  ASSERT_TRUE(h.bring_up()) << h.master.bring_up_error(0);
  EXPECT_TRUE(Harness::has(h.events(), Cia402EventKind::configuration_skipped));
}

TEST(Cia402MasterHeartbeat, RefusesAHostNodeIdThatADriveHas) {
  Cia402MasterOptions o;
  o.host_node_id = 3;
  std::string error;
  EXPECT_FALSE(Cia402Master::validate(o, axes_for({3}), &error));
  EXPECT_NE(error.find("heartbeat COB-ID 0x703 is already used"), std::string::npos) << error;
}

}  // namespace
}  // namespace autoshaper::can_io
