// The sampling instants of synchronous PDOs, from the bus's own clock.
//
// A synchronous TPDO (transmission type 1-240) carries values the drive latched at the SYNC
// that triggered it. Its receive time adds bus arbitration, the drive's reply latency and the
// adapter's timestamping (60-200 µs of jitter on ordinary set-ups; 1 ms batches on adapters
// that timestamp on the host, slcan and many USB ones). At a ring velocity v a timing error δt
// reads as a position error v·δt, which on a good encoder dwarfs the quantization; so a
// sample's time is the SYNC's time (plus a constant offset), not its receive time.
//
// SyncTimeline follows the SYNC frames of one bus and numbers them; SynchronousStream gives
// each sample of one synchronous PDO the number and the time of the SYNC it belongs to:
//  - a reply is the latest SYNC's; when two replies of one stream follow the same SYNC (a late
//    reply and the next one bunched together), the earlier belongs to the SYNC before, so no
//    sample is dropped or put on another's instant; when the two come a period apart, the
//    capture lost the SYNC between them (the drive did not), and the later reply is that SYNC's,
//    whose instant lies between the logged SYNCs either side;
//  - TimeBase::sync uses the SYNC frames' own timestamps (a logger with kernel or hardware
//    timestamps); TimeBase::sync_grid rebuilds a uniform grid from the SYNC sequence and
//    period (host-side batched timestamps), by a slow phase-locked loop initialized by a
//    least-squares line through the first SYNCs: the batching delay becomes a constant offset,
//    which moves no frequency or damping ratio;
//  - TimeBase::pdo_grid is for a log without SYNC frames (a logger that filters on the node's
//    PDOs) whose PDO still comes once per period (synchronous to an unlogged SYNC, or an event
//    timer on the drive's clock): each PDO frame is given to SyncTimeline::on_sync as if it
//    were the SYNC, and its sample is placed on the grid that loop rebuilds. The reply jitter
//    (60-200 µs) becomes a constant offset, the mean latency, as with batches.
// Once the grid is locked and its scatter is well under a period, a gap of 1.5 periods or
// more counts as missing SYNCs (or PDOs), by rounding; with a scatter near a period (batches)
// only a gap clearly beyond it does.
// Sans-IO and allocation-free after construction: feed it frames in log order.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace autoshaper::can_io {

enum class TimeBase {
  receive,    // the frames' receive times (no SYNC, or asked for)
  sync,       // the triggering SYNC's timestamp
  sync_grid,  // the triggering SYNC's place on a grid rebuilt from the SYNC sequence
  pdo_grid,   // no SYNC in the log: a grid rebuilt from the PDO's own sequence (on_sync per PDO)
};

std::string_view to_string(TimeBase base);
// "receive", "sync", "sync-grid", "pdo-grid" (also with '_'); nothing for anything else.
std::optional<TimeBase> time_base_from_string(std::string_view text);

struct SyncTimelineOptions {
  TimeBase time_base = TimeBase::sync;
  // Added to every SYNC time: the drive's latching delay after the SYNC, when known. A constant
  // offset changes no frequency or damping ratio; it only moves the phase origin.
  double sample_offset_s = 0.0;
  // sync_grid: the SYNCs fitted by least squares before the loop runs (their own times are
  // used meanwhile), and the loop's phase and period gains per SYNC. Small gains average the
  // batching (1 ms batches leave about 15 µs RMS of phase wander at 0.005).
  std::size_t grid_init_syncs = 128;
  double grid_phase_gain = 0.005;
  double grid_period_gain = 6.25e-6;  // α²/4: the critically damped loop
  // sync_grid: a SYNC further than this from its grid instant (after counting whole missing
  // periods) restarts the grid at its own time: the master restarted its timer. 0: four times
  // the running mean scatter (or batch_s if larger).
  double grid_resync_s = 0.0;
  // sync_grid: the timestamp batch of the adapter, if known: a floor of the restart limit.
  double batch_s = 0.0;
  // The period, when the caller measured it and the timestamps scatter well under it (0: not
  // known): until the grid locks, gaps are counted in whole periods of it, so lost frames
  // among the first ones do not bend the least-squares line.
  double period_hint_s = 0.0;

  bool is_valid(std::string* error = nullptr) const;
};

struct SyncTimelineStats {
  std::uint64_t syncs = 0;          // SYNC frames seen
  std::uint64_t missing_syncs = 0;  // SYNCs counted by the SYNC counter or a clear time gap
  std::uint64_t resyncs = 0;        // grid restarts
  double period_s = 0.0;            // current estimate of the SYNC period (0: not known yet)
};

class SyncTimeline {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit SyncTimeline(SyncTimelineOptions options = {});

  // A SYNC frame at receive time t; `counter` is its 1-byte SYNC counter when it has one.
  void on_sync(double time_s, std::optional<std::uint8_t> counter = std::nullopt);

  bool has_sync() const { return stats_.syncs > 0; }
  std::uint64_t latest_index() const { return latest_; }  // valid when has_sync()
  // The sampling time of SYNC k (with the offset), for k among the last kHistory SYNCs.
  std::optional<double> time_of(std::uint64_t index) const;
  double period_s() const { return stats_.period_s; }
  const SyncTimelineStats& stats() const { return stats_; }
  const SyncTimelineOptions& options() const { return options_; }

  static constexpr std::size_t kHistory = 64;

 private:
  void record(std::uint64_t previous, double time_since_origin_s);

  SyncTimelineOptions options_;
  SyncTimelineStats stats_;
  std::uint64_t latest_ = 0;
  double last_raw_s_ = 0.0;
  double origin_s_ = 0.0;  // the first SYNC's time: the loop's times are relative to it
  std::optional<std::uint8_t> last_counter_;
  std::uint8_t max_counter_ = 0;
  // Grid: least-squares sums over the first SYNCs, then the loop's phase and period.
  double s_k_ = 0.0, s_t_ = 0.0, s_kk_ = 0.0, s_kt_ = 0.0;
  std::size_t init_count_ = 0;
  std::uint64_t init_first_ = 0;
  double init_first_t_ = 0.0;
  bool locked_ = false;
  double phase_s_ = 0.0;  // grid time of latest_
  double scatter_s_ = 0.0;  // running mean |SYNC time - grid|
  std::array<double, kHistory> times_{};  // sampling time of index k at [k % kHistory]
};

// One sample of a synchronous stream with the SYNC it belongs to.
struct TimedSample {
  std::uint64_t sync_index = 0;
  double time_s = 0.0;     // sampling time (the SYNC's, with the offset)
  double receive_s = 0.0;  // the frame's own receive time
  double value = 0.0;
};

struct SynchronousStreamStats {
  std::uint64_t samples = 0;     // handed out
  std::uint64_t before_sync = 0; // received before any SYNC: no instant, dropped
  std::uint64_t bunched = 0;     // moved to the SYNC before (two replies after one SYNC)
  std::uint64_t duplicates = 0;  // a third reply after one SYNC, or no earlier SYNC free: dropped
  std::uint64_t unlogged_sync = 0;  // a reply a period after another with no SYNC logged between
  double latency_sum_s = 0.0;    // receive time - SYNC time, summed (mean latency)
};

// The samples of one synchronous PDO (one node's TPDO), each placed on its SYNC. Holds one
// sample back, to tell a late reply from the next one.
class SynchronousStream {
 public:
  explicit SynchronousStream(const SyncTimeline& timeline) : timeline_(&timeline) {}

  // A received sample. Returns true when a sample is ready in `out` (the one before).
  bool push(double receive_s, double value, TimedSample& out);
  // The held-back sample at the end of the data.
  bool flush(TimedSample& out);

  const SynchronousStreamStats& stats() const { return stats_; }
  double mean_latency_s() const {
    return stats_.samples ? stats_.latency_sum_s / static_cast<double>(stats_.samples) : 0.0;
  }

 private:
  bool emit(TimedSample& out);

  const SyncTimeline* timeline_;
  SynchronousStreamStats stats_;
  bool pending_ = false;
  TimedSample held_;
  bool emitted_any_ = false;
  std::uint64_t last_emitted_ = 0;
};

}  // namespace autoshaper::can_io
