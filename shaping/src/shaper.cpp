#include "autoshaper/shaping/shaper.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <numbers>

namespace autoshaper::shaping {

Mode Mode::from_hz(double frequency_hz, double damping_ratio) {
  return Mode{2.0 * std::numbers::pi * frequency_hz, damping_ratio};
}

double Mode::frequency_hz() const { return natural_frequency_rad_s / (2.0 * std::numbers::pi); }

double Mode::damped_frequency_rad_s() const {
  return natural_frequency_rad_s * std::sqrt(1.0 - damping_ratio * damping_ratio);
}

void validate_mode(const Mode& mode, std::string_view what) {
  if (!std::isfinite(mode.natural_frequency_rad_s) || mode.natural_frequency_rad_s <= 0.0) {
    throw InvalidArgument(fmt::format("{}: natural frequency must be finite and > 0, got {} rad/s",
                                      what, mode.natural_frequency_rad_s));
  }
  if (!std::isfinite(mode.damping_ratio) || mode.damping_ratio < 0.0 ||
      mode.damping_ratio >= 1.0) {
    throw InvalidArgument(
        fmt::format("{}: damping ratio must be in [0, 1), got {}", what, mode.damping_ratio));
  }
}

Shaper::Shaper() : name_("none"), impulses_{{0.0, 1.0}} {}

Shaper::Shaper(std::string name, std::vector<Impulse> impulses)
    : name_(std::move(name)), impulses_(std::move(impulses)) {
  if (impulses_.empty()) throw InvalidArgument(fmt::format("shaper '{}': no impulses", name_));
  double sum = 0.0;
  for (std::size_t i = 0; i < impulses_.size(); ++i) {
    const Impulse& p = impulses_[i];
    if (!std::isfinite(p.time_s) || !std::isfinite(p.amplitude)) {
      throw InvalidArgument(fmt::format("shaper '{}': impulse {} is not finite (t = {}, A = {})",
                                        name_, i + 1, p.time_s, p.amplitude));
    }
    if (i > 0 && p.time_s < impulses_[i - 1].time_s) {
      throw InvalidArgument(fmt::format(
          "shaper '{}': impulse times must not decrease (t{} = {} s < t{} = {} s)", name_, i + 1,
          p.time_s, i, impulses_[i - 1].time_s));
    }
    sum += p.amplitude;
  }
  if (impulses_.front().time_s != 0.0) {
    throw InvalidArgument(fmt::format("shaper '{}': the first impulse must be at t = 0, got {} s",
                                      name_, impulses_.front().time_s));
  }
  if (std::abs(sum - 1.0) > 1e-9) {
    throw InvalidArgument(
        fmt::format("shaper '{}': amplitudes must sum to 1, they sum to {:.12g}", name_, sum));
  }
  // Merge coincident impulses (they arise from convolution and discretization).
  std::vector<Impulse> merged;
  merged.reserve(impulses_.size());
  for (const Impulse& p : impulses_) {
    if (!merged.empty() && merged.back().time_s == p.time_s) {
      merged.back().amplitude += p.amplitude;
    } else {
      merged.push_back(p);
    }
  }
  impulses_ = std::move(merged);
}

bool Shaper::has_negative_amplitudes() const {
  return std::any_of(impulses_.begin(), impulses_.end(),
                     [](const Impulse& p) { return p.amplitude < 0.0; });
}

Shaper Shaper::convolve(const Shaper& other) const {
  std::vector<Impulse> out;
  out.reserve(size() * other.size());
  for (const Impulse& a : impulses_) {
    for (const Impulse& b : other.impulses_) out.push_back({a.time_s + b.time_s, a.amplitude * b.amplitude});
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Impulse& x, const Impulse& y) { return x.time_s < y.time_s; });
  // Renormalise the sum against rounding: the product of two unit sums is 1 up to ~1e-16.
  return Shaper(name_ + "*" + other.name_, std::move(out));
}

}  // namespace autoshaper::shaping
