// Issue 11's demo item: the demo with a realistic plant over the bus (realistic_demo_options():
// a servo axis with two load modes, friction and a servo tail, AR(1) encoder noise, TPDO
// jitter). Fails (never skips) when the plugin is not part of the build.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/demo.hpp"

namespace autoshaper::host {
namespace {

#ifdef AUTOSHAPER_REAL_PLUGIN
const DemoResult& realistic_run() {
  static const DemoResult r = [] {
    DemoOptions o = realistic_demo_options();
    o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
    return run_demo(o);
  }();
  return r;
}

// The plugin's events about one axis (JSON lines), for the record of what it refused and why.
std::vector<nlohmann::json> axis_events(const DemoResult& r, int axis) {
  std::vector<nlohmann::json> out;
  std::size_t start = 0;
  for (std::size_t end = r.events.find('\n'); end != std::string::npos;
       start = end + 1, end = r.events.find('\n', start)) {
    auto e = nlohmann::json::parse(r.events.substr(start, end - start), nullptr, false);
    if (e.is_discarded()) continue;
    if (e.contains("axis") && e["axis"].is_number() && e["axis"].get<int>() != axis - 1) continue;
    out.push_back(std::move(e));
  }
  return out;
}

// The estimate nearest to `truth_hz` among a row's estimates (NaN: none).
double nearest_estimate(const DemoMove& m, double truth_hz) {
  double best = std::nan("");
  for (double f : m.estimated_frequencies_hz)
    if (std::isnan(best) || std::abs(f - truth_hz) < std::abs(best - truth_hz)) best = f;
  return best;
}
#endif

// The plugin has data from move 1 on (its free decay), but refuses that first window ("residuals
// are not white" even refitted with AR(4) noise: the servo tail and the friction are not in its
// model), identifies move 2 confidently and adopts a shaper during move 2's dwell. So move 3, the
// second move after the first data, is the first one shaped: <= 5 % from move 3 to move 20 (issue
// 11 asks for it within 3 moves: by move 4). Measured (simulated time, reproducible): moves 1-2
// 99.9 %, then about 1.0 % with the 5.46 Hz mode shaped. The shaped windows have the 13.84 Hz
// mode dominant beside the 400-count servo tail and the 5.46 Hz mode's 2-3 count remnant; it is
// a new mode beside the shaped one (it used to be refused as a 154 % change of it). Since
// 22 Dec 2026 a weak mode that makes the residuals whiter is kept before the coloured-noise
// refit (it had been left out and its line absorbed by the AR(4) noise model, and the window
// refused as not white): both are shaped from move 8 (0.2 %), was from move 16 (0.4 %).
TEST(RealisticDemo, ServoAxisUnderFivePercentFromTheSecondMoveAfterTheFirstData) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = realistic_run();
  const auto moves = axis_moves(r, 1);
  ASSERT_EQ(moves.size(), 20u);
  EXPECT_GT(moves[0].residual_vibration_percent, 80.0) << "move 1 runs without a shaper";
  for (std::size_t k = 2; k < moves.size(); ++k)  // moves 3..20
    EXPECT_LE(moves[k].residual_vibration_percent, 5.0)
        << "move " << k + 1 << ": " << moves[k].shaper;
  // Both modes shaped by the end, the 5.46 Hz one kept while only 13.84 Hz was measured: by the
  // convolution of two designs or by one joint design ("joint-insensitivity@13.84Hz+5.458Hz").
  const DemoMove& last = moves.back();
  EXPECT_NE(last.shaper.find("13.8"), std::string::npos) << last.shaper;
  EXPECT_NE(last.shaper.find("5.4"), std::string::npos) << last.shaper;
  EXPECT_LE(last.residual_vibration_percent, 0.5) << last.shaper;
  for (std::size_t k = 9; k < moves.size(); ++k)  // moves 10..20: both modes shaped
    EXPECT_NE(moves[k].shaper.find("13.8"), std::string::npos)
        << "move " << k + 1 << ": " << moves[k].shaper;
  // The control axis (a FlexiblePlant with the same noise and bus) as in the default demo.
  const auto control = axis_moves(r, 2);
  ASSERT_EQ(control.size(), 20u);
  for (std::size_t k = 2; k < control.size(); ++k)
    EXPECT_LE(control[k].residual_vibration_percent, 5.0) << "axis 2 move " << k + 1;
#endif
}

// The truth is the closed loop's (5.457 and 13.845 Hz; locked: 5.5 and 14 Hz), and both modes
// are found within 0.5 % of it once the plugin has an estimate (measured: 5.4576 Hz, 13.832-13.840
// Hz; the estimate also carries a spurious 7.07 ± 0.48 Hz term, the servo tail fitted as a mode).
// Measured 22 Dec 2026: 5.441-5.466 Hz in moves 3-20, 13.836-13.840 Hz in moves 3-16.
TEST(RealisticDemo, EstimatesMatchTheClosedLoopTruthNotTheLockedModes) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = realistic_run();
  const auto moves = axis_moves(r, 1);
  ASSERT_EQ(moves.size(), 20u);
  for (const DemoMove& m : moves) {
    ASSERT_EQ(m.true_frequencies_hz.size(), 2u);
    EXPECT_NEAR(m.true_frequencies_hz[0], 5.457, 0.001);
    EXPECT_NEAR(m.true_frequencies_hz[1], 13.845, 0.001);
    EXPECT_DOUBLE_EQ(m.true_frequency_hz, m.true_frequencies_hz[0]) << "the dominant mode";
  }
  // A mode the shaper already cancels may sink under the noise of the latest windows and leave
  // the estimate (13.84 Hz from move 17, shaped by the joint design since move 6); the tracker keeps it in the
  // shaper. Every estimate near a truth is within 0.5 % of it, 1 % while the shaper in use shapes
  // that mode (its ring is then the remnant of V = 0 at the estimate, a fraction of a percent of
  // the unshaped one: under ASan the joint design's remnant of 5.457 Hz gave 5.493-5.497 Hz in
  // moves 16-20, 0.6-0.7 % off; the ±5 % band covers it), and each mode is estimated in most
  // moves.
  std::size_t found[2] = {0, 0};
  for (std::size_t k = 2; k < moves.size(); ++k) {  // moves 3..20: the estimate of move 2 on
    for (std::size_t i = 0; i < 2; ++i) {
      const double truth = moves[k].true_frequencies_hz[i];
      const double est = nearest_estimate(moves[k], truth);
      if (std::abs(est - truth) < 0.2 * truth) {
        ++found[i];
        const bool shaped = moves[k].shaper.find(i == 0 ? "5.4" : "13.8") != std::string::npos;
        EXPECT_NEAR(est, truth, (shaped ? 0.01 : 0.005) * truth)
            << "move " << k + 1 << ", mode at " << truth << " Hz (" << moves[k].shaper << ")";
      } else {
        EXPECT_NE(moves[k].shaper.find(i == 0 ? "5.4" : "13.8"), std::string::npos)
            << "move " << k + 1 << ": the mode at " << truth << " Hz is neither estimated nor shaped ("
            << moves[k].shaper << ")";
      }
    }
  }
  EXPECT_GE(found[0], 12u) << "the 5.46 Hz mode";
  EXPECT_GE(found[1], 12u) << "the 13.84 Hz mode";
#endif
}

// Other encoder noise (the bus's jitter sequence is the same): issue 11's requirement as it is,
// <= 5 % within 3 moves of the first data (moves 4..20), and the dominant mode's estimate within
// 0.5 %. Measured (seeds 1-5): seeds 1, 2, 4, 5 accept move 1's window (0.5-1.0 % from move 2),
// seed 3 refuses it as seed 7 does (1.0 % from move 3); every seed shapes both modes by move 7
// (0.2-0.7 %).
TEST(RealisticDemo, OtherNoiseSeedsUnderFivePercentWithinThreeMoves) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  for (std::uint64_t seed : {1u, 3u}) {
    DemoOptions o = realistic_demo_options();
    o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
    o.seed = seed;
    const auto moves = axis_moves(run_demo(o), 1);
    ASSERT_EQ(moves.size(), 20u);
    for (std::size_t k = 3; k < moves.size(); ++k) {  // moves 4..20
      EXPECT_LE(moves[k].residual_vibration_percent, 5.0) << "seed " << seed << " move " << k + 1;
      EXPECT_NEAR(nearest_estimate(moves[k], moves[k].true_frequency_hz),
                  moves[k].true_frequency_hz, 0.005 * moves[k].true_frequency_hz)
          << "seed " << seed << " move " << k + 1;
    }
    EXPECT_NE(moves.back().shaper.find("13.8"), std::string::npos)
        << "seed " << seed << ": " << moves.back().shaper;
    EXPECT_LE(moves.back().residual_vibration_percent, 1.0) << "seed " << seed;
  }
#endif
}

// The bus really was late: replies matched to their SYNCs despite the jitter, none lost.
TEST(RealisticDemo, EveryPositionArrivesDespiteTheJitter) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin is not part of this build";
#else
  const DemoResult& r = realistic_run();
  ASSERT_EQ(r.missing_feedback_share.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_LT(r.missing_feedback_share[i], 1e-3) << "axis " << i + 1;
    EXPECT_GT(static_cast<double>(r.measurements[i]), 0.9 * r.simulated_s / 1e-3)
        << "axis " << i + 1;
  }
  // For the record: what the plugin said about axis 1's windows.
  for (const auto& e : axis_events(r, 1)) {
    if (e.value("event", "") != "identification" && e.value("event", "") != "rejected") continue;
    std::printf("move %d: %s\n", e.value("move", 0),
                e.value("confident", false)
                    ? "confident"
                    : e.value("reason", e.value("detail", "")).substr(0, 160).c_str());
  }
#endif
}

}  // namespace
}  // namespace autoshaper::host
