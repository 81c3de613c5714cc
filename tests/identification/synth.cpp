#include "synth.hpp"

#include <cmath>
#include <numbers>
#include <random>

namespace autoshaper::identification::testing {

namespace {

double signal(const std::vector<SynthMode>& modes, const SynthOptions& o, double tau) {
  double s = o.offset + o.drift_per_s * tau;
  for (const SynthMode& m : modes) {
    const double wn = 2.0 * std::numbers::pi * m.frequency_hz;
    const double wd = wn * std::sqrt(1.0 - m.damping_ratio * m.damping_ratio);
    const double chirp = m.chirp_rad * (1.0 - std::exp(-2.0 * m.damping_ratio * wn * tau));
    s += m.amplitude * std::exp(-m.damping_ratio * wn * tau) *
         std::cos(wd * tau + chirp + m.phase_rad);
  }
  // The hum runs on absolute time (it does not know when the move ended).
  if (o.hum_amplitude != 0.0)
    s += o.hum_amplitude * std::sin(2.0 * std::numbers::pi * o.hum_hz * (o.start_s + tau) + 0.7);
  if (o.tail_amplitude != 0.0) s += o.tail_amplitude * std::exp(-o.tail_rate_per_s * tau);
  return s;
}

}  // namespace

FreeDecay synth_decay(const std::vector<SynthMode>& modes, const SynthOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  FreeDecay d;
  d.start_s = o.start_s;
  d.rest_position = o.rest_position;
  const auto n = static_cast<std::size_t>(std::llround(o.duration_s * o.sample_rate_hz));
  const double innovation = std::sqrt(1.0 - o.noise_ar1 * o.noise_ar1);
  double coloured = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double jitter = o.jitter_s * (2.0 * uni(rng) - 1.0);
    const double drop = uni(rng);
    // AR(1) with the stationary variance noise_std² (white when φ = 0); dropped frames do not
    // stop the noise process.
    coloured = k == 0 ? noise(rng) : o.noise_ar1 * coloured + innovation * noise(rng);
    const double e = coloured;
    double tau = static_cast<double>(k) / o.sample_rate_hz + (k > 0 ? jitter : 0.0);
    if (k > 0 && drop < o.drop_fraction) continue;
    double x = o.rest_position + signal(modes, o, tau) + o.noise_std * e;
    if (o.quantization > 0.0) x = o.quantization * std::round(x / o.quantization);
    d.time_s.push_back(o.start_s + tau);
    d.value.push_back(x - o.rest_position);
  }
  d.end_s = o.start_s + o.duration_s;
  return d;
}

Recording synth_recording(const std::vector<SynthMode>& modes, const SynthOptions& o, int moves,
                          double rest_s, double stroke) {
  Recording r;
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double dt = 1.0 / o.sample_rate_hz;
  double t = 0.0;
  double pos = 0.0;
  // A short quiet stretch before the first move.
  for (int k = 0; k < 100; ++k, t += dt) {
    r.target.push_back(t, pos);
    r.measured.push_back(t, pos + o.noise_std * noise(rng));
  }
  for (int m = 0; m < moves; ++m) {
    const double from = pos;
    const double to = (m % 2 == 0) ? stroke : 0.0;
    const int ramp = static_cast<int>(0.1 * o.sample_rate_hz);
    for (int k = 1; k <= ramp; ++k, t += dt) {
      const double g = from + (to - from) * static_cast<double>(k) / ramp;
      r.target.push_back(t, g);
      r.measured.push_back(t, g + o.noise_std * noise(rng));
    }
    pos = to;
    SynthOptions so = o;
    so.start_s = t - dt;  // the target reached `to` at the last ramp sample
    so.duration_s = rest_s;
    so.rest_position = to;
    so.seed = o.seed * 1000 + static_cast<std::uint64_t>(m);
    FreeDecay d = synth_decay(modes, so);
    // The last ramp sample already holds the final target: the decay starts there.
    r.measured.time_s.pop_back();
    r.measured.value.pop_back();
    for (std::size_t i = 0; i < d.size(); ++i) r.measured.push_back(d.time_s[i], d.value[i] + to);
    const auto n = static_cast<int>(std::llround(rest_s * o.sample_rate_hz));
    for (int k = 1; k < n; ++k) r.target.push_back(so.start_s + k * dt, to);
    t = so.start_s + n * dt;
  }
  return r;
}

}  // namespace autoshaper::identification::testing
