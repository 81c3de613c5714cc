#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

CanFrame frame(std::uint32_t id, std::uint8_t first_byte = 0, std::uint8_t len = 1) {
  CanFrame f;
  f.id = id;
  f.len = len;
  f.data[0] = first_byte;
  return f;
}

std::vector<ReceivedFrame> drain(CanChannel& ch) {
  std::vector<ReceivedFrame> out;
  ReceivedFrame rx;
  while (ch.receive(rx)) out.push_back(rx);
  return out;
}

struct Bus : ::testing::Test {
  std::shared_ptr<ManualClock> clock = std::make_shared<ManualClock>(1000s);
  InProcessBus bus{BusOptions{clock, 64, 42}};
};

TEST_F(Bus, OtherEndpointsReceiveAndTheSenderDoesNotByDefault) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  auto& c = bus.add_endpoint("c");
  a.send(frame(0x181, 7));
  EXPECT_TRUE(drain(a).empty());
  for (CanChannel* ch : {static_cast<CanChannel*>(&b), static_cast<CanChannel*>(&c)}) {
    const auto got = drain(*ch);
    ASSERT_EQ(got.size(), 1u);
    EXPECT_EQ(got[0].frame, frame(0x181, 7));
    EXPECT_FALSE(got[0].own);
    EXPECT_EQ(got[0].timestamp, 1000s);
  }
  EXPECT_EQ(a.stats().frames_sent, 1u);
  EXPECT_EQ(b.stats().frames_received, 1u);
  EXPECT_EQ(a.name(), "a");
}

TEST_F(Bus, ReceiveOwnReturnsTheFrameFlaggedOwn) {
  EndpointOptions own;
  own.receive_own = true;
  auto& master = bus.add_endpoint("master", own);
  auto& drive = bus.add_endpoint("drive");
  master.send(frame(0x201, 1));
  drive.send(frame(0x181, 2));
  const auto got = drain(master);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_TRUE(got[0].own);
  EXPECT_EQ(got[0].frame.id, 0x201u);
  EXPECT_FALSE(got[1].own);
  EXPECT_EQ(got[1].frame.id, 0x181u);
}

TEST_F(Bus, OwnFramesPassThroughTheSameFiltersAsOthers) {
  auto& master = bus.add_endpoint("master", EndpointOptions{.receive_own = true});
  auto& drive = bus.add_endpoint("drive");
  const CanFilter only_tpdo1[] = {standard_id_mask(0x180, 0x780)};
  master.set_filters(only_tpdo1);
  master.send(frame(0x201));  // own RPDO: filtered out, like any 0x201
  master.send(frame(0x181));  // own frame that passes
  drive.send(frame(0x182));
  const auto got = drain(master);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].frame.id, 0x181u);
  EXPECT_TRUE(got[0].own);
  EXPECT_EQ(got[1].frame.id, 0x182u);
  EXPECT_FALSE(got[1].own);
}

TEST_F(Bus, SentErrorFramesArriveAsErrorFrames) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b", EndpointOptions{.error_mask = error_class::kController});
  a.send(make_error_frame(error_class::kController, controller_flag::kRxPassive));
  a.send(make_error_frame(error_class::kBusOff));  // not in b's error mask
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_TRUE(got[0].frame.error);
  EXPECT_EQ(decode_error_frame(got[0].frame).state, BusState::error_passive);
  EXPECT_EQ(bus.stats().error_frames, 2u);
}

TEST_F(Bus, TimestampsComeFromTheInjectedClock) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  a.send(frame(1));
  clock->advance(250us);
  a.send(frame(2));
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[1].timestamp - got[0].timestamp, 250us);
}

TEST_F(Bus, FiltersFollowSocketCanSemantics) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  const CanFilter tpdo[] = {standard_id_mask(0x180, 0x780), exact_standard_id(0x701)};
  b.set_filters(tpdo);
  for (std::uint32_t id : {0x080u, 0x181u, 0x1FFu, 0x201u, 0x701u, 0x702u}) a.send(frame(id));
  std::vector<std::uint32_t> ids;
  for (const auto& rx : drain(b)) ids.push_back(rx.frame.id);
  EXPECT_EQ(ids, (std::vector<std::uint32_t>{0x181, 0x1FF, 0x701}));

  b.set_filters({});  // receives nothing
  a.send(frame(0x181));
  EXPECT_TRUE(drain(b).empty());
}

TEST_F(Bus, JoinedFiltersMustAllMatch) {
  auto& a = bus.add_endpoint("a");
  EndpointOptions join;
  join.join_filters = true;
  auto& b = bus.add_endpoint("b", join);
  CanFilter not_181 = exact_standard_id(0x181);
  not_181.invert = true;
  const CanFilter f[] = {standard_id_mask(0x180, 0x780), not_181};
  b.set_filters(f);
  for (std::uint32_t id : {0x181u, 0x182u, 0x201u}) a.send(frame(id));
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].frame.id, 0x182u);
}

TEST_F(Bus, EndpointWithoutFdNeitherSendsNorReceivesFd) {
  EndpointOptions classic;
  classic.fd_frames = false;
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b", classic);
  CanFrame fd = frame(0x123, 1, 12);
  fd.fd = true;
  a.send(fd);
  EXPECT_TRUE(drain(b).empty());
  std::error_code ec;
  EXPECT_FALSE(b.send(fd, ec));
  EXPECT_EQ(ec, CanErrc::fd_not_enabled);
}

TEST_F(Bus, InvalidFrameIsRefusedWithAReason) {
  auto& a = bus.add_endpoint("a");
  std::error_code ec;
  EXPECT_FALSE(a.send(frame(0x800), ec));
  EXPECT_EQ(ec, CanErrc::invalid_frame);
  try {
    a.send(frame(0x900));
    FAIL() << "expected a throw";
  } catch (const std::system_error& e) {
    EXPECT_NE(std::string(e.what()).find("a: cannot send frame 0x900"), std::string::npos)
        << e.what();
  }
}

TEST_F(Bus, FullReceiveQueueDropsAndCounts) {
  auto& a = bus.add_endpoint("a");
  EndpointOptions small;
  small.receive_capacity = 4;
  auto& b = bus.add_endpoint("b", small);
  for (std::uint8_t i = 0; i < 10; ++i) a.send(frame(0x100, i));
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 4u);
  EXPECT_EQ(got[3].frame.data[0], 3);  // the oldest are kept, as in a socket buffer
  EXPECT_EQ(b.stats().receive_dropped, 6u);
  EXPECT_EQ(b.stats().frames_received, 4u);
}

TEST_F(Bus, DropNextAndDropProbability) {
  auto& a = bus.add_endpoint("a", EndpointOptions{.receive_own = true});
  auto& b = bus.add_endpoint("b", EndpointOptions{.receive_capacity = 8192});
  FaultPlan plan;
  plan.drop_next = 2;
  bus.set_faults(a, plan);
  for (std::uint8_t i = 0; i < 5; ++i) a.send(frame(0x100, i));
  auto got = drain(b);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].frame.data[0], 2);
  EXPECT_EQ(drain(a).size(), 3u);  // dropped frames never reached the bus: no confirmation
  EXPECT_EQ(bus.stats().dropped_by_fault, 2u);

  plan = {};
  plan.drop_probability = 0.25;
  bus.set_faults(plan);
  constexpr int kFrames = 4000;
  for (int i = 0; i < kFrames; ++i) a.send(frame(0x100));
  const auto received = static_cast<double>(drain(b).size());
  EXPECT_EQ(b.stats().receive_dropped, 0u);
  EXPECT_NEAR(received / kFrames, 0.75, 0.03);
  EXPECT_EQ(bus.stats().dropped_by_fault, 2u + static_cast<std::uint64_t>(kFrames - received));
}

TEST_F(Bus, DelayHoldsFramesUntilTheClockReachesThem) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.delay = 2ms;
  bus.set_faults(plan);
  a.send(frame(0x100, 1));
  clock->advance(1ms);
  a.send(frame(0x100, 2));
  EXPECT_TRUE(drain(b).empty());
  EXPECT_EQ(bus.in_flight(), 2u);
  clock->advance(1ms);
  auto got = drain(b);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].frame.data[0], 1);
  EXPECT_EQ(got[0].timestamp, 1000s + 2ms);  // the time it reached the bus
  clock->advance(1ms);
  got = drain(b);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].timestamp, 1000s + 3ms);
  EXPECT_EQ(bus.stats().delayed, 2u);
}

TEST_F(Bus, JitterReordersButDeliversEverythingInTimestampOrder) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.jitter = 5ms;
  bus.set_faults(plan);
  for (std::uint8_t i = 0; i < 50; ++i) {
    a.send(frame(0x100, i));
    clock->advance(100us);
  }
  clock->advance(10ms);
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 50u);
  bool out_of_order = false;
  for (std::size_t i = 1; i < got.size(); ++i) {
    EXPECT_LE(got[i - 1].timestamp, got[i].timestamp);
    out_of_order |= got[i].frame.data[0] < got[i - 1].frame.data[0];
  }
  EXPECT_TRUE(out_of_order);
}

// keep_order (issue 16): late frames never overtake each other; a late one holds back those
// behind it, and they arrive together (bunched), as on a CAN bus read by a busy host.
TEST_F(Bus, JitterWithKeepOrderDeliversInSendOrderAndBunches) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.delay = 5ms;
  plan.jitter = 8ms;
  plan.keep_order = true;
  bus.set_faults(plan);
  for (std::uint8_t i = 0; i < 50; ++i) {
    a.send(frame(0x100, i));
    clock->advance(1ms);
  }
  clock->advance(20ms);
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 50u);
  int same_time = 0;
  for (std::size_t i = 1; i < got.size(); ++i) {
    EXPECT_EQ(got[i].frame.data[0], got[i - 1].frame.data[0] + 1) << "in order";
    EXPECT_LE(got[i - 1].timestamp, got[i].timestamp);
    same_time += got[i].timestamp - got[i - 1].timestamp < 1ms;
  }
  EXPECT_GT(same_time, 5) << "bunched: several within less than the send interval";
}

TEST_F(Bus, ReorderSwapsAFrameWithTheNext) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.reorder_next = 1;
  bus.set_faults(a, plan);
  for (std::uint8_t i = 0; i < 4; ++i) a.send(frame(0x100, i));
  std::vector<int> order;
  for (const auto& rx : drain(b)) order.push_back(rx.frame.data[0]);
  EXPECT_EQ(order, (std::vector<int>{1, 0, 2, 3}));
  EXPECT_EQ(bus.stats().reordered, 1u);

  plan.reorder_next = 1;
  bus.set_faults(a, plan);
  a.send(frame(0x100, 9));
  EXPECT_TRUE(drain(b).empty());  // held until the next frame or release_held()
  bus.release_held();
  ASSERT_EQ(drain(b).size(), 1u);
}

// A plan with applies_to touches only the frames its filter passes: the others neither
// suffer the faults nor use up the "next N" counts nor draw from the generator.
TEST_F(Bus, FaultsApplyOnlyToFramesTheFilterPasses) {
  auto& a = bus.add_endpoint("a", EndpointOptions{.receive_own = true});
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.applies_to = exact_standard_id(0x181);
  plan.drop_next = 2;
  bus.set_faults(a, plan);
  a.send(frame(0x7F0, 1));  // not subject: delivered, does not count down drop_next
  a.send(frame(0x181, 2));  // dropped
  a.send(frame(0x182, 3));  // not subject
  a.send(frame(0x181, 4));  // dropped
  a.send(frame(0x181, 5));  // count used up: delivered
  std::vector<int> got;
  for (const auto& rx : drain(b)) got.push_back(rx.frame.data[0]);
  EXPECT_EQ(got, (std::vector<int>{1, 3, 5}));
  EXPECT_EQ(bus.stats().dropped_by_fault, 2u);
  EXPECT_EQ(drain(a).size(), 3u);  // confirmations for what reached the bus
}

TEST_F(Bus, InvertedFilterExemptsTheLockstepMarkersFromEveryFault) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.applies_to = standard_id_mask(0x7F0, 0x7FE);
  plan.applies_to.invert = true;
  plan.drop_probability = 1.0;
  plan.delay = 5ms;
  bus.set_faults(a, plan);
  a.send(frame(0x181, 1));
  a.send(frame(0x7F0, 2));
  a.send(frame(0x7F1, 3));
  a.send(frame(0x701, 4));
  std::vector<int> got;
  for (const auto& rx : drain(b)) got.push_back(rx.frame.data[0]);
  EXPECT_EQ(got, (std::vector<int>{2, 3}));  // at once: no delay for the markers
  EXPECT_EQ(bus.stats().dropped_by_fault, 2u);
  EXPECT_EQ(bus.in_flight(), 0u);

  // A full transmit queue refuses only the frames the plan applies to.
  plan = {};
  plan.applies_to = standard_id_mask(0x7F0, 0x7FE);
  plan.applies_to.invert = true;
  plan.transmit_busy = true;
  bus.set_faults(a, plan);
  std::error_code ec;
  EXPECT_FALSE(a.send(frame(0x080, 5), ec));
  EXPECT_EQ(ec, std::errc::no_buffer_space);
  EXPECT_TRUE(a.send(frame(0x7F0, 6), ec));
  EXPECT_FALSE(ec);
  ASSERT_EQ(drain(b).size(), 1u);
}

TEST_F(Bus, AHeldFrameWaitsForTheNextFrameThePlanAppliesTo) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.applies_to = exact_standard_id(0x181);
  plan.reorder_next = 1;
  bus.set_faults(a, plan);
  a.send(frame(0x181, 1));  // held
  a.send(frame(0x7F1, 2));  // not subject: goes, the held frame stays
  a.send(frame(0x181, 3));  // goes, then the held one
  std::vector<int> got;
  for (const auto& rx : drain(b)) got.push_back(rx.frame.data[0]);
  EXPECT_EQ(got, (std::vector<int>{2, 3, 1}));
  EXPECT_EQ(bus.stats().reordered, 1u);
}

TEST_F(Bus, UnfilteredFramesDrawNothingSoTheFaultedStreamIsReproducible) {
  // The same seed gives the same drops of 0x181 whether or not other frames are interleaved.
  auto run = [](bool interleave) {
    auto clk = std::make_shared<ManualClock>();
    InProcessBus b2{BusOptions{clk, 64, 7}};
    auto& s = b2.add_endpoint("s");
    auto& r = b2.add_endpoint("r", EndpointOptions{.receive_capacity = 4096});
    FaultPlan p;
    p.applies_to = exact_standard_id(0x181);
    p.drop_probability = 0.5;
    b2.set_faults(s, p);
    std::vector<int> kept;
    for (int i = 0; i < 200; ++i) {
      if (interleave) s.send(frame(0x200, 0));
      s.send(frame(0x181, static_cast<std::uint8_t>(i)));
    }
    for (const auto& rx : drain(r))
      if (rx.frame.id == 0x181) kept.push_back(rx.frame.data[0]);
    return kept;
  };
  const auto plain = run(false);
  EXPECT_GT(plain.size(), 60u);
  EXPECT_LT(plain.size(), 140u);
  EXPECT_EQ(plain, run(true));
}

// Found by the soak's frame accounting: a frame both duplicated and held back by a reorder
// fault lost its duplicate (counted in `duplicated`, delivered once).
TEST_F(Bus, AFrameDuplicatedAndReorderedStillArrivesTwice) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.duplicate_next = 1;
  plan.reorder_next = 1;
  bus.set_faults(a, plan);
  a.send(frame(0x100, 1));
  a.send(frame(0x100, 2));
  std::vector<int> got;
  for (const auto& rx : drain(b)) got.push_back(rx.frame.data[0]);
  EXPECT_EQ(got, (std::vector<int>{2, 1, 1}));
  EXPECT_EQ(bus.stats().frames_on_bus, 3u);
  EXPECT_EQ(bus.stats().duplicated, 1u);
}

TEST_F(Bus, DuplicateDeliversTwiceAndConfirmsOnce) {
  auto& a = bus.add_endpoint("a", EndpointOptions{.receive_own = true});
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.duplicate_next = 1;
  bus.set_faults(a, plan);
  a.send(frame(0x100, 1));
  a.send(frame(0x100, 2));
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0].frame, got[1].frame);
  EXPECT_EQ(drain(a).size(), 2u);
  EXPECT_EQ(bus.stats().duplicated, 1u);
}

TEST_F(Bus, BusyTransmitQueueRefusesWithNoBufferSpace) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.transmit_busy_next = 2;
  bus.set_faults(a, plan);
  std::error_code ec;
  EXPECT_FALSE(a.send(frame(0x100, 1), ec));
  EXPECT_EQ(ec, std::errc::no_buffer_space);
  EXPECT_TRUE(is_busy(ec));
  EXPECT_FALSE(a.send(frame(0x100, 2), ec));
  EXPECT_TRUE(a.send(frame(0x100, 3), ec));
  EXPECT_FALSE(ec);
  EXPECT_EQ(a.stats().transmit_busy, 2u);
  EXPECT_EQ(a.stats().frames_sent, 1u);
  EXPECT_EQ(drain(b).size(), 1u);

  plan = {};
  plan.transmit_busy = true;
  bus.set_faults(a, plan);
  EXPECT_FALSE(a.send(frame(0x100), ec));
  bus.clear_faults();
  EXPECT_TRUE(a.send(frame(0x100), ec));
}

TEST_F(Bus, BusOffReachesEveryEndpointAndStopsSendsUntilRestart) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  auto& deaf = bus.add_endpoint("deaf", EndpointOptions{.error_mask = 0});
  bus.inject_bus_off();
  EXPECT_EQ(bus.state(), BusState::bus_off);
  for (CanChannel* ch : {static_cast<CanChannel*>(&a), static_cast<CanChannel*>(&b)}) {
    const auto got = drain(*ch);
    ASSERT_EQ(got.size(), 1u);
    EXPECT_TRUE(got[0].frame.error);
    EXPECT_TRUE(decode_error_frame(got[0].frame).bus_off());
    EXPECT_EQ(ch->stats().error_frames, 1u);
  }
  EXPECT_TRUE(drain(deaf).empty());
  std::error_code ec;
  EXPECT_FALSE(a.send(frame(0x100), ec));
  EXPECT_EQ(ec, CanErrc::bus_off);
  bus.restart();
  const auto restarted = drain(b);
  ASSERT_EQ(restarted.size(), 1u);
  EXPECT_EQ(decode_error_frame(restarted[0].frame).state, BusState::error_active);
  EXPECT_TRUE(a.send(frame(0x100), ec));
}

TEST_F(Bus, InjectedErrorFramesAreFilteredByErrorMask) {
  auto& a = bus.add_endpoint("a", EndpointOptions{.error_mask = error_class::kBusOff});
  auto& b = bus.add_endpoint("b");
  bus.inject_error_frame(make_error_frame(error_class::kController, controller_flag::kTxPassive));
  EXPECT_TRUE(drain(a).empty());
  const auto got = drain(b);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(decode_error_frame(got[0].frame).state, BusState::error_passive);
}

TEST_F(Bus, SendAndReceiveAllocateNothingInSteadyState) {
  auto& a = bus.add_endpoint("a", EndpointOptions{.receive_own = true});
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.delay = 10us;
  plan.duplicate_probability = 0.1;
  plan.reorder_probability = 0.1;
  bus.set_faults(plan);
  std::error_code ec;
  ReceivedFrame rx;
  const auto before = testing::allocation_count();
  for (int i = 0; i < 1000; ++i) {
    a.send(frame(0x181, static_cast<std::uint8_t>(i)), ec);
    b.send(frame(0x201, static_cast<std::uint8_t>(i)), ec);
    clock->advance(20us);
    while (a.receive(rx, ec)) {
    }
    while (b.receive(rx, ec)) {
    }
  }
  EXPECT_EQ(testing::allocation_count(), before);
  EXPECT_GT(b.stats().frames_received, 900u);
}

TEST_F(Bus, InFlightOverflowIsCounted) {
  auto& a = bus.add_endpoint("a");
  auto& b = bus.add_endpoint("b");
  FaultPlan plan;
  plan.delay = 1s;
  bus.set_faults(plan);
  for (int i = 0; i < 70; ++i) a.send(frame(0x100));  // store holds 64
  EXPECT_EQ(bus.in_flight(), 64u);
  EXPECT_EQ(bus.stats().in_flight_overflow, 6u);
  clock->advance(1s);
  EXPECT_EQ(drain(b).size(), 64u);
}

TEST(InProcessBusThreads, OneProducerThreadPerEndpoint) {
  InProcessBus bus;  // real clock
  constexpr int kFrames = 20000;
  auto& a = bus.add_endpoint("a", EndpointOptions{.receive_capacity = kFrames * 2});
  auto& b = bus.add_endpoint("b", EndpointOptions{.receive_capacity = kFrames * 2});
  auto producer = [](InProcessEndpoint& ep, std::uint32_t id) {
    std::error_code ec;
    for (int i = 0; i < kFrames; ++i) {
      CanFrame f = frame(id, 0, 4);
      std::memcpy(f.data.data(), &i, 4);
      ASSERT_TRUE(ep.send(f, ec));
    }
  };
  std::thread ta(producer, std::ref(a), 0x181u);
  std::thread tb(producer, std::ref(b), 0x182u);
  ta.join();
  tb.join();
  for (auto* ep : {&a, &b}) {
    const auto got = drain(*ep);
    ASSERT_EQ(got.size(), static_cast<std::size_t>(kFrames));
    for (int i = 0; i < kFrames; ++i) {  // each producer's frames arrive in its order
      int v = 0;
      std::memcpy(&v, got[static_cast<std::size_t>(i)].frame.data.data(), 4);
      ASSERT_EQ(v, i);
    }
  }
}

}  // namespace
}  // namespace autoshaper::can_io
