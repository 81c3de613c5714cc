#include "autoshaper/identification/noise_model.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include "autoshaper/identification/identify.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthOptions;
using testing::synth_decay;

std::vector<double> ar_series(const std::vector<double>& phi, std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> e(0.0, 1.0);
  std::vector<double> x(n + 200, 0.0);
  for (std::size_t i = 0; i < x.size(); ++i) {
    double v = e(rng);
    for (std::size_t j = 0; j < phi.size() && j < i; ++j) v += phi[j] * x[i - 1 - j];
    x[i] = v;
  }
  return {x.begin() + 200, x.end()};  // past the start-up transient
}

ArNoise estimate_one(const std::vector<double>& x, std::size_t max_order = 4) {
  std::vector<std::uint8_t> h(x.size());
  for (std::size_t i = 0; i < h.size(); ++i) h[i] = static_cast<std::uint8_t>(std::min<std::size_t>(i, 255));
  const std::span<const double> xs(x);
  const std::span<const std::uint8_t> hs(h);
  return estimate_ar_noise(std::span(&xs, 1), std::span(&hs, 1), max_order);
}

TEST(ArNoise, EstimatesAr1AndAr2Coefficients) {
  const ArNoise a1 = estimate_one(ar_series({0.6}, 4000, 1));
  ASSERT_EQ(a1.order(), 1u);
  EXPECT_NEAR(a1.ar[0], 0.6, 0.04);
  EXPECT_NEAR(a1.innovation_variance, 1.0, 0.08);
  const ArNoise a2 = estimate_one(ar_series({0.9, -0.5}, 4000, 2));
  ASSERT_EQ(a2.order(), 2u);
  EXPECT_NEAR(a2.ar[0], 0.9, 0.04);
  EXPECT_NEAR(a2.ar[1], -0.5, 0.04);
}

TEST(ArNoise, BicKeepsWhiteNoiseWhite) {
  int white = 0;
  for (std::uint64_t seed = 0; seed < 50; ++seed) white += estimate_one(ar_series({}, 1000, 100 + seed)).white();
  EXPECT_GE(white, 45);
}

TEST(ArNoise, CoefficientsGiveTheStartPredictorsOfTheStationaryProcess) {
  const ArNoise n = ar_noise_from_coefficients({0.6});
  ASSERT_EQ(n.order(), 1u);
  EXPECT_TRUE(n.predictors[0].empty());
  EXPECT_NEAR(n.scale[0], 0.8, 1e-12);  // √(1 - φ²): the first sample's innovation scale
  EXPECT_NEAR(n.scale[1], 1.0, 1e-12);
  // AR(2): the order-1 predictor is the lag-1 autocorrelation φ1 / (1 - φ2).
  const ArNoise m = ar_noise_from_coefficients({0.9, -0.5});
  ASSERT_EQ(m.predictors[1].size(), 1u);
  EXPECT_NEAR(m.predictors[1][0], 0.9 / 1.5, 1e-12);
  // The estimate from data agrees with the model built from its own coefficients.
  const ArNoise e = estimate_one(ar_series({0.9, -0.5}, 4000, 3));
  const ArNoise f = ar_noise_from_coefficients(e.ar);
  ASSERT_EQ(e.order(), f.order());
  for (std::size_t j = 0; j <= e.order(); ++j) {
    EXPECT_NEAR(e.scale[j], f.scale[j], 1e-9);
    for (std::size_t l = 0; l < j; ++l) EXPECT_NEAR(e.predictors[j][l], f.predictors[j][l], 1e-9);
  }
}

TEST(ArNoise, WhiteningGivesUnitWhiteInnovationsAndRestartsAfterAGap) {
  const std::vector<double> x = ar_series({0.6}, 20000, 4);
  std::vector<double> t(x.size());
  for (std::size_t i = 0; i < t.size(); ++i) t[i] = 1e-3 * static_cast<double>(i) + (i >= 10000 ? 0.05 : 0.0);
  const std::vector<std::uint8_t> h = run_history(t);
  EXPECT_EQ(h[0], 0);
  EXPECT_EQ(h[1], 1);
  EXPECT_EQ(h[300], 255);
  EXPECT_EQ(h[10000], 0);  // the gap starts a new run
  EXPECT_EQ(h[10001], 1);
  const ArNoise n = ar_noise_from_coefficients({0.6});
  std::vector<double> w = x;
  whiten(n, h, w.data(), w.size());
  // Stationary AR(1) with unit innovations: variance 1/(1-φ²) = 1.5625; whitened: 1.
  double v = 0.0, c1 = 0.0;
  for (std::size_t i = 0; i < w.size(); ++i) {
    v += w[i] * w[i];
    if (i > 0) c1 += w[i] * w[i - 1];
  }
  v /= static_cast<double>(w.size());
  c1 /= static_cast<double>(w.size()) * v;
  EXPECT_NEAR(v, 1.5625 * 0.64, 0.05);  // the scale maps the innovations to the process variance
  EXPECT_LT(std::abs(c1), 0.03);
  EXPECT_DOUBLE_EQ(w[10000], 0.8 * x[10000]);  // first sample after the gap: scaled only
  // Strided: a column of a row-major matrix.
  std::vector<double> m(2 * 50, 0.0);
  for (std::size_t i = 0; i < 50; ++i) m[2 * i + 1] = x[i];
  whiten(n, h, m.data() + 1, 50, 2);
  for (std::size_t i = 0; i < 50; ++i) {
    EXPECT_DOUBLE_EQ(m[2 * i + 1], w[i]);
    EXPECT_EQ(m[2 * i], 0.0);
  }
}

// Coloured noise (AR(1), φ per sample): refused as "not white" before; now fitted by
// generalized least squares, with intervals that cover the truth.
TEST(EstimateDecay, IdentifiesAModeUnderColouredNoiseWithHonestIntervals) {
  constexpr double f0 = 20.37, z0 = 0.03;
  for (const double phi : {0.1, 0.6, 0.85}) {
    int confident = 0, coloured = 0, covered_f = 0, covered_z = 0;
    const int trials = 150;
    for (int k = 0; k < trials; ++k) {
      SynthOptions o;
      o.duration_s = 1.0;
      o.noise_std = 0.05;
      o.noise_ar1 = phi;
      o.seed = 5000 + static_cast<std::uint64_t>(k);
      const FreeDecay d = synth_decay({{f0, z0, 1.0, 0.1 * k}}, o);
      const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
      if (!e.confident()) continue;
      ++confident;
      coloured += !e.noise.white();
      const ModeEstimate& m = e.modes[0];
      covered_f += std::abs(m.frequency_hz - f0) <= 1.96 * m.frequency_std_hz;
      covered_z += std::abs(m.damping_ratio - z0) <= 1.96 * m.damping_ratio_std;
    }
    EXPECT_GE(confident, trials * 97 / 100) << "φ = " << phi;
    if (phi >= 0.6) {
      EXPECT_GE(coloured, confident * 9 / 10) << "φ = " << phi;
    }
    const double cf = static_cast<double>(covered_f) / confident;
    const double cz = static_cast<double>(covered_z) / confident;
    EXPECT_GE(cf, 0.90) << "φ = " << phi;
    EXPECT_LE(cf, 0.99) << "φ = " << phi;
    EXPECT_GE(cz, 0.90) << "φ = " << phi;
    EXPECT_LE(cz, 0.99) << "φ = " << phi;
  }
}

// The AR model must not explain a missed mode away: a second, decaying mode left out of the
// model still shows in the residual balance or is found by the residual search.
TEST(EstimateDecay, ColouredNoiseDoesNotHideASecondMode) {
  SynthOptions o;
  o.noise_std = 0.02;
  o.seed = 11;
  const FreeDecay d = synth_decay({{20.0, 0.02, 1.0, 0.2}, {47.0, 0.03, 0.4, 1.0}}, o);
  IdentificationOptions opt;
  opt.max_modes = 1;  // the model cannot hold the second mode
  const DecayEstimate e = estimate_decay(d, opt);
  EXPECT_FALSE(e.confident() && std::abs(e.modes[0].frequency_hz - 20.0) > 3 * e.modes[0].frequency_std_hz)
      << "a confident estimate biased by the missed mode";
  opt.max_modes = 3;
  const DecayEstimate both = estimate_decay(d, opt);
  ASSERT_TRUE(both.confident()) << both.rejection->detail;
  EXPECT_EQ(both.modes.size(), 2u);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

// A persistent floor vibration (50 Hz at 1 % of the mode's amplitude) does not decay: it stays in
// the model, reported apart, and the mode is identified beside it.
TEST(EstimateDecay, KeepsAPersistentFloorVibrationInTheModelAndReportsItApart) {
  int confident = 0, covered = 0, hum_found = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    SynthOptions o;
    o.duration_s = 2.0;
    o.noise_std = 0.001;
    o.hum_hz = 50.0;
    o.hum_amplitude = 0.01;
    o.seed = 300 + seed;
    const DecayEstimate e = estimate_decay(synth_decay({{10.0, 0.02, 1.0, 0.4}}, o), IdentificationOptions{});
    if (!e.confident()) {
      ADD_FAILURE() << "seed " << seed << ": " << e.rejection->detail;
      continue;
    }
    ++confident;
    ASSERT_EQ(e.modes.size(), 1u);
    covered += std::abs(e.modes[0].frequency_hz - 10.0) < 3 * e.modes[0].frequency_std_hz &&
               std::abs(e.modes[0].damping_ratio - 0.02) < 3 * e.modes[0].damping_ratio_std;
    for (const Disturbance& d : e.disturbances)
      hum_found += d.kind == ComponentKind::persistent && std::abs(d.frequency_hz() - 50.0) < 0.1 &&
                   std::abs(d.amplitude - 0.01) < 0.002;
  }
  EXPECT_EQ(confident, 20);
  EXPECT_GE(covered, 19);
  EXPECT_EQ(hum_found, confident);
}

// A servo loop without feedforward: the position error decays through a real pole at a few Hz,
// far larger than the 35 Hz mode beside it. The tail is a transient in the model, not a mode.
TEST(EstimateDecay, KeepsAServoTailInTheModelAndIdentifiesTheModeBesideIt) {
  int confident = 0, covered = 0, tail_found = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    SynthOptions o;
    o.duration_s = 1.0;
    o.noise_std = 0.002;
    o.tail_amplitude = 2.0;
    o.tail_rate_per_s = 2.0 * std::numbers::pi * 3.0;
    o.seed = 400 + seed;
    const DecayEstimate e = estimate_decay(synth_decay({{35.0, 0.03, 0.5, 1.1}}, o), IdentificationOptions{});
    if (!e.confident()) {
      ADD_FAILURE() << "seed " << seed << ": " << e.rejection->detail;
      continue;
    }
    ++confident;
    ASSERT_EQ(e.modes.size(), 1u) << e.modes[1].frequency_hz << " Hz, ζ " << e.modes[1].damping_ratio;
    covered += std::abs(e.modes[0].frequency_hz - 35.0) < 3 * e.modes[0].frequency_std_hz &&
               std::abs(e.modes[0].damping_ratio - 0.03) < 3 * e.modes[0].damping_ratio_std;
    for (const Disturbance& d : e.disturbances) tail_found += d.kind == ComponentKind::transient;
  }
  EXPECT_EQ(confident, 20);
  EXPECT_GE(covered, 19);
  EXPECT_GE(tail_found, confident);
}

// A weak servo tail (a real pole at 100/s, 3 % of the mode, as after a move with feedforward):
// under the pencil's singular-value threshold, but 30σ at its start. Without the search in the
// residual 17 of 40 windows were refused (not white); in the scenario library's clean baseline
// such a tail (real poles at 90/s and 315/s, 3 µm) was absorbed by AR(1-3) noise instead and
// put ζ 0.3 % low, z_ζ −8 to −13 on every seed. Found, it stays in the model as a transient.
TEST(EstimateDecay, FindsAWeakServoTailThatThePencilMisses) {
  constexpr int kTrials = 40;
  int confident = 0, within2 = 0, tail_found = 0;
  double z_sum = 0.0;
  for (int seed = 0; seed < kTrials; ++seed) {
    SynthOptions o;
    o.duration_s = 2.0;
    o.noise_std = 0.001;
    o.tail_amplitude = 0.03;
    o.tail_rate_per_s = 100.0;
    o.seed = 700 + static_cast<std::uint64_t>(seed);
    const DecayEstimate e = estimate_decay(synth_decay({{33.0, 0.03, 1.0, 0.7}}, o), IdentificationOptions{});
    if (!e.confident()) continue;
    ++confident;
    ASSERT_EQ(e.modes.size(), 1u);
    const double z = (e.modes[0].damping_ratio - 0.03) / e.modes[0].damping_ratio_std;
    z_sum += z;
    within2 += std::abs(z) < 2.0 && std::abs(e.modes[0].frequency_hz - 33.0) < 2.0 * e.modes[0].frequency_std_hz;
    for (const Disturbance& d : e.disturbances) tail_found += d.kind == ComponentKind::transient;
  }
  std::printf("weak tail: %d/%d confident, %d within 2σ (f and ζ), mean z_ζ %.2f, tail found %d\n",
              confident, kTrials, within2, z_sum / std::max(confident, 1), tail_found);
  EXPECT_EQ(confident, kTrials);
  EXPECT_GE(within2, kTrials * 85 / 100);
  EXPECT_LT(std::abs(z_sum / std::max(confident, 1)), 0.6);
  EXPECT_GE(tail_found, confident * 9 / 10);
}

TEST(EstimateDecay, IdentifiesThreeModesFourFifteenAndSixtyHertz) {
  SynthOptions o;
  o.duration_s = 3.0;
  o.noise_std = 0.002;
  o.seed = 21;
  const DecayEstimate e = estimate_decay(
      synth_decay({{4.0, 0.02, 1.0, 0.2}, {15.0, 0.03, 0.5, 1.0}, {60.0, 0.02, 0.2, 2.0}}, o),
      IdentificationOptions{});
  ASSERT_TRUE(e.confident()) << e.rejection->detail;
  ASSERT_EQ(e.modes.size(), 3u);
  std::vector<double> f;
  for (const auto& m : e.modes) f.push_back(m.frequency_hz);
  std::sort(f.begin(), f.end());
  EXPECT_NEAR(f[0], 4.0, 0.01 * 4.0);
  EXPECT_NEAR(f[1], 15.0, 0.01 * 15.0);
  EXPECT_NEAR(f[2], 60.0, 0.01 * 60.0);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

// Eight windows along 700 mm of travel; the mode's frequency rises linearly by `rise` towards
// the far end (a stiffness that changes along the axis).
// ζ rises by `damping_rise` (relative) likewise.
std::vector<FreeDecay> windows_along_the_travel(double rise, std::uint64_t seed, double damping_rise = 0.0) {
  std::vector<FreeDecay> d;
  for (int w = 0; w < 8; ++w) {
    SynthOptions o;
    o.duration_s = 1.5;
    o.noise_std = 0.005;
    o.rest_position = 100.0 * w;
    o.start_s = 3.0 * w;
    o.seed = seed + static_cast<std::uint64_t>(w);
    d.push_back(synth_decay({{20.0 * (1.0 + rise * w / 7.0), 0.02 * (1.0 + damping_rise * w / 7.0), 1.0, 0.3 * w}}, o));
  }
  return d;
}

TEST(Identify, AModeThatMovesWithThePositionIsReportedWithItsLawAndBand) {
  for (const double rise : {0.002, 0.15}) {
    SCOPED_TRACE(fmt::format("rise {}", rise));
    const IdentificationResult r = identify_decays(windows_along_the_travel(rise, 40), IdentificationOptions{});
    ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
    const ModeEstimate& m = r.modes[0];
    ASSERT_TRUE(m.position_dependent);
    const double slope = 20.0 * rise / 700.0;
    EXPECT_NEAR(m.position_slope_hz_per_unit, slope, 4 * m.position_slope_std_hz_per_unit);
    EXPECT_NEAR(m.band_lo_hz, 20.0, 4 * m.band_lo_std_hz + 1e-4);
    EXPECT_NEAR(m.band_hi_hz, 20.0 * (1 + rise), 4 * m.band_hi_std_hz + 1e-4);
    // The design band (±3σ) holds the frequency at both ends.
    EXPECT_LE(m.frequency_hz - 3 * m.frequency_std_hz, 20.0);
    EXPECT_GE(m.frequency_hz + 3 * m.frequency_std_hz, 20.0 * (1 + rise));
    EXPECT_NEAR(m.damping_ratio, 0.02, 4 * m.damping_ratio_std);
    // ζ does not move here: its line's slope is zero within its σ.
    EXPECT_NEAR(m.damping_slope_per_unit, 0.0, 4 * m.damping_slope_std_per_unit);
    EXPECT_EQ(r.windows_used, 8u);
  }
}

// The carriage's load changes the damping along the travel too (ζ 0.020 → 0.026): ζ gets its
// line, its band holds both ends, and the design's ζ ± 3σ covers the whole range, which the
// windows' weighted mean with its own σ (what was reported before) did not.
TEST(Identify, ADampingRatioThatMovesWithThePositionGetsItsLawToo) {
  const IdentificationResult r =
      identify_decays(windows_along_the_travel(0.15, 40, 0.3), IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  const ModeEstimate& m = r.modes[0];
  ASSERT_TRUE(m.position_dependent);
  EXPECT_NEAR(m.damping_slope_per_unit, 0.02 * 0.3 / 700.0, 4 * m.damping_slope_std_per_unit);
  EXPECT_GT(m.damping_slope_per_unit, 5 * m.damping_slope_std_per_unit);
  EXPECT_NEAR(m.damping_band_lo, 0.020, 4 * m.damping_band_lo_std);
  EXPECT_NEAR(m.damping_band_hi, 0.026, 4 * m.damping_band_hi_std);
  EXPECT_LE(m.damping_ratio - 3 * m.damping_ratio_std, 0.020);
  EXPECT_GE(m.damping_ratio + 3 * m.damping_ratio_std, 0.026);
  EXPECT_LT(m.damping_ratio_std, 0.003);  // not wider than the range needs
}

// Windows whose modes differ from move to move (each 0.05 % off, at random) far more than one
// window resolves (0.002 %): the mode's σ is widened by the windows' Birge ratio (about 25),
// which covers where the mode may be after the next move, but each window's own σ, honest
// about its own move, is not (a ratio of 1.2-2.5, on the scenario library, is the windows' own
// error and widens them too: bench_scenarios, position rows).
TEST(Identify, WindowsOfAModeThatChangesBetweenMovesKeepTheirOwnSigma) {
  std::mt19937_64 rng(8);
  std::normal_distribution<double> offset(0.0, 5e-4);
  std::vector<FreeDecay> d;
  std::vector<double> truth;
  for (int w = 0; w < 8; ++w) {
    SynthOptions o;
    o.duration_s = 1.5;
    o.noise_std = 0.005;
    o.start_s = 3.0 * w;
    o.seed = 70 + static_cast<std::uint64_t>(w);
    truth.push_back(20.0 * (1.0 + offset(rng)));
    d.push_back(synth_decay({{truth.back(), 0.02, 1.0, 0.3 * w}}, o));
  }
  const IdentificationResult r = identify_decays(d, IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  ASSERT_EQ(r.window_estimates.size(), 8u);
  double mean = 0.0;
  for (const double f : truth) mean += f / 8.0;
  EXPECT_NEAR(r.modes[0].frequency_hz, mean, 3 * r.modes[0].frequency_std_hz);
  int within = 0;
  for (std::size_t w = 0; w < 8; ++w) {
    ASSERT_EQ(r.window_estimates[w].modes.size(), 1u);
    const ModeEstimate& m = r.window_estimates[w].modes[0];
    if (std::abs(m.frequency_hz - truth[w]) < 3 * m.frequency_std_hz) ++within;
    EXPECT_LT(m.frequency_std_hz, r.modes[0].frequency_std_hz / 5) << "window " << w;
  }
  EXPECT_GE(within, 7);
}

TEST(Identify, AModeThatStaysPutHasNoPositionLaw) {
  const IdentificationResult r = identify_decays(windows_along_the_travel(0.0, 60), IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  EXPECT_FALSE(r.modes[0].position_dependent);
  EXPECT_NEAR(r.modes[0].frequency_hz, 20.0, 4 * r.modes[0].frequency_std_hz);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

// Backlash, friction, a mode that changes a little from move to move: the windows scatter far
// more than each one's σ. The joint estimate's σ follows that scatter (Birge ratio), so the
// truth of the machine (the mean over its moves) stays within a few σ.
TEST(Identify, WidensTheJointSigmaWhenWindowsScatterBeyondTheirOwnSigma) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> wobble(0.0, 0.003);
  std::vector<FreeDecay> d;
  double mean_f = 0.0;
  for (int w = 0; w < 8; ++w) {
    SynthOptions o;
    o.duration_s = 1.5;
    o.noise_std = 0.005;
    o.rest_position = 10.0 * (w % 2);
    o.start_s = 3.0 * w;
    o.seed = 900 + static_cast<std::uint64_t>(w);
    const double f = 20.0 * (1.0 + wobble(rng));
    mean_f += f / 8.0;
    d.push_back(synth_decay({{f, 0.02, 1.0, 0.3 * w}}, o));
  }
  const IdentificationResult r = identify_decays(d, IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  const ModeEstimate& m = r.modes[0];
  EXPECT_LT(std::abs(m.frequency_hz - mean_f), 3.0 * m.frequency_std_hz)
      << m.frequency_hz << " ± " << m.frequency_std_hz << " vs " << mean_f;
  bool noted = false;
  for (const auto& n : r.notes) noted |= n.find("widened") != std::string::npos;
  EXPECT_TRUE(noted);
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

// Moves back and forth between two ends of the travel whose frequencies differ by 15 %: the
// frequency clusters split in two; they are one mode with a law, not a majority and a minority
// (which would leave one end's frequency, confident, for the whole axis).
TEST(Identify, TwoEndsOfTheTravelFifteenPercentApartAreOneModeWithABand) {
  std::vector<FreeDecay> d;
  for (int w = 0; w < 8; ++w) {
    SynthOptions o;
    o.duration_s = 1.5;
    o.noise_std = 0.005;
    o.rest_position = w % 2 ? 100.0 : 0.0;
    o.start_s = 3.0 * w;
    o.seed = 1200 + static_cast<std::uint64_t>(w);
    d.push_back(synth_decay({{w % 2 ? 23.0 : 20.0, 0.02, 1.0, 0.3 * w}}, o));
  }
  const IdentificationResult r = identify_decays(d, IdentificationOptions{});
  ASSERT_TRUE(r.confident()) << r.no_confidence_reason;
  ASSERT_EQ(r.modes.size(), 1u);
  const ModeEstimate& m = r.modes[0];
  EXPECT_TRUE(m.position_dependent);
  EXPECT_LE(m.frequency_hz - 3 * m.frequency_std_hz, 20.0);
  EXPECT_GE(m.frequency_hz + 3 * m.frequency_std_hz, 23.0);
  EXPECT_EQ(r.windows_used, 8u);
  // No joint model: the plots get each kept window with its own fit.
  ASSERT_FALSE(r.fits.empty());
  EXPECT_FALSE(r.fits[0].modes.empty());
  EXPECT_FALSE(r.fits[0].decay.time_s.empty());
}

}  // namespace
}  // namespace autoshaper::identification
