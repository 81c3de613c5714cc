// The real-time side of shaping: a discrete shaper (taps on the servo cycle), the ring of
// past targets it convolves, and the per-axis streaming shaper. Everything that allocates
// happens at construction; the per-cycle calls allocate nothing, lock nothing and throw
// nothing, and cost O(number of taps).
#pragma once

#include <cstddef>
#include <span>
#include <vector>

#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

struct Tap {
  std::size_t delay_samples = 0;
  double amplitude = 0.0;
};

// A shaper on the cycle grid. Immutable once built, so that a real-time thread may read it
// while another thread builds the next one.
class DiscreteShaper {
 public:
  // The identity: one tap of 1 at delay 0.
  DiscreteShaper();

  // Splits the impulses onto the grid with `discretize` (keeping zero vibration and the
  // derivative constraints at the design modes given in `options`). Throws InvalidArgument.
  DiscreteShaper(const Shaper& shaper, double sample_period_s,
                 const DiscretizationOptions& options);

  // From a shaper whose impulse times already lie on the grid (to 1e-9 of a sample).
  static DiscreteShaper from_grid_shaper(const Shaper& on_grid, double sample_period_s);

  std::span<const Tap> taps() const { return taps_; }
  // Samples of history the shaper reads: the largest delay + 1.
  std::size_t length_samples() const { return taps_.back().delay_samples + 1; }
  double sample_period_s() const { return sample_period_s_; }
  // The delay (in samples) of a constant-velocity command through this shaper: Σ a_j d_j.
  double centroid_delay_samples() const;
  // The same shaper as impulses (times k·T_s), for sensitivity analysis and reports.
  const Shaper& as_shaper() const { return shaper_; }

 private:
  void build_taps();
  Shaper shaper_;
  double sample_period_s_ = 1.0;
  std::vector<Tap> taps_;
};

// The last `capacity` targets of one axis, newest first. Capacity is rounded up to a power
// of two so that indexing is a mask.
class TargetHistory {
 public:
  explicit TargetHistory(std::size_t capacity, double initial = 0.0);

  std::size_t capacity() const noexcept { return mask_ + 1; }
  void push(double target) noexcept {
    head_ = (head_ + 1) & mask_;
    values_[head_] = target;
  }
  // delay 0 is the newest target; delay must be < capacity().
  double at(std::size_t delay) const noexcept { return values_[(head_ - delay) & mask_]; }
  // Sets the whole history to one value (an axis at rest at `target`).
  void fill(double target) noexcept;
  // True when the newest `span` targets are all within `tolerance` of the newest one.
  bool at_rest(std::size_t span, double tolerance) const noexcept;

 private:
  std::vector<double> values_;
  std::size_t mask_ = 0;
  std::size_t head_ = 0;
};

// Σ a_j x_{k-d_j} over the history. The shaper must fit: length_samples() <= capacity().
inline double convolve(const DiscreteShaper& shaper, const TargetHistory& history) noexcept {
  double y = 0.0;
  for (const Tap& tap : shaper.taps()) y += tap.amplitude * history.at(tap.delay_samples);
  return y;
}

// One axis: the history plus the shaper in use. The shaper is not owned: whoever swaps
// shapers (the plugin) keeps them alive while they are in use.
class StreamingShaper {
 public:
  // capacity_samples: the longest shaper this axis may ever use, in samples.
  explicit StreamingShaper(std::size_t capacity_samples, double initial_target = 0.0);

  // Uses `shaper` from the next step on; false (and no change) if it does not fit the
  // history. nullptr means no shaping. No allocation.
  bool set_shaper(const DiscreteShaper* shaper) noexcept;
  const DiscreteShaper* shaper() const noexcept { return shaper_; }

  // Pushes the new target and returns the shaped one.
  double step(double target) noexcept {
    history_.push(target);
    return shaper_ ? convolve(*shaper_, history_) : target;
  }

  // The output another shaper would give on the same history (for a swap without a jump).
  double output_with(const DiscreteShaper* shaper) const noexcept {
    return shaper ? convolve(*shaper, history_) : history_.at(0);
  }

  const TargetHistory& history() const noexcept { return history_; }
  void reset(double target) noexcept { history_.fill(target); }

 private:
  TargetHistory history_;
  const DiscreteShaper* shaper_ = nullptr;
};

}  // namespace autoshaper::shaping
