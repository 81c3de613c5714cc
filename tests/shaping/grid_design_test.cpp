#include "../../shaping/src/grid_design.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping::internal {
namespace {

std::vector<GridSample> band_samples(const Mode& m, double lo, double hi, double tol, int count) {
  std::vector<GridSample> out;
  for (int j = 0; j < count; ++j) {
    out.push_back({m.natural_frequency_rad_s * (lo + (hi - lo) * j / (count - 1)), m.damping_ratio, tol});
  }
  return out;
}

TEST(GridDesign, TheInscribedPolygonMeetsEverySampleAndTheCircumscribedOneIsShorter) {
  // 10 and 27 Hz, ±5 %, V <= 5 %: the least D (to 1 %) with a feasible grid, both ways.
  const Mode slow = Mode::from_hz(10.0, 0.05);
  const Mode fast = Mode::from_hz(27.0, 0.05);
  std::vector<GridSample> samples = band_samples(slow, 0.95, 1.05, 0.05, 16);
  for (const GridSample& s : band_samples(fast, 0.95, 1.05, 0.05, 16)) samples.push_back(s);
  auto shortest = [&](bool inscribed) {
    GridDesignOptions o;
    o.inscribed = inscribed;
    double lo = 0.02, hi = 0.2;
    EXPECT_TRUE(grid_amplitudes(samples, hi, o).has_value());
    while (hi - lo > 0.01 * hi) {
      const double mid = 0.5 * (lo + hi);
      (grid_amplitudes(samples, mid, o) ? hi : lo) = mid;
    }
    return hi;
  };
  const double inside = shortest(true);
  const double around = shortest(false);
  EXPECT_LT(around, inside);
  GridDesignOptions o;
  const auto a = grid_amplitudes(samples, inside, o);
  ASSERT_TRUE(a.has_value());
  const Shaper s = grid_shaper(*a, inside, "grid");
  EXPECT_FALSE(s.has_negative_amplitudes());
  for (const GridSample& p : samples) {
    EXPECT_LE(residual_vibration(s, Mode{p.omega, p.zeta}), p.tolerance * (1 + 1e-6));
  }
}

TEST(GridDesign, MergesRunsOfAdjacentGridImpulsesOnly) {
  const Shaper grid("grid", {{0.0, 0.2}, {0.1, 0.2}, {0.3, 0.3}, {0.5, 0.1}, {0.6, 0.2}});
  const Shaper m = merged_grid_shaper(grid, 0.1);
  ASSERT_EQ(m.size(), 3u);
  EXPECT_NEAR(m.impulses()[0].amplitude, 0.4, 1e-12);
  EXPECT_NEAR(m.impulses()[0].time_s, 0.0, 1e-12);  // from t = 0: the run's mean was 0.05
  EXPECT_NEAR(m.impulses()[1].time_s, 0.25, 1e-12);
  EXPECT_NEAR(m.impulses()[2].amplitude, 0.3, 1e-12);
  EXPECT_NEAR(m.impulses()[2].time_s, 0.5 + 0.2 / 0.3 * 0.1 - 0.05, 1e-12);
}

}  // namespace
}  // namespace autoshaper::shaping::internal
