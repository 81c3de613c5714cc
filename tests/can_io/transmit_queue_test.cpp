#include <gtest/gtest.h>

#include <vector>

#include "alloc_counter.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/can_io/transmit_queue.hpp"

namespace autoshaper::can_io {
namespace {

CanFrame frame(std::uint8_t n) {
  CanFrame f;
  f.id = 0x200 + n;
  f.len = 1;
  f.data[0] = n;
  return f;
}

std::vector<int> received_ids(CanChannel& ch) {
  std::vector<int> ids;
  ReceivedFrame rx;
  while (ch.receive(rx)) ids.push_back(static_cast<int>(rx.frame.id - 0x200));
  return ids;
}

struct Queue : ::testing::Test {
  InProcessBus bus{BusOptions{std::make_shared<ManualClock>(), 16, 1}};
  InProcessEndpoint& host = bus.add_endpoint("host");
  InProcessEndpoint& drive = bus.add_endpoint("drive");
  void busy_for(std::uint32_t sends) {
    FaultPlan plan;
    plan.transmit_busy_next = sends;
    bus.set_faults(host, plan);
  }
};

TEST_F(Queue, SendsDirectlyWhenTheChannelIsFree) {
  TransmitQueue q(4);
  std::error_code ec;
  EXPECT_TRUE(q.send(host, frame(1), ec));
  EXPECT_FALSE(ec);
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(received_ids(drive), std::vector<int>{1});
  EXPECT_EQ(q.stats().sent, 1u);
}

TEST_F(Queue, BusyChannelKeepsFramesForTheNextCycleInOrder) {
  TransmitQueue q(8);
  std::error_code ec;
  busy_for(1);
  EXPECT_TRUE(q.send(host, frame(1), ec));
  EXPECT_FALSE(ec) << "busy is not an error";
  EXPECT_TRUE(q.send(host, frame(2), ec));  // goes behind frame 1, both sent now
  EXPECT_EQ(received_ids(drive), (std::vector<int>{1, 2}));

  busy_for(3);
  q.push(frame(3));
  q.push(frame(4));
  EXPECT_EQ(q.flush(host, ec), 0u);  // cycle 1: busy
  EXPECT_EQ(q.flush(host, ec), 0u);  // cycle 2: busy
  EXPECT_EQ(q.size(), 2u);
  EXPECT_EQ(q.flush(host, ec), 0u);  // cycle 3: busy
  EXPECT_EQ(q.flush(host, ec), 2u);  // cycle 4: free
  EXPECT_EQ(received_ids(drive), (std::vector<int>{3, 4}));
  EXPECT_GE(q.stats().busy, 4u);
}

TEST_F(Queue, OverflowRejectsNewestByDefault) {
  TransmitQueue q(2);
  FaultPlan plan;
  plan.transmit_busy = true;
  bus.set_faults(host, plan);
  std::error_code ec;
  EXPECT_TRUE(q.send(host, frame(1), ec));
  EXPECT_TRUE(q.send(host, frame(2), ec));
  EXPECT_FALSE(q.send(host, frame(3), ec));
  EXPECT_EQ(q.stats().overflow, 1u);
  bus.clear_faults();
  q.flush(host, ec);
  EXPECT_EQ(received_ids(drive), (std::vector<int>{1, 2}));
}

TEST_F(Queue, OverflowCanDropTheOldest) {
  TransmitQueue q(2, OverflowPolicy::drop_oldest);
  FaultPlan plan;
  plan.transmit_busy = true;
  bus.set_faults(host, plan);
  std::error_code ec;
  for (std::uint8_t i = 1; i <= 4; ++i) EXPECT_TRUE(q.send(host, frame(i), ec));
  EXPECT_EQ(q.stats().overflow, 2u);
  bus.clear_faults();
  q.flush(host, ec);
  EXPECT_EQ(received_ids(drive), (std::vector<int>{3, 4}));
}

TEST_F(Queue, FrameRefusedForGoodIsDroppedAndReported) {
  TransmitQueue q(4);
  CanFrame bad = frame(1);
  bad.len = 9;
  q.push(bad);
  q.push(frame(2));
  std::error_code ec;
  EXPECT_EQ(q.flush(host, ec), 1u);
  EXPECT_EQ(ec, CanErrc::invalid_frame);
  EXPECT_EQ(q.stats().rejected, 1u);
  EXPECT_EQ(received_ids(drive), std::vector<int>{2});
}

TEST_F(Queue, BusOffStopsTheFlushAndKeepsTheFrames) {
  TransmitQueue q(4);
  bus.inject_bus_off();
  std::error_code ec;
  q.push(frame(1));
  q.push(frame(2));
  EXPECT_EQ(q.flush(host, ec), 0u);
  EXPECT_EQ(ec, CanErrc::bus_off);
  EXPECT_EQ(q.size(), 2u);
  bus.restart();
  EXPECT_EQ(q.flush(host, ec), 2u);
  EXPECT_FALSE(ec);
}

TEST_F(Queue, NeverAllocatesAfterConstruction) {
  TransmitQueue q(16, OverflowPolicy::drop_oldest);
  std::error_code ec;
  ReceivedFrame rx;
  const auto before = testing::allocation_count();
  for (int i = 0; i < 500; ++i) {
    busy_for(i % 3 == 0 ? 2 : 0);
    q.send(host, frame(static_cast<std::uint8_t>(i % 100)), ec);
    q.flush(host, ec);
    while (drive.receive(rx, ec)) {
    }
  }
  EXPECT_EQ(testing::allocation_count(), before);
}

}  // namespace
}  // namespace autoshaper::can_io
