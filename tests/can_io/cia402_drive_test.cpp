#include "autoshaper/can_io/cia402_drive.hpp"

#include <gtest/gtest.h>

#include <limits>

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;
using namespace cia402;
using std::chrono::nanoseconds;

class DriveTest : public ::testing::Test {
 protected:
  DriveTest()
      : drive({.node = 2, .initial_position_counts = 500}, [this](std::int32_t target) {
          ++plant_calls;
          last_plant_target = target;
          return target;
        }) {}

  void boot_operational() {
    drive.power_on(now, out);
    send(encode_nmt({NmtCommand::start, 2}));
    out.clear();
  }
  void send(const CanFrame& f) { drive.on_frame(f, now, out); }
  void sync() { send(encode_sync({})); }
  void sdo_cw(std::uint16_t cw) { ASSERT_EQ(drive.write_object(kControlword, 0, cw, 2), 0u); }
  void enable_by_sdo() {
    sdo_cw(kCwShutdown);
    sdo_cw(kCwSwitchOn);
    sdo_cw(kCwEnableOperation);
    ASSERT_EQ(drive.state(), Cia402State::operation_enabled);
  }
  const CanFrame* find(std::uint32_t id) const {
    for (const auto& f : out.frames()) {
      if (f.id == id) return &f;
    }
    return nullptr;
  }

  nanoseconds now{1s};
  int plant_calls = 0;
  std::int32_t last_plant_target = 0;
  Cia402Drive drive;
  FrameOutbox out{64};
};

TEST_F(DriveTest, PowerOnSendsBootUpAndEntersPreOperational) {
  drive.power_on(now, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.frames()[0].id, 0x702u);
  EXPECT_EQ(out.frames()[0].len, 1);
  EXPECT_EQ(out.frames()[0].data[0], 0x00);
  EXPECT_EQ(drive.nmt_state(), NmtState::pre_operational);
}

TEST_F(DriveTest, FollowsNmtCommandsForItselfAndForAll) {
  drive.power_on(now, out);
  send(encode_nmt({NmtCommand::start, 2}));
  EXPECT_EQ(drive.nmt_state(), NmtState::operational);
  send(encode_nmt({NmtCommand::stop, 0}));
  EXPECT_EQ(drive.nmt_state(), NmtState::stopped);
  send(encode_nmt({NmtCommand::enter_pre_operational, 3}));  // someone else
  EXPECT_EQ(drive.nmt_state(), NmtState::stopped);
  send(encode_nmt({NmtCommand::enter_pre_operational, 2}));
  EXPECT_EQ(drive.nmt_state(), NmtState::pre_operational);
}

TEST_F(DriveTest, ResetCommunicationBootsAgainWithDefaultHeartbeat) {
  drive.power_on(now, out);
  ASSERT_EQ(drive.write_object(kProducerHeartbeat, 0, 50, 2), 0u);
  out.clear();
  send(encode_nmt({NmtCommand::reset_communication, 2}));
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.frames()[0].id, 0x702u);
  EXPECT_EQ(drive.heartbeat_ms(), 0);
  EXPECT_EQ(drive.nmt_state(), NmtState::pre_operational);
}

TEST_F(DriveTest, ProducesHeartbeatsAtThe1017Period) {
  drive.power_on(now, out);
  ASSERT_EQ(drive.write_object(kProducerHeartbeat, 0, 20, 2), 0u);
  out.clear();
  for (int ms = 1; ms <= 100; ++ms) drive.poll(now + std::chrono::milliseconds(ms), out);
  ASSERT_EQ(out.size(), 5u);
  EXPECT_EQ(out.frames()[0].id, 0x702u);
  EXPECT_EQ(out.frames()[0].data[0], 0x7F);
}

TEST_F(DriveTest, IgnoresSdoWhenStopped) {
  drive.power_on(now, out);
  send(encode_nmt({NmtCommand::stop, 2}));
  out.clear();
  send(encode_sdo_upload_request(2, kStatusword, 0));
  EXPECT_TRUE(out.empty());
}

TEST_F(DriveTest, SendsNoPdoInPreOperational) {
  drive.power_on(now, out);
  out.clear();
  sync();
  EXPECT_TRUE(out.empty());
}

TEST_F(DriveTest, WalksThePowerStateMachine) {
  boot_operational();
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
  sdo_cw(kCwShutdown);
  EXPECT_EQ(drive.state(), Cia402State::ready_to_switch_on);
  EXPECT_EQ(drive.statusword() & 0x6F, 0x21);
  sdo_cw(kCwSwitchOn);
  EXPECT_EQ(drive.statusword() & 0x6F, 0x23);
  sdo_cw(kCwEnableOperation);
  EXPECT_EQ(drive.statusword() & 0x6F, 0x27);
  sdo_cw(kCwSwitchOn);  // disable operation
  EXPECT_EQ(drive.state(), Cia402State::switched_on);
  sdo_cw(kCwDisableVoltage);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
  EXPECT_EQ(drive.statusword() & 0x4F, 0x40);
}

TEST_F(DriveTest, IgnoresEnableFromSwitchOnDisabled) {
  boot_operational();
  sdo_cw(kCwEnableOperation);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
}

TEST_F(DriveTest, SendsTpdo1AndTpdo2OnSync) {
  boot_operational();
  sync();
  const CanFrame* t1 = find(0x182);
  const CanFrame* t2 = find(0x282);
  ASSERT_NE(t1, nullptr);
  ASSERT_NE(t2, nullptr);
  Tpdo1 p;
  ASSERT_TRUE(decode_tpdo1(*t1, 2, p));
  EXPECT_EQ(p.position_counts, 500);
  EXPECT_EQ(p.statusword & 0x4F, 0x40);
  EXPECT_EQ(plant_calls, 0);  // not enabled: the plant is not driven
}

TEST_F(DriveTest, AppliesTheTargetReceivedAfterThePreviousSync) {
  boot_operational();
  enable_by_sdo();
  send(encode_rpdo1(2, {kCwEnableOperation, 700}));
  EXPECT_EQ(drive.position_counts(), 500);  // not before the SYNC
  sync();
  EXPECT_EQ(last_plant_target, 700);
  EXPECT_EQ(drive.position_counts(), 700);
  Tpdo1 p;
  ASSERT_TRUE(decode_tpdo1(*find(0x182), 2, p));
  EXPECT_EQ(p.position_counts, 700);
}

TEST_F(DriveTest, LatchesTheControlwordAtSync) {
  boot_operational();
  send(encode_rpdo1(2, {kCwShutdown, 500}));
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
  sync();
  EXPECT_EQ(drive.state(), Cia402State::ready_to_switch_on);
}

TEST_F(DriveTest, ReportsFollowingErrorInTpdo2) {
  drive = Cia402Drive({.node = 2, .initial_position_counts = 0},
                      [](std::int32_t target) { return target / 2; });
  boot_operational();
  enable_by_sdo();
  send(encode_rpdo1(2, {kCwEnableOperation, 100}));
  sync();
  Tpdo2 p;
  ASSERT_TRUE(decode_tpdo2(*find(0x282), 2, p));
  EXPECT_EQ(p.following_error_counts, 50);
}

TEST_F(DriveTest, FaultSendsEmcyAndShowsFault) {
  boot_operational();
  enable_by_sdo();
  drive.raise_fault(0x2310, now, out);
  const CanFrame* e = find(0x082);
  ASSERT_NE(e, nullptr);
  EmcyMessage m;
  ASSERT_TRUE(decode_emcy(*e, m));
  EXPECT_EQ(m.error_code, 0x2310);
  EXPECT_EQ(m.error_register, 0x03);
  EXPECT_EQ(drive.state(), Cia402State::fault_reaction_active);
  sync();
  EXPECT_EQ(drive.state(), Cia402State::fault);
  EXPECT_EQ(drive.statusword() & 0x4F, 0x08);
}

TEST_F(DriveTest, FaultResetNeedsARisingEdge) {
  boot_operational();
  sdo_cw(kCwFaultReset);  // bit 7 already high when the fault comes
  drive.raise_fault(0x5530, now, out);
  sync();
  sdo_cw(kCwFaultReset);
  EXPECT_EQ(drive.state(), Cia402State::fault);
  sdo_cw(kCwDisableVoltage);
  sdo_cw(kCwFaultReset);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
  EXPECT_EQ(drive.error_code(), 0);
}

TEST_F(DriveTest, FaultResetSendsEmcyErrorReset) {
  boot_operational();
  drive.raise_fault(0x5530, now, out);
  sync();
  send(encode_rpdo1(2, {kCwDisableVoltage, 500}));
  sync();
  send(encode_rpdo1(2, {kCwFaultReset, 500}));
  out.clear();
  sync();
  const CanFrame* e = find(0x082);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(get_le16(e->data.data()), 0x0000);
}

TEST_F(DriveTest, PersistentFaultSurvivesAReset) {
  boot_operational();
  drive.raise_fault(0x4310, now, out, true);
  sync();
  sdo_cw(kCwDisableVoltage);
  sdo_cw(kCwFaultReset);
  EXPECT_EQ(drive.state(), Cia402State::fault);
  drive.clear_fault_condition();
  sdo_cw(kCwDisableVoltage);
  sdo_cw(kCwFaultReset);
  EXPECT_EQ(drive.state(), Cia402State::switch_on_disabled);
}

TEST_F(DriveTest, QuickStopHoldsTheSetpoint) {
  boot_operational();
  enable_by_sdo();
  send(encode_rpdo1(2, {kCwEnableOperation, 600}));
  sync();
  send(encode_rpdo1(2, {kCwQuickStop, 900}));
  sync();
  EXPECT_EQ(drive.state(), Cia402State::quick_stop_active);
  EXPECT_EQ(drive.position_counts(), 600);
  EXPECT_EQ(drive.statusword() & 0x6F, 0x07);
}

TEST_F(DriveTest, FaultsOnAFollowingErrorBeyondTheWindow) {
  drive = Cia402Drive({.node = 2, .following_error_window_counts = 100},
                      [](std::int32_t target) { return target > 1000 ? 1000 : target; });
  boot_operational();
  enable_by_sdo();
  send(encode_rpdo1(2, {kCwEnableOperation, 1050}));
  sync();
  EXPECT_EQ(drive.state(), Cia402State::operation_enabled);
  send(encode_rpdo1(2, {kCwEnableOperation, 1200}));
  sync();
  EXPECT_EQ(drive.state(), Cia402State::fault);
  EXPECT_EQ(drive.error_code(), 0x8611);
  const CanFrame* e = find(0x082);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(get_le16(e->data.data()), 0x8611);
}

// The position counter is modular INTEGER32: a load 50 counts ahead of a set-point just below
// INT32_MAX has wrapped to the bottom of the range. The following error is still -50 (not
// 2^32 - 50, and no signed overflow): no fault.
TEST_F(DriveTest, TheFollowingErrorIsModularAcrossAPositionWrap) {
  drive = Cia402Drive({.node = 2, .following_error_window_counts = 100}, [](std::int32_t target) {
    return static_cast<std::int32_t>(static_cast<std::uint32_t>(target) + 50u);
  });
  boot_operational();
  enable_by_sdo();
  constexpr std::int32_t kNearTop = std::numeric_limits<std::int32_t>::max() - 10;
  send(encode_rpdo1(2, {kCwEnableOperation, kNearTop}));
  sync();
  EXPECT_EQ(drive.state(), Cia402State::operation_enabled);
  EXPECT_EQ(drive.position_counts(), std::numeric_limits<std::int32_t>::min() + 39);
  EXPECT_EQ(drive.following_error_counts(), -50);
}

TEST_F(DriveTest, AnswersAWrongLengthSyncWithEmcy8240) {
  boot_operational();
  CanFrame f = encode_sync({});
  f.len = 3;
  send(f);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.frames()[0].id, 0x082u);
  EXPECT_EQ(get_le16(out.frames()[0].data.data()), 0x8240);
  EXPECT_EQ(drive.stats().syncs, 0u);
}

TEST_F(DriveTest, AcceptsASyncWithCounter) {
  boot_operational();
  send(encode_sync({true, 5}));
  EXPECT_EQ(drive.stats().syncs, 1u);
}

TEST_F(DriveTest, SendsATpdoEveryNthSyncForTransmissionTypeN) {
  drive.power_on(now, out);
  ASSERT_EQ(drive.write_object(kTpdo2Communication, 2, 3, 1), 0u);
  send(encode_nmt({NmtCommand::start, 2}));
  out.clear();
  for (int i = 0; i < 6; ++i) sync();
  int tpdo2 = 0;
  for (const auto& f : out.frames()) tpdo2 += f.id == 0x282;
  EXPECT_EQ(tpdo2, 2);
}

TEST_F(DriveTest, AnswersAWrongLengthRpdoWithEmcy8210) {
  boot_operational();
  CanFrame f = encode_rpdo1(2, {kCwShutdown, 0});
  f.len = 4;
  send(f);
  const CanFrame* e = find(0x082);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(get_le16(e->data.data()), 0x8210);
  EXPECT_EQ(drive.stats().rpdo_length_errors, 1u);
}

TEST_F(DriveTest, AbortsReadsOfUnknownObjects) {
  std::uint32_t v = 0;
  std::uint8_t size = 0;
  EXPECT_EQ(drive.read_object(0x6502, 0, v, size), sdo_abort::kNoObject);
  EXPECT_EQ(drive.read_object(0x6041, 1, v, size), sdo_abort::kNoSubindex);
}

TEST_F(DriveTest, RejectsWritesToReadOnlyObjects) {
  for (std::uint16_t index : {kStatusword, kModesOfOperationDisplay, kPositionActual,
                              kFollowingError, kVelocityActual, kDeviceType}) {
    EXPECT_EQ(drive.write_object(index, 0, 0, 0), sdo_abort::kReadOnly) << std::hex << index;
  }
}

TEST_F(DriveTest, ChangesPdoMappingOnlyWhileThePdoIsDisabled) {
  drive.power_on(now, out);
  EXPECT_EQ(drive.write_object(kTpdo1Mapping, 0, 0, 1), sdo_abort::kDeviceState);
  ASSERT_EQ(drive.write_object(kTpdo1Communication, 1, 0x80000182u, 4), 0u);
  ASSERT_EQ(drive.write_object(kTpdo1Mapping, 0, 0, 1), 0u);
  ASSERT_EQ(drive.write_object(kTpdo1Mapping, 1, 0x60640020u, 4), 0u);
  EXPECT_EQ(drive.write_object(kTpdo1Mapping, 2, 0x60400010u, 4), sdo_abort::kCannotMap);
  ASSERT_EQ(drive.write_object(kTpdo1Mapping, 0, 1, 1), 0u);
  ASSERT_EQ(drive.write_object(kTpdo1Communication, 1, 0x1A2, 4), 0u);
  EXPECT_EQ(drive.mapping().tpdo1.cob_id, 0x1A2u);
  EXPECT_EQ(drive.mapping().tpdo1.count, 1);
  EXPECT_EQ(drive.mapping().tpdo1.length_bytes(), 4);
}

TEST_F(DriveTest, ReportsVelocityFromTheInterpolationPeriod) {
  boot_operational();
  enable_by_sdo();
  send(encode_rpdo1(2, {kCwEnableOperation, 510}));
  sync();
  std::uint32_t v = 0;
  std::uint8_t size = 0;
  ASSERT_EQ(drive.read_object(kVelocityActual, 0, v, size), 0u);
  EXPECT_EQ(static_cast<std::int32_t>(v), 10000);  // 10 counts in 1 ms
}

}  // namespace
}  // namespace autoshaper::can_io
