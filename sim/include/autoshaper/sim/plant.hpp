// The simulated machine behind a virtual axis: a flexible load driven by the position target.
//
// The load position is y = Σ_i g_i x_i, where each mode x_i follows the seed's
// ω_i²/(s² + 2ζ_iω_i s + ω_i²) driven by the target u, and the gains g_i are weights
// normalized to sum to 1 (so the load comes to rest at the target). The target is taken as
// linear between two cycles (first-order hold, as a drive interpolates CSP set-points), and
// each mode is advanced by the exact discretization of that: the matrix exponential of the
// augmented system [x, ẋ, u, u̇]. The state is kept as physical position and velocity, so
// that a mode's frequency or damping can change (a payload change, drift) without a jump in
// the position.
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace autoshaper::sim {

struct ModeSpec {
  double frequency_hz = 10.0;  // undamped natural frequency
  double damping_ratio = 0.02;  // 0 <= ζ < 1
  double gain = 1.0;            // relative weight in the load position (> 0)
};

struct PlantOptions {
  std::vector<ModeSpec> modes;  // at least one
  double cycle_period_s = 1e-3;  // one step() advances this much
  double initial_position = 0.0;  // the load and target at rest here
  // Names the bad field: "mode 2: damping_ratio must be in [0, 1), got 1.5".
  bool is_valid(std::string* error) const;
};

// What the simulator knows and the tuner should find.
struct ModeTruth {
  double frequency_hz = 0.0;
  double damping_ratio = 0.0;
  double gain = 0.0;  // normalized
};

class FlexiblePlant {
 public:
  // Throws shaping::InvalidArgument when the options are not valid.
  explicit FlexiblePlant(PlantOptions options);

  // Advances one cycle: the target moves linearly from the previous one to `target`; returns
  // the load position at the end of the cycle. Allocates nothing.
  double step(double target) noexcept;
  // The same over any duration > 0 (a cycle that came early or late): the target moves
  // linearly from the previous one to `target` over `duration_s`. Computes the transition for
  // that duration (a 4×4 matrix exponential per mode); allocates nothing.
  double step_for(double target, double duration_s) noexcept;

  double position() const noexcept;
  double velocity() const noexcept;
  double target() const noexcept { return previous_target_; }
  double time_s() const noexcept { return static_cast<double>(steps_) * period_s_ + extra_time_s_; }
  std::uint64_t steps() const noexcept { return steps_; }
  double cycle_period_s() const noexcept { return period_s_; }

  std::size_t mode_count() const noexcept { return modes_.size(); }
  const ModeTruth& truth(std::size_t mode) const { return modes_.at(mode).truth; }
  std::vector<ModeTruth> truth() const;
  // Changes a mode from the next step on; position and velocity stay as they are. Throws
  // shaping::InvalidArgument for a bad value, std::out_of_range for a bad index.
  void set_frequency_hz(std::size_t mode, double frequency_hz);
  void set_damping_ratio(std::size_t mode, double damping_ratio);

  // Everything at rest at `position`.
  void reset(double position) noexcept;

 private:
  struct Mode {
    ModeTruth truth;
    // x_{k+1} = Φ x_k + Γ0 u_k + Γ1 (u_{k+1} - u_k) / T
    double phi[2][2]{};
    double gamma0[2]{};
    double gamma1[2]{};
    double x = 0.0;
    double v = 0.0;
  };
  void discretize(Mode& mode) const;

  std::vector<Mode> modes_;
  double period_s_;
  double previous_target_ = 0.0;
  std::uint64_t steps_ = 0;
  double extra_time_s_ = 0.0;  // advanced by step_for()
};

// An incremental encoder on the load: counts = round(y · counts_per_unit + n_k), with a seeded
// generator so that a run is reproducible. The noise n_k is white N(0, σ²), or coloured:
// AR(1) n_k = φ n_{k-1} + sqrt(1 − φ²) σ w_k (w_k white, unit variance), whose spread stays σ
// and whose lag-1 autocorrelation is φ (a drive's filtered position, an interpolated encoder).
struct EncoderOptions {
  double counts_per_unit = 10000.0;
  double noise_counts = 0.0;  // σ of Gaussian noise before quantization, in counts
  std::uint64_t seed = 1;
  // false: counts saturate at the int32 limits; true: they wrap modulo 2^32 (INT32_MAX + 1 is
  // INT32_MIN), as a drive's position counter does with its position range limit (0x607B).
  bool wrap = false;
  // φ of the AR(1) noise, in [0, 1): 0 (the default) is white noise.
  double noise_ar1_coefficient = 0.0;
  bool is_valid(std::string* error) const;
};

class Encoder {
 public:
  explicit Encoder(EncoderOptions options);
  // Saturates to the int32 range (0x6064 is an INTEGER32), or wraps (options.wrap).
  std::int32_t counts(double position) noexcept;
  double counts_per_unit() const noexcept { return options_.counts_per_unit; }

 private:
  EncoderOptions options_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
  double previous_noise_counts_ = 0.0;  // n_{k-1} of the AR(1) noise
  bool noise_started_ = false;
};

}  // namespace autoshaper::sim
