// The configuration: defaults, every field, messages that name the field, hostile input.
#include "autoshaper/plugin/config.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>

namespace autoshaper::plugin {
namespace {

std::string error_of(const std::string& json) {
  std::string error;
  const auto c = parse_config(json, &error);
  EXPECT_FALSE(c.has_value()) << json;
  return error;
}

const char* kFull = R"({
  "axes": [
    {"node_id": 3, "name": "x", "counts_per_unit": 1000, "signal": "position",
     "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02},
     "tolerance": 0.05,
     "bounds": {"frequency_min_hz": 1.0, "frequency_max_hz": 50.0, "duration_max_s": 0.8,
                "max_change_ratio": 0.4},
     "mode": "recommend", "drift_margin": 0.05,
     "swap": {"rest_tolerance": 0.5, "max_wait_s": 1.0, "crossfade_s": 0.2},
     "verification": {"moves": 3, "margin": 0.3},
     "identification": {"window_s": 1.5, "min_window_s": 0.2, "max_modes": 2,
                        "min_contribution": 0.1}},
    {"node_id": 4, "signal": "following_error",
     "initial_shaper": {"impulses": [{"time_s": 0, "amplitude": 0.5},
                                     {"time_s": 0.1, "amplitude": 0.5}]}},
    {"node_id": 5, "initial_shaper": "none"}
  ],
  "ring_capacity": 8192, "worker_period_s": 0.01, "event_capacity": 100
})";

TEST(PluginConfig, DefaultsAreValid) {
  PluginConfig c;
  c.axes.emplace_back();
  std::string error;
  EXPECT_TRUE(c.is_valid(&error)) << error;
  const auto parsed = parse_config(R"({"axes": [{"node_id": 1}]})", &error);
  ASSERT_TRUE(parsed) << error;
  const AxisConfig& a = parsed->axes[0];
  EXPECT_EQ(a.tolerance, 0.05);
  EXPECT_EQ(a.mode, TuningMode::automatic);
  EXPECT_FALSE(a.initial_shaper.has_value());
  EXPECT_EQ(a.name, "axis0");
}

TEST(PluginConfig, ReadsEveryField) {
  std::string error;
  const auto c = parse_config(kFull, &error);
  ASSERT_TRUE(c) << error;
  ASSERT_EQ(c->axes.size(), 3u);
  const AxisConfig& a = c->axes[0];
  EXPECT_EQ(a.node_id, 3);
  EXPECT_EQ(a.name, "x");
  EXPECT_EQ(a.counts_per_unit, 1000.0);
  ASSERT_TRUE(a.initial_shaper);
  EXPECT_EQ(a.initial_shaper->size(), 3u);
  EXPECT_EQ(a.bounds.frequency_max_hz, 50.0);
  EXPECT_EQ(a.bounds.duration_max_s, 0.8);
  EXPECT_EQ(a.bounds.max_change_ratio, 0.4);
  EXPECT_EQ(a.mode, TuningMode::recommend);
  EXPECT_EQ(a.drift_margin, 0.05);
  EXPECT_EQ(a.swap.crossfade_s, 0.2);
  EXPECT_EQ(a.verification.moves, 3);
  EXPECT_EQ(a.identification.max_modes, 2);
  EXPECT_EQ(c->axes[1].signal, SignalKind::following_error);
  ASSERT_TRUE(c->axes[1].initial_shaper);
  EXPECT_EQ(c->axes[1].initial_shaper->size(), 2u);
  EXPECT_FALSE(c->axes[2].initial_shaper);
  EXPECT_EQ(c->ring_capacity, 8192u);
}

// Issue 16: the move resolution, the minimum identification run and the design mode of a
// typed initial shaper.
TEST(PluginConfig, ReadsTheMoveResolutionTheMinimumRunAndTheInitialShapersMode) {
  std::string error;
  const auto c = parse_config(R"({"axes": [
      {"node_id": 1, "target_resolution": 2.0,
       "initial_shaper": {"type": "zvd", "frequency_hz": 4.0, "damping_ratio": 0.02},
       "identification": {"min_run_samples": 20}},
      {"node_id": 2, "identification": {"min_run_s": 0.8},
       "initial_shaper": {"impulses": [{"time_s": 0, "amplitude": 0.5},
                                       {"time_s": 0.1, "amplitude": 0.5}]}}]})", &error);
  ASSERT_TRUE(c) << error;
  EXPECT_EQ(c->axes[0].target_resolution, 2.0);
  EXPECT_EQ(c->axes[1].target_resolution, 0.5);  // half a count
  EXPECT_EQ(c->axes[0].identification.min_run_samples, 20);
  EXPECT_EQ(c->axes[1].identification.min_run_samples, 40);
  EXPECT_EQ(c->axes[1].identification.min_run_s, 0.8);
  ASSERT_EQ(c->axes[0].initial_shaper_modes.size(), 1u);
  EXPECT_NEAR(c->axes[0].initial_shaper_modes[0].frequency_hz(), 4.0, 1e-12);
  EXPECT_NEAR(c->axes[0].initial_shaper_modes[0].damping_ratio, 0.02, 1e-12);
  EXPECT_TRUE(c->axes[1].initial_shaper_modes.empty());  // impulses: no mode known
  EXPECT_NE(error_of(R"({"axes": [{"node_id": 1, "target_resolution": -1}]})")
                .find("axes[0].target_resolution"), std::string::npos);
  EXPECT_NE(error_of(R"({"axes": [{"node_id": 1, "identification": {"min_run_samples": 3}}]})")
                .find("axes[0].identification.min_run_samples"), std::string::npos);
}

TEST(PluginConfig, ErrorsNameTheField) {
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1},
      {"node_id": 2, "bounds": {"frequency_min_hz": 2.0, "frequency_max_hz": 1.0}}]})"),
            "axes[1].bounds.frequency_max_hz: must be > frequency_min_hz (2)");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "tolerence": 0.1}]})").rfind("axes[0].tolerence: unknown field", 0), 0u);
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": "1"}]})"), "axes[0].node_id: must be an integer, got string");
  EXPECT_EQ(error_of(R"({"axes": [{}]})"), "axes[0].node_id: required");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1}, {"node_id": 1}]})"),
            "axes[1].node_id: 1 is already used by axes[0]");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "mode": "manual"}]})"),
            "axes[0].mode: must be auto, recommend or fixed, got \"manual\"");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "tolerance": 0}]})"),
            "axes[0].tolerance: must be > 0, got 0");
  EXPECT_NE(error_of(R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zzz", "frequency_hz": 3}}]})")
                .find("axes[0].initial_shaper.type"), std::string::npos);
  EXPECT_NE(error_of(R"({"axes": [{"node_id": 1, "initial_shaper": {"impulses": [{"time_s": 0, "amplitude": 0.3}]}}]})")
                .find("axes[0].initial_shaper"), std::string::npos);
  EXPECT_NE(error_of(R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zvddd", "frequency_hz": 0.5}}]})")
                .find("longer than bounds.duration_max_s"), std::string::npos);
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1}], "ring_capacity": 1000})"),
            "ring_capacity: must be a power of two, got 1000");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1}, {"node_id": 2}, {"node_id": 3}, {"node_id": 4},
      {"node_id": 5}], "ring_capacity": 4194304})"),
            "ring_capacity: 4194304 samples × 5 axes would take more than 1 GiB");
  EXPECT_EQ(error_of(R"({"axes": []})"), "axes: must be an array of 1 to 256 axes");
  EXPECT_EQ(error_of(R"([1, 2])"), "(root): must be an object, got array");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "swap": {"crossfade_s": -1}}]})"),
            "axes[0].swap.crossfade_s: must be >= 0, got -1");
  const std::string overflow = error_of(R"({"axes": [{"node_id": 1, "tolerance": 1e999}]})");
  EXPECT_FALSE(overflow.empty());
  std::printf("1e999: %s\n", overflow.c_str());
  EXPECT_EQ(error_of("").rfind("(root): not valid JSON", 0), 0u);
}

// Random bytes, truncations and byte flips of a valid configuration: never a crash, and
// every refusal says why.
TEST(PluginConfig, HostileInputIsRefusedWithoutCrashing) {
  std::mt19937_64 rng(42);
  const std::string full = kFull;
  std::size_t accepted = 0;
  auto check = [&](const std::string& text) {
    std::string error;
    const auto c = parse_config(text, &error);
    if (c) {
      ++accepted;
    } else {
      EXPECT_FALSE(error.empty());
    }
  };
  for (std::size_t n = 0; n <= full.size(); ++n) check(full.substr(0, n));
  for (int k = 0; k < 3000; ++k) {
    std::string t = full;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) t[rng() % t.size()] = static_cast<char>(rng() % 256);
    check(t);
  }
  for (int k = 0; k < 500; ++k) {
    std::string t(rng() % 300, '\0');
    for (char& ch : t) ch = static_cast<char>(rng() % 256);
    check(t);
  }
  check(std::string(100000, '['));
  check(std::string(100000, '{'));
  EXPECT_GE(accepted, 1u);  // the untruncated original
}

// Issue 15 row 3: amplitudes 1e6 and -999999 sum to 1 and were accepted (a 1-count step
// became a 1e6-count target); row 13: a 1 ns worker period burnt a quarter of a core.
TEST(PluginConfig, ImpulseAmplitudesTheStepOvershootAndTheWorkerPeriodAreBounded) {
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "initial_shaper": {"impulses": [
      {"time_s": 0, "amplitude": 1e6}, {"time_s": 0.01, "amplitude": -999999}]}}]})"),
            "axes[0].initial_shaper: impulse 0 has amplitude 1000000, beyond "
            "max_impulse_amplitude (2)");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "max_step_overshoot": 0.2, "initial_shaper":
      {"impulses": [{"time_s": 0, "amplitude": 1.5}, {"time_s": 0.01, "amplitude": -0.5}]}}]})"),
            "axes[0].initial_shaper: a unit step reaches 1.5 after impulse 0, beyond "
            "max_step_overshoot (0.2)");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1, "max_impulse_amplitude": 0.5}]})"),
            "axes[0].max_impulse_amplitude: must be >= 1, got 0.5");
  EXPECT_EQ(error_of(R"({"axes": [{"node_id": 1}], "worker_period_s": 1e-9})"),
            "worker_period_s: must be >= 0.0001, got 1e-09");
  // A specified-negative shaper within the bounds still loads.
  std::string error;
  const auto c = parse_config(R"({"axes": [{"node_id": 1, "initial_shaper": {"impulses": [
      {"time_s": 0, "amplitude": 1.0}, {"time_s": 0.05, "amplitude": -1.0},
      {"time_s": 0.1, "amplitude": 1.0}]}}]})", &error);
  EXPECT_TRUE(c.has_value()) << error;
  PluginConfig bad = *c;
  bad.axes[0].max_impulse_amplitude = 0.9;
  EXPECT_FALSE(bad.is_valid(&error));
}

}  // namespace
}  // namespace autoshaper::plugin
