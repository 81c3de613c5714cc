#include "autoshaper/shaping/streaming.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

#include <fmt/format.h>

namespace autoshaper::shaping {

DiscreteShaper::DiscreteShaper() : taps_{{0, 1.0}} {}

DiscreteShaper::DiscreteShaper(const Shaper& shaper, double sample_period_s,
                               const DiscretizationOptions& options)
    : shaper_(discretize(shaper, sample_period_s, options)), sample_period_s_(sample_period_s) {
  build_taps();
}

DiscreteShaper DiscreteShaper::from_grid_shaper(const Shaper& on_grid, double sample_period_s) {
  if (!std::isfinite(sample_period_s) || sample_period_s <= 0.0) {
    throw InvalidArgument(fmt::format("sample period must be finite and > 0 s, got {}", sample_period_s));
  }
  for (const Impulse& imp : on_grid.impulses()) {
    const double k = imp.time_s / sample_period_s;
    if (std::abs(k - std::round(k)) > 1e-9 * std::max(1.0, k)) {
      throw InvalidArgument(fmt::format(
          "shaper '{}': impulse at {} s is not on the {} s grid", on_grid.name(), imp.time_s,
          sample_period_s));
    }
  }
  DiscreteShaper d;
  d.shaper_ = on_grid;
  d.sample_period_s_ = sample_period_s;
  d.build_taps();
  return d;
}

void DiscreteShaper::build_taps() {
  taps_.clear();
  for (const Impulse& imp : shaper_.impulses()) {
    const auto k = static_cast<std::size_t>(std::llround(imp.time_s / sample_period_s_));
    if (!taps_.empty() && taps_.back().delay_samples == k) {
      taps_.back().amplitude += imp.amplitude;
    } else {
      taps_.push_back({k, imp.amplitude});
    }
  }
}

double DiscreteShaper::centroid_delay_samples() const {
  double d = 0.0;
  for (const Tap& t : taps_) d += t.amplitude * static_cast<double>(t.delay_samples);
  return d;
}

TargetHistory::TargetHistory(std::size_t capacity, double initial)
    : values_(std::bit_ceil(std::max<std::size_t>(capacity, 1)), initial),
      mask_(values_.size() - 1) {}

void TargetHistory::fill(double target) noexcept {
  std::fill(values_.begin(), values_.end(), target);
}

bool TargetHistory::at_rest(std::size_t span, double tolerance) const noexcept {
  const double newest = at(0);
  span = std::min(span, capacity());
  for (std::size_t d = 1; d < span; ++d) {
    if (!(std::abs(at(d) - newest) <= tolerance)) return false;
  }
  return true;
}

StreamingShaper::StreamingShaper(std::size_t capacity_samples, double initial_target)
    : history_(capacity_samples, initial_target) {}

bool StreamingShaper::set_shaper(const DiscreteShaper* shaper) noexcept {
  if (shaper && shaper->length_samples() > history_.capacity()) return false;
  shaper_ = shaper;
  return true;
}

}  // namespace autoshaper::shaping
