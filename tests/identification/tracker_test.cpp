#include <gtest/gtest.h>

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
