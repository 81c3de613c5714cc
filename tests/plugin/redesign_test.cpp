// Redesign for an amplitude-dependent (hardening / softening) mode: its frequency band is
// frequency uncertainty to the design (plugin::design_frequency_std_hz).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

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

std::string family(const DesignOutcome& o) {
  return o.design ? o.design->description.substr(0, o.design->description.find('@')) : o.reason;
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
  EXPECT_NE(family(a), family(b));
  EXPECT_GT(b.design->shaper.duration_s(), a.design->shaper.duration_s());
  EXPECT_GT(design_frequency_std_hz(wide), 3.0 * design_frequency_std_hz(narrow));
  // The linear design does not cover the band, the robust one does.
  EXPECT_GT(worst_vibration(a.design->shaper, std::span(&wide, 1), config.drift_margin),
            config.tolerance);
  EXPECT_LE(b.design->worst_vibration, config.tolerance);
}

// A band beyond what ZVDDD covers (a frequency doubling) is declined, and the detail says so.
TEST(NonlinearRedesign, ABandBeyondEveryFamilyIsDeclinedWithAReason) {
  const AxisConfig config;
  const auto e = nonlinear_estimate(4.0, 8.1);
  const DesignOutcome o = design_shaper(std::span(&e, 1), config, kCycle, {});
  EXPECT_FALSE(o.design);
  EXPECT_EQ(o.reason, "no_shaper_within_tolerance");
  EXPECT_NE(o.detail.find("nonlinear mode: frequency spans 4-8.1 Hz over the window, beyond the "
                          "shapers' insensitivity"),
            std::string::npos)
      << o.detail;
}

// A linear estimate is designed as before: its σ is its own.
TEST(NonlinearRedesign, ALinearEstimateKeepsItsOwnUncertainty) {
  const auto e = linear_estimate(4.0);
  EXPECT_EQ(design_frequency_std_hz(e), e.frequency_std_hz);
}

}  // namespace
}  // namespace autoshaper::plugin
