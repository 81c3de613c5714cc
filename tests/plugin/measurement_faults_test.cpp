// Fault campaign, measurement and plant faults (issue 5, item 3): one axis in closed loop with
// the exact plant of sim/, the measurement corrupted (spikes, NaN / inf, saturation, a frozen
// sensor, timestamps out of order) or the plant's mode nonlinear, vanishing or jumping.
// Common checks: the shaped target is always finite and never steps more than the target
// does, no shaper identified from bad data is swapped in, and the event log says what happened.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "fault_rig.hpp"

namespace autoshaper::plugin::testing {
namespace {

const char* kAuto = R"({"axes": [{"node_id": 1}]})";
// Recommend mode: no shaper is ever swapped in, so every move rings fully and every window
// carries the mode; clean and faulty runs then see the same plant response move for move.
const char* kRecommend = R"({"axes": [{"node_id": 1, "mode": "recommend"}]})";
const std::vector<sim::ModeSpec> kOneMode = {{4.0, 0.02, 1.0}};
constexpr double kNoise = 2.0;  // encoder noise σ, counts
constexpr double kDistance = 20000.0;

void expect_safe(FaultRig& rig) {
  EXPECT_EQ(rig.non_finite_shaped(), 0u);
  EXPECT_EQ(rig.errors(), 0u);
  EXPECT_LE(rig.max_shaped_step(), rig.max_target_step() + 1e-6);
}

std::set<int> rejected_moves(FaultRig& rig, const std::string& reason) {
  std::set<int> moves;
  for (const auto& e : rig.events_named("window_rejected")) {
    EXPECT_EQ(e["reason"], reason) << e.dump();
    EXPECT_FALSE(e.value("detail", "").empty()) << e.dump();
    moves.insert(e["move"].get<int>());
  }
  return moves;
}

// The confident identification of each move: move -> the measured estimates.
std::map<int, nlohmann::json> measured_by_move(FaultRig& rig) {
  std::map<int, nlohmann::json> out;
  for (const auto& e : rig.events_named("identification"))
    if (e["confident"].get<bool>()) out[e["move"].get<int>()] = e["measured"];
  return out;
}

struct FaultCase {
  const char* name;
  const char* reason;  // of the window_rejected event
  MeasurementFault fault;  // applied on the faulty moves only
};

// Cycles 0-399 are the move, the window opens at about cycle 400 (no shaper) and lasts 2 s.
FaultCase spikes(const char* name, double times_noise) {
  return {name, "outlier", [times_noise](MeasuredCycle& m) {
            if (m.cycle == 900) m.position += times_noise * kNoise;
            if (m.cycle == 1700) m.position -= times_noise * kNoise;
          }};
}

std::vector<FaultCase> fault_cases() {
  return {
      spikes("spikes_10x_noise", 10.0),
      spikes("spikes_100x_noise", 100.0),
      spikes("spikes_1000x_noise", 1000.0),
      {"nan_burst", "non_finite",
       [](MeasuredCycle& m) {
         if (m.cycle >= 1000 && m.cycle < 1050) m.position = std::nan("");
       }},
      {"inf_burst", "non_finite",
       [](MeasuredCycle& m) {
         if (m.cycle >= 1500 && m.cycle < 1530)
           m.position = m.cycle % 2 ? HUGE_VAL : -HUGE_VAL;
       }},
      // The sensor (or the drive's range) limits at 300 counts above the rest position: the
      // first swings of the decay are cut flat.
      {"saturated", "saturated",
       [](MeasuredCycle& m) {
         const double limit = (m.move % 2 ? kDistance : 0.0) + 300.0;
         if (m.cycle >= 300 && m.cycle < 1400) m.position = std::min(m.position, limit);
       }},
      {"frozen_sensor", "frozen",
       [frozen = 0.0](MeasuredCycle& m) mutable {
         if (m.cycle == 350) frozen = m.position;
         if (m.cycle >= 350) m.position = frozen;
       }},
      // The sensor's clock jumps back by half a second and runs on from there.
      {"time_backwards", "time_order",
       [](MeasuredCycle& m) {
         if (m.cycle >= 1200) m.timestamp_ns -= 500'000'000;
       }},
      // Every 20th measurement repeats the previous timestamp (a stale time stamp register).
      {"duplicated_timestamps", "time_order",
       [](MeasuredCycle& m) {
         if (m.cycle % 20 == 0) m.timestamp_ns -= 1'000'000;
       }},
  };
}

class MeasurementFaults : public ::testing::TestWithParam<FaultCase> {};

// A clean run and a run whose moves 2 and 4 carry the fault must differ only there: those two
// windows are rejected with the fault's reason (and not identified), every other move gives
// exactly the same estimate as in the clean run, and the recommendation is never based on a
// faulty window.
TEST_P(MeasurementFaults, FaultyWindowsAreRejectedWithTheirReasonAndNothingElseChanges) {
  const FaultCase& c = GetParam();
  const std::set<int> faulty = {2, 4};
  FaultRig clean(kRecommend, kOneMode, kNoise);
  FaultRig bad(kRecommend, kOneMode, kNoise);
  double distance = kDistance;
  for (int k = 1; k <= 6; ++k) {
    const RigMove a = clean.move(distance);
    const RigMove b = bad.move(distance, faulty.count(k) ? c.fault : MeasurementFault{});
    distance = -distance;
    EXPECT_DOUBLE_EQ(a.shaped_residual, b.shaped_residual) << "move " << k;
    EXPECT_EQ(a.shaper_id, b.shaper_id) << "move " << k;
  }
  expect_safe(bad);
  EXPECT_TRUE(rejected_moves(clean, c.reason).empty());
  EXPECT_EQ(rejected_moves(bad, c.reason), faulty);
  const auto ma = measured_by_move(clean), mb = measured_by_move(bad);
  for (int k = 1; k <= 6; ++k) {
    ASSERT_TRUE(ma.count(k)) << "the clean run identifies every move; move " << k;
    if (faulty.count(k)) {
      EXPECT_FALSE(mb.count(k)) << "a faulty window was identified: move " << k;
    } else {
      ASSERT_TRUE(mb.count(k)) << "move " << k;
      EXPECT_EQ(ma.at(k), mb.at(k)) << "move " << k;
    }
  }
  EXPECT_EQ(bad.events_named("recommendation").size(),
            clean.events_named("recommendation").size() - faulty.size());
  const auto status = bad.tuner().status();
  EXPECT_EQ(status["windows_rejected"], faulty.size()) << status.dump();
  EXPECT_EQ(status["window_rejection_reasons"].value(c.reason, 0u), faulty.size());
  EXPECT_EQ(status["swaps_published"], 0u);
}

INSTANTIATE_TEST_SUITE_P(Cases, MeasurementFaults, ::testing::ValuesIn(fault_cases()),
                         [](const ::testing::TestParamInfo<FaultCase>& p) { return std::string(p.param.name); });

// In auto mode a fault on the first move (the one a shaper is designed from) must not lead to
// a swap: the window is rejected, nothing is published from it, and the next clean move gives
// the shaper the clean run had designed from its first move.
// The ladder: the shortest search's time budget can cut design (c) in one run and not in the
// other (a slow build, a busy machine), which would make the two runs' shapers differ for a
// reason that is not the fault.
TEST(MeasurementFaults, NoShaperIsEverPublishedFromAFaultyWindow) {
  const char* ladder = R"({"axes": [{"node_id": 1, "redesign": {"search": "ladder"}}]})";
  for (const FaultCase& c : fault_cases()) {
    SCOPED_TRACE(c.name);
    FaultRig clean(ladder, kOneMode, kNoise);
    FaultRig bad(ladder, kOneMode, kNoise);
    clean.move(kDistance);
    bad.move(kDistance, c.fault);
    EXPECT_EQ(rejected_moves(bad, c.reason), std::set<int>{1});
    EXPECT_TRUE(bad.events_named("publish").empty());
    ASSERT_EQ(clean.events_named("publish").size(), 1u);
    bad.move(-kDistance);
    const auto published = bad.events_named("publish");
    ASSERT_EQ(published.size(), 1u);
    EXPECT_EQ(published[0]["shaper"], clean.events_named("publish")[0]["shaper"]);
    // From then on the axis is shaped as well as the clean one.
    const RigMove r = bad.move(kDistance);
    EXPECT_LE(r.ratio(), 0.05);
    expect_safe(bad);
  }
}

// A single NaN is not a fault of the window: process() ignores it, the worker sees a gap at
// the real timestamps, and identification uses the rest (a repair, not a rejection).
TEST(MeasurementFaults, ASingleNanIsAGapNotARejection) {
  FaultRig clean(kRecommend, kOneMode, kNoise);
  FaultRig gap(kRecommend, kOneMode, kNoise);
  clean.move(kDistance);
  gap.move(kDistance, [](MeasuredCycle& m) {
    if (m.cycle == 1000) m.position = std::nan("");
  });
  EXPECT_TRUE(gap.events_named("window_rejected").empty());
  const auto ma = measured_by_move(clean), mb = measured_by_move(gap);
  ASSERT_TRUE(ma.count(1) && mb.count(1));
  const double fa = ma.at(1)[0]["frequency_hz"], fb = mb.at(1)[0]["frequency_hz"];
  const double sb = mb.at(1)[0]["frequency_std_hz"];
  EXPECT_NEAR(fb, fa, 3.0 * sb + 1e-9);
  EXPECT_NEAR(fb, 4.0, 0.02);
  const auto moves = gap.events_named("move");
  ASSERT_EQ(moves.size(), 1u);
  EXPECT_EQ(moves[0]["non_finite_measurements"], 1u);
  const auto status = nlohmann::json::parse(gap.instance().status_json())["axes"][0];
  EXPECT_EQ(status["nan_measurements_ignored"], 1u);
  expect_safe(gap);
}

// --- The plant: a mode that is nonlinear, vanishes or jumps ------------------------------

// Hardening spring: the frequency rises with the vibration amplitude, f = f0 (1 + g (e/e0)²)
// (capped at 1 + 4g) with e the deflection (load - target) and e0 = 2000 counts, about the
// amplitude an unshaped move leaves. Runs the loop for ten moves and returns them.
std::vector<RigMove> run_hardening(FaultRig& rig, double g) {
  const PlantHook hardening = [g](sim::FlexiblePlant& p, int, std::int64_t) {
    const double e = (p.position() - p.target()) / 2000.0;
    p.set_frequency_hz(0, 4.0 * (1.0 + g * std::min(e * e, 4.0)));
  };
  double distance = kDistance;
  std::vector<RigMove> moves;
  for (int k = 1; k <= 10; ++k) {
    moves.push_back(rig.move(distance, {}, hardening));
    distance = -distance;
    const auto ids = rig.events_named("identification");
    std::string what = ids.empty() ? "" : ids.back().value("reason", "");
    if (!ids.empty() && ids.back()["confident"].get<bool>()) {
      const auto& m = ids.back()["measured"][0];
      what = fmt::format("{:.4f} Hz", m["frequency_hz"].get<double>());
      if (m.value("amplitude_dependent", false))
        what += fmt::format(" amplitude-dependent: beta {:.3f} ± {:.3f}, band {:.4f}-{:.4f} Hz",
                            m["beta"].get<double>(), m["beta_std"].get<double>(),
                            m["band_hz"][0].get<double>(), m["band_hz"][1].get<double>());
    }
    std::printf("hardening +%.0f %%: move %d shaper %u residual %.1f %% %s\n", 100.0 * g, k,
                moves.back().shaper_id, 100.0 * moves.back().ratio(), what.c_str());
  }
  expect_safe(rig);
  return moves;
}

void expect_no_ping_pong(FaultRig& rig) {
  // No A -> B -> A -> B between designs in the sequence of shapers adopted.
  std::vector<std::string> in_use;
  for (const auto& e : rig.events_named("adopted")) in_use.push_back(e["shaper"]);
  for (std::size_t i = 3; i < in_use.size(); ++i)
    EXPECT_FALSE(in_use[i] == in_use[i - 2] && in_use[i - 1] == in_use[i - 3])
        << "ping-pong between " << in_use[i] << " and " << in_use[i - 1];
}

// A mild hardening (+2 % and +10 % at the amplitude of an unshaped move). The linear model's
// residuals are not white over the 2 s window (portmanteau ~1.8e4 against 29.8 at +2 %), the
// amplitude-dependent refit (a phase chirp β) is. Expected: the axis is tuned from a confident,
// amplitude-dependent estimate (its band is frequency uncertainty to the design), the last
// moves ring clearly less than the first, unshaped one, a bounded number of swaps, no ping-pong
// between two designs, no move worse than the first, and the log says why when a window is
// not identified.
TEST(PlantFaults, AMildlyHardeningSpringIsTunedWithFewSwapsNoPingPongAndNothingWorse) {
  for (const double g : {0.02, 0.1}) {
    SCOPED_TRACE(g);
    FaultRig rig(kAuto, kOneMode, kNoise);
    const std::vector<RigMove> moves = run_hardening(rig, g);
    const auto status = rig.tuner().status();
    EXPECT_LE(status["swaps"].get<int>(), 4) << status.dump();
    expect_no_ping_pong(rig);
    for (std::size_t k = 1; k < moves.size(); ++k)
      EXPECT_LE(moves[k].shaped_residual, moves[0].shaped_residual * 1.25) << "move " << k + 1;
    bool amplitude_dependent = false;
    for (const auto& e : rig.events_named("identification")) {
      if (!e["confident"].get<bool>()) {
        EXPECT_FALSE(e.value("reason", "").empty()) << e.dump();
        continue;
      }
      for (const auto& m : e["measured"]) {
        if (!m.value("amplitude_dependent", false)) continue;
        amplitude_dependent = true;
        const double lo = m["band_hz"][0], hi = m["band_hz"][1];
        EXPECT_LT(lo, hi) << m.dump();
        EXPECT_GT(m["beta"].get<double>(), 0.0) << "hardening: " << m.dump();
        // The plant runs between 4 Hz and 4 (1 + 4g) Hz.
        EXPECT_GT(lo, 3.9) << m.dump();
        EXPECT_LT(hi, 4.0 * (1.0 + 4.0 * g) + 0.1) << m.dump();
      }
    }
    EXPECT_TRUE(amplitude_dependent) << "no amplitude-dependent estimate";
    // The first swap is designed from the first move's window, which is amplitude-dependent.
    const auto ids = rig.events_named("identification");
    ASSERT_FALSE(ids.empty());
    EXPECT_EQ(ids[0]["move"], 1);
    ASSERT_TRUE(ids[0]["confident"].get<bool>()) << ids[0].dump();
    EXPECT_TRUE(ids[0]["measured"][0].value("amplitude_dependent", false)) << ids[0].dump();
    const auto published = rig.events_named("publish");
    ASSERT_GE(published.size(), 1u) << status.dump();
    EXPECT_GE(status["swaps"].get<int>(), 1) << status.dump();
    std::printf("hardening +%.0f %%: first shaper %s\n", 100.0 * g,
                published[0]["shaper"].get<std::string>().c_str());
    for (std::size_t k = moves.size() - 3; k < moves.size(); ++k)
      EXPECT_LE(moves[k].shaped_residual, 0.25 * moves[0].shaped_residual) << "move " << k + 1;
  }
}

// A strong hardening (the frequency doubles at that amplitude): no linear mode fits the decay.
// Expected: no shaper is invented (no swap), and every identification says why it is not
// confident (the residuals of a linear model are not white).
TEST(PlantFaults, AStronglyHardeningSpringIsNotShapedAndTheLogSaysWhy) {
  FaultRig rig(kAuto, kOneMode, kNoise);
  run_hardening(rig, 1.0);
  const auto status = rig.tuner().status();
  EXPECT_EQ(status["swaps_published"], 0u) << status.dump();
  const auto ids = rig.events_named("identification");
  ASSERT_EQ(ids.size(), 10u);
  for (const auto& e : ids) {
    EXPECT_FALSE(e["confident"].get<bool>()) << e.dump();
    EXPECT_NE(e.value("reason", "").find("low_confidence"), std::string::npos) << e.dump();
  }
}

// The mode vanishes: its damping ratio goes to 0.5 (or more): what is left of it dies within a
// cycle. Expected: no new shaper is published, the one in use (harmless: it only delays) stays,
// and the identification says why there is no confident estimate.
TEST(PlantFaults, AVanishedModeKeepsTheShaperAndSaysThereIsNoConfidentEstimate) {
  FaultRig rig(kAuto, kOneMode, kNoise);
  double distance = kDistance;
  for (int k = 0; k < 3; ++k) {
    rig.move(distance);
    distance = -distance;
  }
  const std::uint32_t tuned = rig.instance().rt(0).active_id();
  const std::size_t published = rig.events_named("publish").size();
  const std::size_t identified = rig.events_named("identification").size();
  rig.plant().set_damping_ratio(0, 0.6);
  rig.raw_plant().set_damping_ratio(0, 0.6);
  for (int k = 0; k < 4; ++k) {
    rig.move(distance);
    distance = -distance;
  }
  expect_safe(rig);
  EXPECT_EQ(rig.instance().rt(0).active_id(), tuned);
  EXPECT_EQ(rig.events_named("publish").size(), published);
  const auto ids = rig.events_named("identification");
  ASSERT_EQ(ids.size(), identified + 4);
  for (std::size_t i = identified; i < ids.size(); ++i) {
    EXPECT_FALSE(ids[i]["confident"].get<bool>()) << ids[i].dump();
    EXPECT_FALSE(ids[i].value("reason", "").empty()) << ids[i].dump();
  }
  EXPECT_TRUE(rig.events_named("rollback").empty());
}

// The mode jumps between 4 and 5 Hz every three moves. Expected: the shaper follows (one
// redesign per jump at most, no more swaps than that plus rollbacks), each redesign within
// max_change_ratio, and a move worse than before the jump only until verification is done.
TEST(PlantFaults, AModeThatJumpsBackAndForthIsFollowedWithoutExtraSwaps) {
  // The ladder: the shortest search (the default) also swaps once more per jump, for the
  // shorter shaper the sharper second estimate allows (> 10 % shorter), which this count
  // does not allow for.
  FaultRig rig(R"({"axes": [{"node_id": 1, "redesign": {"search": "ladder"}}]})", kOneMode, kNoise);
  double distance = kDistance;
  int jumps = 0;
  std::vector<RigMove> moves;
  for (int k = 1; k <= 18; ++k) {
    const double hz = ((k - 1) / 3) % 2 ? 5.0 : 4.0;
    if (k > 1 && hz != rig.plant().truth(0).frequency_hz) ++jumps;
    rig.plant().set_frequency_hz(0, hz);
    rig.raw_plant().set_frequency_hz(0, hz);
    moves.push_back(rig.move(distance));
    distance = -distance;
    std::printf("jumping move %d (%.0f Hz): shaper %u residual %.1f %%\n", k, hz,
                moves.back().shaper_id, 100.0 * moves.back().ratio());
  }
  expect_safe(rig);
  const auto status = rig.tuner().status();
  const int rollbacks = status["rollbacks"];
  EXPECT_LE(status["swaps"].get<int>(), 1 + jumps + rollbacks) << status.dump();
  EXPECT_EQ(static_cast<std::size_t>(rollbacks), rig.events_named("rollback").size());
  // Each segment of three moves at one frequency: its last move is shaped again.
  for (std::size_t k = 2; k < moves.size(); k += 3)
    EXPECT_LE(moves[k].ratio(), 0.1) << "move " << k + 1;
}

}  // namespace
}  // namespace autoshaper::plugin::testing
