// Issue 16: the closed loop on a late, jittery bus, in-process. The demo's machine (axis 1:
// 4 Hz, ζ 0.02, -30 % at move 10; axis 2: 11 Hz, ζ 0.05) with the real plugin, and every
// drive's TPDO1 5-13 ms late (5 ms + 0..8 ms uniform: 9 ± 4 ms) in order, so that a late reply
// holds back those behind it and they arrive bunched, several in one 1 ms cycle. The host
// stamps each position with its SYNC's time and hands every one to the plugin (ABI 1.1), so
// the plugin tunes as on the ideal bus: ≤ 5 % residual vibration within 3 moves of the first
// move and of the frequency change, and no phantom move.
#include <cmath>
#include <iostream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/demo.hpp"

namespace autoshaper::host {
namespace {

using namespace std::chrono_literals;

#ifdef AUTOSHAPER_REAL_PLUGIN
const DemoResult& late_run() {
  static const DemoResult r = [] {
    DemoOptions o;
    o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
    can_io::FaultPlan p;
    p.applies_to = can_io::standard_id_mask(0x180, 0x780);  // every node's TPDO1
    p.delay = 5ms;
    p.jitter = 8ms;
    p.keep_order = true;
    o.drive_faults = p;
    // Replies up to 13 ms late: a reply is taken for a later SYNC only past 20 ms, and
    // monitoring allows the gaps bunching leaves (up to ~9 cycles without a TPDO1).
    o.host_overrides = R"({"max_reply_latency_s": 0.02, "max_missing_cycles": 40})";
    DemoResult result = run_demo(o);
    print_demo_table(result, std::cout);
    for (std::size_t i = 0; i < result.measurements.size(); ++i)
      std::cout << "axis " << i + 1 << ": " << result.measurements[i] << " positions, up to "
                << result.max_measurements_per_cycle[i] << " in one cycle, "
                << 100.0 * result.missing_feedback_share[i] << " % of cycles without one\n";
    return result;
  }();
  return r;
}

#define REQUIRE_PLUGIN()
#else
#define REQUIRE_PLUGIN() FAIL() << "the plugin (plugin/CMakeLists.txt) is not part of this build"
#endif

TEST(LateBus, RepliesArriveBunchedAndEveryOneReachesThePlugin) {
  REQUIRE_PLUGIN();
#ifdef AUTOSHAPER_REAL_PLUGIN
  const DemoResult& r = late_run();
  ASSERT_EQ(r.measurements.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_GE(r.max_measurements_per_cycle[i], 3u) << "axis " << i + 1 << ": bunched replies";
    EXPECT_LE(r.missing_feedback_share[i], 0.001) << "axis " << i + 1 << ": none lost";
  }
  const auto status = nlohmann::json::parse(r.final_status);
  for (const auto& a : status["axes"]) {
    EXPECT_EQ(a["ring_overflows"], 0u);
    EXPECT_EQ(a["windows_rejected"], 0u) << a.dump();
  }
#endif
}

TEST(LateBus, FromNoShaperUnderFivePercentWithinThreeMoves) {
  REQUIRE_PLUGIN();
#ifdef AUTOSHAPER_REAL_PLUGIN
  const DemoResult& r = late_run();
  for (int axis : {1, 2}) {
    const auto moves = axis_moves(r, axis);
    ASSERT_EQ(moves.size(), 20u);
    EXPECT_GT(moves[0].residual_vibration_percent, 80.0) << "move 1 runs without a shaper";
    const std::size_t last = axis == 1 ? 9 : 20;
    for (std::size_t k = 2; k < last; ++k)
      EXPECT_LE(moves[k].residual_vibration_percent, 5.0) << "axis " << axis << " move " << k + 1;
  }
#endif
}

TEST(LateBus, AfterAThirtyPercentDropBackUnderFivePercentWithinThreeMoves) {
  REQUIRE_PLUGIN();
#ifdef AUTOSHAPER_REAL_PLUGIN
  const auto moves = axis_moves(late_run(), 1);
  ASSERT_EQ(moves.size(), 20u);
  EXPECT_NEAR(moves[9].true_frequency_hz, 2.8, 1e-9);
  EXPECT_GT(moves[9].residual_vibration_percent, 5.0) << "the change is seen";
  for (std::size_t k = 11; k < moves.size(); ++k)  // moves 12..20
    EXPECT_LE(moves[k].residual_vibration_percent, 5.0) << "move " << k + 1;
#endif
}

TEST(LateBus, NoPhantomMove) {
  REQUIRE_PLUGIN();
#ifdef AUTOSHAPER_REAL_PLUGIN
  const DemoResult& r = late_run();
  std::size_t moves = 0, start = 0;
  for (std::size_t end = r.events.find('\n'); end != std::string::npos;
       start = end + 1, end = r.events.find('\n', start)) {
    const auto e = nlohmann::json::parse(r.events.substr(start, end - start), nullptr, false);
    if (e.is_discarded() || e.value("event", "") != "move") continue;
    ++moves;
    EXPECT_GT(e["distance"].get<double>(), 39000.0) << "a move of 40 mm, not " << e.dump();
  }
  EXPECT_EQ(moves, 40u);  // 20 per axis
  const auto status = nlohmann::json::parse(r.final_status);
  for (const auto& a : status["axes"]) EXPECT_EQ(a["moves"], 20u);
#endif
}

}  // namespace
}  // namespace autoshaper::host
