#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "autoshaper/identification/tracker.hpp"

namespace autoshaper::identification {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

ModeEstimate estimate(double f, double z, double f_std, double z_std) {
  ModeEstimate e;
  e.frequency_hz = f;
  e.damping_ratio = z;
  e.frequency_std_hz = f_std;
  e.damping_ratio_std = z_std;
  e.covariance << std::pow(kTwoPi * f_std, 2), 0.0, 0.0, z_std * z_std;
  e.contribution = 1.0;
  return e;
}

TEST(ModeTracker, DefaultOptionsAreValid) {
  std::string error;
  EXPECT_TRUE(TrackerOptions{}.is_valid(&error)) << error;
  TrackerOptions bad;
  bad.change_threshold = 0.0;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("change_threshold"), std::string::npos);
}

TEST(ModeTracker, CombinesEstimatesByTheirCovariance) {
  TrackerOptions o;
  o.frequency_drift_per_update = 0.0;
  o.damping_drift_per_update = 0.0;
  ModeTracker t(o);
  const ModeEstimate a = estimate(20.0, 0.030, 0.02, 0.002);
  const ModeEstimate b = estimate(20.02, 0.031, 0.02, 0.002);
  t.update(std::span(&a, 1));
  const auto& tracks = t.update(std::span(&b, 1));
  ASSERT_EQ(tracks.size(), 1u);
  EXPECT_NEAR(tracks[0].estimate.frequency_hz, 20.01, 1e-9);
  EXPECT_NEAR(tracks[0].estimate.frequency_std_hz, 0.02 / std::sqrt(2.0), 1e-9);
  EXPECT_EQ(tracks[0].updates, 2u);
  EXPECT_FALSE(t.changed());
}

// Found by fuzz_identify: with ω and ζ strongly correlated, the update carried ζ below 0.
TEST(ModeTracker, KeepsTheDampingRatioInRangeWithCorrelatedEstimates) {
  for (double rho : {-0.999, -0.9, 0.9, 0.999}) {
    for (double df : {-0.03, -0.01, 0.01, 0.03}) {
      ModeTracker t;
      ModeEstimate a = estimate(10.0, 0.002, 0.1, 0.01);
      a.covariance(0, 1) = a.covariance(1, 0) = rho * kTwoPi * 0.1 * 0.01;
      const ModeEstimate b = estimate(10.0 * (1.0 + df), 0.002, 0.1, 0.01);
      t.update(std::span(&a, 1));
      const auto& tracks = t.update(std::span(&b, 1));
      ASSERT_EQ(tracks.size(), 1u);
      const double z = tracks[0].estimate.damping_ratio;
      EXPECT_TRUE(z >= 0.0 && z < 1.0) << "rho " << rho << " df " << df << ": zeta " << z;
      EXPECT_GT(tracks[0].estimate.frequency_hz, 0.0);
    }
  }
}

TEST(ModeTracker, FollowsAThirtyPercentStepOnTheNextMove) {
  ModeTracker t;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int k = 0; k < 20; ++k) {
    const ModeEstimate e = estimate(20.0 + 0.02 * n(rng), 0.03 + 0.002 * n(rng), 0.02, 0.002);
    t.update(std::span(&e, 1));
  }
  ASSERT_FALSE(t.changed());
  const ModeEstimate step = estimate(14.0, 0.03, 0.02, 0.002);
  const auto& tracks = t.update(std::span(&step, 1));
  ASSERT_EQ(tracks.size(), 1u);
  EXPECT_TRUE(tracks[0].changed);
  EXPECT_NEAR(tracks[0].estimate.frequency_hz, 14.0, 1e-9);
  EXPECT_NEAR(tracks[0].estimate.frequency_std_hz, 0.02, 1e-9);
}

TEST(ModeTracker, DoesNotResetOnOrdinaryNoise) {
  ModeTracker t;
  std::mt19937_64 rng(9);
  std::normal_distribution<double> n(0.0, 1.0);
  int resets = 0;
  for (int k = 0; k < 200; ++k) {
    const ModeEstimate e = estimate(20.0 + 0.02 * n(rng), 0.03 + 0.002 * n(rng), 0.02, 0.002);
    t.update(std::span(&e, 1));
    resets += t.changed() ? 1 : 0;
  }
  EXPECT_LE(resets, 1);
  EXPECT_NEAR(t.modes()[0].estimate.frequency_hz, 20.0, 0.02);
}

TEST(ModeTracker, TracksTwoModesAndDropsOneNotSeenAgain) {
  TrackerOptions o;
  o.max_missed_updates = 3;
  ModeTracker t(o);
  std::vector<ModeEstimate> both = {estimate(20.0, 0.03, 0.02, 0.002), estimate(47.0, 0.02, 0.05, 0.002)};
  both[1].contribution = 0.3;
  t.update(both);
  ASSERT_EQ(t.modes().size(), 2u);
  EXPECT_NEAR(t.modes()[0].estimate.frequency_hz, 20.0, 1e-9);
  const ModeEstimate only = estimate(20.0, 0.03, 0.02, 0.002);
  for (int k = 0; k < 3; ++k) t.update(std::span(&only, 1));
  EXPECT_EQ(t.modes().size(), 1u);
}

}  // namespace
}  // namespace autoshaper::identification

#include "autoshaper/identification/online.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

// The online path end to end: a payload change lowers the mode by 30 % between two moves; the
// tracked frequency follows on the first move after the change.
TEST(OnlineIdentifier, FollowsAPayloadStepOnTheFirstMoveAfterIt) {
  testing::SynthOptions o;
  o.noise_std = 0.01;
  const Recording before = testing::synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 4, 1.0);
  o.seed = 2;
  const Recording after = testing::synth_recording({{14.0, 0.03, 0.5, 0.0}}, o, 2, 1.0);
  OnlineIdentifier online;
  std::vector<double> tracked;
  auto feed = [&](const Recording& r, double t0) {
    for (std::size_t i = 0; i < r.target.size(); ++i) online.push_target(t0 + r.target.time_s[i], r.target.value[i]);
    // (the synthetic recordings hold target and measured at the same instants)
    for (std::size_t i = 0; i < r.measured.size(); ++i) {
      online.push_measured(t0 + r.measured.time_s[i], r.measured.value[i]);
    }
  };
  // Interleave properly: push sample by sample.
  auto feed_interleaved = [&](const Recording& r, double t0) {
    std::size_t j = 0;
    for (std::size_t i = 0; i < r.target.size(); ++i) {
      online.push_target(t0 + r.target.time_s[i], r.target.value[i]);
      while (j < r.measured.size() && r.measured.time_s[j] <= r.target.time_s[i]) {
        online.push_measured(t0 + r.measured.time_s[j], r.measured.value[j]);
        ++j;
      }
      for (const DecayEstimate& e : online.poll()) {
        if (e.confident()) tracked.push_back(online.tracker().modes().front().estimate.frequency_hz);
      }
    }
  };
  (void)feed;
  feed_interleaved(before, 0.0);
  const double t_end = before.target.time_s.back() + 1e-3;
  feed_interleaved(after, t_end);
  // The last window of `before` closes when `after` starts moving, the last of `after` never
  // closes (no further move): 4 + 1 estimates.
  ASSERT_EQ(tracked.size(), 5u);
  EXPECT_NEAR(tracked[3], 20.0, 0.05);
  EXPECT_NEAR(tracked[4], 14.0, 0.05);
  EXPECT_TRUE(online.tracker().changed());
}

}  // namespace
}  // namespace autoshaper::identification
