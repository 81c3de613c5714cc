// Matrix pencil initializer (Hua & Sarkar, IEEE Trans. ASSP 38(5), 1990): damped modes of
// uniformly sampled data with no starting guess. Run it on a gap-free uniform run only (see
// longest_uniform_run): samples around a dropped frame are not contiguous.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace autoshaper::identification {

struct PencilOptions {
  // At most this many modes are returned (2 singular values per mode, 1 for an offset).
  int max_modes = 3;
  // Cap on the pencil parameter L (Hua & Sarkar suggest N/3). The pencil only initializes the
  // refiner, so a small L costs little accuracy and keeps the SVD cheap (O(N·L + L³)).
  std::size_t max_pencil_parameter = 40;
  // Singular values above threshold_factor·σ·(√(N-L) + √(L+1)) are signal: the count gives
  // the model order (1.5 found the right order in 99 of 100 two-mode trials).
  double threshold_factor = 1.5;
  // Band of interest (Hz). max 0: 0.45 × the sample rate. Poles outside are dropped, and when
  // the band ends far below the sample rate the data are averaged and decimated first
  // (a moving average keeps the poles of a sum of exponentials, it only scales residues).
  double min_frequency_hz = 0.0;
  double max_frequency_hz = 0.0;
  // Poles more damped than this are not vibration modes (offset, drift, servo transient).
  double max_damping_ratio = 0.9;
  // Noise standard deviation if known (a quiet stretch); else estimated from the trailing
  // singular values.
  std::optional<double> noise_std;
  // Keep only modes that persist (within 5 % in frequency) at model order M + 2.
  bool check_order_stability = true;

  bool is_valid(std::string* error) const;
};

struct PencilMode {
  double natural_frequency_rad_s = 0.0;
  double damping_ratio = 0.0;
};

struct PencilResult {
  std::vector<PencilMode> modes;  // physical modes in band, by increasing frequency
  // Real poles that decay within the data (rates α in 1/s, e^{-ατ}): a servo loop's tail, a
  // settling transient. Not modes; an offset or a drift (α ≈ 0) is not among them.
  std::vector<double> transient_rates;
  std::size_t model_order = 0;    // number of singular values counted as signal
  std::size_t pencil_parameter = 0;
  std::size_t decimation = 1;
  double noise_std = 0.0;             // of the input samples
  std::vector<double> singular_values;  // descending, of the (decimated) Hankel matrix
};

// `samples` uniformly spaced by sample_period_s. Returns no modes (never throws) when the data
// are too short (< 16 samples) or hold nothing above the noise.
PencilResult matrix_pencil(std::span<const double> samples, double sample_period_s,
                           const PencilOptions& options = {});

}  // namespace autoshaper::identification
