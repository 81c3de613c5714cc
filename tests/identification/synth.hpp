// Synthetic free decays and recordings with a known truth, for the identification tests.
#pragma once

#include <cstdint>
#include <vector>

#include "autoshaper/identification/types.hpp"

namespace autoshaper::identification::testing {

struct SynthMode {
  double frequency_hz = 20.0;  // undamped natural frequency
  double damping_ratio = 0.03;
  double amplitude = 1.0;
  double phase_rad = 0.3;
  // Amplitude-dependent frequency: extra phase β (1 - e^{-2ζω_n τ}) (see DampedMode::chirp_rad).
  double chirp_rad = 0.0;
};

struct SynthOptions {
  double sample_rate_hz = 1000.0;
  double duration_s = 1.0;
  double noise_std = 0.01;     // stationary std of the noise
  double noise_ar1 = 0.0;      // AR(1) colour φ of the noise, per sample (0: white)
  double jitter_s = 0.0;       // uniform ±jitter_s on each timestamp
  double drop_fraction = 0.0;  // frames dropped at random
  double quantization = 0.0;   // round to this step (0: none)
  double offset = 0.0;
  double drift_per_s = 0.0;
  // A persistent floor vibration (present all the time, not decaying) added to the signal.
  double hum_hz = 0.0;
  double hum_amplitude = 0.0;
  // A servo loop's tail: tail_amplitude · e^{-tail_rate_per_s · τ} (a real pole, no oscillation).
  double tail_amplitude = 0.0;
  double tail_rate_per_s = 0.0;
  double start_s = 0.0;
  double rest_position = 0.0;  // added to the raw signal (subtracted again in FreeDecay)
  std::uint64_t seed = 1;
};

// The decay as the segmenter would hand it over (rest position already subtracted).
FreeDecay synth_decay(const std::vector<SynthMode>& modes, const SynthOptions& options);

// A recording of `moves` point-to-point moves (0.1 s ramps between 0 and `stroke`), each
// followed by `rest_s` of free decay of `modes` (same noise options).
Recording synth_recording(const std::vector<SynthMode>& modes, const SynthOptions& options,
                          int moves, double rest_s, double stroke = 10.0);

}  // namespace autoshaper::identification::testing
