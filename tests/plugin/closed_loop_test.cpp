// The tuning loop of one axis in closed loop with an exact plant (worker driven by hand).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "plant.hpp"

namespace autoshaper::plugin::testing {
namespace {

const char* kOneAxis = R"({"axes": [{"node_id": 1}]})";

std::string events_of(Instance& instance) {
  std::string all;
  std::vector<char> buffer(1 << 16);
  std::size_t n = 0;
  while (instance.events().take(buffer.data(), buffer.size(), &n) && n > 0)
    all.append(buffer.data(), n);
  return all;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

void print(const char* label, int move, const MoveResult& r, const AxisTuner& tuner) {
  std::printf("%s move %d: shaper %u (%s, %.3f s) residual %.2f %% of unshaped (%.1f / %.1f)\n",
              label, move, r.shaper_id,
              tuner.status()["shaper"]["description"].get<std::string>().c_str(),
              tuner.active_shaper().duration_s(), 100.0 * r.ratio(), r.shaped_residual,
              r.unshaped_residual);
}

// Runs moves until the ratio is under `limit`; returns the 1-based move where it first was,
// and checks that it stays there for `hold` more moves.
int moves_until_under(Loop& loop, const char* label, double limit, int max_moves, int hold,
                      double& distance) {
  int first = 0;
  for (int k = 1; k <= max_moves + hold; ++k) {
    const MoveResult r = loop.move(distance);
    distance = -distance;
    print(label, k, r, loop.tuner());
    if (std::getenv("AUTOSHAPER_TEST_EVENTS")) std::printf("%s", events_of(loop.instance()).c_str());
    if (first == 0 && r.ratio() <= limit) {
      first = k;
    } else if (first != 0) {
      EXPECT_LE(r.ratio(), limit) << label << " move " << k;
    }
    if (first == 0 && k >= max_moves) return 0;
    if (first != 0 && k >= first + hold) break;
  }
  return first;
}

TEST(ClosedLoop, OneModeFromNoShaperUnderFivePercentWithinThreeMoves) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  const int first = moves_until_under(loop, "one mode", 0.05, 3, 2, distance);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
}

TEST(ClosedLoop, FollowsAThirtyPercentFrequencyDropWithinThreeMoves) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "before", 0.05, 3, 2, distance), 0);
  loop.set_frequency(0, 4.0 * 0.7);
  const int first = moves_until_under(loop, "after -30 %", 0.05, 3, 1, distance);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
}

TEST(ClosedLoop, TwoModesShapedTogetherUnderFivePercentWithinThreeMoves) {
  Loop loop(kOneAxis, {{4.0, 0.02, 0.7}, {11.0, 0.05, 0.3}});
  double distance = 20000.0;
  const int first = moves_until_under(loop, "two modes", 0.05, 3, 2, distance);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
  EXPECT_GE(loop.tuner().status()["estimate"].size(), 2u);
}

TEST(ClosedLoop, TwoModesFollowAThirtyPercentDropOfTheFirst) {
  Loop loop(kOneAxis, {{4.0, 0.02, 0.7}, {11.0, 0.05, 0.3}});
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "two modes before", 0.05, 3, 1, distance), 0);
  loop.set_frequency(0, 4.0 * 0.7);
  const int first = moves_until_under(loop, "two modes after", 0.05, 3, 1, distance);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
}

TEST(ClosedLoop, RollsBackWhenASwapMakesThingsWorse) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "tune", 0.05, 3, 2, distance), 0);
  for (int k = 0; k < 5 && !loop.tuner().status()["verifying_shaper_id"].is_null(); ++k) {
    loop.move(distance);
    distance = -distance;
  }
  ASSERT_TRUE(loop.tuner().status()["verifying_shaper_id"].is_null());
  const std::uint32_t good = loop.tuner().active_shaper_id();
  const double good_duration = loop.tuner().active_shaper().duration_s();
  (void)events_of(loop.instance());
  // A confident but wrong estimate (+40 %): the swap to it must be undone.
  identification::ModeEstimate wrong;
  wrong.frequency_hz = 5.6;
  wrong.damping_ratio = 0.02;
  wrong.frequency_std_hz = 0.005;
  wrong.damping_ratio_std = 0.002;
  wrong.contribution = 1.0;
  loop.tuner().inject_estimates({wrong});
  for (int k = 0; k < 6; ++k) {
    const MoveResult r = loop.move(distance);
    distance = -distance;
    print("rollback", k + 1, r, loop.tuner());
  }
  const std::string events = events_of(loop.instance());
  EXPECT_EQ(count(events, "\"event\":\"rollback\""), 1u) << events;
  EXPECT_EQ(loop.tuner().status()["rollbacks"], 1u);
  EXPECT_NE(loop.tuner().active_shaper_id(), good);  // a new object, the same shaper
  EXPECT_NEAR(loop.tuner().active_shaper().duration_s(), good_duration, 0.05 * good_duration);
  const MoveResult last = loop.move(distance);
  EXPECT_LE(last.ratio(), 0.05);
}

TEST(ClosedLoop, RecommendModeReportsButNeverSwaps) {
  Loop loop(R"({"axes": [{"node_id": 1, "mode": "recommend"}]})", {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  const std::uint32_t initial = loop.instance().rt(0).active_id();
  for (int k = 0; k < 4; ++k) {
    loop.move(distance);
    distance = -distance;
  }
  EXPECT_EQ(loop.instance().rt(0).active_id(), initial);
  const auto status = loop.tuner().status();
  EXPECT_EQ(status["swaps"], 0u);
  EXPECT_EQ(status["swaps_published"], 0u);
  ASSERT_FALSE(status["recommendation"].is_null());
  EXPECT_TRUE(status["recommendation"].contains("shaper")) << status.dump();
  EXPECT_GE(status["identified_moves"], 1u);
}

TEST(ClosedLoop, FixedModeNeverIdentifies) {
  Loop loop(R"({"axes": [{"node_id": 1, "mode": "fixed",
                "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02}}]})",
            {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  const std::uint32_t initial = loop.instance().rt(0).active_id();
  for (int k = 0; k < 3; ++k) {
    const MoveResult r = loop.move(distance);
    distance = -distance;
    EXPECT_LE(r.ratio(), 0.05);  // the configured shaper is applied
  }
  const auto status = loop.tuner().status();
  EXPECT_EQ(loop.instance().rt(0).active_id(), initial);
  EXPECT_EQ(status["identified_moves"], 0u);
  EXPECT_EQ(status["unidentified_moves"], 0u);
  EXPECT_TRUE(status["estimate"].empty());
  EXPECT_EQ(status["moves"], 3u);
}

TEST(ClosedLoop, ARedesignOutsideTheBoundsIsRejectedWithItsReasonAndTheOldShaperStays) {
  // 4 Hz is below the configured band: nothing may be shaped.
  Loop loop(R"({"axes": [{"node_id": 1, "bounds": {"frequency_min_hz": 6.0}}]})",
            {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  const std::uint32_t initial = loop.instance().rt(0).active_id();
  for (int k = 0; k < 2; ++k) {
    loop.move(distance);
    distance = -distance;
  }
  const auto status = loop.tuner().status();
  EXPECT_EQ(loop.instance().rt(0).active_id(), initial);
  EXPECT_GE(status["rejections"], 1u) << status.dump();
  EXPECT_GE(status["rejection_reasons"].value("frequency_out_of_bounds", 0u), 1u)
      << status.dump();
  const std::string events = events_of(loop.instance());
  EXPECT_NE(events.find("\"reason\":\"frequency_out_of_bounds\""), std::string::npos);
}

TEST(ClosedLoop, TheShapedTargetNeverStepsMoreThanTheMoveItself) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  for (int k = 0; k < 4; ++k) {
    const MoveResult r = loop.move(distance);
    distance = -distance;
    EXPECT_LE(r.max_shaped_step, r.max_target_step + 1e-6) << "move " << k + 1;
  }
  EXPECT_GE(loop.tuner().status()["swaps"], 1u);
}

}  // namespace
}  // namespace autoshaper::plugin::testing
