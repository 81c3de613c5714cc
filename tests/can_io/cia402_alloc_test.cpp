// The real-time path allocates nothing: the master's cycle (SYNC + RPDOs) and the consumption
// of TPDOs, with 8 enabled axes, counted by a replaced global operator new.
#include <gtest/gtest.h>

#include "allocation_counter.hpp"
#include "cia402_harness.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

TEST(Cia402RealTime, CycleAndTpdoConsumptionAllocateNothing) {
  testing::Harness h({1, 2, 3, 4, 5, 6, 7, 8});
  ASSERT_TRUE(h.bring_up());
  h.run(10);  // warm the harness's own buffers
  // Drive frames of one cycle, produced outside the measured region.
  FrameOutbox master_out(64);
  FrameOutbox drive_out(64);
  std::vector<ReceivedFrame> replies;
  replies.reserve(64);
  for (std::size_t i = 0; i < 8; ++i) {
    PositionSample p;
    while (h.master.pop_position(i, p)) {
    }
  }
  std::size_t positions = 0;
  const long before = static_cast<long>(autoshaper::testing::allocations_total());
  for (int k = 0; k < 1000; ++k) {
    h.now += 1ms;
    master_out.clear();
    for (std::size_t i = 0; i < 8; ++i) h.master.set_target(i, k);
    h.master.cycle(h.now, master_out);
    drive_out.clear();
    for (const auto& f : master_out.frames()) {
      for (auto& d : h.drives) d->on_frame(f, h.now, drive_out);
    }
    for (auto& d : h.drives) d->poll(h.now, drive_out);
    for (const auto& f : drive_out.frames()) h.master.on_frame({f, h.now + 50us, false});
    // Each position with its SYNC's time (issue 16): matched and queued without allocating.
    for (std::size_t i = 0; i < 8; ++i) {
      PositionSample p;
      while (h.master.pop_position(i, p)) {
        positions += p.sample_time == h.now;
      }
    }
  }
  const long after = static_cast<long>(autoshaper::testing::allocations_total());
  EXPECT_EQ(after - before, 0);
  EXPECT_TRUE(h.master.all_enabled());
  EXPECT_EQ(h.master.axis(7).position_counts, 998);
  EXPECT_EQ(h.master.stats().transmit_refused, 0u);
  EXPECT_EQ(positions, 8u * 1000u);
}

TEST(Cia402RealTime, TheCounterSeesAllocations) {
  const long before = static_cast<long>(autoshaper::testing::allocations_total());
  void* p = ::operator new(16);  // a new-expression could be elided
  ::operator delete(p);
  EXPECT_EQ(static_cast<long>(autoshaper::testing::allocations_total()) - before, 1);
}

}  // namespace
}  // namespace autoshaper::can_io
