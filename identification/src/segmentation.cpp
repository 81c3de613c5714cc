#include "autoshaper/identification/segmentation.hpp"

#include <algorithm>
#include <map>
#include <cmath>
#include <fmt/format.h>
#include <limits>

namespace autoshaper::identification {

std::string_view to_string(RejectionReason reason) {
  switch (reason) {
    case RejectionReason::too_short: return "too_short";
    case RejectionReason::too_many_gaps: return "too_many_gaps";
    case RejectionReason::no_oscillation: return "no_oscillation";
    case RejectionReason::clipped: return "clipped";
    case RejectionReason::disturbed: return "disturbed";
    case RejectionReason::low_confidence: return "low_confidence";
    case RejectionReason::inconsistent: return "inconsistent";
    case RejectionReason::frozen: return "frozen";
    case RejectionReason::outlier: return "outlier";
    case RejectionReason::invalid_samples: return "invalid_samples";
    case RejectionReason::nonlinear: return "nonlinear";
  }
  return "unknown";
}

namespace {
bool starts_before(const RejectedWindow& a, const RejectedWindow& b) { return a.start_s < b.start_s; }
}  // namespace

void RejectionLog::add(RejectedWindow window) {
  ++total_;
  ++by_reason_[static_cast<std::size_t>(window.reason)];
  if (max_kept_ == 0) return;
  if (kept_.size() < max_kept_) {
    kept_.push_back(std::move(window));
    std::push_heap(kept_.begin(), kept_.end(), starts_before);
  } else if (window.start_s < kept_.front().start_s) {
    std::pop_heap(kept_.begin(), kept_.end(), starts_before);
    kept_.back() = std::move(window);
    std::push_heap(kept_.begin(), kept_.end(), starts_before);
  }
}

const RejectedWindow* RejectionLog::earliest() const {
  if (kept_.empty()) return nullptr;
  return &*std::min_element(kept_.begin(), kept_.end(), starts_before);
}

std::vector<RejectedWindow> RejectionLog::take_kept() {
  std::sort_heap(kept_.begin(), kept_.end(), starts_before);
  std::vector<RejectedWindow> out;
  out.swap(kept_);
  return out;
}

double ModeEstimate::natural_frequency_rad_s() const {
  return 2.0 * 3.14159265358979323846 * frequency_hz;
}

shaping::Mode ModeEstimate::mode() const {
  return shaping::Mode::from_hz(frequency_hz, damping_ratio);
}

bool SegmentationOptions::is_valid(std::string* error) const {
  auto fail = [error](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (!(target_rest_tolerance >= 0.0) || !std::isfinite(target_rest_tolerance))
    return fail(fmt::format("segmentation.target_rest_tolerance must be finite and >= 0, got {}",
                            target_rest_tolerance));
  if (!(min_reported_rest_s >= 0.0))
    return fail(fmt::format("segmentation.min_reported_rest_s must be >= 0, got {}",
                            min_reported_rest_s));
  if (!(min_window_s > 0.0))
    return fail(fmt::format("segmentation.min_window_s must be > 0, got {}", min_window_s));
  if (!(max_window_s > min_window_s) || !std::isfinite(max_window_s))
    return fail(fmt::format("segmentation.max_window_s ({}) must be finite and > min_window_s ({})",
                            max_window_s, min_window_s));
  if (min_samples < 16)
    return fail(fmt::format("segmentation.min_samples must be >= 16, got {}", min_samples));
  if (max_window_samples < min_samples)
    return fail(fmt::format("segmentation.max_window_samples ({}) must be >= min_samples ({})",
                            max_window_samples, min_samples));
  if (!(settle_delay_s >= 0.0) || settle_delay_s >= max_window_s)
    return fail(fmt::format("segmentation.settle_delay_s must be in [0, max_window_s), got {}",
                            settle_delay_s));
  if (!(max_filled_fraction >= 0.0 && max_filled_fraction < 1.0))
    return fail(fmt::format("segmentation.max_filled_fraction must be in [0, 1), got {}",
                            max_filled_fraction));
  if (clip_min_run < 2)
    return fail(fmt::format("segmentation.clip_min_run must be >= 2, got {}", clip_min_run));
  if (!(disturbance_ratio > 1.0))
    return fail(
        fmt::format("segmentation.disturbance_ratio must be > 1, got {}", disturbance_ratio));
  if (saturation_min && saturation_max && !(*saturation_min < *saturation_max))
    return fail("segmentation.saturation_min must be below saturation_max");
  return true;
}

DecaySegmenter::DecaySegmenter(SegmentationOptions options) : options_(std::move(options)) {}

void DecaySegmenter::push_target(double time_s, double target) {
  last_time_s_ = std::max(last_time_s_, time_s);
  if (!have_target_) {
    have_target_ = true;
    last_target_ = target;
    rest_start_s_ = time_s;
    return;
  }
  const bool changed = std::abs(target - last_target_) > options_.target_rest_tolerance;
  last_target_ = target;
  if (!changed) return;
  if (!in_move_) {
    ++moves_;
    in_move_ = true;
  }
  if (moved_) close_rest(time_s);
  // The target reached this value now: if it holds, a rest (free decay) starts here.
  moved_ = true;
  rest_start_s_ = time_s;
  current_ = FreeDecay{};
  current_cut_ = false;
  current_.start_s = time_s;
  current_.rest_position = target;
}

void DecaySegmenter::push_measured(double time_s, double value) {
  last_time_s_ = std::max(last_time_s_, time_s);
  if (!moved_) return;
  const double tau = time_s - rest_start_s_;
  if (tau < options_.settle_delay_s || tau >= options_.max_window_s) return;
  // The move has ended once the target has held as long as a rest must (a shorter hold is a
  // pause inside the move). Comparing with 0 instead counted every sample of a move as a move
  // when the measurement comes a little after the target of the same cycle (as on a bus).
  if (tau >= options_.min_reported_rest_s) in_move_ = false;
  if (current_.size() >= options_.max_window_samples) {
    if (!current_cut_) {
      current_cut_ = true;
      ++windows_cut_;
    }
    return;
  }
  current_.time_s.push_back(time_s);
  current_.value.push_back(value - current_.rest_position);
}

void DecaySegmenter::close_rest(double end_s) {
  FreeDecay decay = std::move(current_);
  current_ = FreeDecay{};
  current_cut_ = false;
  // Samples at or after the next move start belong to the move.
  std::size_t keep = decay.time_s.size();
  while (keep > 0 && decay.time_s[keep - 1] >= end_s) --keep;
  decay.time_s.resize(keep);
  decay.value.resize(keep);
  const double duration = end_s - decay.start_s;
  if (duration < options_.min_reported_rest_s) return;  // a pause inside a move
  decay.end_s = std::min(end_s, decay.start_s + options_.max_window_s);
  const double kept_s = decay.end_s - decay.start_s;
  if (kept_s < options_.min_window_s || decay.size() < options_.min_samples) {
    rejected_.push_back(RejectedWindow{
        decay.start_s, RejectionReason::too_short,
        fmt::format("{:.3f} s and {} samples at rest (need {:.3f} s and {})", kept_s,
                    decay.size(), options_.min_window_s, options_.min_samples)});
    return;
  }
  ready_.push_back(std::move(decay));
}

void DecaySegmenter::finish() {
  if (moved_) {
    // The end of data closes the rest just after the last sample.
    close_rest(std::nextafter(last_time_s_, std::numeric_limits<double>::infinity()));
    moved_ = false;
  }
}

bool DecaySegmenter::pop_window(FreeDecay& out) {
  if (ready_.empty()) return false;
  out = std::move(ready_.front());
  ready_.pop_front();
  return true;
}

std::vector<RejectedWindow> DecaySegmenter::take_rejected() {
  std::vector<RejectedWindow> out;
  out.swap(rejected_);
  return out;
}

std::vector<FreeDecay> segment_free_decays(const Recording& recording,
                                           const SegmentationOptions& options,
                                           std::vector<RejectedWindow>* rejected,
                                           bool use_secondary) {
  const TimeSeries& signal =
      use_secondary && recording.secondary ? *recording.secondary : recording.measured;
  DecaySegmenter segmenter(options);
  std::vector<FreeDecay> out;
  std::size_t i = 0;
  std::size_t j = 0;
  auto drain = [&] {
    FreeDecay d;
    while (segmenter.pop_window(d)) out.push_back(std::move(d));
    if (rejected) {
      for (auto& r : segmenter.take_rejected()) rejected->push_back(std::move(r));
    }
  };
  // Merge the two streams by time; at equal times the target goes first.
  while (i < recording.target.size() || j < signal.size()) {
    const bool take_target =
        j >= signal.size() ||
        (i < recording.target.size() && recording.target.time_s[i] <= signal.time_s[j]);
    if (take_target) {
      segmenter.push_target(recording.target.time_s[i], recording.target.value[i]);
      ++i;
    } else {
      segmenter.push_measured(signal.time_s[j], signal.value[j]);
      ++j;
    }
    drain();
  }
  segmenter.finish();
  drain();
  return out;
}

double median_sample_period(std::span<const double> time_s) {
  if (time_s.size() < 2) return 0.0;
  std::vector<double> dt(time_s.size() - 1);
  for (std::size_t i = 1; i < time_s.size(); ++i) dt[i - 1] = time_s[i] - time_s[i - 1];
  auto mid = dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2);
  std::nth_element(dt.begin(), mid, dt.end());
  return *mid;
}

namespace {

// Integer grid index of every sample (see UniformRun): a first-order phase-tracking loop on
// the expected next grid time, so a slowly drifting clock is followed and jitter averaged.
std::vector<long long> grid_pass(std::span<const double> t, double period) {
  std::vector<long long> k(t.size());
  if (t.empty()) return k;
  constexpr double kGain = 0.1;
  const double inv_period = 1.0 / period;
  double grid = t[0];
  k[0] = 0;
  for (std::size_t i = 1; i < t.size(); ++i) {
    double steps = std::max(0.0, std::floor((t[i] - grid) * inv_period + 0.5));
    // A gap of more than 2^50 periods (or an infinite time) is a gap all the same; the bound
    // keeps the index sum far from overflowing long long.
    if (!(steps <= 0x1p50)) steps = 0x1p50;
    const double expected = grid + steps * period;
    grid = expected + kGain * (t[i] - expected);
    k[i] = k[i - 1] + static_cast<long long>(steps);
  }
  return k;
}

std::vector<long long> grid_indices(std::span<const double> t, double* period) {
  *period = median_sample_period(t);
  if (t.size() < 3 || !(*period > 0.0)) return std::vector<long long>(t.size(), 0);
  // Dropped frames pull the median up: average the spacings near one period instead.
  for (int iteration = 0; iteration < 3; ++iteration) {
    double sum = 0.0;
    std::size_t count = 0;
    for (std::size_t i = 1; i < t.size(); ++i) {
      const double dt = t[i] - t[i - 1];
      if (dt > 0.5 * *period && dt < 1.5 * *period) {
        sum += dt;
        ++count;
      }
    }
    if (count > 0) *period = sum / static_cast<double>(count);
  }
  std::vector<long long> k = grid_pass(t, *period);
  // Refine the period by least squares of time against index, then assign again.
  {
  const double n = static_cast<double>(t.size());
  double sk = 0.0, st = 0.0, skk = 0.0, skt = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double ki = static_cast<double>(k[i]);
    const double ti = t[i] - t[0];
    sk += ki;
    st += ti;
    skk += ki * ki;
    skt += ki * ti;
  }
  const double den = n * skk - sk * sk;
  if (den > 0.0) {
    const double refined = (n * skt - sk * st) / den;
    if (refined > 0.5 * *period && refined < 1.5 * *period) {
      *period = refined;
      k = grid_pass(t, *period);
    }
  }
  }
  return k;
}

}  // namespace

namespace {

// Calls fn(run) for every maximal run (gaps of at most max_filled_gap frames bridged).
template <typename Fn>
void for_each_run(std::span<const double> time_s, std::size_t max_filled_gap, Fn&& fn) {
  double period = 0.0;
  const std::vector<long long> k = grid_indices(time_s, &period);
  if (!(period > 0.0)) {
    UniformRun r;
    r.count = 1;
    r.grid_length = 1;
    fn(r);
    return;
  }
  const auto max_step = static_cast<long long>(max_filled_gap) + 1;
  std::size_t first = 0;
  auto emit = [&](std::size_t end) {
    UniformRun r;
    r.first = first;
    r.count = end - first;
    r.grid_length = static_cast<std::size_t>(k[end - 1] - k[first]) + 1;
    r.filled = r.grid_length - r.count;
    r.sample_period_s = period;
    fn(r);
  };
  for (std::size_t i = 1; i < time_s.size(); ++i) {
    const long long step = k[i] - k[i - 1];
    if (step < 1 || step > max_step) {
      emit(i);
      first = i;
    }
  }
  emit(time_s.size());
}

}  // namespace

std::vector<UniformRun> uniform_runs(std::span<const double> time_s, std::size_t max_filled_gap) {
  std::vector<UniformRun> runs;
  if (time_s.empty()) return runs;
  for_each_run(time_s, max_filled_gap, [&](const UniformRun& r) { runs.push_back(r); });
  return runs;
}

UniformRun longest_uniform_run(std::span<const UniformRun> runs) {
  UniformRun best;
  for (const UniformRun& r : runs)
    if (r.grid_length > best.grid_length) best = r;
  return best;
}

UniformRun longest_uniform_run(std::span<const double> time_s, std::size_t max_filled_gap) {
  if (time_s.empty()) return UniformRun{};
  return longest_uniform_run(uniform_runs(time_s, max_filled_gap));
}

UniformRun strongest_uniform_run(std::span<const double> time_s, std::span<const double> values,
                                 std::size_t max_filled_gap, std::size_t min_length) {
  if (time_s.empty()) return UniformRun{};
  return strongest_uniform_run(uniform_runs(time_s, max_filled_gap), values, min_length);
}

UniformRun strongest_uniform_run(std::span<const UniformRun> runs, std::span<const double> values,
                                 std::size_t min_length) {
  if (values.empty()) return UniformRun{};
  const std::size_t n = values.size();
  const std::size_t tail = std::max<std::size_t>(n / 4, 1);
  double rest = 0.0;
  for (std::size_t i = n - tail; i < n; ++i) rest += values[i];
  rest /= static_cast<double>(tail);
  UniformRun best;
  UniformRun longest;
  double best_energy = -1.0;
  for (const UniformRun& r : runs) {
    if (r.grid_length > longest.grid_length) longest = r;
    if (r.grid_length < min_length) continue;
    double e = 0.0;
    for (std::size_t i = r.first; i < r.first + r.count; ++i) e += (values[i] - rest) * (values[i] - rest);
    if (e > best_energy) {
      best_energy = e;
      best = r;
    }
  }
  return best_energy >= 0.0 ? best : longest;
}

std::vector<double> uniform_run_values(std::span<const double> time_s,
                                       std::span<const double> values, const UniformRun& run) {
  std::vector<double> out;
  if (run.count == 0) return out;
  // Nothing filled: every step in the run is one frame, and the grid indices (a phase-tracking
  // pass over every sample, a tenth of a one-window identification) are not needed.
  const auto first = values.begin() + static_cast<std::ptrdiff_t>(run.first);
  if (run.filled == 0) return std::vector<double>(first, first + static_cast<std::ptrdiff_t>(run.count));
  double period = 0.0;
  const std::vector<long long> k = grid_indices(time_s, &period);
  out.reserve(run.grid_length);
  out.push_back(values[run.first]);
  for (std::size_t i = run.first + 1; i < run.first + run.count; ++i) {
    const long long step = k[i] - k[i - 1];
    for (long long j = 1; j < step; ++j) {
      const double w = static_cast<double>(j) / static_cast<double>(step);
      out.push_back(values[i - 1] + w * (values[i] - values[i - 1]));
    }
    out.push_back(values[i]);
  }
  return out;
}

std::optional<double> detect_quantization_step(std::span<const double> values) {
  double smallest = std::numeric_limits<double>::infinity();
  std::size_t changes = 0;
  for (std::size_t i = 1; i < values.size(); ++i) {
    const double d = std::abs(values[i] - values[i - 1]);
    if (d > 0.0) {
      smallest = std::min(smallest, d);
      ++changes;
    }
  }
  if (changes < 10 || !std::isfinite(smallest)) return std::nullopt;
  for (std::size_t i = 1; i < values.size(); ++i) {
    const double ratio = std::abs(values[i] - values[i - 1]) / smallest;
    if (std::abs(ratio - std::round(ratio)) > 1e-3 * std::max(1.0, ratio)) return std::nullopt;
  }
  return smallest;
}

double difference_noise_std(std::span<const double> values) {
  if (values.size() < 3) return 0.0;
  std::vector<double> d(values.size() - 1);
  for (std::size_t i = 1; i < values.size(); ++i) d[i - 1] = std::abs(values[i] - values[i - 1]);
  auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
  std::nth_element(d.begin(), mid, d.end());
  return *mid / 0.6745 / std::sqrt(2.0);
}

namespace {

// Longest-run clip detector: counts runs of >= min_run samples equal to `extreme`.
std::size_t runs_at(std::span<const double> v, double extreme, std::size_t min_run) {
  std::size_t runs = 0;
  std::size_t len = 0;
  for (std::size_t i = 0; i <= v.size(); ++i) {
    if (i < v.size() && v[i] == extreme) {
      ++len;
    } else {
      if (len >= min_run) ++runs;
      len = 0;
    }
  }
  return runs;
}

}  // namespace

std::optional<RejectedWindow> check_free_decay(const FreeDecay& decay,
                                               const SegmentationOptions& options,
                                               double quantization_step,
                                               std::vector<UniformRun>* runs) {
  const std::span<const double> v(decay.value);
  if (decay.size() < options.min_samples) {
    return RejectedWindow{decay.start_s, RejectionReason::too_short,
                          fmt::format("{} samples (need {})", decay.size(), options.min_samples)};
  }
  // Nothing below holds for samples that are not numbers or times that go back (a corrupt
  // log, a failed sensor); the fit would turn them into NaN estimates.
  if (!std::isfinite(decay.start_s) || !std::isfinite(decay.rest_position)) {
    return RejectedWindow{decay.start_s, RejectionReason::invalid_samples,
                          fmt::format("the window starts at t = {} with rest position {}",
                                      decay.start_s, decay.rest_position)};
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(decay.time_s[i]) || !std::isfinite(v[i])) {
      return RejectedWindow{decay.start_s, RejectionReason::invalid_samples,
                            fmt::format("sample {} (t = {}) has value {}: not finite", i,
                                        decay.time_s[i], v[i])};
    }
    if (i > 0 && decay.time_s[i] < decay.time_s[i - 1]) {
      return RejectedWindow{decay.start_s, RejectionReason::invalid_samples,
                            fmt::format("sample {} goes back in time: t = {} after {}", i,
                                        decay.time_s[i], decay.time_s[i - 1])};
    }
  }
  // Known saturation limits.
  if (options.saturation_min || options.saturation_max) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      const double x = v[i] + decay.rest_position;
      if ((options.saturation_min && x <= *options.saturation_min) ||
          (options.saturation_max && x >= *options.saturation_max)) {
        return RejectedWindow{decay.start_s, RejectionReason::clipped,
                              fmt::format("measured {} reaches the saturation limit at t = {:.4f} s",
                                          x, decay.time_s[i])};
      }
    }
  }
  const auto [lo_it, hi_it] = std::minmax_element(v.begin(), v.end());
  const double lo = *lo_it;
  const double hi = *hi_it;
  // A real sensor after a move shows at least noise or a count of quantization: a value that
  // never changes over the whole window is a frozen sensor or a stale register.
  if (hi == lo) {
    return RejectedWindow{
        decay.start_s, RejectionReason::frozen,
        fmt::format("the measurement holds {} in all {} samples over {:.3f} s (frozen sensor?)",
                    hi + decay.rest_position, v.size(), decay.duration_s())};
  }
  const bool big_enough =
      quantization_step <= 0.0 || (hi - lo) >= options.clip_min_range_steps * quantization_step;
  if (big_enough && hi > lo) {
    const std::size_t top = runs_at(v, hi, options.clip_min_run);
    const std::size_t bottom = runs_at(v, lo, options.clip_min_run);
    if (top >= 2 || bottom >= 2) {
      return RejectedWindow{
          decay.start_s, RejectionReason::clipped,
          fmt::format("the signal holds its {} value {} in {} separate flat runs",
                      top >= 2 ? "maximum" : "minimum", top >= 2 ? hi : lo,
                      top >= 2 ? top : bottom)};
    }
    // Saturated for part of the window only: the window's extremes lie outside that part, but
    // the peaks inside it are cut flat at one value. Count flat runs at local peaks (both
    // neighbours on the same side) by value; a decaying vibration peaks at a different value
    // every cycle. Only peaks well above the noise and the quantization step count (the tail
    // of a decay sits on a few counts and peaks flat there naturally), and only runs twice
    // as long as a natural peak of that size holds one count.
    const double floor = std::max(20.0 * quantization_step, 10.0 * difference_noise_std(v));
    std::map<double, std::size_t> flat_peaks;
    for (std::size_t i = 0; i < v.size();) {
      std::size_t j = i;
      while (j + 1 < v.size() && v[j + 1] == v[i]) ++j;
      const std::size_t len = j - i + 1;
      if (len >= 2 * options.clip_min_run && i > 0 && j + 1 < v.size() &&
          std::abs(v[i]) >= floor && (v[i - 1] - v[i]) * (v[j + 1] - v[i]) > 0.0)
        ++flat_peaks[v[i]];
      i = j + 1;
    }
    for (const auto& [value, count] : flat_peaks) {
      if (count >= 3) {
        return RejectedWindow{
            decay.start_s, RejectionReason::clipped,
            fmt::format("the signal peaks flat at {} in {} separate runs of at least {} samples: "
                        "a limit (saturated sensor or drive) for part of the window",
                        value + decay.rest_position, count, options.clip_min_run)};
      }
    }
  }
  // Disturbance: the vibration must not grow from one quarter of the window to the next.
  {
    const std::size_t n = v.size();
    const std::size_t q = n / 4;
    double tail_mean = 0.0;
    for (std::size_t i = n - q; i < n; ++i) tail_mean += v[i];
    tail_mean /= static_cast<double>(q);
    const double noise = std::max(difference_noise_std(v), quantization_step / std::sqrt(12.0));
    double prev_rms = -1.0;
    for (std::size_t part = 0; part < 4; ++part) {
      const std::size_t b = part * q;
      const std::size_t e = part == 3 ? n : b + q;
      double ss = 0.0;
      for (std::size_t i = b; i < e; ++i) ss += (v[i] - tail_mean) * (v[i] - tail_mean);
      const double rms = std::sqrt(ss / static_cast<double>(e - b));
      if (prev_rms >= 0.0 && rms > options.disturbance_ratio * prev_rms + 3.0 * noise) {
        return RejectedWindow{
            decay.start_s, RejectionReason::disturbed,
            fmt::format("vibration grows from {:.4g} to {:.4g} RMS around t = {:.3f} s", prev_rms,
                        rms, decay.time_s[b])};
      }
      prev_rms = rms;
    }
  }
  std::vector<UniformRun> own;
  std::vector<UniformRun>& all = runs ? *runs : own;
  all = uniform_runs(decay.time_s, options.max_filled_gap);
  const UniformRun run = longest_uniform_run(all);
  if (run.grid_length < options.min_samples ||
      static_cast<double>(run.filled) > options.max_filled_fraction * static_cast<double>(run.grid_length)) {
    return RejectedWindow{
        decay.start_s, RejectionReason::too_many_gaps,
        fmt::format("the longest run bridging gaps of at most {} dropped frames has {} samples "
                    "({} filled); need {} with at most {:.0f} % filled",
                    options.max_filled_gap, run.grid_length, run.filled, options.min_samples,
                    100.0 * options.max_filled_fraction)};
  }
  return std::nullopt;
}

}  // namespace autoshaper::identification
