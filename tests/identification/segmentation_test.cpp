#include <gtest/gtest.h>

#include <limits>

#include "autoshaper/identification/identify.hpp"
#include "autoshaper/identification/segmentation.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthMode;
using testing::SynthOptions;
using testing::synth_decay;
using testing::synth_recording;

TEST(DecaySegmenter, CutsOneWindowPerMoveFromMoveEndToNextMove) {
  SynthOptions o;
  const Recording rec = synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 3, 1.0);
  std::vector<RejectedWindow> rejected;
  const auto windows = segment_free_decays(rec, SegmentationOptions{}, &rejected);
  ASSERT_EQ(windows.size(), 3u);
  EXPECT_TRUE(rejected.empty());
  // The first move ramps from t = 0.1 s for 0.1 s: it ends at the sample t = 0.199 s.
  EXPECT_NEAR(windows[0].start_s, 0.199, 1e-9);
  EXPECT_EQ(windows[0].size(), 1000u);
  EXPECT_DOUBLE_EQ(windows[0].rest_position, 10.0);
  EXPECT_DOUBLE_EQ(windows[1].rest_position, 0.0);
  // The rest position is subtracted: the decay is about zero.
  EXPECT_LT(std::abs(windows[0].value.back()), 0.1);
}

TEST(DecaySegmenter, RejectsARestShorterThanTheMinimumWithItsStartTime) {
  SynthOptions o;
  const Recording rec = synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 2, 0.05);
  std::vector<RejectedWindow> rejected;
  const auto windows = segment_free_decays(rec, SegmentationOptions{}, &rejected);
  EXPECT_TRUE(windows.empty());
  ASSERT_EQ(rejected.size(), 2u);
  EXPECT_EQ(rejected[0].reason, RejectionReason::too_short);
  EXPECT_NEAR(rejected[0].start_s, 0.199, 1e-9);
}

TEST(DecaySegmenter, KeepsOnlyMaxWindowOfALongRest) {
  SynthOptions o;
  const Recording rec = synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 1, 10.0);
  SegmentationOptions so;
  so.max_window_s = 2.0;
  const auto windows = segment_free_decays(rec, so);
  ASSERT_EQ(windows.size(), 1u);
  EXPECT_EQ(windows[0].size(), 2000u);
  EXPECT_NEAR(windows[0].end_s - windows[0].start_s, 2.0, 1e-9);
}

// Issue 15 row 9: a rest whose timestamps do not advance is never max_window_s long, so one
// window held every sample of the log (52 MB for 66 MB). It is cut at max_window_samples.
TEST(DecaySegmenter, CutsAWindowWhoseTimeStandsStillAtMaxWindowSamples) {
  SegmentationOptions so;
  so.max_window_samples = 5000;
  DecaySegmenter seg(so);
  seg.push_target(0.0, 0.0);
  seg.push_target(0.001, 1.0);
  for (int k = 0; k < 200'000; ++k) seg.push_measured(0.5, 1.0 + 1e-3 * (k % 7));
  EXPECT_EQ(seg.windows_cut(), 1u);
  seg.push_target(0.6, 2.0);  // a second move: a new window, not cut
  for (int k = 0; k < 1000; ++k) seg.push_measured(0.6 + 1e-3 * k, 2.0);
  seg.finish();
  FreeDecay d;
  ASSERT_TRUE(seg.pop_window(d));
  EXPECT_EQ(d.size(), 5000u);
  ASSERT_TRUE(seg.pop_window(d));
  EXPECT_EQ(d.size(), 1000u);
  EXPECT_EQ(seg.windows_cut(), 1u);

  SegmentationOptions bad;
  bad.max_window_samples = bad.min_samples - 1;
  std::string error;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("max_window_samples"), std::string::npos) << error;
}

TEST(DecaySegmenter, IgnoresTheRestBeforeTheFirstMove) {
  DecaySegmenter seg;
  for (int k = 0; k < 2000; ++k) {
    seg.push_target(k * 1e-3, 5.0);
    seg.push_measured(k * 1e-3, 5.0);
  }
  seg.finish();
  FreeDecay d;
  EXPECT_FALSE(seg.pop_window(d));
  EXPECT_TRUE(seg.take_rejected().empty());
  EXPECT_EQ(seg.moves_seen(), 0u);
}

TEST(UniformRun, BreaksAtADroppedFrameButNotAtJitter) {
  SynthOptions o;
  o.jitter_s = 0.3e-3;
  FreeDecay d = synth_decay({}, o);
  // Drop the frame at index 600.
  d.time_s.erase(d.time_s.begin() + 600);
  d.value.erase(d.value.begin() + 600);
  const UniformRun run = longest_uniform_run(d.time_s);
  EXPECT_EQ(run.first, 0u);
  EXPECT_EQ(run.count, 600u);
  EXPECT_NEAR(run.sample_period_s, 1e-3, 2e-5);
}

TEST(UniformRun, BridgesShortGapsAtTheirGridTimesWhenAllowed) {
  SynthOptions o;
  o.jitter_s = 0.3e-3;
  o.drop_fraction = 0.1;
  o.noise_std = 0.0;
  const FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.0}}, o);
  const UniformRun strict = longest_uniform_run(d.time_s);
  EXPECT_LT(strict.grid_length, 100u);
  EXPECT_EQ(strict.filled, 0u);
  const UniformRun run = longest_uniform_run(d.time_s, 2);
  EXPECT_GT(run.grid_length, 500u);
  EXPECT_GT(run.filled, 30u);
  const std::vector<double> v = uniform_run_values(d.time_s, d.value, run);
  ASSERT_EQ(v.size(), run.grid_length);
  // Every grid value is near the true signal at its grid time (jitter and interpolation only).
  const long long k0 = std::llround((d.time_s[run.first] - d.start_s) / 1e-3);
  const FreeDecay truth = synth_decay({{20.0, 0.03, 1.0, 0.0}}, SynthOptions{.noise_std = 0.0});
  double worst = 0.0;
  for (std::size_t i = 0; i < v.size(); ++i)
    worst = std::max(worst, std::abs(v[i] - truth.value[static_cast<std::size_t>(k0) + i]));
  EXPECT_LT(worst, 0.05);
}

TEST(FreeDecayCheck, RejectsAClippedDecay) {
  SynthOptions o;
  FreeDecay d = synth_decay({{10.0, 0.02, 1.0, 0.0}}, o);
  for (double& v : d.value) v = std::min(v, 0.6);
  const auto r = check_free_decay(d, SegmentationOptions{});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->reason, RejectionReason::clipped);
}

// Found by fuzz_identify: an infinite time reached the grid index (UB converting inf to an
// integer); NaN samples went into the fit.
TEST(FreeDecayCheck, RejectsNonFiniteSamplesAndTimesGoingBack) {
  const FreeDecay clean = synth_decay({{10.0, 0.02, 1.0, 0.0}}, SynthOptions{});
  ASSERT_FALSE(check_free_decay(clean, SegmentationOptions{}));
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  for (int bad = 0; bad < 4; ++bad) {
    FreeDecay d = clean;
    if (bad == 0) d.value[200] = kNan;
    if (bad == 1) d.time_s[200] = kInf;
    if (bad == 2) std::swap(d.time_s[200], d.time_s[201]);
    if (bad == 3) d.start_s = kNan;
    const auto r = check_free_decay(d, SegmentationOptions{});
    ASSERT_TRUE(r) << bad;
    EXPECT_EQ(r->reason, RejectionReason::invalid_samples) << bad;
    EXPECT_FALSE(r->detail.empty());
    const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
    EXPECT_FALSE(e.confident()) << bad;
  }
}

TEST(FreeDecayCheck, RejectsADecayBeyondAKnownSaturationLimit) {
  SynthOptions o;
  o.rest_position = 100.0;
  FreeDecay d = synth_decay({{10.0, 0.02, 1.0, 0.0}}, o);
  SegmentationOptions so;
  so.saturation_max = 100.9;
  const auto r = check_free_decay(d, so);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->reason, RejectionReason::clipped);
}

TEST(FreeDecayCheck, RejectsAWindowWhoseVibrationGrows) {
  SynthOptions o;
  FreeDecay d = synth_decay({{20.0, 0.05, 1.0, 0.0}}, o);
  // A knock at 0.6 s.
  SynthOptions k = o;
  k.start_s = 0.6;
  k.duration_s = 0.4;
  k.noise_std = 0.0;
  const FreeDecay knock = synth_decay({{20.0, 0.05, 1.0, 0.0}}, k);
  for (std::size_t i = 0; i < knock.size(); ++i) d.value[600 + i] += knock.value[i];
  const auto r = check_free_decay(d, SegmentationOptions{});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->reason, RejectionReason::disturbed);
}

TEST(FreeDecayCheck, RejectsAWindowWithoutALongGapFreeRun) {
  SynthOptions o;
  FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.0}}, o);
  FreeDecay holes = d;
  holes.time_s.clear();
  holes.value.clear();
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (i % 30 >= 26) continue;  // four dropped frames every 30
    holes.time_s.push_back(d.time_s[i]);
    holes.value.push_back(d.value[i]);
  }
  const auto r = check_free_decay(holes, SegmentationOptions{});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->reason, RejectionReason::too_many_gaps);
}

TEST(FreeDecayCheck, DoesNotTakeQuantizedLightlyDampedPeaksForClipping) {
  for (const double amplitude : {15.0, 60.0, 300.0}) {
    SynthOptions o;
    o.quantization = 1.0;
    o.noise_std = 0.02;
    o.duration_s = 2.0;
    const FreeDecay d = synth_decay({{20.0, 0.002, amplitude, 0.0}}, o);
    const auto r = check_free_decay(d, SegmentationOptions{}, 1.0);
    EXPECT_FALSE(r) << amplitude << " counts: " << r->detail;
  }
}

TEST(FreeDecayCheck, RejectsAQuantizedDecayOnASaturationPlateau) {
  SynthOptions o;
  o.quantization = 1.0;
  o.noise_std = 0.3;
  const FreeDecay d = synth_decay({{10.0, 0.02, 500.0, 0.0}}, o);
  FreeDecay clipped = d;
  for (double& v : clipped.value) v = std::min(v, 300.0);
  const auto r = check_free_decay(clipped, SegmentationOptions{}, 1.0);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->reason, RejectionReason::clipped);
}

TEST(FreeDecayCheck, AcceptsACleanDecay) {
  SynthOptions o;
  o.quantization = 0.01;
  const FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.0}}, o);
  EXPECT_FALSE(check_free_decay(d, SegmentationOptions{}, 0.01));
}

TEST(Quantization, DetectsTheEncoderStep) {
  SynthOptions o;
  o.quantization = 0.25;
  o.noise_std = 0.3;
  const FreeDecay d = synth_decay({{20.0, 0.03, 5.0, 0.0}}, o);
  const auto q = detect_quantization_step(d.value);
  ASSERT_TRUE(q);
  EXPECT_DOUBLE_EQ(*q, 0.25);
  SynthOptions analog = o;
  analog.quantization = 0.0;
  EXPECT_FALSE(detect_quantization_step(synth_decay({{20.0, 0.03, 5.0, 0.0}}, analog).value));
}

TEST(SegmentationOptions, DefaultsAreValidAndBadValuesAreNamed) {
  std::string error;
  EXPECT_TRUE(SegmentationOptions{}.is_valid(&error)) << error;
  SegmentationOptions bad;
  bad.max_window_s = 0.05;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("max_window_s"), std::string::npos);
}

}  // namespace
}  // namespace autoshaper::identification
