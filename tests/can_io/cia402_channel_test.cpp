// The master over a CanChannel: a small fake channel (loopback to drives in the test) stands in
// for SocketCAN and the in-process bus.
#include "autoshaper/can_io/cia402_channel.hpp"

#include <gtest/gtest.h>

#include <deque>

#include "autoshaper/can_io/cia402_drive.hpp"
#include "cia402_harness.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

// Frames sent go to `sent`; frames in `inbox` are received. Injectable busy / errors.
class FakeChannel final : public CanChannel {
 public:
  std::string_view name() const override { return "fake0"; }
  bool send(const CanFrame& frame, std::error_code& ec) noexcept override {
    if (busy > 0) {
      --busy;
      ec = std::make_error_code(std::errc::no_buffer_space);
      return false;
    }
    if (down) {
      ec = std::make_error_code(std::errc::network_down);
      return false;
    }
    ec.clear();
    sent.push_back(frame);
    ++stats_.frames_sent;
    return true;
  }
  bool receive(ReceivedFrame& out, std::error_code& ec) noexcept override {
    if (down) {
      ec = std::make_error_code(std::errc::network_down);
      return false;
    }
    ec.clear();
    if (inbox.empty()) return false;
    out = inbox.front();
    inbox.pop_front();
    ++stats_.frames_received;
    return true;
  }
  void set_filters(std::span<const CanFilter>, std::error_code& ec) noexcept override {
    ec.clear();
  }
  ChannelStats stats() const noexcept override { return stats_; }

  std::deque<CanFrame> sent;
  std::deque<ReceivedFrame> inbox;
  int busy = 0;
  bool down = false;

 private:
  ChannelStats stats_;
};

class ChannelRunnerTest : public ::testing::Test {
 protected:
  ChannelRunnerTest()
      : master({}, testing::axes_for({1, 2})),
        runner(master, channel, 8),
        d1({.node = 1}, follow_target_plant()),
        d2({.node = 2}, follow_target_plant()) {}

  // Drives answer what the channel sent; their frames land in the channel's inbox.
  void serve() {
    FrameOutbox out(64);
    while (!channel.sent.empty()) {
      const CanFrame f = channel.sent.front();
      channel.sent.pop_front();
      d1.on_frame(f, now, out);
      d2.on_frame(f, now, out);
    }
    d1.poll(now, out);
    d2.poll(now, out);
    for (const auto& f : out.frames()) channel.inbox.push_back({f, now, false});
  }

  void step() {
    now += 1ms;
    runner.cycle(now);
    serve();
  }

  std::chrono::nanoseconds now{1s};
  FakeChannel channel;
  Cia402Master master;
  Cia402ChannelRunner runner;
  Cia402Drive d1;
  Cia402Drive d2;
};

TEST_F(ChannelRunnerTest, BringsUpDrivesOverAChannel) {
  FrameOutbox boot(8);
  d1.power_on(now, boot);
  d2.power_on(now, boot);
  master.bring_up_all(now);
  for (int i = 0; i < 2000 && master.any_bringing_up(); ++i) step();
  EXPECT_TRUE(master.all_enabled()) << master.bring_up_error(0) << master.bring_up_error(1);
}

TEST_F(ChannelRunnerTest, ParksFramesWhileTheChannelIsBusyAndResendsThem) {
  channel.busy = 3;  // the NMT command's send and two retries fail
  CanFrame nmt;
  nmt.id = 0x000;
  nmt.len = 2;
  EXPECT_TRUE(runner.sink().push(nmt));  // parked
  runner.cycle(now);                     // SYNC parked behind it
  EXPECT_EQ(runner.sink().backlog(), 2u);
  EXPECT_TRUE(channel.sent.empty());
  channel.busy = 0;
  runner.cycle(now + 1ms);
  EXPECT_EQ(runner.sink().backlog(), 0u);
  // The NMT command goes out late; the old SYNC does not (the new cycle's replaces it).
  ASSERT_EQ(channel.sent.size(), 2u);
  EXPECT_EQ(channel.sent[0].id, 0x000u);
  EXPECT_EQ(channel.sent[1].id, 0x080u);
  EXPECT_EQ(runner.sink().discarded(), 1u);
  EXPECT_EQ(runner.sink().busy_count(), 3u);
}

// A transmit queue that stays full must not make the drives replay an old trajectory when it
// clears: only the newest cycle's SYNC and RPDOs are kept.
TEST_F(ChannelRunnerTest, AFullTransmitQueueKeepsOnlyTheNewestCycle) {
  channel.busy = 1000;
  for (int i = 0; i < 20; ++i) runner.cycle(now + std::chrono::milliseconds(i));
  EXPECT_EQ(runner.sink().backlog(), 1u);
  EXPECT_EQ(runner.sink().discarded(), 19u);
  channel.busy = 0;
  runner.cycle(now + 20ms);
  int syncs = 0;
  for (const auto& f : channel.sent) syncs += f.id == 0x080;
  EXPECT_EQ(syncs, 1);
}

TEST_F(ChannelRunnerTest, DropsAndCountsBeyondTheBacklog) {
  channel.busy = 1000;
  CanFrame nmt;
  nmt.id = 0x000;
  nmt.len = 2;
  for (int i = 0; i < 8; ++i) EXPECT_TRUE(runner.sink().push(nmt));
  EXPECT_FALSE(runner.sink().push(nmt));
  runner.cycle(now);
  EXPECT_EQ(runner.sink().backlog(), 8u);
  EXPECT_GT(runner.sink().dropped(), 0u);
  EXPECT_GT(master.stats().transmit_refused, 0u);
}

TEST_F(ChannelRunnerTest, ServiceSendsSyncOnlyWhenDue) {
  EXPECT_TRUE(runner.service(now));
  EXPECT_FALSE(runner.service(now + 500us));
  EXPECT_TRUE(runner.service(now + 1ms));
  int syncs = 0;
  for (const auto& f : channel.sent) syncs += f.id == 0x080;
  EXPECT_EQ(syncs, 2);
}

TEST_F(ChannelRunnerTest, InterfaceDownIsAnEventAndStopsTheAxes) {
  FrameOutbox boot(8);
  d1.power_on(now, boot);
  d2.power_on(now, boot);
  master.bring_up_all(now);
  for (int i = 0; i < 2000 && master.any_bringing_up(); ++i) step();
  ASSERT_TRUE(master.all_enabled());
  Cia402Event e;
  while (master.pop_event(e)) {
  }
  channel.down = true;
  runner.cycle(now + 1ms);
  EXPECT_EQ(master.axis(0).phase, AxisPhase::stopped);
  EXPECT_EQ(master.axis(1).phase, AxisPhase::stopped);
  ASSERT_TRUE(master.pop_event(e));
  EXPECT_EQ(e.kind, Cia402EventKind::channel_error);
  EXPECT_EQ(e.error, std::errc::network_down);
}

// Master and drive each over their own channel, frames crossing between the two fakes.
TEST(Cia402DriveRunner, ServesAMasterOverChannels) {
  FakeChannel host_side;
  FakeChannel drive_side;
  Cia402Master master({}, testing::axes_for({4}));
  Cia402ChannelRunner host(master, host_side);
  Cia402Drive drive({.node = 4, .initial_position_counts = 77}, follow_target_plant());
  Cia402DriveRunner node(drive, drive_side);
  std::chrono::nanoseconds now{1s};
  auto cross = [&] {
    while (!host_side.sent.empty()) {
      drive_side.inbox.push_back({host_side.sent.front(), now, false});
      host_side.sent.pop_front();
    }
    while (!drive_side.sent.empty()) {
      host_side.inbox.push_back({drive_side.sent.front(), now, false});
      drive_side.sent.pop_front();
    }
  };
  node.power_on(now);
  cross();
  master.bring_up_all(now);
  for (int i = 0; i < 2000 && master.any_bringing_up(); ++i) {
    now += 1ms;
    host.cycle(now);
    cross();
    EXPECT_FALSE(node.service(now));
    cross();
  }
  ASSERT_TRUE(master.all_enabled()) << master.bring_up_error(0);
  EXPECT_EQ(master.axis(0).position_counts, 77);
  EXPECT_EQ(drive.state(), Cia402State::operation_enabled);
}

TEST(Cia402DriveRunner, ReportsAChannelError) {
  FakeChannel ch;
  Cia402Drive drive({.node = 4}, follow_target_plant());
  Cia402DriveRunner node(drive, ch);
  ch.down = true;
  EXPECT_EQ(node.service(1s), std::errc::network_down);
}

}  // namespace
}  // namespace autoshaper::can_io
