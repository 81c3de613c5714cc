#include "autoshaper/shaping/shortest_design.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <numbers>
#include <thread>
#include <vector>

#include "autoshaper/shaping/sensitivity.hpp"
#include "band_check.hpp"

namespace autoshaper::shaping {
namespace {

UncertainMode uncertain(double f_hz, double zeta, double f_std_rel, double zeta_std = 0.0) {
  const Mode m = Mode::from_hz(f_hz, zeta);
  return {m, f_std_rel * m.natural_frequency_rad_s, zeta_std};
}

using testing::worst_by_curves;

double periods(const Shaper& s, const Mode& m) {
  return s.duration_s() * m.damped_frequency_rad_s() / (2 * std::numbers::pi);
}

TEST(ShortestDesign, EveryChoiceMeetsTheToleranceAndIsNeverLongerThanTheLadder) {
  ShortestDesignOptions o;
  o.time_budget_s = 0.05;
  for (double half : {0.01, 0.03, 0.05, 0.1, 0.2, 0.3}) {
    for (double zeta : {0.005, 0.05, 0.2}) {
      for (double zeta_std_rel : {0.0, 0.1}) {
        // The band ±half from 3σ alone (no drift margin).
        UncertainMode m = uncertain(10.0, zeta, half / 3.0, zeta_std_rel * zeta);
        const ShortestDesign d = design_shortest_shaper(std::span(&m, 1), o);
        const ModeBand b = mode_band(m, o.band);
        SCOPED_TRACE(::testing::Message() << "±" << half << " ζ " << zeta << " σζ " << zeta_std_rel
                                          << ": " << d.family);
        if (!d.meets_tolerance) {
          // Only where the ladder cannot either (±30 % needs more than ZVDDD at 5 %).
          EXPECT_FALSE(d.ladder.meets_tolerance);
          continue;
        }
        EXPECT_LE(worst_by_curves(d.shaper, b), o.band.vibration_tolerance + 1e-9);
        EXPECT_FALSE(d.shaper.has_negative_amplitudes());
        if (d.ladder.meets_tolerance) {
          EXPECT_LE(d.shaper.duration_s(), d.ladder.shaper.duration_s() * (1 + 1e-9));
        }
      }
    }
  }
}

TEST(ShortestDesign, FillsTheGapsOfTheLadder) {
  // The table: 10 Hz, ζ 0.03, V <= 5 %; the ladder needs ZVD (1.0 period) from ±5 %.
  ShortestDesignOptions o;
  o.time_budget_s = std::numeric_limits<double>::infinity();
  struct Row { double half, at_most_periods; };
  for (const Row row : {Row{0.03, 0.51}, Row{0.05, 0.75}, Row{0.07, 0.84}, Row{0.10, 0.90}}) {
    const UncertainMode m = uncertain(10.0, 0.03, row.half / 3.0);
    const ShortestDesign d = design_shortest_shaper(std::span(&m, 1), o);
    ASSERT_TRUE(d.meets_tolerance) << row.half;
    EXPECT_LE(periods(d.shaper, m.estimate), row.at_most_periods) << row.half << " " << d.family;
  }
}

TEST(ShortestDesign, ClosedFormsOnlyWithoutABudget) {
  ShortestDesignOptions o;
  o.time_budget_s = 0.0;
  const UncertainMode m = uncertain(10.0, 0.03, 0.05 / 3.0);
  const ShortestDesign d = design_shortest_shaper(std::span(&m, 1), o);
  ASSERT_TRUE(d.meets_tolerance);
  EXPECT_EQ(d.family.find("insensitivity"), std::string::npos);
  EXPECT_LE(d.shaper.duration_s(), d.ladder.shaper.duration_s());
}

// The budget is counted in work, not read from a clock: a small one stops design (c) early,
// the closed forms still answer, and the work done stays within the budget plus one step.
TEST(ShortestDesign, ABudgetBoundsTheWorkAndTheLadderRemains) {
  ShortestDesignOptions o;
  o.time_budget_s = 1e-4;
  o.wall_limit_factor = 1e9;  // the hard stop (8 × 0.1 ms of CPU or wall time) would come first
  const UncertainMode m = uncertain(10.0, 0.05, 0.2 / 3.0, 0.01);
  const ShortestDesign d = design_shortest_shaper(std::span(&m, 1), o);
  EXPECT_TRUE(d.meets_tolerance);
  EXPECT_TRUE(d.budget_exhausted);
  const double budget = o.time_budget_s * kDesignWorkPerSecond;
  EXPECT_GE(static_cast<double>(d.work), budget);
  // Past the budget by at most the last step: a few starts' worth (0.25 ms of the reference).
  EXPECT_LE(static_cast<double>(d.work), budget + 1e-4 * kDesignWorkPerSecond * 2.5);
  EXPECT_LE(d.shaper.duration_s(), d.ladder.shaper.duration_s() * (1 + 1e-9));
  ShortestDesignOptions unlimited = o;
  unlimited.time_budget_s = std::numeric_limits<double>::infinity();
  EXPECT_GT(design_shortest_shaper(std::span(&m, 1), unlimited).work, 2 * d.work);
}

// Issue 14: with a budget of CPU time the choice depended on the machine's speed (a test
// passed here and failed under ASan in CI). Counted in work it depends on the options alone:
// the same shaper and the same work on every run, with the machine idle or busy.
TEST(ShortestDesign, TheChoiceUnderABudgetDoesNotDependOnTheMachinesLoad) {
  ShortestDesignOptions o;  // the plugin's default budget
  // The hard limit on a starved thread is the documented exception: out of the way here
  // (CI's machine is busy already).
  o.wall_limit_factor = 1e9;
  const UncertainMode modes[] = {uncertain(4.0, 0.02, 0.05 / 3.0), uncertain(11.0, 0.05, 0.08 / 3.0)};
  const ShortestDesign quiet = design_shortest_shaper(modes, o);
  ASSERT_TRUE(quiet.budget_exhausted);  // else the test shows nothing about the budget
  EXPECT_LE(static_cast<double>(quiet.work), 1.1 * o.time_budget_s * kDesignWorkPerSecond);
  std::atomic<bool> stop{false};
  std::vector<std::thread> load;
  for (int i = 0; i < 2; ++i) {
    load.emplace_back([&stop] {
      volatile double x = 1.0;
      while (!stop.load(std::memory_order_relaxed)) x = x * 1.0000001 + 1e-9;
    });
  }
  std::vector<ShortestDesign> busy;
  for (int i = 0; i < 3; ++i) busy.push_back(design_shortest_shaper(modes, o));
  stop = true;
  for (std::thread& t : load) t.join();
  for (const ShortestDesign& d : busy) {
    EXPECT_EQ(d.shaper, quiet.shaper);
    EXPECT_EQ(d.family, quiet.family);
    EXPECT_EQ(d.work, quiet.work);
    EXPECT_EQ(d.budget_exhausted, quiet.budget_exhausted);
  }
}

TEST(ShortestDesign, TheCacheReturnsTheSameDesignForTheSameBand) {
  ShortestDesignOptions o;
  o.time_budget_s = std::numeric_limits<double>::infinity();
  DesignCache cache;
  const UncertainMode m = uncertain(10.0, 0.03, 0.07 / 3.0);
  const ShortestDesign a = design_shortest_shaper(std::span(&m, 1), o, &cache);
  EXPECT_EQ(cache.misses(), 1u);
  // A band a hair narrower rounds to the same key.
  const UncertainMode m2 = uncertain(10.0, 0.03, 0.0699 / 3.0);
  const ShortestDesign b = design_shortest_shaper(std::span(&m2, 1), o, &cache);
  EXPECT_EQ(cache.hits(), 1u);
  EXPECT_EQ(a.shaper, b.shaper);
  EXPECT_TRUE(b.meets_tolerance);
}

TEST(ShortestDesign, TwoModesJointlyOrConvolvedWhicheverIsShorter) {
  ShortestDesignOptions o;
  o.time_budget_s = std::numeric_limits<double>::infinity();
  const UncertainMode modes[] = {uncertain(4.0, 0.02, 0.05 / 3.0), uncertain(11.0, 0.05, 0.08 / 3.0)};
  const ShortestDesign d = design_shortest_shaper(modes, o);
  ASSERT_TRUE(d.meets_tolerance) << d.reason;
  for (const UncertainMode& m : modes)
    EXPECT_LE(worst_by_curves(d.shaper, mode_band(m, o.band)), o.band.vibration_tolerance + 1e-9);
  EXPECT_LE(d.shaper.duration_s(), d.ladder.shaper.duration_s() * (1 + 1e-9));
  bool joint = false, convolved = false;
  for (const DesignCandidate& c : d.candidates) {
    joint = joint || c.family == "joint-insensitivity";
    convolved = convolved || c.note == "per-mode shortest, convolved";
    if (c.meets_tolerance) {
      EXPECT_GE(c.duration_s, d.shaper.duration_s());
    }
  }
  EXPECT_TRUE(joint);
  EXPECT_TRUE(convolved);
}

TEST(ShortestDesign, TwoModesAtTheBudgetLeaveTheJointDesignItsShare) {
  // ±1 %, ζ 0.005, 10 and 27 Hz at the plugin's budget: the per-mode designs used to spend it
  // all and the convolution (0.68 periods) won; the joint designs now get their share: 0.54
  // (the grid's or the SQP's, whichever is shorter in the build's rounding). Either is well
  // under the convolution.
  const UncertainMode modes[] = {uncertain(10.0, 0.005, 0.01 / 3.0, 0.005 / 30.0),
                                 uncertain(27.0, 0.005, 0.01 / 3.0, 0.005 / 30.0)};
  const ShortestDesignOptions o;
  const ShortestDesign d = design_shortest_shaper(modes, o);
  ASSERT_TRUE(d.meets_tolerance) << d.reason;
  EXPECT_TRUE(d.family == "joint-insensitivity" || d.family == "joint-grid") << d.family;
  EXPECT_LE(periods(d.shaper, modes[0].estimate), 0.62);
  for (const UncertainMode& m : modes)
    EXPECT_LE(worst_by_curves(d.shaper, mode_band(m, o.band)), o.band.vibration_tolerance + 1e-9);
}

TEST(ShortestDesign, TwoModesAtTheBudgetComeNearTheUnlimitedDesign) {
  // 10 and 27 Hz, the same relative band, at the plugin's budget. Before the time grid's
  // design (a candidate and the joint SQP's start) the SQP from the 9-impulse convolution ran
  // out of budget (±5 % ζ 0.1: 0.87 periods, unlimited 0.73), and with the flatness (27) the
  // convolution of flat per-mode designs won (±20 % ζ 0.1: 1.76, the grid's 1.44). Bounds
  // with a margin for the sanitizer build's rounding; each well under the convolution. The
  // joint designs have V = 0 at each estimate since 22 Dec 2026 (was V <= 1 %): ±5 % ζ 0.2
  // 0.646 periods, was 0.609 (bound 0.64, now 0.67).
  struct Row {
    double half, zeta, at_most_periods;
  };
  const ShortestDesignOptions o;
  for (const Row row : {Row{0.02, 0.1, 0.59}, Row{0.05, 0.1, 0.77}, Row{0.05, 0.2, 0.67}, Row{0.2, 0.1, 1.5},
                        Row{0.3, 0.1, 1.87}}) {
    const UncertainMode modes[] = {uncertain(10.0, row.zeta, row.half / 3.0, row.zeta / 30.0),
                                   uncertain(27.0, row.zeta, row.half / 3.0, row.zeta / 30.0)};
    const ShortestDesign d = design_shortest_shaper(modes, o);
    SCOPED_TRACE(::testing::Message() << "±" << row.half << " ζ " << row.zeta << ": " << d.family);
    ASSERT_TRUE(d.meets_tolerance) << d.reason;
    EXPECT_LE(periods(d.shaper, modes[0].estimate), row.at_most_periods);
    for (const DesignCandidate& c : d.candidates) {
      if (c.note == "per-mode shortest, convolved") {
        EXPECT_LE(d.shaper.duration_s(), 0.9 * c.duration_s);
      }
    }
    for (const UncertainMode& m : modes)
      EXPECT_LE(worst_by_curves(d.shaper, mode_band(m, o.band)), o.band.vibration_tolerance + 1e-9);
    EXPECT_LE(d.shaper.duration_s(), d.ladder.shaper.duration_s() * (1 + 1e-9));
  }
}

TEST(ShortestDesign, AWideBandWithFlatnessAtTheBudgetIsNearTheOptimum) {
  // ±20 %, ζ 0.2 ± 10 %: design (c) with (27) used to end at 1.50 periods (a local optimum of
  // the Ceres bisection, 1.39 times the reference of bench_shortest_design); the SQP from ZVDD
  // reaches 1.10.
  const UncertainMode modes[] = {uncertain(10.0, 0.2, 0.2 / 3.0, 0.2 / 30.0)};
  const ShortestDesignOptions o;
  const ShortestDesign d = design_shortest_shaper(modes, o);
  ASSERT_TRUE(d.meets_tolerance) << d.reason;
  EXPECT_EQ(d.family, "insensitivity+flat");
  EXPECT_LE(periods(d.shaper, modes[0].estimate), 1.15);
  EXPECT_LE(worst_by_curves(d.shaper, mode_band(modes[0], o.band)), o.band.vibration_tolerance + 1e-9);
}

TEST(ShortestDesign, NegativeAmplitudesOnlyWhenAllowed) {
  ShortestDesignOptions o;
  o.time_budget_s = std::numeric_limits<double>::infinity();
  o.amplitude_lower_bound = -0.5;
  const UncertainMode m = uncertain(10.0, 0.03, 0.1 / 3.0);
  const ShortestDesign d = design_shortest_shaper(std::span(&m, 1), o);
  ASSERT_TRUE(d.meets_tolerance);
  EXPECT_LE(worst_by_curves(d.shaper, mode_band(m, o.band)), 0.05 + 1e-9);
}

TEST(ShortestDesign, RejectsBadOptions) {
  ShortestDesignOptions o;
  o.time_budget_s = -1;
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("time_budget_s"), std::string::npos);
  EXPECT_TRUE(ShortestDesignOptions{}.is_valid(nullptr));
}

}  // namespace
}  // namespace autoshaper::shaping
