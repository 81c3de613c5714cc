#include "autoshaper/sim/plant.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Core>
#include <fmt/format.h>
#include <unsupported/Eigen/MatrixFunctions>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::sim {
namespace {

constexpr double kTwoPi = 6.283185307179586;

bool check_mode(const ModeSpec& m, std::size_t i, std::string* error) {
  auto fail = [&](const std::string& what) {
    if (error) *error = fmt::format("mode {}: {}", i + 1, what);
    return false;
  };
  if (!std::isfinite(m.frequency_hz) || m.frequency_hz <= 0.0)
    return fail(fmt::format("frequency_hz must be finite and > 0, got {}", m.frequency_hz));
  if (!std::isfinite(m.damping_ratio) || m.damping_ratio < 0.0 || m.damping_ratio >= 1.0)
    return fail(fmt::format("damping_ratio must be in [0, 1), got {}", m.damping_ratio));
  if (!std::isfinite(m.gain) || m.gain <= 0.0)
    return fail(fmt::format("gain must be finite and > 0, got {}", m.gain));
  return true;
}

}  // namespace

bool PlantOptions::is_valid(std::string* error) const {
  if (modes.empty()) {
    if (error) *error = "modes: at least one mode is needed";
    return false;
  }
  for (std::size_t i = 0; i < modes.size(); ++i)
    if (!check_mode(modes[i], i, error)) return false;
  if (!std::isfinite(cycle_period_s) || cycle_period_s <= 0.0) {
    if (error) *error = fmt::format("cycle_period_s must be finite and > 0, got {}", cycle_period_s);
    return false;
  }
  for (const ModeSpec& m : modes) {
    // The exact discretization is fine at any ratio, but a mode above Nyquist cannot be
    // observed by the tuner; refuse it as a likely unit mistake.
    if (m.frequency_hz >= 0.5 / cycle_period_s) {
      if (error)
        *error = fmt::format("mode at {} Hz is above the Nyquist frequency of the {} s cycle",
                             m.frequency_hz, cycle_period_s);
      return false;
    }
  }
  if (!std::isfinite(initial_position)) {
    if (error) *error = "initial_position must be finite";
    return false;
  }
  return true;
}

FlexiblePlant::FlexiblePlant(PlantOptions options) : period_s_(options.cycle_period_s) {
  std::string error;
  if (!options.is_valid(&error)) throw shaping::InvalidArgument("plant: " + error);
  double gain_sum = 0.0;
  for (const ModeSpec& m : options.modes) gain_sum += m.gain;
  for (const ModeSpec& m : options.modes) {
    Mode mode;
    mode.truth = ModeTruth{m.frequency_hz, m.damping_ratio, m.gain / gain_sum};
    discretize(mode);
    modes_.push_back(mode);
  }
  reset(options.initial_position);
}

namespace {

// The exact transition over dt of one mode driven by a target ramp: [x, ẋ] from the state, the
// held target's Γ0 and the ramp rate's Γ1 (augmented state [x, ẋ, u, u̇]:
// ẍ = -ω²x - 2ζωẋ + ω²u, u̇ constant over dt).
Eigen::Matrix4d transition(const ModeTruth& truth, double dt) noexcept {
  const double w = kTwoPi * truth.frequency_hz;
  const double z = truth.damping_ratio;
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m(0, 1) = 1.0;
  m(1, 0) = -w * w;
  m(1, 1) = -2.0 * z * w;
  m(1, 2) = w * w;
  m(2, 3) = 1.0;
  return (m * dt).exp();
}

}  // namespace

void FlexiblePlant::discretize(Mode& mode) const {
  const Eigen::Matrix4d e = transition(mode.truth, period_s_);
  for (int r = 0; r < 2; ++r) {
    mode.phi[r][0] = e(r, 0);
    mode.phi[r][1] = e(r, 1);
    mode.gamma0[r] = e(r, 2);
    mode.gamma1[r] = e(r, 3);
  }
}

double FlexiblePlant::step(double target) noexcept {
  const double u0 = previous_target_;
  const double du_dt = (target - u0) / period_s_;
  for (Mode& m : modes_) {
    // Work on the deviation from the held target for accuracy at large positions: with
    // d = x - u0, the same equations hold for d driven by 0 at u0 (Γ0 u0 = (1 - Φ) u0 for
    // the position, since the mode has unit DC gain).
    const double d = m.x - u0;
    const double nd = m.phi[0][0] * d + m.phi[0][1] * m.v + m.gamma1[0] * du_dt;
    const double nv = m.phi[1][0] * d + m.phi[1][1] * m.v + m.gamma1[1] * du_dt;
    m.x = u0 + nd;
    m.v = nv;
  }
  previous_target_ = target;
  ++steps_;
  return position();
}

double FlexiblePlant::step_for(double target, double duration_s) noexcept {
  if (!(duration_s > 0.0)) return position();
  const double u0 = previous_target_;
  const double du_dt = (target - u0) / duration_s;
  for (Mode& m : modes_) {
    const Eigen::Matrix4d e = transition(m.truth, duration_s);  // as step(), for this duration
    const double d = m.x - u0;
    const double nd = e(0, 0) * d + e(0, 1) * m.v + e(0, 3) * du_dt;
    const double nv = e(1, 0) * d + e(1, 1) * m.v + e(1, 3) * du_dt;
    m.x = u0 + nd;
    m.v = nv;
  }
  previous_target_ = target;
  extra_time_s_ += duration_s;
  return position();
}

double FlexiblePlant::position() const noexcept {
  double y = 0.0;
  for (const Mode& m : modes_) y += m.truth.gain * m.x;
  return y;
}

double FlexiblePlant::velocity() const noexcept {
  double v = 0.0;
  for (const Mode& m : modes_) v += m.truth.gain * m.v;
  return v;
}

std::vector<ModeTruth> FlexiblePlant::truth() const {
  std::vector<ModeTruth> out;
  for (const Mode& m : modes_) out.push_back(m.truth);
  return out;
}

void FlexiblePlant::set_frequency_hz(std::size_t mode, double frequency_hz) {
  Mode& m = modes_.at(mode);
  ModeSpec spec{frequency_hz, m.truth.damping_ratio, 1.0};
  std::string error;
  if (!check_mode(spec, mode, &error)) throw shaping::InvalidArgument("plant: " + error);
  if (frequency_hz >= 0.5 / period_s_)
    throw shaping::InvalidArgument(
        fmt::format("plant: mode {}: {} Hz is above the Nyquist frequency", mode + 1, frequency_hz));
  m.truth.frequency_hz = frequency_hz;
  discretize(m);
}

void FlexiblePlant::set_damping_ratio(std::size_t mode, double damping_ratio) {
  Mode& m = modes_.at(mode);
  ModeSpec spec{m.truth.frequency_hz, damping_ratio, 1.0};
  std::string error;
  if (!check_mode(spec, mode, &error)) throw shaping::InvalidArgument("plant: " + error);
  m.truth.damping_ratio = damping_ratio;
  discretize(m);
}

void FlexiblePlant::reset(double position) noexcept {
  for (Mode& m : modes_) {
    m.x = position;
    m.v = 0.0;
  }
  previous_target_ = position;
}

bool EncoderOptions::is_valid(std::string* error) const {
  if (!std::isfinite(counts_per_unit) || counts_per_unit <= 0.0) {
    if (error) *error = fmt::format("counts_per_unit must be finite and > 0, got {}", counts_per_unit);
    return false;
  }
  if (!std::isfinite(noise_counts) || noise_counts < 0.0) {
    if (error) *error = fmt::format("noise_counts must be finite and >= 0, got {}", noise_counts);
    return false;
  }
  if (!(noise_ar1_coefficient >= 0.0 && noise_ar1_coefficient < 1.0)) {
    if (error)
      *error = fmt::format("noise_ar1_coefficient must be in [0, 1), got {}", noise_ar1_coefficient);
    return false;
  }
  return true;
}

Encoder::Encoder(EncoderOptions options) : options_(options), rng_(options.seed) {
  std::string error;
  if (!options_.is_valid(&error)) throw shaping::InvalidArgument("encoder: " + error);
}

std::int32_t Encoder::counts(double position) noexcept {
  double c = position * options_.counts_per_unit;
  if (options_.noise_counts > 0.0) {
    const double phi = options_.noise_ar1_coefficient;
    if (phi == 0.0) {
      c += options_.noise_counts * noise_(rng_);
    } else {
      // The stationary start: the first sample has the full spread, as every later one.
      const double innovation = noise_started_ ? std::sqrt(1.0 - phi * phi) : 1.0;
      noise_started_ = true;
      previous_noise_counts_ =
          phi * previous_noise_counts_ + innovation * options_.noise_counts * noise_(rng_);
      c += previous_noise_counts_;
    }
  }
  c = std::round(c);
  if (options_.wrap && std::isfinite(c) && std::abs(c) < 9e18) {
    const auto wide = static_cast<std::int64_t>(c);
    return static_cast<std::int32_t>(static_cast<std::uint32_t>(static_cast<std::uint64_t>(wide)));
  }
  constexpr double lo = std::numeric_limits<std::int32_t>::min();
  constexpr double hi = std::numeric_limits<std::int32_t>::max();
  if (!(c >= lo)) return std::numeric_limits<std::int32_t>::min();
  if (c > hi) return std::numeric_limits<std::int32_t>::max();
  return static_cast<std::int32_t>(c);
}

}  // namespace autoshaper::sim
