// The tuning loop of one axis in closed loop with an exact plant (worker driven by hand).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <chrono>
#include <cstdlib>
#include <set>
#include <thread>
#include <string>
#include <vector>

#include "autoshaper/shaping/sensitivity.hpp"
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

// An estimate to inject (the only mode in the window: contribution 1).
identification::ModeEstimate injected(double frequency_hz, double damping_ratio, double frequency_std_hz,
                                      double damping_ratio_std) {
  identification::ModeEstimate e;
  e.frequency_hz = frequency_hz;
  e.damping_ratio = damping_ratio;
  e.frequency_std_hz = frequency_std_hz;
  e.damping_ratio_std = damping_ratio_std;
  e.contribution = 1.0;
  return e;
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
  const identification::ModeEstimate wrong = injected(5.6, 0.02, 0.005, 0.002);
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

// Issue 16: a shaper swapped at rest changes the shaped target by rounding only (~1e-12
// counts); that used to count as a move with a residual ratio near 1e13.
TEST(ClosedLoop, AShaperSwappedAtRestIsNoMove) {
  // Whether the swap changes the output at all depends on how the amplitudes of the shaper in
  // use round against the rest position: a few rest positions, at least one of which rounds.
  int rounded = 0;
  for (double distance : {12345.0, 10001.0, 7777.0, 3333.0, 31415.0}) {
    Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
    for (int k = 0; k < 3; ++k) {
      loop.move(distance);
      distance = -distance;
    }
    const auto before = loop.tuner().status();
    ASSERT_GE(before["swaps"].get<int>(), 1) << before.dump();
    ASSERT_GT(loop.tuner().active_shaper().duration_s(), 0.0);
    // Back to the configured identity, adopted while the axis rests.
    std::string error;
    ASSERT_EQ(loop.instance().command(0, TunerCommand::set_mode, "fixed", &error), Result::ok);
    ASSERT_EQ(loop.instance().command(0, TunerCommand::reset, "", &error), Result::ok) << error;
    const MoveResult rest = loop.move(0.0);
    const auto after = loop.tuner().status();
    EXPECT_EQ(after["swaps"].get<int>(), before["swaps"].get<int>() + 1) << after.dump();
    EXPECT_EQ(loop.tuner().active_shaper().duration_s(), 0.0);
    if (rest.max_shaped_step > 0.0) ++rounded;  // the swap did change the output ...
    EXPECT_LT(rest.max_shaped_step, 1e-6);       // ... by rounding only
    EXPECT_EQ(after["moves"], before["moves"]);  // and that is no move
    const std::string events = events_of(loop.instance());
    EXPECT_EQ(count(events, "\"event\":\"move\""), 3u) << events;
  }
  EXPECT_GE(rounded, 1) << "no rest position rounded: the test saw no phantom step to ignore";
}

// Issue 16: a configured ZVD used to be put on the cycle by a plain linear split (0.4 % left
// at its own mode on a 40 ms cycle) while the redesign's ZVD got the exact discretization.
// Both go through the same one now: the same residual vibration at the same mode.
TEST(ClosedLoop, AConfiguredAndARedesignedZvdAtTheSameModeLeaveTheSameVibration) {
  constexpr double kPeriod = 0.04;  // coarse: where a linear split shows
  Loop configured(R"({"axes": [{"node_id": 1, "mode": "fixed",
      "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02}}]})",
                  {{4.0, 0.02, 1.0}}, kPeriod);
  // The ladder: a ZVD is what this test compares (the shortest search picks design (c) here).
  Loop redesigned(R"({"axes": [{"node_id": 1, "redesign": {"search": "ladder"}}]})",
                   {{4.0, 0.02, 1.0}}, kPeriod);
  // σ 0.004 Hz: with the 5 % drift margin too wide for ZV, a ZVD at 4 Hz.
  const identification::ModeEstimate e = injected(4.0, 0.02, 0.004, 0.001);
  redesigned.tuner().inject_estimates({e});
  redesigned.move(20000.0);  // unshaped; "identified" by the injection, redesigned
  std::string error;
  ASSERT_EQ(redesigned.instance().command(0, TunerCommand::set_mode, "fixed", &error), Result::ok);
  ASSERT_EQ(redesigned.tuner().status()["shaper"]["description"], "zvd@4Hz")
      << redesigned.tuner().status().dump();
  configured.move(20000.0);
  double distance = -20000.0;
  for (int k = 0; k < 3; ++k) {
    const MoveResult a = configured.move(distance);
    const MoveResult b = redesigned.move(distance);
    distance = -distance;
    std::printf("move %d: configured zvd %.4f %%, redesigned zvd %.4f %%\n", k + 2,
                100.0 * a.ratio(), 100.0 * b.ratio());
    EXPECT_NEAR(a.ratio(), b.ratio(), 5e-4) << "move " << k + 2;
    EXPECT_LE(a.ratio(), 1e-3) << "move " << k + 2;
  }
}

// Issue 16: on a slow cycle the fixed 40-sample minimum run needed 1.6 s of decay at 40 ms;
// the minimum is configurable (in samples or seconds).
TEST(ClosedLoop, TheMinimumIdentificationRunIsConfigurable) {
  constexpr double kPeriod = 0.04;
  struct Outcome {
    int identified = 0;
    bool analysed = false;  // the window went to identification (a note was made)
  };
  auto run = [&](const char* identification) {
    Loop loop(std::string(R"({"axes": [{"node_id": 1, "identification": )") + identification + "}]}",
              {{4.0, 0.02, 1.0}}, kPeriod);
    loop.move(20000.0, 2.5);
    loop.move(-20000.0, 2.5);
    const auto status = loop.tuner().status();
    return Outcome{status["identified_moves"].get<int>(),
                   !status["last_identification_note"].get<std::string>().empty()};
  };
  // 2 s windows hold 50 samples at 40 ms: enough for the default 40, not for 60 (or 2.4 s).
  EXPECT_GE(run(R"({"window_s": 2.0})").identified, 1);
  EXPECT_EQ(run(R"({"window_s": 2.0, "min_run_samples": 60})").identified, 0);
  EXPECT_EQ(run(R"({"window_s": 2.0, "min_run_s": 2.4})").identified, 0);
  // 1.2 s windows (30 samples) are skipped by default, analysed with a lower minimum.
  EXPECT_FALSE(run(R"({"window_s": 1.2})").analysed);
  EXPECT_TRUE(run(R"({"window_s": 1.2, "min_run_samples": 24})").analysed);
  EXPECT_TRUE(run(R"({"window_s": 1.2, "min_run_s": 0.96})").analysed);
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

// A step through a ZVD is a staircase: the shaped target stands still between the impulses
// (125 ms at 4 Hz). Each flat stretch used to end a "move" of its own (seen under LinuxCNC with
// step commands: 23 moves for 9 steps). A move ends when the output rests at the target.
TEST(ClosedLoop, AStepThroughAShaperIsOneMoveNotOnePerImpulse) {
  for (const char* mode : {"fixed", "auto"}) {
    Loop loop(std::string(R"({"axes": [{"node_id": 1, "mode": ")") + mode +
                  R"(", "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02}}]})",
              {{4.0, 0.02, 1.0}});
    double distance = 20000.0;
    for (int k = 0; k < 4; ++k) {
      loop.move(distance, 3.0, 0.001, 0.0);  // one cycle of acceleration: a step
      distance = -distance;
    }
    const auto status = loop.tuner().status();
    EXPECT_EQ(status["moves"], 4u) << mode << ": " << status.dump();
  }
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

// Two modes of similar weight, excited by a short acceleration: both must be shaped, by one
// shaper for both (a convolution of per-mode shapers, or design (c) over both bands at once,
// whichever is shorter: issue 14).
TEST(ClosedLoop, TwoComparableModesAreShapedByOneShaperForBoth) {
  Loop loop(kOneAxis, {{4.0, 0.02, 0.5}, {9.0, 0.03, 0.5}});
  int first = 0;
  double distance = 20000.0;
  for (int k = 1; k <= 6; ++k) {
    const MoveResult r = loop.move(distance, 3.0, 0.03, 0.2);
    distance = -distance;
    print("comparable modes", k, r, loop.tuner());
    if (first == 0 && r.ratio() <= 0.05) first = k;
  }
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
  const std::string description = loop.tuner().status()["shaper"]["description"];
  const bool convolved = description.find('*') != std::string::npos;
  // "joint-insensitivity@4Hz+8.984Hz": the estimates as identified, within 1 % of the truth.
  auto names = [&](double hz) {
    for (std::size_t at = description.find_first_of("@+"); at != std::string::npos;
         at = description.find_first_of("@+", at + 1)) {
      if (std::abs(std::strtod(description.c_str() + at + 1, nullptr) / hz - 1.0) <= 0.01) return true;
    }
    return false;
  };
  const bool joint = description.starts_with("joint-") && names(4.0) && names(9.0);
  EXPECT_TRUE(convolved || joint) << description;
}

// Issue 11: a weak mode that the strong one's vibration hid shows up once the strong one is
// shaped. It is a new mode, not a 225 % change of the shaped one (that was refused as
// change_too_large), and the shaped-away mode stays shaped after the tracker has forgotten it.
TEST(ClosedLoop, AModeThatAppearsAfterTuningIsAddedAndTheShapedOneIsKept) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}, {13.0, 0.02, 0.005}});
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "tune", 0.05, 3, 1, distance), 0);
  const shaping::Mode strong = shaping::Mode::from_hz(4.0, 0.02);
  // Alone in the window: the 4 Hz mode is shaped away.
  identification::ModeEstimate hidden = injected(13.0, 0.02, 0.01, 0.002);
  (void)events_of(loop.instance());
  // Eleven moves in which only the weak mode is measured: the tracker drops the 4 Hz track
  // after ten of them. Then the weak mode moves (by 10-46 %, to where the shaper in use leaves
  // over 10 %), and the redesign
  // that follows keeps the 4 Hz mode that no estimate shows any more.
  std::string events;
  for (int k = 1; k <= 13; ++k) {
    if (k == 12) {
      // Where the shaper in use leaves > 10 % (it covers some frequencies beside its modes).
      for (double f = 7.0; f <= 19.0; f += 0.25) {
        if (std::abs(f / 13.0 - 1.0) < 0.1) continue;
        if (shaping::residual_vibration(loop.tuner().active_shaper(),
                                        shaping::Mode::from_hz(f, 0.02)) > 0.10) {
          hidden.frequency_hz = f;
          break;
        }
      }
      ASSERT_NE(hidden.frequency_hz, 13.0) << "the shaper covers 7-19 Hz: pick another jump";
    }
    loop.tuner().inject_estimates({hidden});
    const MoveResult r = loop.move(distance);
    distance = -distance;
    print("hidden mode", k, r, loop.tuner());
    events += events_of(loop.instance());
  }
  const auto status = loop.tuner().status();
  EXPECT_EQ(status["rejection_reasons"].value("change_too_large", 0u), 0u) << status.dump();
  EXPECT_EQ(status["rollbacks"], 0u) << events;
  const shaping::Shaper& active = loop.tuner().active_shaper();
  EXPECT_LE(shaping::residual_vibration(active, shaping::Mode::from_hz(hidden.frequency_hz, 0.02)), 0.05)
      << status.dump();
  EXPECT_LE(shaping::residual_vibration(active, strong), 0.05) << status.dump();
  EXPECT_NE(events.find("\"kept_modes_hz\":[4"), std::string::npos) << events;
  const MoveResult last = loop.move(distance);
  EXPECT_LE(last.ratio(), 0.05);
}

TEST(ClosedLoop, FreezeKeepsTheShaperAndReportsARecommendation) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  std::string error;
  ASSERT_EQ(loop.instance().command(0, TunerCommand::freeze, "on", &error), Result::ok) << error;
  const std::uint32_t initial = loop.instance().rt(0).active_id();
  loop.move(20000.0);
  loop.move(-20000.0);
  EXPECT_EQ(loop.instance().rt(0).active_id(), initial);
  EXPECT_FALSE(loop.tuner().status()["recommendation"].is_null());
  ASSERT_EQ(loop.instance().command(0, TunerCommand::freeze, "off", &error), Result::ok);
  loop.move(20000.0);
  EXPECT_NE(loop.instance().rt(0).active_id(), initial);
}

TEST(ClosedLoop, ResetReturnsToTheInitialShaperAndRollBackToTheLastGood) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "tune", 0.05, 3, 2, distance), 0);
  const double tuned = loop.tuner().active_shaper().duration_s();
  ASSERT_GT(tuned, 0.0);
  std::string error;
  EXPECT_EQ(loop.instance().command(0, TunerCommand::roll_back, "", &error),
            Result::invalid_argument);  // already on the last good one
  EXPECT_NE(error.find("last good"), std::string::npos) << error;
  ASSERT_EQ(loop.instance().command(0, TunerCommand::set_mode, "recommend", &error), Result::ok);
  ASSERT_EQ(loop.instance().command(0, TunerCommand::reset, "", &error), Result::ok) << error;
  loop.move(distance);
  distance = -distance;
  EXPECT_EQ(loop.tuner().active_shaper().duration_s(), 0.0);  // none, as configured
  EXPECT_TRUE(loop.tuner().status()["estimate"].size() <= 1u);
  ASSERT_EQ(loop.instance().command(0, TunerCommand::set_mode, "auto", &error), Result::ok);
  ASSERT_EQ(loop.instance().command(0, TunerCommand::reidentify, "", &error), Result::ok);
  const MoveResult r1 = loop.move(distance);
  distance = -distance;
  EXPECT_GT(r1.ratio(), 0.5);  // unshaped move: identified, redesigned
  const MoveResult r2 = loop.move(distance);
  EXPECT_LE(r2.ratio(), 0.05);
}

TEST(ClosedLoop, NoisyEncoderStillConvergesWithinThreeMoves) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}}, 1e-3, /*noise_counts=*/3.0, /*seed=*/7);
  double distance = 20000.0;
  const int first = moves_until_under(loop, "noisy", 0.05, 3, 2, distance);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
}

// Issue 14: designs cover exactly the band (no slack beyond it), and an axis whose estimates
// move by their noise alone keeps its shaper: no swap and verification per identification.
TEST(ClosedLoop, ASteadyNoisyAxisKeepsItsShaper) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}}, 1e-3, 3.0, 7);
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "steady", 0.05, 3, 1, distance), 0);
  // One more for a clearly shorter design as the estimates sharpen.
  for (int k = 0; k < 2; ++k, distance = -distance) loop.move(distance);
  const auto swaps = loop.tuner().status()["swaps_published"].get<std::uint64_t>();
  const std::uint32_t kept = loop.tuner().active_shaper_id();
  for (int k = 0; k < 15; ++k, distance = -distance) {
    const MoveResult r = loop.move(distance);
    print("steady", k + 1, r, loop.tuner());
    EXPECT_LE(r.ratio(), 0.05);
  }
  EXPECT_EQ(loop.tuner().status()["swaps_published"].get<std::uint64_t>(), swaps);
  EXPECT_EQ(loop.tuner().active_shaper_id(), kept);
}

// The keep rule's other side: an estimate that moved beyond its noise (+3 %, σ 0.1 %), whose
// band the shaper in use no longer covers, is designed for.
TEST(ClosedLoop, AnEstimateThatMovedBeyondItsNoiseIsRedesignedFor) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}}, 1e-3, 3.0, 7);
  double distance = 20000.0;
  ASSERT_GT(moves_until_under(loop, "moved", 0.05, 3, 3, distance), 0);
  const auto swaps = loop.tuner().status()["swaps_published"].get<std::uint64_t>();
  const identification::ModeEstimate moved = injected(4.12, 0.02, 0.004, 0.002);
  loop.tuner().inject_estimates({moved});
  loop.move(distance);
  EXPECT_GT(loop.tuner().status()["swaps_published"].get<std::uint64_t>(), swaps);
}

TEST(ClosedLoop, StatusReportsShaperEstimateResidualAndCounts) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  loop.move(20000.0);
  loop.move(-20000.0);
  const auto axis = nlohmann::json::parse(loop.instance().status_json())["axes"][0];
  EXPECT_EQ(axis["mode"], "auto");
  EXPECT_GE(axis["shaper"]["impulses"].size(), 2u);
  ASSERT_EQ(axis["estimate"].size(), 1u) << axis.dump();
  EXPECT_NEAR(axis["estimate"][0]["frequency_hz"].get<double>(), 4.0, 0.04);
  EXPECT_GT(axis["estimate"][0]["frequency_std_hz"].get<double>(), 0.0);
  EXPECT_EQ(axis["moves"], 2u);
  EXPECT_TRUE(axis["last_move"].contains("residual_vibration"));
  EXPECT_EQ(axis["swaps"], 1u);
  EXPECT_EQ(axis["rollbacks"], 0u);
  EXPECT_EQ(axis["rejections"], 0u);
  EXPECT_EQ(axis["nan_targets_ignored"], 0u);
  EXPECT_EQ(axis["ring_overflows"], 0u);
  EXPECT_EQ(axis["cycles"], 2u * 3400u);
}

// The plant is never reset: each move carries what is left of the previous one (8 s of rest:
// e^-4 of it at 4 Hz, ζ = 0.02). Verification must not mistake that for a bad shaper.
TEST(ClosedLoop, ConvergesAndFollowsTheDropWithLeftoverVibrationBetweenMoves) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  double distance = 20000.0;
  auto run = [&](const char* label, int moves) {
    int first = 0;
    for (int k = 1; k <= moves; ++k) {
      const MoveResult r = loop.move(distance, 8.0, 0.1, 0.2, /*settle=*/false);
      distance = -distance;
      print(label, k, r, loop.tuner());
      if (std::getenv("AUTOSHAPER_TEST_EVENTS")) std::printf("%s", events_of(loop.instance()).c_str());
      if (first == 0 && r.ratio() <= 0.05) first = k;
    }
    return first;
  };
  const int first = run("leftover", 5);
  EXPECT_GE(first, 1);
  EXPECT_LE(first, 3);
  loop.set_frequency(0, 2.8);
  const int after = run("leftover after -30 %", 5);
  EXPECT_GE(after, 1);
  EXPECT_LE(after, 3);
  EXPECT_EQ(loop.tuner().status()["rollbacks"], 0u);
}

TEST(ClosedLoop, EventsAreJsonLinesWithAxisEventAndTime) {
  Loop loop(kOneAxis, {{4.0, 0.02, 1.0}});
  loop.move(20000.0);
  loop.move(-20000.0);
  const std::string events = events_of(loop.instance());
  std::size_t lines = 0, start = 0;
  std::set<std::string> kinds;
  for (std::size_t end = events.find('\n'); end != std::string::npos;
       start = end + 1, end = events.find('\n', start)) {
    const auto e = nlohmann::json::parse(events.substr(start, end - start));
    EXPECT_EQ(e["axis"], 0);
    EXPECT_TRUE(e["time_s"].is_number());
    kinds.insert(e["event"].get<std::string>());
    ++lines;
  }
  EXPECT_EQ(start, events.size());  // whole lines only
  EXPECT_GE(lines, 5u);
  for (const char* k : {"activated", "move", "identification", "publish", "adopted"})
    EXPECT_TRUE(kinds.count(k)) << k << " missing in\n" << events;
}

TEST(ClosedLoop, ActivateRefusesABandAboveTheCycleRateNamingTheField) {
  auto config = parse_config(R"({"axes": [{"node_id": 1},
      {"node_id": 2, "bounds": {"frequency_min_hz": 100, "frequency_max_hz": 200}}]})", nullptr);
  ASSERT_TRUE(config);
  Instance instance(std::move(*config));
  std::string error;
  EXPECT_EQ(instance.activate(0.01, &error, false), Result::invalid_argument);
  EXPECT_EQ(error.rfind("axes[1].bounds.frequency_min_hz", 0), 0u) << error;
  EXPECT_FALSE(instance.active());
  EXPECT_EQ(instance.activate(1e-3, &error, false), Result::ok) << error;
}

TEST(ClosedLoop, RunsWithTheWorkerThread) {
  // The same loop, the worker on its own thread (timing is the OS's: only the outcome is checked).
  auto config = parse_config(R"({"axes": [{"node_id": 1}], "worker_period_s": 0.001})", nullptr);
  ASSERT_TRUE(config);
  Instance instance(std::move(*config));
  std::string error;
  ASSERT_EQ(instance.activate(1e-3, &error), Result::ok) << error;
  Plant plant({{4.0, 0.02, 1.0}}, 1e-3);
  double measured = 0.0, position = 0.0;
  std::int64_t t = 1'000'000'000;
  for (int move = 0; move < 4; ++move) {
    const double distance = move % 2 ? -20000.0 : 20000.0;
    plant.reset(position);
    measured = position;
    for (int k = 0; k < 3400; ++k) {
      const double target = std::round(position + trapezoid(k * 1e-3, distance, 0.1, 0.2));
      RtMeasurement m{std::round(measured), t, true};
      double shaped = 0.0;
      ASSERT_EQ(instance.process(0, t, target, &m, &shaped), Result::ok);
      measured = plant.step(shaped);
      t += 1'000'000;
      if (k % 100 == 99) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    // Hold at rest, cycling as a host does, until the worker has analysed this move and the
    // RT side has adopted what it published (under ThreadSanitizer the worker is much slower
    // than the cycle: without cycling a published shaper could only be adopted in the next
    // move, and the last one never). Bounded: the outcome is checked below.
    const double rest = std::round(position + distance);
    for (int w = 0; w < 20000; ++w) {
      if (w % 10 == 0) {
        const auto a = nlohmann::json::parse(instance.status_json())["axes"][0];
        const bool analysed = a["identified_moves"].get<int>() + a["unidentified_moves"].get<int>() > move;
        if (analysed && a["pending_shaper_id"].is_null() && !instance.rt(0).swap_pending()) break;
      }
      RtMeasurement m{std::round(measured), t, true};
      double shaped = 0.0;
      ASSERT_EQ(instance.process(0, t, rest, &m, &shaped), Result::ok);
      measured = plant.step(shaped);
      t += 1'000'000;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    position += distance;
  }
  ASSERT_EQ(instance.deactivate(), Result::ok);
  const auto status = nlohmann::json::parse(instance.status_json())["axes"][0];
  EXPECT_GE(status["swaps"], 1u) << status.dump();
  EXPECT_EQ(status["ring_overflows"], 0u);
  EXPECT_EQ(status["moves"], 4u) << "no phantom move (e.g. from a swap at rest)\n" << status.dump();
}

}  // namespace
}  // namespace autoshaper::plugin::testing
