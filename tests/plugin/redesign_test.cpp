// Redesign for an amplitude-dependent (hardening / softening) mode: its frequency band is
// frequency uncertainty to the design (plugin::design_frequency_std_hz).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "autoshaper/plugin/redesign.hpp"

namespace autoshaper::plugin {
namespace {

constexpr double kCycle = 1e-3;

identification::ModeEstimate linear_estimate(double hz) {
  identification::ModeEstimate e;
  e.frequency_hz = hz;
  e.frequency_std_hz = 0.002;
  e.damping_ratio = 0.02;
  e.damping_ratio_std = 0.0005;
  e.contribution = 1.0;
  return e;
}

// An amplitude-dependent estimate whose damped frequency runs from lo to hi over the window,
// designed at the band's geometric middle.
identification::ModeEstimate nonlinear_estimate(double lo, double hi) {
  identification::ModeEstimate e = linear_estimate(std::sqrt(lo * hi) / std::sqrt(1.0 - 0.02 * 0.02));
  e.amplitude_dependent = true;
  e.chirp_rad = 1.0;
  e.chirp_std_rad = 0.01;
  e.band_lo_hz = lo;
  e.band_hi_hz = hi;
  e.band_lo_std_hz = e.band_hi_std_hz = 0.002;
  e.small_amplitude_frequency_hz = lo;
  return e;
}

// The same design frequency: a linear estimate gets the shortest family, a band of ±10 % a
// more robust one (longer), and the design keeps V within tolerance over the whole band.
TEST(NonlinearRedesign, AWideBandPicksAMoreRobustFamily) {
  const AxisConfig config;
  const auto narrow = linear_estimate(4.2);
  const auto wide = nonlinear_estimate(3.8, 4.64);
  const DesignOutcome a = design_shaper(std::span(&narrow, 1), config, kCycle, {});
  const DesignOutcome b = design_shaper(std::span(&wide, 1), config, kCycle, {});
  ASSERT_TRUE(a.design) << a.detail;
  ASSERT_TRUE(b.design) << b.detail;
  std::printf("linear: %s (%.3f s); band 3.8-4.64 Hz: %s (%.3f s)\n",
              a.design->description.c_str(), a.design->shaper.duration_s(),
              b.design->description.c_str(), b.design->shaper.duration_s());
  // The shortest search may pick design (c) for both bands (each for its own band).
  EXPECT_GT(b.design->shaper.duration_s(), a.design->shaper.duration_s());
  EXPECT_GT(design_frequency_std_hz(wide), 3.0 * design_frequency_std_hz(narrow));
  // The robust one covers the band.
  EXPECT_LE(b.design->worst_vibration, config.tolerance);
  EXPECT_LE(worst_vibration(b.design->discrete.as_shaper(), std::span(&wide, 1), config.drift_margin),
            config.tolerance);
}

// A band beyond what ZVDDD covers (a frequency doubling) is declined by the ladder, and the
// detail says so. (The shortest search may cover it with design (c): checked below.)
TEST(NonlinearRedesign, ABandBeyondEveryFamilyIsDeclinedWithAReason) {
  AxisConfig config;
  config.redesign.search = RedesignSearch::ladder;
  const auto e = nonlinear_estimate(4.0, 8.1);
  const DesignOutcome o = design_shaper(std::span(&e, 1), config, kCycle, {});
  EXPECT_FALSE(o.design);
  EXPECT_EQ(o.reason, "no_shaper_within_tolerance");
  EXPECT_NE(o.detail.find("nonlinear mode: frequency spans 4-8.1 Hz over the window, beyond the "
                          "shapers' insensitivity"),
            std::string::npos)
      << o.detail;
}

TEST(NonlinearRedesign, TheShortestSearchCoversADoublingOnlyWithinTheTolerance) {
  AxisConfig config;
  config.redesign.time_budget_s = 1.0;
  const auto e = nonlinear_estimate(4.0, 8.1);
  const DesignOutcome o = design_shaper(std::span(&e, 1), config, kCycle, {});
  if (o.design) {
    std::printf("4-8.1 Hz: %s (%.3f s)\n", o.design->description.c_str(), o.design->shaper.duration_s());
    EXPECT_LE(worst_vibration(o.design->discrete.as_shaper(), std::span(&e, 1), config.drift_margin),
              config.tolerance);
  } else {
    EXPECT_EQ(o.reason, "no_shaper_within_tolerance");
  }
}

// A linear estimate is designed as before: its σ is its own.
TEST(NonlinearRedesign, ALinearEstimateKeepsItsOwnUncertainty) {
  const auto e = linear_estimate(4.0);
  EXPECT_EQ(design_frequency_std_hz(e), e.frequency_std_hz);
}

// Issue 14: every family, the shortest that keeps V under the tolerance on the cycle; never
// longer than the ladder's pick.
TEST(ShortestRedesign, IsNeverLongerThanTheLadderAndMeetsTheToleranceOnTheCycle) {
  AxisConfig shortest;
  shortest.redesign.time_budget_s = 1.0;  // unhurried: what the budget would allow on a fast host
  AxisConfig ladder;
  ladder.redesign.search = RedesignSearch::ladder;
  for (double std_rel : {0.0005, 0.01, 0.02, 0.04}) {
    identification::ModeEstimate e = linear_estimate(4.0);
    e.frequency_std_hz = std_rel * 4.0;
    const DesignOutcome a = design_shaper(std::span(&e, 1), shortest, kCycle, {});
    const DesignOutcome b = design_shaper(std::span(&e, 1), ladder, kCycle, {});
    ASSERT_TRUE(a.design) << a.detail;
    ASSERT_TRUE(b.design) << b.detail;
    std::printf("σ %.4g: shortest %s %.4f s, ladder %s %.4f s\n", std_rel,
                a.design->description.c_str(), a.design->shaper.duration_s(),
                b.design->description.c_str(), b.design->shaper.duration_s());
    EXPECT_LE(a.design->shaper.duration_s(), b.design->shaper.duration_s() * (1 + 1e-9));
    EXPECT_LE(worst_vibration(a.design->discrete.as_shaper(), std::span(&e, 1), shortest.drift_margin),
              shortest.tolerance);
    EXPECT_FALSE(a.design->shaper.has_negative_amplitudes());
    EXPECT_FALSE(a.design->alternatives.empty());
  }
}

TEST(ShortestRedesign, TheCacheServesTheSameBandWithoutTheDesigner) {
  AxisConfig config;
  config.redesign.time_budget_s = 1.0;
  shaping::DesignCache cache;
  const auto e = linear_estimate(4.0);
  const DesignOutcome a = design_shaper(std::span(&e, 1), config, kCycle, {}, {&cache, {}});
  const DesignOutcome b = design_shaper(std::span(&e, 1), config, kCycle, {}, {&cache, {}});
  ASSERT_TRUE(a.design && b.design);
  EXPECT_EQ(cache.hits(), 1u);
  EXPECT_EQ(a.design->shaper, b.design->shaper);
}

TEST(ShortestRedesign, WithoutABudgetTheClosedFormsRemain) {
  AxisConfig config;
  config.redesign.time_budget_s = 0.0;
  const auto e = linear_estimate(4.0);
  const DesignOutcome o = design_shaper(std::span(&e, 1), config, kCycle, {});
  ASSERT_TRUE(o.design) << o.detail;
  EXPECT_EQ(o.design->family.find("insensitivity"), std::string::npos) << o.design->family;
}

TEST(ShortestRedesign, AWiderDriftMarginInForceBuysALongerShaper) {
  AxisConfig config;
  config.redesign.time_budget_s = 1.0;
  const auto e = linear_estimate(4.0);
  const DesignOutcome a = design_shaper(std::span(&e, 1), config, kCycle, {}, {nullptr, 0.05});
  const DesignOutcome b = design_shaper(std::span(&e, 1), config, kCycle, {}, {nullptr, 0.10});
  ASSERT_TRUE(a.design && b.design);
  EXPECT_GT(b.design->shaper.duration_s(), a.design->shaper.duration_s());
  EXPECT_LE(worst_vibration(b.design->discrete.as_shaper(), std::span(&e, 1), 0.10), config.tolerance);
}

// Estimates pair one to one with the shaper's design modes, closest first: a second estimate
// near the same design mode does not pair with it too.
TEST(ModePairing, ClosestPairsFirstAndLeftoversHaveNoPartner) {
  const std::vector<shaping::Mode> previous = {shaping::Mode::from_hz(5.0, 0.02),
                                               shaping::Mode::from_hz(20.0, 0.02)};
  const std::vector<identification::ModeEstimate> modes = {linear_estimate(14.0),
                                                           linear_estimate(5.1),
                                                           linear_estimate(21.0)};
  const std::vector<std::size_t> partner = pair_with_previous(modes, previous);
  ASSERT_EQ(partner.size(), 3u);
  EXPECT_EQ(partner[1], 0u);           // 5.1 with 5
  EXPECT_EQ(partner[2], 1u);           // 21 with 20 (closer than 14 is)
  EXPECT_EQ(partner[0], kNoPartner);   // 14: a new mode
  EXPECT_EQ(pair_with_previous(modes, {}), std::vector<std::size_t>(3, kNoPartner));
}

TEST(ModePairing, ANewModeBesideTheShapedOneIsDesignedAndAJumpIsStillRefused) {
  AxisConfig config;
  config.redesign.time_budget_s = 1.0;
  const std::vector<shaping::Mode> previous = {shaping::Mode::from_hz(5.46, 0.03)};
  const std::vector<identification::ModeEstimate> both = {linear_estimate(5.46),
                                                          linear_estimate(13.84)};
  const DesignOutcome added = design_shaper(both, config, kCycle, previous);
  ASSERT_TRUE(added.design) << added.reason << ": " << added.detail;
  EXPECT_EQ(added.design->design_modes.size(), 2u);
  EXPECT_LE(worst_vibration(added.design->discrete.as_shaper(), both, config.drift_margin),
            config.tolerance);
  // The only estimate far from the only design mode: a change, bounded.
  const identification::ModeEstimate jump = linear_estimate(13.84);
  const DesignOutcome refused = design_shaper(std::span(&jump, 1), config, kCycle, previous);
  EXPECT_FALSE(refused.design);
  EXPECT_EQ(refused.reason, "change_too_large");
  EXPECT_NE(refused.detail.find("5.46 Hz"), std::string::npos) << refused.detail;
}

}  // namespace
}  // namespace autoshaper::plugin
