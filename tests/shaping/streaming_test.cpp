#include "autoshaper/shaping/streaming.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "allocation_counter.hpp"
#include "autoshaper/shaping/designs.hpp"

namespace autoshaper::shaping {
namespace {

constexpr double kTs = 1e-3;

DiscreteShaper make(ShaperType type, double f_hz, double zeta) {
  const Mode m = Mode::from_hz(f_hz, zeta);
  return DiscreteShaper(design_shaper(type, m), kTs, {.design_modes = {m}});
}

TEST(StreamingShaper, EqualsDirectConvolutionOnRandomInput) {
  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (ShaperType type : {ShaperType::kZv, ShaperType::kZvd, ShaperType::kZvddd, ShaperType::kEi}) {
    const DiscreteShaper d = make(type, 13.7, 0.04);
    StreamingShaper s(d.length_samples(), 0.0);
    ASSERT_TRUE(s.set_shaper(&d));
    std::vector<double> x(3000);
    for (double& v : x) v = noise(rng);
    for (std::size_t k = 0; k < x.size(); ++k) {
      const double y = s.step(x[k]);
      double direct = 0.0;  // before t = 0 the input was at its initial value, 0
      for (const Tap& tap : d.taps()) {
        if (tap.delay_samples <= k) direct += tap.amplitude * x[k - tap.delay_samples];
      }
      ASSERT_NEAR(y, direct, 1e-12) << to_string(type) << " sample " << k;
    }
  }
}

TEST(StreamingShaper, ConstantVelocityPassesWithTheCentroidDelay) {
  const DiscreteShaper d = make(ShaperType::kZvdd, 8.3, 0.07);
  StreamingShaper s(d.length_samples(), 0.0);
  ASSERT_TRUE(s.set_shaper(&d));
  const double v = 0.37;  // units per sample
  const double delay = d.centroid_delay_samples();
  EXPECT_GT(delay, 0.0);
  double y = 0.0;
  for (int k = 0; k < 2000; ++k) {
    y = s.step(v * k);
    if (static_cast<std::size_t>(k) >= d.length_samples()) {
      ASSERT_NEAR(y, v * (k - delay), 1e-9) << k;
    }
  }
}

TEST(StreamingShaper, AStepSettlesToTheTargetAfterTheShaperDuration) {
  const DiscreteShaper d = make(ShaperType::kZvd, 20.0, 0.1);
  StreamingShaper s(d.length_samples(), 1.0);
  ASSERT_TRUE(s.set_shaper(&d));
  EXPECT_DOUBLE_EQ(s.step(1.0), 1.0);  // initialised at rest: no transient at start
  double y = 0.0;
  for (std::size_t k = 0; k < d.length_samples(); ++k) y = s.step(5.0);
  EXPECT_NEAR(y, 5.0, 1e-12);
  EXPECT_TRUE(s.history().at_rest(d.length_samples(), 1e-12));
}

TEST(StreamingShaper, RefusesAShaperLongerThanItsHistory) {
  const DiscreteShaper d = make(ShaperType::kZvd, 2.0, 0.0);  // 500 samples
  StreamingShaper s(100, 0.0);
  EXPECT_FALSE(s.set_shaper(&d));
  EXPECT_EQ(s.shaper(), nullptr);
  EXPECT_DOUBLE_EQ(s.step(3.0), 3.0);  // still unshaped
}

TEST(StreamingShaper, OldAndNewShapersReadTheSameHistory) {
  const DiscreteShaper a = make(ShaperType::kZvd, 10.0, 0.05);
  const DiscreteShaper b = make(ShaperType::kZvdd, 9.0, 0.05);
  StreamingShaper s(std::max(a.length_samples(), b.length_samples()), 0.0);
  ASSERT_TRUE(s.set_shaper(&a));
  for (int k = 0; k < 50; ++k) s.step(0.01 * k * k);
  const double with_b = s.output_with(&b);
  ASSERT_TRUE(s.set_shaper(&b));
  // The next output with b continues from the same history as b's output would have.
  const double next = s.step(0.01 * 50 * 50);
  double direct = 0.0;
  for (const Tap& t : b.taps()) {
    const int k = 50 - static_cast<int>(t.delay_samples);
    direct += t.amplitude * (k >= 0 ? 0.01 * k * k : 0.0);
  }
  EXPECT_NEAR(next, direct, 1e-12);
  EXPECT_NE(with_b, s.output_with(&a));
}

TEST(StreamingShaper, StepAllocatesNothing) {
  const DiscreteShaper d = make(ShaperType::kZvddd, 5.0, 0.02);
  const DiscreteShaper e = make(ShaperType::kZv, 5.0, 0.02);
  StreamingShaper s(d.length_samples(), 0.0);
  ASSERT_TRUE(s.set_shaper(&d));
  double sink = 0.0;
  testing::AllocationScope scope;
  for (int k = 0; k < 100000; ++k) {
    sink += s.step(k % 1000 < 500 ? 1.0 : -1.0);
    if (k == 50000) {
      s.set_shaper(&e);
      sink += s.output_with(&d);
    }
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(AllocationCounter, CountsAllocations) {  // the instrument itself can fail
  testing::AllocationScope scope;
  std::vector<double> v;
  for (int i = 0; i < 100; ++i) v.push_back(i);  // grows: several allocations
  volatile double keep = v.back();
  (void)keep;
  EXPECT_GE(scope.count(), 2u);
}

TEST(DiscreteShaper, FromGridRejectsOffGridImpulses) {
  const Shaper s("x", {{0.0, 0.5}, {0.0105, 0.5}});
  EXPECT_THROW(DiscreteShaper::from_grid_shaper(s, kTs), InvalidArgument);
  const Shaper g("g", {{0.0, 0.5}, {0.010, 0.5}});
  const DiscreteShaper d = DiscreteShaper::from_grid_shaper(g, kTs);
  ASSERT_EQ(d.taps().size(), 2u);
  EXPECT_EQ(d.taps()[1].delay_samples, 10u);
  EXPECT_EQ(d.length_samples(), 11u);
}

}  // namespace
}  // namespace autoshaper::shaping
