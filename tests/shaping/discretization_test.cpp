#include "autoshaper/shaping/discretization.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {
namespace {

constexpr double kTs = 1e-3;

bool on_grid(const Shaper& s, double ts) {
  for (const Impulse& p : s.impulses()) {
    const double k = p.time_s / ts;
    if (std::abs(k - std::round(k)) > 1e-9) return false;
  }
  return true;
}

TEST(Discretization, ZvdKeepsZeroVibrationAt1msFrom1To100HzWhereRoundingDoesNot) {
  double worst_rounded = 0.0, worst_split = 0.0;
  for (double f = 1.0; f <= 100.0; f += 0.25) {
    const Mode m = Mode::from_hz(f, 0.05);
    const Shaper zvd = zvd_shaper(m);
    const Shaper rounded = round_to_samples(zvd, kTs);
    const Shaper split = discretize(zvd, kTs, {.design_modes = {m}});
    ASSERT_TRUE(on_grid(split, kTs)) << f;
    EXPECT_FALSE(split.has_negative_amplitudes()) << f;
    const double v_split = residual_vibration(split, m);
    EXPECT_LT(v_split, 0.005) << f << " Hz";
    worst_split = std::max(worst_split, v_split);
    worst_rounded = std::max(worst_rounded, residual_vibration(rounded, m));
  }
  EXPECT_GT(worst_rounded, 0.005);  // rounding alone fails the 0.5 % bound somewhere
  EXPECT_LT(worst_split, 1e-9);     // the split keeps it to rounding error everywhere
}

TEST(Discretization, KeepsTheDerivativeConstraintsOfTheDesign) {
  const Mode m = Mode::from_hz(37.3, 0.1);
  const Shaper zvdd = zvdd_shaper(m);
  EXPECT_EQ(satisfied_derivative_order(zvdd, m), 2);
  const Shaper split = discretize(zvdd, kTs, {.design_modes = {m}});
  EXPECT_EQ(satisfied_derivative_order(split, m), 2);
  // The robustness (band width) survives too.
  const auto band = insensitivity_band(split, m, 0.05);
  const auto ideal = insensitivity_band(zvdd, m, 0.05);
  ASSERT_TRUE(band && ideal);
  EXPECT_NEAR(band->width_ratio(), ideal->width_ratio(), 0.01);
}

TEST(Discretization, ImpulsesOnTheGridStayWhereTheyAre) {
  const Mode m = Mode::from_hz(50.0, 0.0);  // ZVD at 0, 10 ms, 20 ms
  const Shaper zvd = zvd_shaper(m);
  const Shaper split = discretize(zvd, kTs, {.design_modes = {m}});
  ASSERT_EQ(split.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(split.impulses()[i].time_s, zvd.impulses()[i].time_s, 1e-12);
    EXPECT_NEAR(split.impulses()[i].amplitude, zvd.impulses()[i].amplitude, 1e-12);
  }
}

TEST(Discretization, MultiModeShaperKeepsBothModes) {
  const Mode a = Mode::from_hz(4.0, 0.02), b = Mode::from_hz(11.0, 0.05);
  const Shaper s = convolve_all({zvd_shaper(a), zvd_shaper(b)});
  const Shaper split = discretize(s, kTs, {.design_modes = {a, b}, .derivative_order = 1});
  EXPECT_LT(residual_vibration(split, a), 1e-9);
  EXPECT_LT(residual_vibration(split, b), 1e-9);
}

TEST(Discretization, KeepsTheHumpOfAnEiShaper) {
  const Mode m = Mode::from_hz(10.3, 0.05);
  const Shaper ei = ei_shaper(m, 0.05);
  const Shaper split = discretize(ei, kTs, {.design_modes = {m}});
  ASSERT_TRUE(on_grid(split, kTs));
  // The vibration left after the shaper, e^{-ζωt}·sqrt(C² + S²), is the continuous one's.
  // (V (12) itself also carries e^{-ζω t_N}, which moves with the last impulse.)
  const ResidualComponents r = residual_components(split, m), r0 = residual_components(ei, m);
  EXPECT_NEAR(r.c, r0.c, 1e-12);
  EXPECT_NEAR(r.s, r0.s, 1e-12);
  const ResidualComponents d = residual_components_domega(split, m);
  const ResidualComponents d0 = residual_components_domega(ei, m);
  EXPECT_NEAR(d.c, d0.c, 1e-12);
  EXPECT_NEAR(d.s, d0.s, 1e-12);
  const auto band = insensitivity_band(split, m, 0.051);
  const auto ideal = insensitivity_band(ei, m, 0.051);
  ASSERT_TRUE(band && ideal);
  EXPECT_NEAR(band->width_ratio(), ideal->width_ratio(), 0.01);
}

TEST(Discretization, RejectsABadPeriod) {
  const Shaper s = zvd_shaper({10.0, 0.1});
  EXPECT_THROW(discretize(s, 0.0, {}), InvalidArgument);
  EXPECT_THROW(discretize(s, std::nan(""), {}), InvalidArgument);
  EXPECT_THROW(round_to_samples(s, -1.0), InvalidArgument);
  EXPECT_THROW(discretize(s, kTs, {.design_modes = {{-1.0, 0.1}}}), InvalidArgument);
}

}  // namespace
}  // namespace autoshaper::shaping
