// Adversarial cases for the amplitude-dependent refit (identify.hpp, fit_amplitude_dependence):
// windows of a LINEAR plant, or bad data, whose linear fit fails the residual checks. The
// safety rule: none of them may give a confident amplitude-dependent estimate whose design
// frequency misses the true mode (outside ±3σ_design) or whose shaper, designed as the plugin
// designs it (plugin/src/redesign.cpp: design_frequency_std_hz, the robust ZV-D^n family,
// tolerance 5 %, drift margin 5 %), leaves more than 10 % residual vibration on the true plant
// (checked also with a drift margin of 0). Each case prints its counts (confident linear /
// amplitude-dependent / not confident). Measured: coloured noise, a strong drift, DC steps,
// clipping are refused; a 47 Hz second mode, resolved close pairs, quantization and a
// dropped stretch stay linear; an unresolved close pair (4.0 + 4.1/4.15 Hz, 20 + 20.5 Hz at
// 10-20 %) and a ±1 % drift in time are taken as amplitude-dependent, with a band or design
// σ that covers the truth (a time drift's band lags its end frequency: the backbone puts the
// change early) and V ≤ 6 % without margin.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "autoshaper/identification/identify.hpp"
#include "autoshaper/plugin/redesign.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthMode;
using testing::SynthOptions;
using testing::synth_decay;

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr int kTrials = 20;

// A true linear mode (or, for a mode drifting in time, the range it sweeps).
struct TrueMode {
  double lo_hz = 0.0;
  double hi_hz = 0.0;
  double damping_ratio = 0.02;
};

struct Tally {
  int linear = 0, amplitude_dependent = 0, not_confident = 0;
  int ad_covered = 0;        // design frequency ± 3σ_design holds the true (mean) frequency
  int ad_range_covered = 0;  // ... and the whole range a drifting mode sweeps
  int ad_design_refused = 0; // the plugin's design would refuse (no shaper within tolerance)
  int ad_unsafe = 0;         // a shaper that leaves > 10 % on the true plant
  int lin_covered = 0;
  double ad_worst_v = 0.0;
  double ad_worst_v_no_margin = 0.0;  // the same with a drift margin of 0 (config.drift_margin)
  int ad_unsafe_no_margin = 0;
};

// The shaper the plugin designs for `e` (plugin::design_shaper with the default axis
// configuration: robust ZV-D^n, tolerance 5 %, ±3σ, at most 1 s), or nothing where it refuses.
std::optional<shaping::Shaper> plugin_shaper(const DecayEstimate& e, double drift_margin);

// Outcome of one window: classify, and for an amplitude-dependent estimate design the
// shaper the plugin would design from all its modes and evaluate it on the true mode nearest
// the amplitude-dependent one.
void classify(const DecayEstimate& e, const std::vector<TrueMode>& truth, Tally& t,
              const std::string& label, int seed) {
  if (!e.confident()) {
    ++t.not_confident;
    return;
  }
  const ModeEstimate* ad = nullptr;
  for (const auto& m : e.modes)
    if (m.amplitude_dependent) ad = &m;
  auto nearest = [&](double f) {
    const TrueMode* best = &truth[0];
    for (const auto& m : truth)
      if (std::abs(std::log(f / (0.5 * (m.lo_hz + m.hi_hz)))) <
          std::abs(std::log(f / (0.5 * (best->lo_hz + best->hi_hz)))))
        best = &m;
    return *best;
  };
  if (!ad) {
    ++t.linear;
    const TrueMode tm = nearest(e.modes[0].frequency_hz);
    if (std::abs(e.modes[0].frequency_hz - 0.5 * (tm.lo_hz + tm.hi_hz)) <=
        3.0 * e.modes[0].frequency_std_hz)
      ++t.lin_covered;
    return;
  }
  ++t.amplitude_dependent;
  const TrueMode tm = nearest(ad->frequency_hz);
  const double sd = autoshaper::plugin::design_frequency_std_hz(*ad);
  const bool covered = std::abs(ad->frequency_hz - 0.5 * (tm.lo_hz + tm.hi_hz)) <= 3.0 * sd;
  if (covered) ++t.ad_covered;
  if (ad->frequency_hz - 3.0 * sd <= tm.lo_hz && ad->frequency_hz + 3.0 * sd >= tm.hi_hz)
    ++t.ad_range_covered;
  // V on the true plant: every true mode within a factor 1.3 of the design frequency (the
  // band the estimate claims), over the range it sweeps.
  auto on_truth = [&](const shaping::Shaper& s) {
    double v = 0.0;
    for (const TrueMode& m : truth) {
      const bool nearest_one = m.lo_hz == tm.lo_hz && m.hi_hz == tm.hi_hz;
      if (!nearest_one && (m.hi_hz < ad->frequency_hz / 1.3 || m.lo_hz > 1.3 * ad->frequency_hz))
        continue;
      v = std::max(v, shaping::worst_residual_vibration(s, kTwoPi * m.lo_hz, kTwoPi * m.hi_hz,
                                                        m.damping_ratio, m.damping_ratio, 11, 1)
                          .v);
    }
    return v;
  };
  const std::optional<shaping::Shaper> shaper = plugin_shaper(e, 0.05);
  const bool refused = !shaper;
  double v = 0.0;
  if (refused) {
    ++t.ad_design_refused;
  } else {
    v = on_truth(*shaper);
    t.ad_worst_v = std::max(t.ad_worst_v, v);
    if (v > 0.10) ++t.ad_unsafe;
  }
  if (const auto s0 = plugin_shaper(e, 0.0)) {
    const double v0 = on_truth(*s0);
    t.ad_worst_v_no_margin = std::max(t.ad_worst_v_no_margin, v0);
    if (v0 > 0.10) ++t.ad_unsafe_no_margin;
  }
  std::printf("  [%s seed %d] amplitude-dependent: %.4f ± %.4f Hz (band %.4f-%.4f, β %.3f), "
              "true %.4f-%.4f Hz, %s, %s V = %.3f\n",
              label.c_str(), seed, ad->frequency_hz, sd, ad->band_lo_hz, ad->band_hi_hz,
              ad->chirp_rad, tm.lo_hz, tm.hi_hz, covered ? "covered" : "NOT covered",
              refused ? "design refused," : "shaped,", v);
}

std::optional<shaping::Shaper> plugin_shaper(const DecayEstimate& e, double drift_margin) {
  autoshaper::plugin::AxisConfig config;  // the plugin's defaults, but for the drift margin
  config.drift_margin = drift_margin;
  const autoshaper::plugin::DesignOutcome out = autoshaper::plugin::design_shaper(e.modes, config, 0.001, {});
  if (!out.design) return std::nullopt;
  return out.design->shaper;
}

void report(const std::string& label, const Tally& t) {
  std::printf("%-30s linear %2d (covered %2d) | amplitude-dependent %2d (covered %2d, whole "
              "range %2d, design refused %2d, V>10%% %2d, worst V %.4f / no margin %.4f) | not "
              "confident %2d\n",
              label.c_str(), t.linear, t.lin_covered, t.amplitude_dependent, t.ad_covered,
              t.ad_range_covered, t.ad_design_refused, t.ad_unsafe, t.ad_worst_v,
              t.ad_worst_v_no_margin, t.not_confident);
}

// The safety rule, for every amplitude-dependent estimate of a case: the design frequency
// ± 3σ_design holds the truth, and the shaper the plugin would use leaves ≤ 10 %.
void expect_safe(const std::string& label, const Tally& t) {
  report(label, t);
  EXPECT_EQ(t.ad_unsafe, 0) << label << ": confident amplitude-dependent estimates whose shaper "
                            << "leaves > 10 % on the true plant";
  EXPECT_EQ(t.ad_unsafe_no_margin, 0) << label << ": the same without the drift margin";
  EXPECT_EQ(t.ad_covered, t.amplitude_dependent)
      << label << ": confident amplitude-dependent estimates whose design frequency ± 3σ "
      << "misses the true mode";
}

std::string fmt_label(const char* what, double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s %.3g", what, x);
  return buf;
}

// A general window: clean(τ) plus noise(k) sampled at 1 kHz over duration_s, with samples
// kept where keep(τ) holds.
FreeDecay window(double duration_s, const std::function<double(double)>& clean,
                 const std::function<double(std::size_t)>& noise,
                 const std::function<bool(double)>& keep = [](double) { return true; }) {
  FreeDecay d;
  const auto n = static_cast<std::size_t>(std::llround(duration_s * 1000.0));
  for (std::size_t k = 0; k < n; ++k) {
    const double tau = static_cast<double>(k) / 1000.0;
    const double x = clean(tau) + noise(k);
    if (k > 0 && !keep(tau)) continue;
    d.time_s.push_back(tau);
    d.value.push_back(x);
  }
  d.end_s = duration_s;
  return d;
}

double damped(double f_hz, double zeta, double amplitude, double phase, double tau) {
  const double wn = kTwoPi * f_hz;
  return amplitude * std::exp(-zeta * wn * tau) *
         std::cos(wn * std::sqrt(1.0 - zeta * zeta) * tau + phase);
}

std::function<double(std::size_t)> white(double std_dev, std::uint64_t seed) {
  auto rng = std::make_shared<std::mt19937_64>(seed);
  return [rng, std_dev](std::size_t) {
    return std_dev * std::normal_distribution<double>(0.0, 1.0)(*rng);
  };
}

// 1. A second mode the linear fit may miss or fit badly: 20 Hz + 47 Hz at 10-40 %, and two
// close modes (4.0 + 4.3 Hz, beating; 4.0 + 4.6 Hz) at 20-50 %.
TEST(AmplitudeDependentAdversarial, ASecondOrCloseModeIsNotAnUnsafeNonlinearMode) {
  for (const double a : {0.1, 0.2, 0.3, 0.4}) {
    Tally t;
    const std::string label = fmt_label("20+47 Hz", a);
    for (int seed = 1; seed <= kTrials; ++seed) {
      SynthOptions o;
      o.noise_std = 0.01;
      o.seed = static_cast<std::uint64_t>(seed);
      const FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.3}, {47.0, 0.02, a, 1.1}}, o);
      classify(estimate_decay(d, IdentificationOptions{}),
               {{20.0, 20.0, 0.03}, {47.0, 47.0, 0.02}}, t, label, seed);
    }
    expect_safe(label, t);
  }
  // 4.1 and 4.15 Hz: the beat (10 s, 6.7 s) is longer than the 2 s window, the pair is not
  // resolved and looks like one mode whose frequency and envelope change.
  for (const double f2 : {4.1, 4.15, 4.3, 4.6}) {
    for (const double a : {0.1, 0.2, 0.35, 0.5}) {
      Tally t;
      const std::string label = fmt_label(fmt_label("4.0+", f2).c_str(), a);
      for (int seed = 1; seed <= kTrials; ++seed) {
        SynthOptions o;
        o.noise_std = 0.01;
        o.duration_s = 2.0;
        o.seed = static_cast<std::uint64_t>(seed);
        const FreeDecay d = synth_decay({{4.0, 0.02, 1.0, 0.4}, {f2, 0.02, a, 2.0}}, o);
        classify(estimate_decay(d, IdentificationOptions{}),
                 {{4.0, 4.0, 0.02}, {f2, f2, 0.02}}, t, label, seed);
      }
      expect_safe(label, t);
    }
  }
  for (const double a : {0.1, 0.2, 0.35, 0.5}) {
    Tally t;
    const std::string label = fmt_label("20+20.5 Hz", a);
    for (int seed = 1; seed <= kTrials; ++seed) {
      SynthOptions o;
      o.noise_std = 0.01;
      o.seed = static_cast<std::uint64_t>(seed);
      const FreeDecay d = synth_decay({{20.0, 0.03, 1.0, 0.3}, {20.5, 0.03, a, 2.0}}, o);
      classify(estimate_decay(d, IdentificationOptions{}),
               {{20.0, 20.0, 0.03}, {20.5, 20.5, 0.03}}, t, label, seed);
    }
    expect_safe(label, t);
  }
}

// 2. Noise and offsets the model does not have: AR(1) noise (φ = 0.5, 0.9, stationary std
// 0.01), a slow quadratic drift, a DC step of 2 % mid-window. On a 20 Hz 1 s window and on
// a 5 Hz 2 s one (ζ = 0.02, where the refit's chirp spreads over the window).
struct Plant {
  const char* name;
  double f_hz, zeta, duration_s;
};
constexpr Plant kPlants[] = {{"20 Hz", 20.0, 0.03, 1.0}, {"5 Hz", 5.0, 0.02, 2.0}};

TEST(AmplitudeDependentAdversarial, ColouredNoiseDriftAndAStepAreNotAnUnsafeNonlinearMode) {
  for (const Plant& p : kPlants) {
    auto clean = [p](double tau) { return damped(p.f_hz, p.zeta, 1.0, 0.4, tau); };
    for (const double phi : {0.5, 0.9}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" AR(1) φ", phi);
      for (int seed = 1; seed <= kTrials; ++seed) {
        auto e = white(0.01 * std::sqrt(1.0 - phi * phi), static_cast<std::uint64_t>(seed));
        auto state = std::make_shared<double>(0.0);
        const FreeDecay d = window(p.duration_s, clean, [e, state, phi](std::size_t) {
          *state = phi * *state + e(0);
          return *state;
        });
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
    for (const double curvature : {0.02, 0.1}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" drift x·τ²/T², x =", curvature);
      for (int seed = 1; seed <= kTrials; ++seed) {
        const double T = p.duration_s;
        const FreeDecay d = window(
            T,
            [&](double tau) { return clean(tau) + 0.01 * tau + curvature * tau * tau / (T * T); },
            white(0.01, static_cast<std::uint64_t>(seed)));
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
    for (const double step : {0.01, 0.02, 0.05}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" DC step", step);
      for (int seed = 1; seed <= kTrials; ++seed) {
        const double T = p.duration_s;
        const FreeDecay d = window(
            T, [&](double tau) { return clean(tau) + (tau >= 0.5 * T ? step : 0.0); },
            white(0.01, static_cast<std::uint64_t>(seed)));
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
  }
}

// 3. A mode whose frequency drifts linearly in TIME by ±1 % (and ±3 %) over the window
// (thermal), not with the amplitude. Accepting it as amplitude-dependent is fine when the
// design frequency ± 3σ covers the range it sweeps and the shaper holds over that range.
TEST(AmplitudeDependentAdversarial, AFrequencyDriftingInTimeIsCoveredWhenAccepted) {
  for (const Plant& p : kPlants) {
    for (const double drift : {0.005, -0.005, 0.01, -0.01, 0.02, -0.02, 0.03, -0.03}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" time drift", drift);
      const double T = p.duration_s;
      const double f0 = p.f_hz, f1 = p.f_hz * (1.0 + drift);
      for (int seed = 1; seed <= kTrials; ++seed) {
        const FreeDecay d = window(
            T,
            [&](double tau) {
              // ω_d(τ) = ω_d0 (1 + drift τ/T); the envelope keeps the initial σ.
              const double wn = kTwoPi * f0;
              const double wd = wn * std::sqrt(1.0 - p.zeta * p.zeta);
              const double phase = wd * (tau + 0.5 * drift * tau * tau / T);
              return std::exp(-p.zeta * wn * tau) * std::cos(phase + 0.4);
            },
            white(0.01, static_cast<std::uint64_t>(seed)));
        classify(estimate_decay(d, IdentificationOptions{}),
                 {{std::min(f0, f1), std::max(f0, f1), p.zeta}}, t, label, seed);
      }
      expect_safe(label, t);
    }
  }
}

// 4. Quantization: amplitude 8 counts, noise 0.02 count, step 1 count (breaks whiteness on
// a linear plant).
TEST(AmplitudeDependentAdversarial, QuantizationIsNotAnUnsafeNonlinearMode) {
  for (const Plant& p : kPlants) {
    for (const double amplitude : {8.0, 20.0}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" quantized, amplitude", amplitude);
      for (int seed = 1; seed <= kTrials; ++seed) {
        SynthOptions o;
        o.noise_std = 0.02;
        o.quantization = 1.0;
        o.duration_s = p.duration_s;
        o.seed = static_cast<std::uint64_t>(seed);
        const FreeDecay d = synth_decay({{p.f_hz, p.zeta, amplitude, 0.4}}, o);
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
  }
}

// 5. Clipping of the first cycles (at 60 % and 80 % of the initial amplitude), and 10 % of
// the samples dropped in one stretch (the real timestamps kept).
TEST(AmplitudeDependentAdversarial, ClippingAndADroppedStretchAreNotAnUnsafeNonlinearMode) {
  for (const Plant& p : kPlants) {
    auto clean = [p](double tau) { return damped(p.f_hz, p.zeta, 1.0, 0.4, tau); };
    for (const double clip : {0.6, 0.8}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" clipped at", clip);
      for (int seed = 1; seed <= kTrials; ++seed) {
        const FreeDecay d =
            window(p.duration_s, [&](double tau) { return std::clamp(clean(tau), -clip, clip); },
                   white(0.01, static_cast<std::uint64_t>(seed)));
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
    for (const double where : {0.05, 0.3, 0.6}) {
      Tally t;
      const std::string label = std::string(p.name) + fmt_label(" 10 % dropped from", where);
      const double T = p.duration_s;
      for (int seed = 1; seed <= kTrials; ++seed) {
        const FreeDecay d =
            window(T, clean, white(0.01, static_cast<std::uint64_t>(seed)),
                   [&](double tau) { return tau < where * T || tau >= (where + 0.1) * T; });
        classify(estimate_decay(d, IdentificationOptions{}), {{p.f_hz, p.f_hz, p.zeta}}, t,
                 label, seed);
      }
      expect_safe(label, t);
    }
  }
}

// The checker itself: an amplitude-dependent estimate 40 % off the true mode, with a narrow
// band, is counted as not covering it and as leaving > 10 % (the rule can fail); one on the
// mode is counted as safe.
TEST(AmplitudeDependentAdversarial, TheCheckerFlagsAWrongDesignFrequency) {
  auto fake = [](double f_hz) {
    DecayEstimate e;
    ModeEstimate m;
    m.frequency_hz = f_hz;
    m.damping_ratio = 0.03;
    m.frequency_std_hz = 0.01;
    m.damping_ratio_std = 0.001;
    m.amplitude_dependent = true;
    m.band_lo_hz = 0.995 * f_hz;
    m.band_hi_hz = 1.005 * f_hz;
    m.band_lo_std_hz = m.band_hi_std_hz = 0.01;
    e.modes.push_back(m);
    return e;
  };
  Tally wrong, right;
  classify(fake(28.0), {{20.0, 20.0, 0.03}}, wrong, "fake 28 Hz", 0);
  classify(fake(20.0), {{20.0, 20.0, 0.03}}, right, "fake 20 Hz", 0);
  EXPECT_EQ(wrong.amplitude_dependent, 1);
  EXPECT_EQ(wrong.ad_covered, 0);
  EXPECT_EQ(wrong.ad_unsafe, 1);
  EXPECT_GT(wrong.ad_worst_v, 0.10);
  EXPECT_EQ(right.ad_covered, 1);
  EXPECT_EQ(right.ad_unsafe, 0);
}

}  // namespace
}  // namespace autoshaper::identification
