#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "autoshaper/identification/crlb.hpp"
#include "autoshaper/identification/identify.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthMode;
using testing::SynthOptions;
using testing::synth_decay;
using testing::synth_recording;

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// |estimate - truth| in standard deviations of the estimate.
double z_score(double est, double truth, double std) { return std::abs(est - truth) / std; }

TEST(EstimateDecay, RecoversOneModeWithJitterAndDroppedFrames) {
  SynthOptions o;
  o.noise_std = 0.02;
  o.jitter_s = 0.3e-3;
  o.drop_fraction = 0.1;
  o.seed = 7;
  const FreeDecay d = synth_decay({{20.37, 0.03, 1.0, 0.5}}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  ASSERT_EQ(e.modes.size(), 1u);
  EXPECT_LT(z_score(e.modes[0].frequency_hz, 20.37, e.modes[0].frequency_std_hz), 4.0);
  EXPECT_LT(z_score(e.modes[0].damping_ratio, 0.03, e.modes[0].damping_ratio_std), 4.0);
  EXPECT_LT(e.modes[0].frequency_std_hz, 0.01);
  EXPECT_NEAR(e.modes[0].amplitude, 1.0, 0.05);
}

// A window whose first samples are followed by a long hole (the plugin's worker fell behind
// and the ring lost 0.53 s): only the stretch after it is fitted, not a fit through the hole
// that is free to slip cycles there. Here a fit through it happens to hold (z < 4 on all 10
// seeds without the cut); the soak test's window did not (12.54 ± 0.05 Hz from an 11 Hz mode,
// in 1-2 of 4 runs under load; 0 of 4 with the cut): the regression check is that test.
TEST(EstimateDecay, FitsNoModeThroughALongHoleAfterTheFirstSamples) {
  int confident = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    SynthOptions o;
    o.noise_std = 0.02;
    o.duration_s = 1.31;
    o.seed = seed;
    FreeDecay d = synth_decay({{11.0, 0.05, 4.0, 0.5}}, o);
    d.time_s.erase(d.time_s.begin() + 13, d.time_s.begin() + 539);
    d.value.erase(d.value.begin() + 13, d.value.begin() + 539);
    const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
    if (!e.confident()) continue;  // refusing is safe; a wrong confident estimate is not
    ++confident;
    ASSERT_FALSE(e.modes.empty());
    EXPECT_LT(z_score(e.modes[0].frequency_hz, 11.0, e.modes[0].frequency_std_hz), 4.0)
        << "seed " << seed << ": " << e.modes[0].frequency_hz << " ± " << e.modes[0].frequency_std_hz;
    EXPECT_GT(e.fit.decay.time_s.front(), d.time_s[12]) << "the head before the hole is left out";
  }
  EXPECT_GE(confident, 8) << "the stretch after the hole holds the mode";
}

TEST(EstimateDecay, RecoversTwoModesOrderedByContribution) {
  SynthOptions o;
  o.noise_std = 0.01;
  o.seed = 3;
  const FreeDecay d = synth_decay({{47.0, 0.02, 0.4, 1.0}, {20.0, 0.03, 1.0, 0.0}}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  ASSERT_EQ(e.modes.size(), 2u);
  EXPECT_NEAR(e.modes[0].frequency_hz, 20.0, 5.0 * e.modes[0].frequency_std_hz);
  EXPECT_NEAR(e.modes[1].frequency_hz, 47.0, 5.0 * e.modes[1].frequency_std_hz);
  EXPECT_NEAR(e.modes[0].damping_ratio, 0.03, 5.0 * e.modes[0].damping_ratio_std);
  EXPECT_NEAR(e.modes[1].damping_ratio, 0.02, 5.0 * e.modes[1].damping_ratio_std);
  EXPECT_GT(e.modes[0].contribution, e.modes[1].contribution);
}

TEST(EstimateDecay, RecoversAModeUnderOffsetAndDrift) {
  SynthOptions o;
  o.noise_std = 0.01;
  o.offset = 0.7;
  o.drift_per_s = 0.2;
  const FreeDecay d = synth_decay({{15.0, 0.05, 1.0, 0.0}}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  EXPECT_LT(z_score(e.modes[0].frequency_hz, 15.0, e.modes[0].frequency_std_hz), 4.0);
  EXPECT_LT(z_score(e.modes[0].damping_ratio, 0.05, e.modes[0].damping_ratio_std), 4.0);
  EXPECT_NEAR(e.fit.coefficients.offset, 0.7, 0.01);
  EXPECT_NEAR(e.fit.coefficients.drift, 0.2, 0.02);
}

TEST(EstimateDecay, WidensTheUncertaintyWhenQuantizationDominates) {
  // 8 counts of amplitude, 0.02 count of analog noise.
  SynthOptions o;
  o.noise_std = 0.02;
  o.quantization = 1.0;
  const FreeDecay d = synth_decay({{20.37, 0.03, 8.0, 0.5}}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  EXPECT_TRUE(e.quantization_limited);
  EXPECT_DOUBLE_EQ(e.quantization_step, 1.0);
  EXPECT_GT(e.uncertainty_widening, 2.0);
  EXPECT_LT(z_score(e.modes[0].frequency_hz, 20.37, e.modes[0].frequency_std_hz), 4.0);
  EXPECT_LT(z_score(e.modes[0].damping_ratio, 0.03, e.modes[0].damping_ratio_std), 4.0);
}

// Rounding at 8 counts biases ζ by ~3 reported standard deviations: unwidened intervals would
// almost never cover the truth; the widened ones must.
TEST(EstimateDecay, WidenedIntervalsCoverTheTruthUnderQuantization) {
  int covered = 0;
  int covered_raw = 0;
  const int trials = 100;
  for (int k = 0; k < trials; ++k) {
    SynthOptions o;
    o.noise_std = 0.02;
    o.quantization = 1.0;
    o.seed = 300 + static_cast<std::uint64_t>(k);
    const DecayEstimate e =
        estimate_decay(synth_decay({{20.37, 0.03, 8.0, 0.37 * k}}, o), IdentificationOptions{});
    ASSERT_TRUE(e.confident());
    const double z = z_score(e.modes[0].damping_ratio, 0.03, e.modes[0].damping_ratio_std);
    covered += z <= 1.96;
    covered_raw += z * e.uncertainty_widening <= 1.96;
  }
  EXPECT_GE(covered, 90);
  EXPECT_LE(covered_raw, 50);
}

TEST(EstimateDecay, DoesNotWidenWhenAnalogNoiseDithersTheCounts) {
  SynthOptions o;
  o.noise_std = 0.6;
  o.quantization = 1.0;
  const FreeDecay d = synth_decay({{20.37, 0.03, 30.0, 0.5}}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  EXPECT_FALSE(e.quantization_limited);
  EXPECT_DOUBLE_EQ(e.uncertainty_widening, 1.0);
}

// Over many noisy trials the reported 95 % intervals must cover the truth 93-97 % of the time.
TEST(EstimateDecay, CovarianceIsHonestOverManyTrials) {
  const int trials = 1200;
  int covered_f = 0;
  int covered_z = 0;
  int confident = 0;
  for (int k = 0; k < trials; ++k) {
    SynthOptions o;
    o.duration_s = 0.5;
    o.noise_std = 0.1;  // A/σ = 10
    o.seed = 1000 + static_cast<std::uint64_t>(k);
    const FreeDecay d = synth_decay({{20.37, 0.03, 1.0, 0.1 * k}}, o);
    const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
    if (!e.confident()) continue;
    ++confident;
    covered_f += z_score(e.modes[0].frequency_hz, 20.37, e.modes[0].frequency_std_hz) <= 1.96;
    covered_z += z_score(e.modes[0].damping_ratio, 0.03, e.modes[0].damping_ratio_std) <= 1.96;
  }
  ASSERT_GE(confident, trials * 98 / 100);
  const double cf = static_cast<double>(covered_f) / confident;
  const double cz = static_cast<double>(covered_z) / confident;
  EXPECT_GE(cf, 0.93);
  EXPECT_LE(cf, 0.97);
  EXPECT_GE(cz, 0.93);
  EXPECT_LE(cz, 0.97);
}

TEST(EstimateDecay, ReportedStdIsNearTheCramerRaoBound) {
  SynthOptions o;
  o.noise_std = 0.05;
  const SynthMode m{20.37, 0.03, 1.0, 0.5};
  const FreeDecay d = synth_decay({m}, o);
  const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
  ASSERT_TRUE(e.confident());
  std::vector<double> tau;
  for (const double t : d.time_s) tau.push_back(t - d.start_s);
  const CrlbResult b = crlb_damped_sinusoid(
      tau, DampedSinusoid::from_mode(kTwoPi * m.frequency_hz, m.damping_ratio, 1.0, 0.5), 0.05);
  // The fit adds a drift term: a little above the bound, never below.
  EXPECT_GT(e.modes[0].frequency_std_hz / b.frequency_std_hz(), 0.9);
  EXPECT_LT(e.modes[0].frequency_std_hz / b.frequency_std_hz(), 1.2);
  EXPECT_GT(e.modes[0].damping_ratio_std / b.damping_ratio_std(), 0.9);
  EXPECT_LT(e.modes[0].damping_ratio_std / b.damping_ratio_std(), 1.2);
}

TEST(EstimateDecay, NoConfidentEstimateOnPureNoise) {
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    SynthOptions o;
    o.noise_std = 1.0;
    o.seed = seed;
    o.drift_per_s = seed % 2 ? 0.0 : 0.3;
    const DecayEstimate e = estimate_decay(synth_decay({}, o), IdentificationOptions{});
    EXPECT_FALSE(e.confident()) << "seed " << seed << ": " << e.modes[0].frequency_hz << " Hz";
    ASSERT_TRUE(e.rejection);
  }
}

TEST(EstimateDecay, RefusesAWindowWithFewerThanTwoCycles) {
  SynthOptions o;
  o.duration_s = 0.15;  // 1.5 cycles of 10 Hz
  o.noise_std = 0.001;
  const DecayEstimate e = estimate_decay(synth_decay({{10.0, 0.02, 1.0, 0.0}}, o),
                                         IdentificationOptions{});
  ASSERT_FALSE(e.confident());
  EXPECT_EQ(e.rejection->reason, RejectionReason::low_confidence);
  EXPECT_NE(e.rejection->detail.find("cycles"), std::string::npos) << e.rejection->detail;
}

TEST(EstimateDecay, RefusesAModeDampedBeyondTheGate) {
  SynthOptions o;
  o.noise_std = 0.001;
  const DecayEstimate e = estimate_decay(synth_decay({{30.0, 0.6, 1.0, 0.0}}, o),
                                         IdentificationOptions{});
  EXPECT_FALSE(e.confident());
}

TEST(EstimateDecay, RejectsAWindowWithoutOscillation) {
  SynthOptions o;
  o.noise_std = 0.01;
  o.drift_per_s = 0.5;
  const DecayEstimate e = estimate_decay(synth_decay({}, o), IdentificationOptions{});
  ASSERT_FALSE(e.confident());
  EXPECT_EQ(e.rejection->reason, RejectionReason::no_oscillation) << e.rejection->detail;
}

TEST(Identify, RecordingGivesModesWindowsUsedAndRejections) {
  SynthOptions o;
  o.noise_std = 0.01;
  o.jitter_s = 0.2e-3;
  Recording rec = synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 4, 1.0);
  // One extra move whose rest is too short, at the end.
  double t = rec.target.time_s.back();
  for (int k = 1; k <= 60; ++k) {
    rec.target.push_back(t + k * 1e-3, k < 10 ? 10.0 * k / 10.0 : 10.0);
    rec.measured.push_back(t + k * 1e-3, k < 10 ? 10.0 * k / 10.0 : 10.0);
  }
  const IdentificationResult r = identify(rec);
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_EQ(r.windows_used, 4u);
  EXPECT_NEAR(r.modes[0].frequency_hz, 20.0, 4.0 * r.modes[0].frequency_std_hz);
  EXPECT_NEAR(r.modes[0].damping_ratio, 0.03, 4.0 * r.modes[0].damping_ratio_std);
  ASSERT_EQ(r.windows_rejected.size(), 1u);
  EXPECT_EQ(r.windows_rejected[0].reason, RejectionReason::too_short);
  EXPECT_EQ(r.fits.size(), 4u);
  // The fitted model follows the data.
  const FittedWindow& f = r.fits[0];
  EXPECT_NEAR(f.model(f.decay.time_s[10]), f.decay.value[10] + f.decay.rest_position, 0.05);
}

TEST(Identify, JointFitIsTighterThanOneWindow) {
  SynthOptions o;
  o.noise_std = 0.05;
  const Recording rec = synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 4, 1.0);
  const IdentificationResult all = identify(rec);
  IdentificationOptions one;
  one.max_windows_in_fit = 1;
  const IdentificationResult single = identify(rec, one);
  ASSERT_TRUE(all.confident() && single.confident());
  EXPECT_LT(all.modes[0].frequency_std_hz, 0.7 * single.modes[0].frequency_std_hz);
  EXPECT_EQ(single.windows_used, 1u);
  EXPECT_FALSE(single.notes.empty());
}

TEST(Identify, SaysWhyWhenTheTargetNeverMoves) {
  Recording rec;
  for (int k = 0; k < 3000; ++k) {
    rec.target.push_back(k * 1e-3, 1.0);
    rec.measured.push_back(k * 1e-3, 1.0);
  }
  const IdentificationResult r = identify(rec);
  EXPECT_FALSE(r.confident());
  EXPECT_NE(r.no_confidence_reason.find("no moves"), std::string::npos) << r.no_confidence_reason;
}

TEST(Identify, NoConfidentEstimateFromMovesWithoutVibration) {
  SynthOptions o;
  o.noise_std = 0.01;
  const IdentificationResult r = identify(synth_recording({}, o, 3, 1.0));
  EXPECT_FALSE(r.confident());
  EXPECT_EQ(r.windows_rejected.size(), 3u);
  EXPECT_NE(r.no_confidence_reason.find("no_oscillation"), std::string::npos)
      << r.no_confidence_reason;
}

TEST(Identify, DropsAWindowThatDisagreesWithTheOthers) {
  SynthOptions o;
  o.noise_std = 0.01;
  std::vector<FreeDecay> decays;
  for (int k = 0; k < 5; ++k) {
    o.start_s = 2.0 * k;
    o.seed = 10 + static_cast<std::uint64_t>(k);
    const double f = k == 3 ? 26.0 : 20.0;  // one move with a different payload
    decays.push_back(synth_decay({{f, 0.03, 1.0, 0.0}}, o));
  }
  const IdentificationResult r = identify_decays(decays, IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  EXPECT_EQ(r.windows_used, 4u);
  ASSERT_EQ(r.windows_rejected.size(), 1u);
  EXPECT_EQ(r.windows_rejected[0].reason, RejectionReason::inconsistent);
  EXPECT_DOUBLE_EQ(r.windows_rejected[0].start_s, 6.0);
}

// Issue 15 row 9: 100k short moves kept 100k rejections (129 MB, 15 MB of JSON). Every one
// is counted; the details of the earliest max_rejected_windows_kept are kept.
TEST(Identify, CountsEveryRejectedWindowAndKeepsTheDetailsOfTheFirstOnes) {
  IdentificationOptions options;
  options.max_rejected_windows_kept = 25;
  StreamingIdentifier id(options);
  double t = 0.0;
  for (int move = 0; move < 3000; ++move) {
    // 50 ms rests: reported (>= 20 ms), too short (< 100 ms).
    for (int k = 0; k < 50; ++k, t += 1e-3) {
      id.push_target(t, static_cast<double>(move % 2));
      id.push_measured(t, static_cast<double>(move % 2));
    }
  }
  const IdentificationResult r = id.finish();
  EXPECT_FALSE(r.confident());
  EXPECT_EQ(r.windows_rejected_total, 2999u);
  EXPECT_EQ(r.rejections_by_reason[static_cast<std::size_t>(RejectionReason::too_short)], 2999u);
  ASSERT_EQ(r.windows_rejected.size(), 25u);
  for (std::size_t i = 1; i < r.windows_rejected.size(); ++i)
    EXPECT_LT(r.windows_rejected[i - 1].start_s, r.windows_rejected[i].start_s);
  EXPECT_NEAR(r.windows_rejected.front().start_s, 0.05, 1e-9);  // the first ones, in time order
  EXPECT_NE(r.no_confidence_reason.find("2999 windows: 2999 too_short"), std::string::npos)
      << r.no_confidence_reason;
  bool said = false;
  for (const std::string& n : r.notes) said |= n.find("2974 left out") != std::string::npos;
  EXPECT_TRUE(said);

  // Later rejections earlier in time (inconsistent windows found at the end) replace later ones.
  RejectionLog log(2);
  log.add({3.0, RejectionReason::too_short, "c"});
  log.add({2.0, RejectionReason::too_short, "b"});
  log.add({5.0, RejectionReason::clipped, "e"});
  log.add({1.0, RejectionReason::inconsistent, "a"});
  EXPECT_EQ(log.total(), 4u);
  EXPECT_EQ(log.left_out(), 2u);
  EXPECT_EQ(log.count(RejectionReason::too_short), 2u);
  EXPECT_EQ(log.earliest()->detail, "a");
  const std::vector<RejectedWindow> kept = log.take_kept();
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].detail, "a");
  EXPECT_EQ(kept[1].detail, "b");
}

TEST(IdentificationOptions, DefaultsAreValidAndErrorsNameTheField) {
  std::string error;
  EXPECT_TRUE(IdentificationOptions{}.is_valid(&error)) << error;
  IdentificationOptions bad;
  bad.max_modes = 0;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("max_modes"), std::string::npos);
  bad = IdentificationOptions{};
  bad.confidence.max_damping_ratio = 1.5;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("max_damping_ratio"), std::string::npos);
  EXPECT_THROW(StreamingIdentifier{bad}, shaping::InvalidArgument);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

TEST(StreamingIdentifier, KeepsAtMostMaxWindowsOfSamples) {
  testing::SynthOptions o;
  o.noise_std = 0.02;
  const Recording rec = testing::synth_recording({{20.0, 0.03, 0.5, 0.0}}, o, 12, 0.8);
  IdentificationOptions opt;
  opt.max_windows_in_fit = 3;
  StreamingIdentifier id(opt);
  for (std::size_t i = 0; i < rec.target.size(); ++i) {
    id.push_target(rec.target.time_s[i], rec.target.value[i]);
    id.push_measured(rec.measured.time_s[i], rec.measured.value[i]);
  }
  const IdentificationResult r = id.finish();
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  EXPECT_EQ(r.windows_seen, 12u);
  EXPECT_EQ(r.windows_used, 3u);
  EXPECT_EQ(r.fits.size(), 3u);
  EXPECT_NEAR(r.modes[0].frequency_hz, 20.0, 4.0 * r.modes[0].frequency_std_hz);
}

TEST(Identify, UsesTheSecondarySignalWhenAsked) {
  testing::SynthOptions o;
  o.noise_std = 0.01;
  Recording rec = testing::synth_recording({}, o, 3, 1.0);  // no vibration in `measured`
  const Recording vib = testing::synth_recording({{30.0, 0.02, 0.5, 0.0}}, o, 3, 1.0);
  rec.secondary = vib.measured;
  EXPECT_FALSE(identify(rec).confident());
  IdentificationOptions opt;
  opt.signal = Signal::secondary;
  const IdentificationResult r = identify(rec, opt);
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  EXPECT_NEAR(r.modes[0].frequency_hz, 30.0, 0.05);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

TEST(Identify, RecoversTwoModesJointlyFromThreeWindowsWithJitterAndGaps) {
  std::vector<FreeDecay> decays;
  for (int k = 0; k < 3; ++k) {
    testing::SynthOptions o;
    o.duration_s = 2.0;
    o.noise_std = 0.02;
    o.jitter_s = 0.3e-3;
    o.drop_fraction = 0.1;
    o.start_s = 3.0 * k;
    o.seed = 60 + static_cast<std::uint64_t>(k);
    decays.push_back(testing::synth_decay({{20.0, 0.03, 1.0, 0.3 * k}, {47.0, 0.02, 0.4, 1.0 + k}}, o));
  }
  const IdentificationResult r = identify_decays(decays, IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  ASSERT_EQ(r.modes.size(), 2u);
  EXPECT_EQ(r.windows_used, 3u);
  EXPECT_NEAR(r.modes[0].frequency_hz, 20.0, 4.0 * r.modes[0].frequency_std_hz);
  EXPECT_NEAR(r.modes[1].frequency_hz, 47.0, 4.0 * r.modes[1].frequency_std_hz);
  EXPECT_NEAR(r.modes[0].damping_ratio, 0.03, 4.0 * r.modes[0].damping_ratio_std);
  EXPECT_NEAR(r.modes[1].damping_ratio, 0.02, 4.0 * r.modes[1].damping_ratio_std);
  EXPECT_NEAR(r.modes[1].amplitude, 0.4, 0.02);
}

}  // namespace
}  // namespace autoshaper::identification

#include <sstream>

#include "autoshaper/identification/csv_reader.hpp"

namespace autoshaper::identification {
namespace {

TEST(EstimateDecay, NoConfidentEstimateOnPureNoiseForShortAndLongWindows) {
  for (const double duration : {0.25, 4.0}) {
    for (std::uint64_t seed = 1; seed <= 15; ++seed) {
      testing::SynthOptions o;
      o.noise_std = 1.0;
      o.duration_s = duration;
      o.seed = 500 + seed;
      const DecayEstimate e = estimate_decay(testing::synth_decay({}, o), IdentificationOptions{});
      EXPECT_FALSE(e.confident()) << duration << " s, seed " << seed;
    }
  }
}

TEST(Identify, CsvRecordingStreamsThroughTheIdentifier) {
  testing::SynthOptions o;
  o.noise_std = 0.01;
  const Recording rec = testing::synth_recording({{25.0, 0.04, 0.5, 0.0}}, o, 3, 1.0);
  std::ostringstream csv;
  csv << "time_s,target,measured\n";
  for (std::size_t i = 0; i < rec.target.size(); ++i) {
    csv << fmt::format("{:.6f},{:.9g},{:.9g}\n", rec.target.time_s[i], rec.target.value[i],
                       rec.measured.value[i]);
    if (i == 500) csv << "0.5,oops\n";  // a malformed line in the middle
  }
  std::istringstream in(csv.str());
  CsvReader reader(in);
  StreamingIdentifier id;
  CsvRow row;
  while (reader.next(row)) {
    id.push_target(row.time_s, row.target);
    id.push_measured(row.time_s, row.measured);
  }
  const IdentificationResult r = id.finish();
  EXPECT_EQ(reader.skipped_lines(), 1u);
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  EXPECT_EQ(r.windows_used, 3u);
  EXPECT_NEAR(r.modes[0].frequency_hz, 25.0, 4.0 * r.modes[0].frequency_std_hz);
  EXPECT_NEAR(r.modes[0].damping_ratio, 0.04, 4.0 * r.modes[0].damping_ratio_std);
}

}  // namespace
}  // namespace autoshaper::identification
