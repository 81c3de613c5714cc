// An input shaper: a sequence of impulses (A_i, t_i) with t_1 = 0 and sum A_i = 1, and the
// flexible mode (ω, ζ) it is designed for. Shapers are plain values; they are validated on
// construction so that everything downstream (sensitivity, streaming) can rely on them.
#pragma once

#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace autoshaper::shaping {

struct Impulse {
  double time_s = 0.0;
  double amplitude = 0.0;
  friend bool operator==(const Impulse&, const Impulse&) = default;
};

// A lightly damped flexible mode ω²/(s² + 2ζωs + ω²).
struct Mode {
  double natural_frequency_rad_s = 0.0;  // ω_n
  double damping_ratio = 0.0;            // ζ, 0 <= ζ < 1

  static Mode from_hz(double frequency_hz, double damping_ratio);
  double frequency_hz() const;
  double damped_frequency_rad_s() const;  // ω_d = ω_n sqrt(1 - ζ²)
  friend bool operator==(const Mode&, const Mode&) = default;
};

// Thrown for values a user can get wrong (a flag, a configuration field); the message names
// the value and says what was expected.
class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Checks a mode: finite, ω > 0, 0 <= ζ < 1. `what` names it in the message ("mode 2").
void validate_mode(const Mode& mode, std::string_view what = "mode");

class Shaper {
 public:
  // The identity shaper: one unit impulse at t = 0 (no shaping, no delay).
  Shaper();

  // Validates: at least one impulse, finite values, t_1 = 0, times non-decreasing, sum of
  // amplitudes 1 (to 1e-9). Impulses at the same time are merged. Throws InvalidArgument.
  Shaper(std::string name, std::vector<Impulse> impulses);

  const std::string& name() const { return name_; }
  std::span<const Impulse> impulses() const { return impulses_; }
  std::size_t size() const { return impulses_.size(); }
  double duration_s() const { return impulses_.back().time_s; }
  bool has_negative_amplitudes() const;

  // The shaper whose output equals applying this one and then `other` (multi-mode shaping).
  Shaper convolve(const Shaper& other) const;

  friend bool operator==(const Shaper&, const Shaper&) = default;

 private:
  std::string name_;
  std::vector<Impulse> impulses_;
};

}  // namespace autoshaper::shaping
