#include <gtest/gtest.h>

#include "autoshaper/identification/baselines.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthOptions;
using testing::synth_decay;

TEST(Baselines, LogarithmicDecrementIsRoughlyRightOnCleanData) {
  SynthOptions o;
  o.noise_std = 0.001;
  const FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.0}}, o);
  const BaselineEstimate b = logarithmic_decrement(DecayView{d.start_s, d.time_s, d.value});
  ASSERT_TRUE(b.ok) << b.message;
  EXPECT_NEAR(b.frequency_hz, 20.0, 0.2);
  EXPECT_NEAR(b.damping_ratio, 0.03, 0.003);
}

TEST(Baselines, HalfPowerBandwidthIsRoughlyRightOnAFullDecay) {
  SynthOptions o;
  o.noise_std = 0.001;
  o.duration_s = 2.0;
  const FreeDecay d = synth_decay({{20.0, 0.05, 1.0, 0.0}}, o);
  const BaselineEstimate b = half_power_bandwidth(DecayView{d.start_s, d.time_s, d.value}, 1.0, 400.0);
  ASSERT_TRUE(b.ok) << b.message;
  EXPECT_NEAR(b.frequency_hz, 20.0, 0.3);
  EXPECT_NEAR(b.damping_ratio, 0.05, 0.01);
}

TEST(Baselines, LogarithmicDecrementFailsOnNoise) {
  SynthOptions o;
  o.noise_std = 1.0;
  const FreeDecay d = synth_decay({}, o);
  EXPECT_FALSE(logarithmic_decrement(DecayView{d.start_s, d.time_s, d.value}).ok);
}

}  // namespace
}  // namespace autoshaper::identification
