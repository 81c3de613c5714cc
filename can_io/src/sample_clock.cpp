#include "autoshaper/can_io/sample_clock.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <stdexcept>

namespace autoshaper::can_io {

std::string_view to_string(TimeBase base) {
  switch (base) {
    case TimeBase::receive: return "receive";
    case TimeBase::sync: return "sync";
    case TimeBase::sync_grid: return "sync-grid";
    case TimeBase::pdo_grid: return "pdo-grid";
  }
  return "?";
}

std::optional<TimeBase> time_base_from_string(std::string_view text) {
  if (text == "receive") return TimeBase::receive;
  if (text == "sync") return TimeBase::sync;
  if (text == "sync-grid" || text == "sync_grid") return TimeBase::sync_grid;
  if (text == "pdo-grid" || text == "pdo_grid") return TimeBase::pdo_grid;
  return std::nullopt;
}

bool SyncTimelineOptions::is_valid(std::string* error) const {
  auto fail = [error](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (!std::isfinite(sample_offset_s) || std::abs(sample_offset_s) > 1.0)
    return fail(fmt::format("sample offset must be finite and within ±1 s, got {}", sample_offset_s));
  if (grid_init_syncs < 8) return fail("grid_init_syncs must be >= 8");
  if (!(period_hint_s >= 0.0) || !std::isfinite(period_hint_s))
    return fail(fmt::format("period_hint_s must be finite and >= 0, got {}", period_hint_s));
  if (!(grid_phase_gain > 0.0 && grid_phase_gain < 1.0))
    return fail(fmt::format("grid_phase_gain must be in (0, 1), got {}", grid_phase_gain));
  if (!(grid_period_gain >= 0.0 && grid_period_gain < grid_phase_gain))
    return fail("grid_period_gain must be in [0, grid_phase_gain)");
  if (!(grid_resync_s >= 0.0) || !(batch_s >= 0.0) || !std::isfinite(grid_resync_s) ||
      !std::isfinite(batch_s))
    return fail("grid_resync_s and batch_s must be finite and >= 0");
  return true;
}

SyncTimeline::SyncTimeline(SyncTimelineOptions options) : options_(options) {
  std::string error;
  if (!options_.is_valid(&error)) throw std::invalid_argument(error);
}

void SyncTimeline::on_sync(double time_s, std::optional<std::uint8_t> counter) {
  if (!std::isfinite(time_s)) return;
  // The loop works on times since the first SYNC: at Unix-epoch magnitudes a double resolves
  // only 0.24 µs, below which its small corrections would be lost.
  if (stats_.syncs == 0) origin_s_ = time_s;
  const double rel = time_s - origin_s_;
  std::uint64_t steps = 1;
  if (stats_.syncs > 0) {
    const double gap = time_s - last_raw_s_;
    if (counter && last_counter_) {
      // CiA 301 counter: 1..N, then 1 again (N = the overflow value, learnt as the largest seen).
      int d = static_cast<int>(*counter) - static_cast<int>(*last_counter_);
      // The same value twice (a repeated frame) is counted by order, not as a whole wrap.
      if (d < 0) d += std::max<int>(max_counter_, *last_counter_);
      if (d > 0) steps = static_cast<std::uint64_t>(d);
    } else if (!locked_ && options_.period_hint_s > 0.0) {
      // The caller knows the period (the median interval) and that the timestamps scatter
      // well under it: a gap is counted in periods from the first frames on.
      const double ahead = gap / options_.period_hint_s;
      if (ahead > 1.5) steps = static_cast<std::uint64_t>(std::llround(ahead));
    } else if (stats_.period_s > 0.0) {
      // Without a counter, SYNCs are counted by their order, and a gap counts as missing SYNCs
      // only where it is clear beyond the timestamps' scatter (about the grid once locked, of
      // the gaps before): a batch as long as a period or longer makes a single missing SYNC
      // indistinguishable from a late batch. With a scatter well under a period (jitter, not
      // batches), 1.5 periods is clear.
      const double period = stats_.period_s;
      const double ahead = locked_ ? (rel - phase_s_) / period : gap / period;
      const double clear = 4.0 * scatter_s_ / period;
      const double limit = clear < 0.25 ? 1.5 : locked_ ? 2.0 + clear : 2.5;
      if (ahead > limit) steps = static_cast<std::uint64_t>(std::llround(ahead));
    }
    // Before the lock the scatter is learnt from the gaps (from a conservative start).
    if (!locked_ && stats_.period_s > 0.0)
      scatter_s_ += 0.05 * (std::abs(gap / static_cast<double>(steps) - stats_.period_s) - scatter_s_);
    stats_.missing_syncs += steps - 1;
    latest_ += steps;
  }
  if (counter) {
    last_counter_ = counter;
    max_counter_ = std::max(max_counter_, *counter);
  } else {
    last_counter_.reset();
  }
  ++stats_.syncs;
  const std::uint64_t previous = latest_ - (stats_.syncs > 1 ? steps : 0);
  last_raw_s_ = time_s;
  record(previous, rel);
  // The SYNCs counted as missing (not in the log, though the drive may have answered them) get
  // their instants between the two logged ones, so that a reply to one of them has a time.
  if (steps > 1 && stats_.syncs > 1) {
    const double t0 = times_[previous % kHistory];
    const double t1 = times_[latest_ % kHistory];
    const std::uint64_t first = latest_ - std::min<std::uint64_t>(steps - 1, kHistory - 1);
    for (std::uint64_t j = std::max(first, previous + 1); j < latest_; ++j)
      times_[j % kHistory] = t0 + (t1 - t0) * static_cast<double>(j - previous) /
                                      static_cast<double>(steps);
  }
}

void SyncTimeline::record(std::uint64_t previous, double t) {
  const std::uint64_t k = latest_;
  if (!locked_) {
    if (init_count_ == 0) {
      init_first_ = k;
      init_first_t_ = t;
      s_k_ = s_t_ = s_kk_ = s_kt_ = 0.0;
    }
    const double x = static_cast<double>(k - init_first_);
    const double y = t - init_first_t_;
    s_k_ += x;
    s_t_ += y;
    s_kk_ += x * x;
    s_kt_ += x * y;
    ++init_count_;
    const double n = static_cast<double>(init_count_);
    const double var = s_kk_ - s_k_ * s_k_ / n;
    if (var > 0.0) stats_.period_s = std::max((s_kt_ - s_k_ * s_t_ / n) / var, 0.0);
    if (init_count_ == 2) scatter_s_ = 0.25 * stats_.period_s;  // conservative until learnt
    phase_s_ = t;
    if (init_count_ >= options_.grid_init_syncs) {
      if (stats_.period_s > 0.0) {
        // The line's value at the latest SYNC.
        const double intercept = (s_t_ - stats_.period_s * s_k_) / n;
        phase_s_ = init_first_t_ + intercept + stats_.period_s * x;
        // The gaps' scatter (about 4/3 of the timestamps' own for uniform jitter): an upper
        // bound of the scatter about the grid, which the loop learns from here on.
        scatter_s_ = std::min(scatter_s_, 0.25 * stats_.period_s);
        locked_ = true;
      } else {
        init_count_ = 0;  // no progress of time: start again
      }
    }
  } else {
    const double steps = static_cast<double>(k - previous);
    const double predicted = phase_s_ + steps * stats_.period_s;
    const double e = t - predicted;
    // Batched timestamps scatter uniformly within a batch about the phase: far beyond their
    // mean scatter the SYNC timing itself changed (the master restarted its timer).
    const double limit = options_.grid_resync_s > 0.0
                             ? options_.grid_resync_s
                             : std::max(4.0 * scatter_s_, options_.batch_s);
    scatter_s_ += 0.01 * (std::abs(e) - scatter_s_);
    if (std::abs(e) > limit) {
      ++stats_.resyncs;
      phase_s_ = std::max(t, phase_s_ + 0.5 * steps * stats_.period_s);
    } else {
      phase_s_ = std::max(predicted + options_.grid_phase_gain * e,
                          phase_s_ + 0.5 * steps * stats_.period_s);
      stats_.period_s += options_.grid_period_gain * e / steps;
    }
  }
  const bool grid =
      (options_.time_base == TimeBase::sync_grid || options_.time_base == TimeBase::pdo_grid) &&
      locked_;
  times_[k % kHistory] = origin_s_ + ((grid ? phase_s_ : t) + options_.sample_offset_s);
}

std::optional<double> SyncTimeline::time_of(std::uint64_t index) const {
  if (stats_.syncs == 0 || index > latest_ || latest_ - index >= kHistory) return std::nullopt;
  return times_[index % kHistory];
}

bool SynchronousStream::push(double receive_s, double value, TimedSample& out) {
  if (!timeline_->has_sync()) {
    ++stats_.before_sync;
    return false;
  }
  const std::uint64_t k = timeline_->latest_index();
  std::uint64_t index = k;
  bool ready = false;
  if (pending_) {
    const double period = timeline_->period_s();
    if (held_.sync_index < k) {
      ready = emit(out);
    } else if (period > 0.0 && receive_s - held_.receive_s > 0.5 * period) {
      // Two replies a period apart after one logged SYNC: the SYNC between them is missing from
      // the log (the capture lost it; the drive did not), and the new reply is its.
      ready = emit(out);
      index = held_.sync_index + 1;
      ++stats_.unlogged_sync;
    } else if (held_.sync_index == k && k > 0 && (!emitted_any_ || k - 1 > last_emitted_) &&
               timeline_->time_of(k - 1)) {
      // Two replies together after one SYNC: the held one was late and belongs to the SYNC
      // before.
      held_.sync_index = k - 1;
      ++stats_.bunched;
      ready = emit(out);
    } else {
      ++stats_.duplicates;
    }
  }
  held_ = TimedSample{index, 0.0, receive_s, value};
  pending_ = true;
  return ready;
}

bool SynchronousStream::flush(TimedSample& out) {
  if (!pending_) return false;
  pending_ = false;
  return emit(out);
}

bool SynchronousStream::emit(TimedSample& out) {
  if (emitted_any_ && held_.sync_index <= last_emitted_) {
    ++stats_.duplicates;
    return false;
  }
  // The instant is looked up now, not when the sample came: a SYNC missing from the log has
  // its instant only once the next logged one shows the gap, and one not yet shown by any is
  // placed a period after the latest.
  const std::uint64_t latest = timeline_->latest_index();
  const std::optional<double> t = held_.sync_index <= latest ? timeline_->time_of(held_.sync_index)
                                                             : timeline_->time_of(latest);
  if (!t) {
    ++stats_.duplicates;  // too far back for the timeline's history
    return false;
  }
  held_.time_s = held_.sync_index <= latest
                     ? *t
                     : *t + static_cast<double>(held_.sync_index - latest) * timeline_->period_s();
  out = held_;
  emitted_any_ = true;
  last_emitted_ = held_.sync_index;
  ++stats_.samples;
  stats_.latency_sum_s += held_.receive_s - held_.time_s;
  return true;
}

}  // namespace autoshaper::can_io
