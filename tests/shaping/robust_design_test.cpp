#include "autoshaper/shaping/robust_design.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {
namespace {

UncertainMode uncertain(double f_hz, double zeta, double f_std_rel, double zeta_std = 0.0) {
  const Mode m = Mode::from_hz(f_hz, zeta);
  return {m, f_std_rel * m.natural_frequency_rad_s, zeta_std};
}

// The worst V over the ±3σ band on a grid finer than the designer's.
double worst_on_fine_grid(const Shaper& s, const UncertainMode& m) {
  const double w = m.estimate.natural_frequency_rad_s, dw = 3 * m.frequency_std_rad_s;
  return worst_residual_vibration(s, w - dw, w + dw, std::max(0.0, m.estimate.damping_ratio - 3 * m.damping_std),
                                  m.estimate.damping_ratio + 3 * m.damping_std, 1001, 9)
      .v;
}

TEST(RobustDesign, MoreUncertaintyBuysMoreDerivatives) {
  int previous = -1;
  for (double rel : {0.001, 0.02, 0.06, 0.09}) {
    const UncertainMode m = uncertain(10.0, 0.05, rel);
    const RobustDesign d = design_robust_shaper(std::span(&m, 1));
    ASSERT_TRUE(d.meets_tolerance) << rel << ": " << d.reason;
    ASSERT_EQ(d.derivatives.size(), 1u);
    EXPECT_GE(d.derivatives[0], previous) << rel;
    previous = d.derivatives[0];
    EXPECT_LE(worst_on_fine_grid(d.shaper, m), 0.05 + 1e-3) << rel;
    // And it is the shortest: one derivative fewer would not do.
    if (d.derivatives[0] > 0) {
      RobustDesignOptions fewer;
      fewer.max_derivatives = d.derivatives[0] - 1;
      EXPECT_FALSE(design_robust_shaper(std::span(&m, 1), fewer).meets_tolerance) << rel;
    }
  }
  EXPECT_EQ(previous, 3);  // ±27 % needs ZVDDD (band 0.687-1.313 at 5 %)
}

// The estimate's random error and the drift between identifications are independent: their
// widths add in quadrature. A band the mode really has adds to the drift.
TEST(RobustDesign, TheBandAddsRandomErrorAndDriftInQuadratureAndARealSpreadToTheDrift) {
  RobustDesignOptions o;
  o.frequency_drift_margin = 0.05;
  UncertainMode m = uncertain(10.0, 0.02, 0.01);  // 3σ: 3 % of ω
  const double w = m.estimate.natural_frequency_rad_s;
  EXPECT_NEAR(frequency_half_width_rad_s(m, o) / w, 0.05831, 1e-5);  // √(3² + 5²) %
  m.frequency_std_is_random = false;
  EXPECT_NEAR(frequency_half_width_rad_s(m, o) / w, 0.08, 1e-12);
  o.frequency_drift_margin = 0.0;
  m.frequency_std_is_random = true;
  EXPECT_NEAR(frequency_half_width_rad_s(m, o) / w, 0.03, 1e-12);
  // The ladder checks that band.
  o.frequency_drift_margin = 0.05;
  const RobustDesign d = design_robust_shaper(std::span(&m, 1), o);
  const double dw = frequency_half_width_rad_s(m, o);
  EXPECT_NEAR(d.worst_vibration.at(0),
              worst_residual_vibration(d.shaper, w - dw, w + dw, 0.02, 0.02, o.frequency_points, 1).v, 1e-9);
}

// The band check steps along each damping ratio's frequency line by recurrence; it finds the
// same worst point as residual_vibration at every grid point does, to rounding, over a long
// grid (past several restarts of the recurrence) and a shaper of many impulses.
TEST(RobustDesign, TheBandCheckIsTheWorstOfTheGridPointByPoint) {
  std::vector<Impulse> impulses;
  double sum = 0.0;
  for (int k = 0; k < 24; ++k) {
    impulses.push_back({0.004 * k + 0.0007 * std::sin(k), 1.0 + 0.5 * std::cos(1.7 * k)});
    sum += impulses.back().amplitude;
  }
  for (Impulse& p : impulses) p.amplitude /= sum;
  const Shaper s("many", impulses);
  const double lo = 2 * std::numbers::pi * 7.0, hi = 2 * std::numbers::pi * 13.0;
  for (const auto& [points, dampings] : {std::pair<std::size_t, std::size_t>{401, 9}, {1, 1}, {2, 3}, {1000, 2}}) {
    WorstCase brute{-1.0, {}};
    for (std::size_t j = 0; j < dampings; ++j) {
      const double zeta = dampings == 1 ? 0.01 : 0.01 + 0.19 * static_cast<double>(j) / static_cast<double>(dampings - 1);
      for (std::size_t i = 0; i < points; ++i) {
        const double w = points == 1 ? lo : lo + (hi - lo) * static_cast<double>(i) / static_cast<double>(points - 1);
        const double v = residual_vibration(s, {w, zeta});
        if (v > brute.v) brute = {v, {w, zeta}};
      }
    }
    const WorstCase fast = worst_residual_vibration(s, lo, hi, 0.01, dampings == 1 ? 0.01 : 0.2, points, dampings);
    EXPECT_NEAR(fast.v, brute.v, 1e-12) << points << " x " << dampings;
    EXPECT_NEAR(fast.plant.natural_frequency_rad_s, brute.plant.natural_frequency_rad_s, 1e-9) << points;
    EXPECT_NEAR(fast.plant.damping_ratio, brute.plant.damping_ratio, 1e-12) << points;
    EXPECT_EQ(fast.v, residual_vibration(s, fast.plant)) << "the worst point's V exactly";
  }
}

TEST(RobustDesign, DurationBoundIsEnforcedWithAReason) {
  const UncertainMode m = uncertain(2.0, 0.02, 0.08);
  RobustDesignOptions o;
  o.max_duration_s = 0.6;  // ZVD at 2 Hz lasts 0.5 s, ZVDD 0.75 s
  const RobustDesign d = design_robust_shaper(std::span(&m, 1), o);
  EXPECT_FALSE(d.meets_tolerance);
  EXPECT_LE(d.shaper.duration_s(), 0.6);
  EXPECT_NE(d.reason.find("mode 1"), std::string::npos) << d.reason;
  o.max_duration_s = 0.1;  // not even ZV
  EXPECT_THROW(design_robust_shaper(std::span(&m, 1), o), InvalidArgument);
}

TEST(RobustDesign, TwoModesAreShapedTogether) {
  const UncertainMode modes[] = {uncertain(4.0, 0.02, 0.01), uncertain(11.0, 0.05, 0.03)};
  const RobustDesign d = design_robust_shaper(modes);
  ASSERT_TRUE(d.meets_tolerance) << d.reason;
  EXPECT_EQ(d.derivatives.size(), 2u);
  for (const UncertainMode& m : modes) EXPECT_LE(worst_on_fine_grid(d.shaper, m), 0.05 + 1e-3);
  EXPECT_EQ(d.name().find('*') != std::string::npos, true);
}

TEST(RobustDesign, RejectsBadInput) {
  const UncertainMode bad = uncertain(10.0, 0.05, -0.1);
  EXPECT_THROW(design_robust_shaper(std::span(&bad, 1)), InvalidArgument);
  RobustDesignOptions o;
  o.vibration_tolerance = 0.0;
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("vibration_tolerance"), std::string::npos);
}

}  // namespace
}  // namespace autoshaper::shaping
