// The acceptance scenario of issue 4 over the in-process bus: the default demo with the real
// plugin. Fails (never skips) when the plugin is not part of the build.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "autoshaper/host/demo.hpp"
#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {
namespace {

#ifdef AUTOSHAPER_REAL_PLUGIN
const DemoResult& default_run() {
  static const DemoResult r = [] {
    DemoOptions o;
    o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
    return run_demo(o);
  }();
  return r;
}
#endif

TEST(DemoAcceptance, FromNoShaperUnderFivePercentWithinThreeMoves) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin (plugin/CMakeLists.txt) is not part of this build";
#else
  const DemoResult& r = default_run();
  for (int axis : {1, 2}) {
    const auto moves = axis_moves(r, axis);
    ASSERT_EQ(moves.size(), 20u);
    EXPECT_GT(moves[0].residual_vibration_percent, 80.0) << "move 1 runs without a shaper";
    // By move 3, and from then on until the payload change (and on axis 2, to the end).
    const std::size_t last = axis == 1 ? 9 : 20;
    for (std::size_t k = 2; k < last; ++k)
      EXPECT_LE(moves[k].residual_vibration_percent, 5.0) << "axis " << axis << " move " << k + 1;
  }
#endif
}

TEST(DemoAcceptance, AfterThePayloadChangeBackUnderFivePercentWithinThreeMoves) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = default_run();
  const auto moves = axis_moves(r, 1);
  ASSERT_EQ(r.payload_change_move, 10);
  EXPECT_NEAR(moves[9].true_frequency_hz, 2.8, 1e-9);
  EXPECT_GT(moves[9].residual_vibration_percent, 5.0) << "the change is seen";
  for (std::size_t k = 11; k < moves.size(); ++k)  // moves 12..20
    EXPECT_LE(moves[k].residual_vibration_percent, 5.0) << "move " << k + 1;
#endif
}

// Issue 14: in the steady state (before and after the payload change) the shaper is at most
// 0.75 damped periods long (the ladder's ZVD: one) and the residual vibration stays under 1 %.
// Design (c) for the band: ±√((3σ)² + 5 %²) with V <= 1 % at the estimate (0.738 periods).
// Budget: counted in design work, the same under ASan; only the 8x CPU limit could cut it.
TEST(DemoAcceptance, TheSteadyStateShaperIsAtMostThreeQuartersOfAPeriodWithUnderOnePercent) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = default_run();
  const auto moves = axis_moves(r, 1);
  ASSERT_EQ(moves.size(), 20u);
  for (std::size_t k : {5u, 6u, 7u, 8u, 15u, 16u, 17u, 18u, 19u}) {  // moves 6..9, 16..20
    const double periods = moves[k].shaper_duration_s * moves[k].true_frequency_hz;
    std::printf("move %zu: %s %.4f s = %.3f periods, residual %.3f %%\n", k + 1,
                moves[k].shaper.c_str(), moves[k].shaper_duration_s, periods,
                moves[k].residual_vibration_percent);
    EXPECT_LE(periods, 0.75) << "move " << k + 1 << ": " << moves[k].shaper;
    EXPECT_LE(moves[k].residual_vibration_percent, 1.0) << "move " << k + 1;
  }
#endif
}

TEST(DemoAcceptance, AFixedZvdAtTheOldFrequencyStaysNearTwentyPercent) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const auto moves = axis_moves(default_run(), 1);
  for (std::size_t k = 9; k < moves.size(); ++k) {
    EXPECT_GT(moves[k].fixed_zvd_residual_vibration_percent, 14.0) << "move " << k + 1;
    EXPECT_LT(moves[k].fixed_zvd_residual_vibration_percent, 28.0) << "move " << k + 1;
  }
#endif
}

TEST(DemoAcceptance, TheShapedTargetNeverJumps) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = default_run();
  for (std::size_t i = 0; i < r.max_shaped_step_counts.size(); ++i) {
    // Never a larger step than the moves themselves make (v·T = 200 mm/s · 1 ms = 200 counts).
    EXPECT_GT(r.max_target_step_counts[i], 150.0);
    EXPECT_LE(r.max_shaped_step_counts[i], r.max_target_step_counts[i] + 1.0) << "axis " << i + 1;
  }
#endif
}

TEST(DemoAcceptance, AbiMismatchedOrMissingPluginIsRefused) {
  DemoOptions o;
  o.moves = 1;
  o.plugin_path = FAKE_PLUGIN_WRONG_ABI;
  try {
    run_demo(o);
    FAIL();
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("ABI mismatch"), std::string::npos) << e.what();
  }
  o.plugin_path = "/nonexistent/plugin.so";
  try {
    run_demo(o);
    FAIL();
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot load plugin"), std::string::npos) << e.what();
  }
}

TEST(DemoAcceptance, ACorruptPluginConfigurationIsRefusedWithTheReason) {
  DemoOptions o;
  o.moves = 1;
#ifdef AUTOSHAPER_REAL_PLUGIN
  o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
#else
  o.plugin_path = FAKE_PLUGIN_PASSTHROUGH;
#endif
  o.plugin_axis_overrides = R"({"tolerance": 7})";
  try {
    run_demo(o);
    FAIL();
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("plugin refused the configuration"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("tolerance"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace autoshaper::host
