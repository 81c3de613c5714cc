// Identification benchmarks.
//   bench_identification                      speed (Google Benchmark)
//   bench_identification --calibrate [--trials=N]    F statistic on pure noise per N
//   bench_identification --accuracy [--trials=N] [--no-drift]
//       Monte Carlo accuracy against the Cramér-Rao bound computed here (one damped sinusoid,
//       1 kHz, f = 20.37 Hz, SNR = A²/(2σ²)), with the baselines on the same data.
#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "autoshaper/identification/baselines.hpp"
#include "autoshaper/identification/crlb.hpp"
#include "autoshaper/identification/identify.hpp"
#include "synth.hpp"

namespace ai = autoshaper::identification;
using ai::testing::SynthMode;
using ai::testing::SynthOptions;
using ai::testing::synth_decay;

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

struct Stats {
  double sum = 0.0, sum2 = 0.0;
  int n = 0;
  void add(double e) {
    sum += e;
    sum2 += e * e;
    ++n;
  }
  double rmse() const { return n ? std::sqrt(sum2 / n) : NAN; }
  double bias() const { return n ? sum / n : NAN; }
};

int run_accuracy(int trials, bool drift) {
  const double f = 20.37, fs = 1000.0, phase = 0.3;
  const double snrs[] = {0, 10, 20, 30, 40};
  const double zetas[] = {0.005, 0.03, 0.1, 0.3};
  const double cycles_list[] = {2, 5, 20};
  ai::IdentificationOptions options;
  options.refiner.fit_drift = drift;
  fmt::print("# accuracy: f = {} Hz, fs = {} Hz, {} trials per cell, drift fitted: {}\n", f, fs,
             trials, drift ? "yes" : "no");
  fmt::print("# ratio = RMSE / sqrt(CRLB); bias in units of sqrt(CRLB) and in % of the truth\n");
  fmt::print("# accepted = share of trials the confidence gate accepted; NLS columns use every "
             "trial with a fitted mode (gate ignored)\n");
  fmt::print("{:>5} {:>6} {:>6} | {:>6} {:>6} | {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} | {:>7} {:>7} | {:>7} {:>7}\n",
             "SNR", "zeta", "cycles", "fitted", "accept", "w_ratio", "w_bias", "z_ratio", "z_bias",
             "LD_z_r", "LD_z_b%", "HP_z_r", "HP_z_b%", "NLS_zb%", "crlb_zr");
  for (const double snr : snrs) {
    for (const double zeta : zetas) {
      for (const double cycles : cycles_list) {
        const double wn = kTwoPi * f;
        const double fd = f * std::sqrt(1.0 - zeta * zeta);
        // Whole samples covering at least `cycles` damped periods.
        const double duration = std::ceil(cycles / fd * fs) / fs;
        const double amplitude = 1.0;
        const double sigma = amplitude / std::sqrt(2.0 * std::pow(10.0, snr / 10.0));
        std::vector<double> tau;
        const auto n = static_cast<std::size_t>(std::llround(duration * fs));
        for (std::size_t k = 0; k < n; ++k) tau.push_back(static_cast<double>(k) / fs);
        const ai::CrlbResult bound = ai::crlb_damped_sinusoid(
            tau, ai::DampedSinusoid::from_mode(wn, zeta, amplitude, phase), sigma);
        const double sw = bound.natural_frequency_std_rad_s();
        const double sz = bound.damping_ratio_std();
        Stats ew, ez, ldz, hpz;
        int fitted = 0, accepted = 0, ld_ok = 0, hp_ok = 0;
        for (int t = 0; t < trials; ++t) {
          SynthOptions o;
          o.sample_rate_hz = fs;
          o.duration_s = duration;
          o.noise_std = sigma;
          o.seed = static_cast<std::uint64_t>(1 + t + 100000 * static_cast<int>(snr) +
                                              static_cast<int>(zeta * 1e4) * 7 +
                                              static_cast<int>(cycles) * 1000003);
          const ai::FreeDecay d = synth_decay({{f, zeta, amplitude, phase}}, o);
          const ai::DecayEstimate e = ai::estimate_decay(d, options);
          if (e.confident()) ++accepted;
          if (!e.fit.modes.empty()) {
            // The fitted mode nearest the truth.
            const ai::DampedMode* best = &e.fit.modes[0];
            for (const auto& m : e.fit.modes)
              if (std::abs(m.natural_frequency_rad_s - wn) < std::abs(best->natural_frequency_rad_s - wn)) best = &m;
            ++fitted;
            ew.add(best->natural_frequency_rad_s - wn);
            ez.add(best->damping_ratio - zeta);
          }
          const ai::DecayView v{d.start_s, d.time_s, d.value};
          const ai::BaselineEstimate ld = ai::logarithmic_decrement(v, sigma);
          if (ld.ok) {
            ++ld_ok;
            ldz.add(ld.damping_ratio - zeta);
          }
          const ai::BaselineEstimate hp = ai::half_power_bandwidth(v, 1.0, 400.0);
          if (hp.ok) {
            ++hp_ok;
            hpz.add(hp.damping_ratio - zeta);
          }
        }
        fmt::print("{:>5.0f} {:>6.3f} {:>6.0f} | {:>5.0f}% {:>5.0f}% | {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f} | {:>7.2f} {:>7.1f} | {:>7.2f} {:>7.1f} | {:>7.2f} {:>7.3f}\n",
                   snr, zeta, cycles, 100.0 * fitted / trials, 100.0 * accepted / trials,
                   ew.rmse() / sw, ew.bias() / sw, ez.rmse() / sz, ez.bias() / sz,
                   ldz.rmse() / sz, 100.0 * ldz.bias() / zeta, hpz.rmse() / sz,
                   100.0 * hpz.bias() / zeta, 100.0 * ez.bias() / zeta, sz / zeta);
        std::fflush(stdout);
      }
    }
  }
  return 0;
}

// Distribution of the F statistic on pure noise, per N: the best of fits started from 12
// frequencies spread over the band (what the pipeline could find in noise at most), against the
// gate's threshold f_per_log_samples·ln(N/2).
int run_calibration(int trials) {
  const ai::IdentificationOptions options;
  fmt::print("# F statistic on pure noise (best of 12 starts, 2-400 Hz), {} trials per N\n", trials);
  fmt::print("{:>6} {:>8} {:>8} {:>8} {:>8} {:>10}\n", "N", "p95", "p99", "p99.9", "max", "threshold");
  for (const std::size_t n : {250u, 500u, 1000u, 2000u, 4000u}) {
    std::vector<double> fs;
    for (int t = 0; t < trials; ++t) {
      SynthOptions o;
      o.duration_s = static_cast<double>(n) / 1000.0;
      o.noise_std = 1.0;
      o.seed = 777 + static_cast<std::uint64_t>(t) + 100000 * n;
      const ai::FreeDecay d = synth_decay({}, o);
      const ai::DecayView v{d.start_s, d.time_s, d.value};
      double rss0 = 0.0;
      ai::fit_coefficients(v, {}, true, &rss0);
      double best = 0.0;
      for (int k = 0; k < 12; ++k) {
        const ai::DampedMode init{kTwoPi * 2.0 * std::pow(200.0, k / 11.0), 0.05};
        ai::RefinerOptions ro;
        ro.compute_covariance = false;
        const ai::RefinerResult r = ai::refine_decays(std::span(&v, 1), std::span(&init, 1), ro);
        if (!r.converged) continue;
        best = std::max(best, (rss0 - r.rss) / 4.0 / r.noise_variance);
      }
      fs.push_back(best);
    }
    std::sort(fs.begin(), fs.end());
    auto q = [&](double p) { return fs[std::min(fs.size() - 1, static_cast<std::size_t>(p * static_cast<double>(fs.size())))]; };
    fmt::print("{:>6} {:>8.2f} {:>8.2f} {:>8.2f} {:>8.2f} {:>10.2f}\n", n, q(0.95), q(0.99), q(0.999), fs.back(),
               options.confidence.f_per_log_samples * std::log(static_cast<double>(n) / 2.0));
  }
  return 0;
}

ai::FreeDecay decay_for_speed(const std::vector<SynthMode>& modes, double duration,
                              std::uint64_t seed, double start = 0.0) {
  SynthOptions o;
  o.duration_s = duration;
  o.noise_std = 0.02;  // ~31 dB for A = 1
  o.seed = seed;
  o.start_s = start;
  o.jitter_s = 0.2e-3;
  return synth_decay(modes, o);
}

void BM_OneWindowOneMode(benchmark::State& state) {
  const ai::FreeDecay d = decay_for_speed({{20.37, 0.03, 1.0, 0.3}}, 2.0, 1);
  const ai::IdentificationOptions options;
  for (auto _ : state) {
    ai::DecayEstimate e = ai::estimate_decay(d, options);
    if (!e.confident()) state.SkipWithError("no confident estimate");
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_OneWindowOneMode)->Unit(benchmark::kMillisecond);

// The same without the two-part refit of ConfidenceOptions::check_amplitude_spread: its cost.
void BM_OneWindowOneModeNoSpreadCheck(benchmark::State& state) {
  const ai::FreeDecay d = decay_for_speed({{20.37, 0.03, 1.0, 0.3}}, 2.0, 1);
  ai::IdentificationOptions options;
  options.confidence.check_amplitude_spread = false;
  for (auto _ : state) {
    ai::DecayEstimate e = ai::estimate_decay(d, options);
    if (!e.confident()) state.SkipWithError("no confident estimate");
    benchmark::DoNotOptimize(e);
  }
}
BENCHMARK(BM_OneWindowOneModeNoSpreadCheck)->Unit(benchmark::kMillisecond);

void BM_ThreeWindowsTwoModes(benchmark::State& state) {
  std::vector<ai::FreeDecay> decays;
  for (int k = 0; k < 3; ++k)
    decays.push_back(decay_for_speed({{20.0, 0.03, 1.0, 0.3 * k}, {47.0, 0.02, 0.4, 1.0}}, 2.0,
                                     10 + static_cast<std::uint64_t>(k), 3.0 * k));
  const ai::IdentificationOptions options;
  for (auto _ : state) {
    ai::IdentificationResult r = ai::identify_decays(decays, options);
    if (r.modes.size() != 2) state.SkipWithError("expected two modes");
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_ThreeWindowsTwoModes)->Unit(benchmark::kMillisecond);

void BM_MatrixPencil2s(benchmark::State& state) {
  const ai::FreeDecay d = decay_for_speed({{20.37, 0.03, 1.0, 0.3}}, 2.0, 1);
  for (auto _ : state) benchmark::DoNotOptimize(ai::matrix_pencil(d.value, 1e-3));
}
BENCHMARK(BM_MatrixPencil2s)->Unit(benchmark::kMicrosecond);

void BM_Refine2s(benchmark::State& state) {
  const ai::FreeDecay d = decay_for_speed({{20.37, 0.03, 1.0, 0.3}}, 2.0, 1);
  const ai::DecayView v{d.start_s, d.time_s, d.value};
  const ai::DampedMode init{kTwoPi * 20.3, 0.032};
  for (auto _ : state)
    benchmark::DoNotOptimize(ai::refine_decays(std::span(&v, 1), std::span(&init, 1)));
}
BENCHMARK(BM_Refine2s)->Unit(benchmark::kMicrosecond);

}  // namespace

int main(int argc, char** argv) {
  bool accuracy = false, drift = true, calibrate = false;
  int trials = 200;
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--accuracy") == 0) accuracy = true;
    else if (std::strncmp(argv[i], "--trials=", 9) == 0) trials = std::atoi(argv[i] + 9);
    else if (std::strcmp(argv[i], "--no-drift") == 0) drift = false;
    else if (std::strcmp(argv[i], "--calibrate") == 0) calibrate = true;
    else rest.push_back(argv[i]);
  }
  if (accuracy) return run_accuracy(trials, drift);
  if (calibrate) return run_calibration(trials);
  int rest_argc = static_cast<int>(rest.size());
  benchmark::Initialize(&rest_argc, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
