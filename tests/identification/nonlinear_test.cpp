// Amplitude-dependent (hardening / softening) modes: the phase-chirp refit of a window whose
// linear fit fails only the residual checks (identify.hpp, ConfidenceOptions::max_band_ratio).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "autoshaper/identification/identify.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthMode;
using testing::SynthOptions;
using testing::synth_decay;

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Instantaneous damped frequency of a chirped synthetic mode at τ: ω_d + 2σβ e^{-2στ}.
double instantaneous_hz(const SynthMode& m, double tau) {
  const double wn = kTwoPi * m.frequency_hz;
  const double sigma = m.damping_ratio * wn;
  const double wd = wn * std::sqrt(1.0 - m.damping_ratio * m.damping_ratio);
  return (wd + 2.0 * sigma * m.chirp_rad * std::exp(-2.0 * sigma * tau)) / kTwoPi;
}

IdentificationOptions linear_only() {
  IdentificationOptions o;
  o.confidence.fit_amplitude_dependence = false;
  return o;
}

// Hardening (β > 0) and softening (β < 0) of ±3 % and ±6 % at the start of a 2 s window of a
// 5 Hz mode (ζ = 0.02: the chirp spreads over the window, as on the plant of
// tests/plugin/measurement_faults_test.cpp) at the noise of the other tests: the linear model is
// refused (not white) or takes the ring for a close pair, the chirped refit is confident (in all
// but at most 2 of 20 trials, where the pair fits as well), β lies within ±3σ of the truth in nearly all trials, the band holds the true
// instantaneous frequency at both ends of the window (±3σ), and the design frequency lies in
// the band.
TEST(AmplitudeDependentMode, RecoversTheChirpAndABandThatHoldsTheTrueFrequencies) {
  // 2σβ = x ω_d: β = x √(1-ζ²) / (2ζ) ≈ 25x.
  for (const double beta : {0.75, -0.75, 1.5, -1.5}) {
    SCOPED_TRACE(beta);
    int beta_covered = 0, band_covered = 0, pairs = 0;
    constexpr int kTrials = 20;
    for (int seed = 1; seed <= kTrials; ++seed) {
      SynthOptions o;
      o.noise_std = 0.01;
      o.duration_s = 2.0;
      o.seed = static_cast<std::uint64_t>(seed);
      const SynthMode truth{5.0, 0.02, 1.0, 0.4, beta};
      const FreeDecay d = synth_decay({truth}, o);
      // The linear model is refused, or needs a second, quickly fading mode beside the first
      // (the pair that APairThatIsOneHardeningModeIsReportedAsThatMode is about).
      const DecayEstimate lin = estimate_decay(d, linear_only());
      if (lin.confident()) {
        ASSERT_EQ(lin.modes.size(), 2u) << "seed " << seed;
        EXPECT_GT(lin.modes[1].damping_ratio, 2.0 * lin.modes[0].damping_ratio) << "seed " << seed;
      } else {
        EXPECT_NE(lin.rejection->detail.find("not white"), std::string::npos) << lin.rejection->detail;
      }
      const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
      ASSERT_TRUE(e.confident()) << "seed " << seed << ": " << e.rejection->detail;
      if (e.modes.size() == 2 && !e.modes[0].amplitude_dependent) {
        // The pair fitted as well as the chirp in its place (seed 15 at β = 0.75: residual
        // 0.19883 against 0.19894): the data cannot tell them apart. The pair is close and
        // covers the ring's band too.
        ++pairs;
        EXPECT_LT(std::abs(std::log(e.modes[1].frequency_hz / e.modes[0].frequency_hz)), 0.05) << "seed " << seed;
        continue;
      }
      ASSERT_EQ(e.modes.size(), 1u) << "seed " << seed;
      const ModeEstimate& m = e.modes[0];
      ASSERT_TRUE(m.amplitude_dependent);
      ASSERT_GT(m.chirp_std_rad, 0.0);
      if (std::abs(m.chirp_rad - beta) <= 3.0 * m.chirp_std_rad) ++beta_covered;
      // The window spans its samples plus one period (fit_stats).
      const double t_end = d.time_s.back() - d.start_s + 1e-3;
      const double f_start = instantaneous_hz(truth, 0.0), f_end = instantaneous_hz(truth, t_end);
      const double lo = std::min(f_start, f_end), hi = std::max(f_start, f_end);
      if (std::abs(m.band_lo_hz - lo) <= 3.0 * m.band_lo_std_hz &&
          std::abs(m.band_hi_hz - hi) <= 3.0 * m.band_hi_std_hz)
        ++band_covered;
      EXPECT_LT(m.band_lo_hz, m.band_hi_hz);
      const double design_damped = m.frequency_hz * std::sqrt(1.0 - m.damping_ratio * m.damping_ratio);
      EXPECT_GT(design_damped, m.band_lo_hz);
      EXPECT_LT(design_damped, m.band_hi_hz);
      EXPECT_NEAR(m.small_amplitude_frequency_hz, 5.0, 0.01);
      EXPECT_NEAR(m.damping_ratio, 0.02, 5.0 * m.damping_ratio_std);
      if (seed == 1)
        std::printf("β = %+.1f: fitted β = %.4f ± %.4f, band %.4f-%.4f Hz (±%.4f, ±%.4f), "
                    "true %.4f-%.4f Hz, design %.4f Hz\n",
                    beta, m.chirp_rad, m.chirp_std_rad, m.band_lo_hz, m.band_hi_hz,
                    m.band_lo_std_hz, m.band_hi_std_hz, lo, hi, m.frequency_hz);
    }
    // ±3σ covers 99.7 %: at most one miss in 20 trials (P(2+ misses) < 2e-3).
    EXPECT_LE(pairs, 2);
    EXPECT_GE(beta_covered, kTrials - pairs - 1);
    EXPECT_GE(band_covered, kTrials - pairs - 2);  // two ends, each at 99.7 %
  }
}

// A linear decay never reaches the refit: its estimate is bit for bit what the linear model
// alone gives, and it is not marked amplitude-dependent.
TEST(AmplitudeDependentMode, ALinearDecayKeepsItsLinearEstimate) {
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    SynthOptions o;
    o.noise_std = 0.02;
    o.seed = seed;
    const FreeDecay d = synth_decay({{20.37, 0.03, 1.0, 0.5}, {47.0, 0.02, 0.4, 1.0}}, o);
    const DecayEstimate a = estimate_decay(d, IdentificationOptions{});
    const DecayEstimate b = estimate_decay(d, linear_only());
    ASSERT_TRUE(a.confident() && b.confident()) << "seed " << seed;
    ASSERT_EQ(a.modes.size(), b.modes.size());
    for (std::size_t i = 0; i < a.modes.size(); ++i) {
      EXPECT_FALSE(a.modes[i].amplitude_dependent);
      EXPECT_EQ(a.modes[i].frequency_hz, b.modes[i].frequency_hz);
      EXPECT_EQ(a.modes[i].frequency_std_hz, b.modes[i].frequency_std_hz);
      EXPECT_EQ(a.modes[i].damping_ratio, b.modes[i].damping_ratio);
      EXPECT_EQ(a.modes[i].damping_ratio_std, b.modes[i].damping_ratio_std);
    }
  }
}

// Pure noise gives no estimate, amplitude-dependent or not.
TEST(AmplitudeDependentMode, PureNoiseIsNotConfident) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    SynthOptions o;
    o.noise_std = 1.0;
    o.seed = seed;
    o.drift_per_s = seed % 2 ? 0.0 : 0.3;
    const DecayEstimate e = estimate_decay(synth_decay({}, o), IdentificationOptions{});
    EXPECT_FALSE(e.confident()) << "seed " << seed;
  }
}

// A chirp whose frequency doubles over the window (2σβ = ω_d) and one that rises by half are
// not a mildly nonlinear mode: refused, and the reason says what was wrong.
TEST(AmplitudeDependentMode, AFrequencyDoublingIsNotConfident) {
  const double zeta = 0.03;
  const double doubling = std::sqrt(1.0 - zeta * zeta) / (2.0 * zeta);
  for (const double beta : {doubling, 0.5 * doubling}) {
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      SynthOptions o;
      o.noise_std = 0.01;
      o.seed = seed;
      const SynthMode truth{20.0, zeta, 1.0, 0.4, beta};
      const DecayEstimate e = estimate_decay(synth_decay({truth}, o), IdentificationOptions{});
      EXPECT_FALSE(e.confident()) << "β = " << beta << " seed " << seed << ": "
                                  << e.modes[0].frequency_hz << " Hz";
      ASSERT_TRUE(e.rejection);
      EXPECT_FALSE(e.rejection->detail.empty());
      if (seed == 1) std::printf("β = %.2f: %s\n", beta, e.rejection->detail.c_str());
    }
  }
}

TEST(AmplitudeDependentMode, BandRatioBelowOneIsInvalid) {
  IdentificationOptions o;
  o.confidence.max_band_ratio = 0.9;
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("max_band_ratio"), std::string::npos) << error;
}

// A mildly hardening mode (β = 0.05: 0.15 % higher at the start of a 2 s window of 20 Hz, ζ 0.03)
// passes the linear model's every gate, but its estimate averages the amplitudes: against the
// small-amplitude (linear) frequency, ±3σ of the linear σ covered 0 of 40 trials. The window's
// loud part fitted again (ConfidenceOptions::check_amplitude_spread) differs beyond its σ, and
// σ widened by the spread covers 39 of 40. A linear decay is not touched (0 of 40 widened:
// every estimate equal to the one without the check). Measured 22 Dec 2026; at β = 0.02 the
// spread is seen in 5 of 40 and ±3σ covers 11 (without: 6): a nonlinearity under the
// detection limit still biases a little.
TEST(AmplitudeSpread, WidensAMildlyNonlinearDecayAndLeavesALinearOneAlone) {
  for (const double beta : {0.0, 0.05}) {
    SCOPED_TRACE(beta);
    int widened = 0, covered_on = 0, covered_off = 0;
    for (std::uint64_t seed = 1; seed <= 40; ++seed) {
      SynthOptions o;
      o.duration_s = 2.0;
      o.noise_std = 0.01;
      o.seed = seed;
      SynthMode m{20.37, 0.03, 1.0, 0.5};
      m.chirp_rad = beta;
      const FreeDecay d = synth_decay({m}, o);
      IdentificationOptions off;
      off.confidence.check_amplitude_spread = false;
      const DecayEstimate a = estimate_decay(d, IdentificationOptions{});
      const DecayEstimate b = estimate_decay(d, off);
      ASSERT_TRUE(a.confident() && b.confident()) << "seed " << seed;
      ASSERT_FALSE(a.modes[0].amplitude_dependent) << "seed " << seed << ": the linear model holds";
      const bool spread = a.modes[0].amplitude_spread_hz > 0.0 || a.modes[0].amplitude_spread_damping > 0.0;
      widened += spread;
      EXPECT_EQ(a.modes[0].frequency_hz, b.modes[0].frequency_hz) << "the estimate itself is the same";
      if (spread) {
        EXPECT_GT(a.modes[0].frequency_std_hz, b.modes[0].frequency_std_hz);
      } else {
        EXPECT_EQ(a.modes[0].frequency_std_hz, b.modes[0].frequency_std_hz);
      }
      auto covers = [&](const ModeEstimate& e) {
        return std::abs(e.frequency_hz - m.frequency_hz) < 3.0 * e.frequency_std_hz;
      };
      covered_on += covers(a.modes[0]);
      covered_off += covers(b.modes[0]);
    }
    if (beta == 0.0) {
      EXPECT_LE(widened, 1);
      EXPECT_GE(covered_on, 38);
    } else {
      EXPECT_GE(widened, 36);
      EXPECT_GE(covered_on, 36);
      EXPECT_LE(covered_off, 4) << "without the check the linear σ misses the bias";
    }
  }
}

// Under the single window's detection limit (β = 0.02: the test above) the bias is the same in
// every window: eight windows' splits together tell it (add_amplitude_spread's pooled mean),
// where one window alone seldom does. A linear mode's windows are hardly widened. Measured
// (12 trials of 8 windows): ±3σ covers the small-amplitude frequency at β 0.01 / 0.02 in 9 /
// 12 trials (the windows' RMS spread alone: 6 / 10; without the check: 0 / 0); at β 0 in 12,
// 2 of them widened.
TEST(AmplitudeSpread, SeveralWindowsTellABiasThatNoWindowAloneDoes) {
  for (const double beta : {0.0, 0.01, 0.02}) {
    SCOPED_TRACE(beta);
    int widened = 0, covered_on = 0, covered_off = 0;
    const int trials = 12;
    for (int trial = 0; trial < trials; ++trial) {
      std::vector<FreeDecay> decays;
      for (int w = 0; w < 8; ++w) {
        SynthOptions o;
        o.duration_s = 2.0;
        o.noise_std = 0.01;
        o.seed = 1000 + static_cast<std::uint64_t>(trial * 8 + w);
        o.start_s = 3.0 * w;
        SynthMode m{20.37, 0.03, 1.0, 0.5};
        m.chirp_rad = beta;
        decays.push_back(synth_decay({m}, o));
      }
      IdentificationOptions off;
      off.confidence.check_amplitude_spread = false;
      const IdentificationResult a = identify_decays(decays, IdentificationOptions{});
      const IdentificationResult b = identify_decays(decays, off);
      ASSERT_EQ(a.modes.size(), 1u) << "trial " << trial;
      ASSERT_EQ(b.modes.size(), 1u) << "trial " << trial;
      widened += a.modes[0].frequency_std_hz > b.modes[0].frequency_std_hz;
      auto covers = [&](const ModeEstimate& e) { return std::abs(e.frequency_hz - 20.37) < 3.0 * e.frequency_std_hz; };
      covered_on += covers(a.modes[0]);
      covered_off += covers(b.modes[0]);
    }
    std::printf("β %.2f: widened %d of %d, ±3σ covers %d (without the check %d)\n", beta, widened, trials,
                covered_on, covered_off);
    if (beta == 0.0) {
      EXPECT_LE(widened, 3);
      EXPECT_GE(covered_on, 11);
    } else {
      EXPECT_GE(covered_on, beta < 0.015 ? 8 : 11);
      EXPECT_LE(covered_off, 2) << "without the check the linear σ misses the bias";
    }
  }
}

}  // namespace
}  // namespace autoshaper::identification

namespace autoshaper::identification {
namespace {

// The phase chirp of a hardening mode (β = 0.5 at 33.2 Hz, ζ 0.03: 1.8 % higher at the start of
// the window) that the linear model takes for a pair, 33.20 Hz ζ 0.030 and a weak 33.8 Hz
// ζ 0.088, passing every gate (as the scenario library's hardening-2pct did on every seed).
// Expected: one amplitude-dependent mode, its backbone on the small-amplitude frequency within
// 3σ, its band holding the true instantaneous frequencies at both ends of the decay.
// A 2 s window at a low noise (0.5 % of the amplitude), for the close pairs below.
SynthOptions quiet_window(std::uint64_t seed) {
  SynthOptions o;
  o.duration_s = 2.0;
  o.noise_std = 0.005;
  o.seed = seed;
  return o;
}

TEST(AmplitudeDependentMode, APairThatIsOneHardeningModeIsReportedAsThatMode) {
  const SynthMode truth{33.2, 0.03, 1.0, 0.5, 0.5};
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE(seed);
    const FreeDecay d = synth_decay({truth}, quiet_window(seed));
    const DecayEstimate lin = estimate_decay(d, linear_only());
    ASSERT_TRUE(lin.confident()) << lin.rejection->detail;
    ASSERT_EQ(lin.modes.size(), 2u) << "the linear model's pair (what this test is about)";
    const DecayEstimate e = estimate_decay(d, IdentificationOptions{});
    ASSERT_TRUE(e.confident()) << e.rejection->detail;
    ASSERT_EQ(e.modes.size(), 1u);
    const ModeEstimate& m = e.modes[0];
    ASSERT_TRUE(m.amplitude_dependent);
    EXPECT_GT(m.chirp_rad, 0.0) << "hardening";
    EXPECT_NEAR(m.small_amplitude_frequency_hz, truth.frequency_hz, 3.0 * m.small_amplitude_frequency_std_hz);
    EXPECT_NEAR(m.damping_ratio, truth.damping_ratio, 3.0 * m.damping_ratio_std);
    const double t_end = d.time_s.back() - d.start_s;
    EXPECT_LE(m.band_lo_hz - 3.0 * m.band_lo_std_hz, instantaneous_hz(truth, t_end));
    EXPECT_GE(m.band_hi_hz + 3.0 * m.band_hi_std_hz, instantaneous_hz(truth, 0.0));
  }
}

// A real weak neighbour 2 % above the mode that fades three times faster (33.2 Hz ζ 0.03 and a
// third as strong 33.9 Hz ζ 0.09) looks in one decay much like a hardening ring, and may be
// reported as one. Expected either way: what the shaper is designed for (each linear mode's
// frequency ± 3σ, an amplitude-dependent one's band ± 3σ) holds both damped frequencies.
TEST(AmplitudeDependentMode, AFastFadingNeighbourIsCoveredEitherWay) {
  const SynthMode strong{33.2, 0.03, 1.0, 0.5}, weak{33.9, 0.09, 0.3, 1.0};
  auto damped = [](double f, double z) { return f * std::sqrt(1.0 - z * z); };
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE(seed);
    const DecayEstimate e = estimate_decay(synth_decay({strong, weak}, quiet_window(seed)), IdentificationOptions{});
    ASSERT_TRUE(e.confident()) << e.rejection->detail;
    for (const SynthMode& t : {strong, weak}) {
      const double ft = damped(t.frequency_hz, t.damping_ratio);
      bool covered = false;
      for (const ModeEstimate& m : e.modes) {
        const double lo = m.amplitude_dependent ? m.band_lo_hz - 3.0 * m.band_lo_std_hz
                                                : damped(m.frequency_hz - 3.0 * m.frequency_std_hz, m.damping_ratio);
        const double hi = m.amplitude_dependent ? m.band_hi_hz + 3.0 * m.band_hi_std_hz
                                                : damped(m.frequency_hz + 3.0 * m.frequency_std_hz, m.damping_ratio);
        covered = covered || (lo <= ft && hi >= ft);
      }
      EXPECT_TRUE(covered) << "the mode at " << t.frequency_hz << " Hz: " << e.modes.size() << " estimates, the first "
                           << e.modes[0].frequency_hz << " Hz" << (e.modes[0].amplitude_dependent ? " amplitude-dependent" : "");
    }
  }
}

}  // namespace
}  // namespace autoshaper::identification
