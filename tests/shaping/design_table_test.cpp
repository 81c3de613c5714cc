#include "../../shaping/src/design_table.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "autoshaper/shaping/sensitivity.hpp"
#include "band_check.hpp"
#include "autoshaper/shaping/shortest_design.hpp"

namespace autoshaper::shaping::internal {
namespace {

UncertainMode uncertain(double f_hz, double zeta, double half) {
  const Mode m = Mode::from_hz(f_hz, zeta);
  return {m, half / 3.0 * m.natural_frequency_rad_s, kDesignTableDampingHalfWidth * zeta / 3.0};
}

const DesignTableEntry* entry_at(double half, double zeta, bool flat) {
  for (const DesignTableEntry& e : design_table())
    if (e.half_width == half && e.zeta == zeta && e.flat == flat) return &e;
  return nullptr;
}

using testing::worst_by_curves;

TEST(DesignTable, CoversItsGridWithAFeasibleDesignAtEveryPoint) {
  const std::vector<DesignTableEntry> grid = design_table_grid();
  ASSERT_EQ(design_table().size(), grid.size())
      << "regenerate design_table.inc with gen_design_table";
  for (std::size_t i = 0; i < grid.size(); ++i) {
    const DesignTableEntry& e = design_table()[i];
    SCOPED_TRACE(::testing::Message()
                 << "±" << e.half_width << " ζ " << e.zeta << (e.flat ? " flat" : ""));
    EXPECT_EQ(e.half_width, grid[i].half_width);
    EXPECT_EQ(e.zeta, grid[i].zeta);
    EXPECT_EQ(e.flat, grid[i].flat);
    ASSERT_GT(e.impulses, 0);
    // Scaled to another frequency, still within the tolerance on its band (the designer's
    // margin of 0.5 % leaves room for the printed digits).
    const UncertainMode u = uncertain(23.0, e.zeta, e.half_width);
    const ModeBand b = mode_band(u, RobustDesignOptions{});
    EXPECT_LE(worst_by_curves(scaled_design(e, u.estimate), b), e.tolerance * (1 + 1e-6));
  }
}

TEST(DesignTable, IsWhatTheGeneratorProduces) {
  struct Point {
    double half, zeta;
    bool flat;
  };
  for (const Point p : {Point{0.05, 0.02, false}, Point{0.10, 0.1, false}, Point{0.015, 0.3, false},
                        Point{0.20, 0.05, true}, Point{0.30, 0.1, true}}) {
    SCOPED_TRACE(::testing::Message()
                 << "±" << p.half << " ζ " << p.zeta << (p.flat ? " flat" : ""));
    const DesignTableEntry* stored = entry_at(p.half, p.zeta, p.flat);
    ASSERT_NE(stored, nullptr);
    const DesignTableEntry fresh = compute_design_table_entry(p.half, p.zeta, p.flat, 0.05, 0.2);
    ASSERT_EQ(fresh.impulses, stored->impulses);
    for (std::size_t i = 0; i < static_cast<std::size_t>(fresh.impulses); ++i) {
      EXPECT_NEAR(fresh.times_periods[i], stored->times_periods[i], 1e-6) << i;
      EXPECT_NEAR(fresh.amplitudes[i], stored->amplitudes[i], 1e-6) << i;
    }
  }
}

TEST(DesignTable, StartsFromTheNarrowestCoveringBandAtTheNearestDamping) {
  const ModeBand b = mode_band(uncertain(10.0, 0.013, 0.043), RobustDesignOptions{});
  const DesignTableEntry* e = design_table_start(b, false, 0.05, 0.2);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->half_width, 0.05);
  EXPECT_EQ(e->zeta, 0.01);
  EXPECT_FALSE(e->flat);
  // Wider than the table: its widest band.
  const ModeBand wide = mode_band(uncertain(10.0, 0.1, 0.5), RobustDesignOptions{});
  ASSERT_NE(design_table_start(wide, true, 0.05, 0.2), nullptr);
  EXPECT_EQ(design_table_start(wide, true, 0.05, 0.2)->half_width, 0.40);
  // Another tolerance: no entry.
  EXPECT_EQ(design_table_start(b, false, 0.02, 0.2), nullptr);
}

TEST(DesignTable, WarmStartsGiveFeasibleDesignsNoLongerThanWithout) {
  // On the grid and off it (half-width, ζ), at the plugin's budget and a frequency of its own.
  struct Band {
    double half, zeta;
  };
  for (const Band band :
       {Band{0.10, 0.1}, Band{0.20, 0.05}, Band{0.30, 0.1}, Band{0.043, 0.013}, Band{0.127, 0.06},
        Band{0.26, 0.13}, Band{0.33, 0.007}, Band{0.185, 0.24}}) {
    SCOPED_TRACE(::testing::Message() << "±" << band.half << " ζ " << band.zeta);
    const UncertainMode u = uncertain(7.3, band.zeta, band.half);
    ShortestDesignOptions with;
    ShortestDesignOptions without;
    without.use_design_table = false;
    const ShortestDesign a = design_shortest_shaper(std::span(&u, 1), with);
    const ShortestDesign b = design_shortest_shaper(std::span(&u, 1), without);
    ASSERT_TRUE(a.meets_tolerance);
    EXPECT_LE(worst_by_curves(a.shaper, a.bands.front()), with.band.vibration_tolerance + 1e-9);
    EXPECT_LE(a.shaper.duration_s(), b.shaper.duration_s() * (1 + 1e-9))
        << a.family << " vs " << b.family;
    if (a.ladder.meets_tolerance) {
      EXPECT_LE(a.shaper.duration_s(), a.ladder.shaper.duration_s() * (1 + 1e-9));
    }
    // Design (c) from the table's start is feasible.
    bool design_c_met = false;
    for (const DesignCandidate& c : a.candidates) {
      if (c.family.starts_with("insensitivity")) design_c_met = c.meets_tolerance;
    }
    EXPECT_TRUE(design_c_met);
  }
}

}  // namespace
}  // namespace autoshaper::shaping::internal
