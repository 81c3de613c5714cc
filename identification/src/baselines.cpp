#include "autoshaper/identification/baselines.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

#include "autoshaper/identification/segmentation.hpp"

namespace autoshaper::identification {

namespace {

constexpr double kPi = std::numbers::pi;

// In-place iterative radix-2 FFT; x.size() must be a power of two.
void fft(std::vector<std::complex<double>>& x) {
  const std::size_t n = x.size();
  for (std::size_t i = 1, j = 0; i < n; ++i) {
    std::size_t bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) std::swap(x[i], x[j]);
  }
  for (std::size_t len = 2; len <= n; len <<= 1) {
    const double ang = -2.0 * kPi / static_cast<double>(len);
    const std::complex<double> wl(std::cos(ang), std::sin(ang));
    for (std::size_t i = 0; i < n; i += len) {
      std::complex<double> w(1.0, 0.0);
      for (std::size_t k = 0; k < len / 2; ++k) {
        const std::complex<double> u = x[i + k];
        const std::complex<double> v = x[i + k + len / 2] * w;
        x[i + k] = u + v;
        x[i + k + len / 2] = u - v;
        w *= wl;
      }
    }
  }
}

}  // namespace

BaselineEstimate logarithmic_decrement(const DecayView& window, double noise_std) {
  BaselineEstimate r;
  const std::size_t n = window.value.size();
  if (n < 16) {
    r.message = "too few samples";
    return r;
  }
  double offset = 0.0;
  const std::size_t tail = std::max<std::size_t>(n / 5, 1);
  for (std::size_t i = n - tail; i < n; ++i) offset += window.value[i];
  offset /= static_cast<double>(tail);
  const double sigma = noise_std > 0.0 ? noise_std : difference_noise_std(window.value);
  const double hyst = 2.0 * sigma;
  // One peak per cycle: the maximum between an upward crossing of +hyst and the next downward
  // crossing of -hyst.
  std::vector<std::pair<double, double>> peaks;  // (time, value)
  bool high = false;
  double best = 0.0;
  double best_t = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = window.value[i] - offset;
    if (!high && x > hyst) {
      high = true;
      best = x;
      best_t = window.time_s[i];
    } else if (high) {
      if (x > best) {
        best = x;
        best_t = window.time_s[i];
      }
      if (x < -hyst) {
        high = false;
        peaks.emplace_back(best_t, best);
      }
    }
  }
  // Drop the first peak if it is a partial one at the window start, keep peaks above 4σ.
  if (!peaks.empty() && peaks.front().first == window.time_s.front()) peaks.erase(peaks.begin());
  std::size_t last = 0;
  while (last + 1 < peaks.size() && peaks[last + 1].second > 4.0 * sigma &&
         peaks[last + 1].second < peaks[last].second * 1.5)
    ++last;
  if (peaks.empty() || last == 0) {
    r.message = "fewer than two cycles above the noise";
    return r;
  }
  const double k = static_cast<double>(last);
  const double delta = std::log(peaks[0].second / peaks[last].second) / k;
  r.damping_ratio = delta / std::sqrt(4.0 * kPi * kPi + delta * delta);
  const double fd = k / (peaks[last].first - peaks[0].first);
  r.frequency_hz = fd / std::sqrt(1.0 - r.damping_ratio * r.damping_ratio);
  r.ok = delta > 0.0;
  if (!r.ok) r.message = "peaks do not decay";
  return r;
}

BaselineEstimate half_power_bandwidth(const DecayView& window, double min_frequency_hz,
                                      double max_frequency_hz, SpectralWindow taper) {
  BaselineEstimate r;
  const UniformRun run = longest_uniform_run(window.time_s, 2);
  const std::vector<double> values = uniform_run_values(window.time_s, window.value, run);
  if (run.grid_length < 16) {
    r.message = "no gap-free run of 16 samples";
    return r;
  }
  const double dt = run.sample_period_s;
  double mean = 0.0;
  for (const double v : values) mean += v;
  mean /= static_cast<double>(values.size());
  std::size_t nfft = 1;
  while (nfft < 16 * values.size()) nfft <<= 1;
  std::vector<std::complex<double>> x(nfft, 0.0);
  for (std::size_t i = 0; i < values.size(); ++i) {
    double w = 1.0;
    if (taper == SpectralWindow::hann) {
      w = 0.5 - 0.5 * std::cos(2.0 * kPi * static_cast<double>(i) /
                               static_cast<double>(values.size() - 1));
    }
    x[i] = w * (values[i] - mean);
  }
  fft(x);
  const double df = 1.0 / (static_cast<double>(nfft) * dt);
  std::vector<double> p(nfft / 2);
  for (std::size_t k = 0; k < p.size(); ++k) p[k] = std::norm(x[k]);
  const auto lo = static_cast<std::size_t>(std::max(1.0, std::ceil(min_frequency_hz / df)));
  const auto hi = std::min(p.size() - 2, static_cast<std::size_t>(max_frequency_hz / df));
  if (lo >= hi) {
    r.message = "band outside the spectrum";
    return r;
  }
  std::size_t kp = lo;
  for (std::size_t k = lo; k <= hi; ++k)
    if (p[k] > p[kp]) kp = k;
  const double half = 0.5 * p[kp];
  std::size_t a = kp;
  while (a > 0 && p[a] > half) --a;
  std::size_t b = kp;
  while (b + 1 < p.size() && p[b] > half) ++b;
  if (a == 0 || b + 1 == p.size()) {
    r.message = "half-power points outside the spectrum";
    return r;
  }
  // Linear interpolation of the crossings, parabolic interpolation of the peak.
  const double fa = (static_cast<double>(a) + (half - p[a]) / (p[a + 1] - p[a])) * df;
  const double fb = (static_cast<double>(b) - (half - p[b]) / (p[b - 1] - p[b])) * df;
  double fpk = static_cast<double>(kp) * df;
  if (kp > 0 && kp + 1 < p.size()) {
    const double den = p[kp - 1] - 2.0 * p[kp] + p[kp + 1];
    if (den < 0.0) fpk += 0.5 * (p[kp - 1] - p[kp + 1]) / den * df;
  }
  r.damping_ratio = (fb - fa) / (2.0 * fpk);
  r.frequency_hz = fpk / std::sqrt(std::max(1.0 - 2.0 * r.damping_ratio * r.damping_ratio, 1e-6));
  r.ok = true;
  return r;
}

}  // namespace autoshaper::identification
