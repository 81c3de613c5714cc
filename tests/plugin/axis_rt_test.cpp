// The real-time half of an axis: bad inputs, the hand-off of shapers, swaps without a jump,
// no allocation.
#include "autoshaper/plugin/axis_rt.hpp"

#include <gtest/gtest.h>

#include <array>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <thread>
#include <type_traits>

#include "allocation_counter.hpp"
#include "autoshaper/plugin/instance.hpp"
#include "autoshaper/shaping/designs.hpp"

namespace autoshaper::plugin {
namespace {

constexpr double kPeriod = 1e-3;

std::unique_ptr<PublishedShaper> make(std::uint32_t id, double hz, int derivatives = 1) {
  const shaping::Mode mode = shaping::Mode::from_hz(hz, 0.02);
  shaping::DiscretizationOptions o;
  o.design_modes = {mode};
  return std::make_unique<PublishedShaper>(PublishedShaper{
      id, shaping::DiscreteShaper(shaping::zv_dn_shaper(mode, derivatives), kPeriod, o)});
}

std::unique_ptr<PublishedShaper> identity(std::uint32_t id) {
  return std::make_unique<PublishedShaper>(PublishedShaper{id, shaping::DiscreteShaper()});
}

SwapOptions swap_options(double max_wait_s = 0.5, double crossfade_s = 0.1) {
  SwapOptions s;
  s.max_wait_s = max_wait_s;
  s.crossfade_s = crossfade_s;
  return s;
}

TEST(AxisRt, ProcessIsNoexcept) {
  static_assert(noexcept(std::declval<AxisRt&>().process(0, 0.0, nullptr)));
  static_assert(noexcept(std::declval<Instance&>().process(0, 0, 0.0, nullptr, nullptr)));
  SUCCEED();
}

TEST(AxisRt, StartsAtTheFirstTargetWithoutAJump) {
  AxisRt rt(1000, 1024, kPeriod, swap_options(), make(1, 4.0));
  EXPECT_DOUBLE_EQ(rt.process(0, 12345.0, nullptr), 12345.0);
  EXPECT_DOUBLE_EQ(rt.process(1, 12345.0, nullptr), 12345.0);
}

TEST(AxisRt, IgnoresAndCountsNanAndInfiniteInputsAndStaysFinite) {
  AxisRt rt(1000, 1024, kPeriod, swap_options(), make(1, 4.0));
  double last = 0.0;
  for (int k = 0; k < 100; ++k) last = rt.process(k, 10.0 * k, nullptr);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(rt.process(100, nan, nullptr), last);  // holds the previous shaped target
  EXPECT_EQ(rt.process(101, inf, nullptr), last);
  EXPECT_EQ(rt.process(102, -inf, nullptr), last);
  RtMeasurement bad{nan, 0, true};
  RtMeasurement bad2{inf, 0, true};
  EXPECT_TRUE(std::isfinite(rt.process(103, 1000.0, &bad)));
  EXPECT_TRUE(std::isfinite(rt.process(104, 1000.0, &bad2)));
  EXPECT_EQ(rt.counters().bad_targets.load(), 3u);
  EXPECT_EQ(rt.counters().bad_measurements.load(), 2u);
  Sample s;
  std::size_t with_measurement = 0, samples = 0;
  while (rt.pop_sample(s)) {
    ++samples;
    EXPECT_TRUE(std::isfinite(s.shaped));
    if (s.flags & Sample::kMeasured) ++with_measurement;
  }
  EXPECT_EQ(samples, 102u);  // bad targets push no sample
  EXPECT_EQ(with_measurement, 0u);
}

TEST(AxisRt, CountsRingOverflowsWithoutBlocking) {
  AxisRt rt(100, 64, kPeriod, swap_options(), identity(1));
  for (int k = 0; k < 200; ++k) rt.process(k, 0.0, nullptr);
  EXPECT_EQ(rt.counters().ring_overflows.load(), 200u - 64u);
}

TEST(AxisRt, AdoptsAPublishedShaperAtRestWithoutAJump) {
  AxisRt rt(1000, 1 << 14, kPeriod, swap_options(10.0), identity(1));
  for (int k = 0; k < 50; ++k) rt.process(k, 100.0 * k, nullptr);  // moving
  ASSERT_TRUE(rt.publish(make(2, 4.0)));
  double prev = rt.process(50, 5000.0, nullptr);
  EXPECT_EQ(rt.active_id(), 1u);  // not while moving
  for (int k = 51; k < 400; ++k) {
    const double y = rt.process(k, 5000.0, nullptr);
    EXPECT_LE(std::abs(y - prev), 1e-9 * 5000.0);
    prev = y;
  }
  EXPECT_EQ(rt.active_id(), 2u);
  EXPECT_EQ(rt.counters().swaps_at_rest.load(), 1u);
  EXPECT_EQ(rt.counters().swaps_crossfade.load(), 0u);
  rt.reclaim();
}

// Continuous motion that never rests: the swap goes through a crossfade whose step never
// exceeds the largest step of the target itself.
TEST(AxisRt, CrossfadesUnderContinuousMotionWithoutAJump) {
  const double wait_s = 0.2, fade_s = 0.1;
  AxisRt rt(1000, 1 << 16, kPeriod, swap_options(wait_s, fade_s), make(1, 4.0));
  auto target = [](int k) {
    const double t = k * kPeriod;
    return 10000.0 * std::sin(2.0 * std::numbers::pi * 0.7 * t) + 3000.0 * std::sin(5.0 * t);
  };
  double max_target_step = 0.0, max_shaped_step_at_swap = 0.0;
  double prev_target = target(0), prev = rt.process(0, prev_target, nullptr);
  int published_at = 0, adopted_at = -1;
  for (int k = 1; k < 5000; ++k) {
    if (k == 2000) {
      ASSERT_TRUE(rt.publish(make(2, 2.5, 2)));  // a longer, lower shaper: a large offset
      published_at = k;
    }
    const double x = target(k);
    const double y = rt.process(k, x, nullptr);
    max_target_step = std::max(max_target_step, std::abs(x - prev_target));
    if (k >= published_at && published_at > 0 && adopted_at < 0)
      max_shaped_step_at_swap = std::max(max_shaped_step_at_swap, std::abs(y - prev));
    if (adopted_at < 0 && rt.active_id() == 2u) adopted_at = k;
    prev_target = x;
    prev = y;
  }
  ASSERT_GT(adopted_at, 0);
  EXPECT_EQ(rt.counters().swaps_crossfade.load(), 1u);
  EXPECT_EQ(rt.counters().swaps_at_rest.load(), 0u);
  EXPECT_LE(max_shaped_step_at_swap, max_target_step + 1e-9);
  // Bounded: the wait plus the crossfade (slowed where the step bound bites).
  EXPECT_LE(adopted_at - published_at, static_cast<int>((wait_s + 4.0 * fade_s) / kPeriod));
  std::printf("crossfade: max shaped step %.3f <= max target step %.3f, adopted after %d cycles\n",
              max_shaped_step_at_swap, max_target_step, adopted_at - published_at);
}

TEST(AxisRt, ReplacesAPendingShaperThatWasNeverTaken) {
  AxisRt rt(1000, 1024, kPeriod, swap_options(100.0), identity(1));
  for (int k = 0; k < 10; ++k) rt.process(k, 10.0 * k, nullptr);
  ASSERT_TRUE(rt.publish(make(2, 4.0)));
  rt.process(10, 200.0, nullptr);  // taken: waits for rest
  ASSERT_TRUE(rt.publish(make(3, 5.0)));  // pending behind it
  ASSERT_TRUE(rt.publish(make(4, 6.0)));  // replaces 3
  for (int k = 11; k < 2000; ++k) rt.process(k, 200.0, nullptr);
  EXPECT_EQ(rt.active_id(), 4u);
  EXPECT_EQ(rt.counters().swaps_at_rest.load(), 2u);
}

TEST(AxisRt, RefusesAShaperLongerThanTheHistory) {
  AxisRt rt(100, 1024, kPeriod, swap_options(), identity(1));
  EXPECT_FALSE(rt.publish(make(2, 1.0)));  // ZVD at 1 Hz lasts 500 samples
}

// 10^5 cycles on a real-time thread while another thread publishes and reclaims shapers:
// process() allocates nothing.
// Issue 16: replies that arrive bunched are several measurements in one cycle, each with its
// own (SYNC) time. Every one reaches the worker, oldest first; the cycle allocates nothing.
TEST(AxisRt, SeveralMeasurementsInOneCycleAllReachTheWorkerWithoutAllocating) {
  AxisRt rt(1000, 1 << 14, kPeriod, swap_options(), make(1, 4.0));
  std::array<RtMeasurement, 4> batch{};
  std::int64_t next_time = 0;
  std::size_t given = 0;
  std::size_t allocations = 1;
  {
    const testing::AllocationScope scope;
    for (int k = 0; k < 3000; ++k) {
      // 0, 1, 2, 3, 0, 1, ... measurements per cycle: bunched and missing cycles.
      const std::size_t n = static_cast<std::size_t>(k % 4);
      for (std::size_t j = 0; j < n; ++j) {
        batch[j] = RtMeasurement{static_cast<double>(next_time), next_time, true};
        ++next_time;
      }
      given += n;
      rt.process(std::int64_t{k} * 1'000'000, k < 1000 ? 0.0 : 500.0, batch.data(), n);
    }
    allocations = scope.count();
  }
  EXPECT_EQ(allocations, 0u);
  Sample s;
  std::size_t measured = 0, cycles = 0;
  std::int64_t last = -1;
  while (rt.pop_sample(s)) {
    if (!(s.flags & Sample::kMeasurementOnly)) ++cycles;
    if (!(s.flags & Sample::kMeasured)) continue;
    ++measured;
    EXPECT_EQ(s.measured_time_ns, last + 1) << "in order, none lost";
    last = s.measured_time_ns;
  }
  EXPECT_EQ(measured, given);
  EXPECT_EQ(cycles, 3000u);
  EXPECT_EQ(rt.counters().ring_overflows.load(), 0u);
}

TEST(AxisRt, ProcessAllocatesNothingOverManyCyclesWithSwaps) {
  AxisRt rt(1024, 1 << 12, kPeriod, swap_options(0.05, 0.02), identity(1));
  std::atomic<bool> done{false};
  std::atomic<std::uint32_t> published{0};
  std::size_t rt_allocations = 1;
  std::thread cycle([&] {
    const testing::AllocationScope scope;
    for (int k = 0; k < 100000; ++k) {
      // Keep pace with the publisher (outside process(): a test-only wait).
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(50);
      while (published.load() < static_cast<std::uint32_t>(k / 1000) &&
             std::chrono::steady_clock::now() < deadline)
        std::this_thread::yield();
      // Moves of 300 cycles and rests of 200: swaps happen both at rest and by crossfade.
      const int phase = k % 500;
      const double x = 2100.0 * (k / 500) + (phase < 300 ? 7.0 * phase : 2100.0);
      RtMeasurement m{x, k, true};
      rt.process(k, (k % 7919 == 0) ? std::numeric_limits<double>::quiet_NaN() : x, &m);
    }
    rt_allocations = scope.count();
    done = true;
  });
  std::uint32_t id = 2;
  Sample s;
  while (!done) {
    while (rt.pop_sample(s)) {
    }
    rt.reclaim();
    if (!rt.swap_pending()) {
      rt.publish(id % 2 ? make(id, 3.0 + id % 5) : identity(id));
      ++id;
      published.fetch_add(1);
    }
    std::this_thread::yield();
  }
  cycle.join();
  EXPECT_EQ(rt_allocations, 0u);
  EXPECT_GT(rt.counters().swaps_at_rest.load() + rt.counters().swaps_crossfade.load(), 10u);
  std::printf("swaps at rest %llu, by crossfade %llu\n",
              static_cast<unsigned long long>(rt.counters().swaps_at_rest.load()),
              static_cast<unsigned long long>(rt.counters().swaps_crossfade.load()));
}

}  // namespace
}  // namespace autoshaper::plugin
