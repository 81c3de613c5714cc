// Classical estimators, kept for comparison only (benchmarks, sanity checks): they are biased
// and far above the Cramér-Rao bound, and they assume a single dominant mode.
#pragma once

#include <string>

#include "autoshaper/identification/refiner.hpp"

namespace autoshaper::identification {

struct BaselineEstimate {
  bool ok = false;
  double frequency_hz = 0.0;  // undamped natural frequency
  double damping_ratio = 0.0;
  std::string message;        // why it failed, when !ok
};

// Logarithmic decrement: δ = ln(x_0 / x_k) / k over the first and the last positive peak
// (one per cycle) that stands above 4σ of noise (σ from first differences when
// noise_std <= 0); ζ = δ / √(4π² + δ²); frequency from the mean peak spacing.
BaselineEstimate logarithmic_decrement(const DecayView& window, double noise_std = 0.0);

enum class SpectralWindow { rectangular, hann };

// FFT peak and half-power bandwidth on the longest uniform run (gaps of up to two frames
// filled), zero-padded to ≥ 16× its
// length: f = peak, ζ = (f₂ - f₁) / (2 f) with f₁, f₂ where |X|² falls to half the peak.
BaselineEstimate half_power_bandwidth(const DecayView& window, double min_frequency_hz,
                                      double max_frequency_hz,
                                      SpectralWindow taper = SpectralWindow::rectangular);

}  // namespace autoshaper::identification
