// Segmentation of a streamed recording into free decays, and the checks that reject windows
// which are not clean free decays.
//
// A move ends when the target stops changing; the free decay runs from that instant to the
// next change of the target (or the end of the data). The segmenter consumes samples one at a
// time and keeps only the current window (at most max_window_s of samples), so a log of any
// size is segmented in bounded memory.
#pragma once

#include <cstddef>
#include <deque>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/identification/types.hpp"

namespace autoshaper::identification {

struct SegmentationOptions {
  // |target change| <= this between consecutive target samples counts as "at rest" (units).
  // 0 suits encoder-count targets; raise it for a target with numeric noise.
  double target_rest_tolerance = 0.0;
  // Rest periods shorter than this are not windows at all (a slow move can hold its target for
  // a few cycles); they are neither used nor reported.
  double min_reported_rest_s = 0.02;
  // Windows shorter than this are rejected as too_short.
  double min_window_s = 0.1;
  // Only the first max_window_s after the move end are kept (the decay is there; it also
  // bounds memory). Must be > min_window_s.
  double max_window_s = 4.0;
  // And at most max_window_samples samples (16 bytes each): max_window_s alone does not bound a
  // window whose timestamps do not advance (a log with one long rest at one time held every
  // sample of 66 MB). 4 s at 25 kHz; a window cut here is counted (windows_cut()). Must be
  // >= min_samples.
  std::size_t max_window_samples = 100'000;
  // Windows with fewer samples than this are rejected as too_short; also the minimum length of
  // the uniform run the initializer needs (else too_many_gaps).
  std::size_t min_samples = 40;
  // The initializer's uniform run may bridge gaps of up to this many dropped frames, filled by
  // interpolation at their grid times (0: strictly gap-free runs; with 10 % of frames dropped
  // a gap-free run is only ~40 samples long, too short to see a cycle).
  std::size_t max_filled_gap = 2;
  // A run with more than this share of filled frames is not used (too_many_gaps).
  double max_filled_fraction = 0.25;
  // Samples in the first settle_delay_s after the move end are skipped (e.g. to let a servo's
  // own transient pass); the time origin stays at the move end.
  double settle_delay_s = 0.0;

  // Clipping: the window's extreme value held for at least clip_min_run consecutive samples in
  // at least two separate runs (a free decay never revisits its first extreme). With encoder
  // counts a lightly damped peak of A counts stays on one count for ~√(1/A)/ω: the check runs
  // only when the peak-to-peak range spans at least clip_min_range_steps quantization steps
  // (when known), where a natural peak holds one count for fewer than clip_min_run samples.
  std::size_t clip_min_run = 4;
  double clip_min_range_steps = 100.0;
  // Known limits of the measured signal (sensor or drive saturation), in the measured units.
  std::optional<double> saturation_min;
  std::optional<double> saturation_max;

  // Disturbance: the window is cut in four equal parts; if the RMS about the window's tail
  // level of any part exceeds disturbance_ratio times that of the part before it plus three
  // noise standard deviations, the vibration grew: something excited the axis.
  double disturbance_ratio = 1.5;

  bool is_valid(std::string* error) const;
};

// Streaming segmenter. Feed target and measured samples in time order (each stream
// non-decreasing; the two may interleave arbitrarily within one sample period), then call
// finish() at the end of the data. Completed windows are collected with pop_window(); windows
// too short to use are reported through rejected().
class DecaySegmenter {
 public:
  explicit DecaySegmenter(SegmentationOptions options = {});

  void push_target(double time_s, double target);
  void push_measured(double time_s, double value);
  // Closes the last rest period at the last sample time.
  void finish();

  // Moves the oldest completed window into `out`; false when there is none.
  bool pop_window(FreeDecay& out);
  std::size_t pending_windows() const { return ready_.size(); }
  // Windows rejected by the segmenter itself (too_short). Cleared by take_rejected().
  std::vector<RejectedWindow> take_rejected();

  std::size_t moves_seen() const { return moves_; }
  // Windows that reached max_window_samples (their later samples were dropped).
  std::size_t windows_cut() const { return windows_cut_; }
  std::size_t rejected_pending() const { return rejected_.size(); }
  const SegmentationOptions& options() const { return options_; }

 private:
  void close_rest(double end_s);

  SegmentationOptions options_;
  bool have_target_ = false;
  bool moved_ = false;  // a move has been seen: rest periods after it are decays
  double last_target_ = 0.0;
  double rest_start_s_ = 0.0;
  double last_time_s_ = 0.0;
  std::size_t moves_ = 0;
  bool in_move_ = false;
  bool current_cut_ = false;
  std::size_t windows_cut_ = 0;
  FreeDecay current_;
  std::deque<FreeDecay> ready_;
  std::vector<RejectedWindow> rejected_;
};

// Segments a whole in-memory recording (wrapper over DecaySegmenter). Uses `measured`, or
// `secondary` when use_secondary is set. Rejected (too_short) windows are appended to
// `rejected` when it is not null.
std::vector<FreeDecay> segment_free_decays(const Recording& recording,
                                           const SegmentationOptions& options,
                                           std::vector<RejectedWindow>* rejected = nullptr,
                                           bool use_secondary = false);

// Content checks of a window: clipped, disturbed, too_many_gaps. `quantization_step` 0 when
// unknown. Returns the rejection, or nothing when the window is fit to use.
// `runs`, when not null, receives uniform_runs(decay.time_s, options.max_filled_gap) once the
// samples have passed the checks that make them a series (finite, times in order).
struct UniformRun;
std::optional<RejectedWindow> check_free_decay(const FreeDecay& decay,
                                               const SegmentationOptions& options,
                                               double quantization_step = 0.0,
                                               std::vector<UniformRun>* runs = nullptr);

// Samples on a uniform grid for the subspace initializer. Every sample gets an integer grid
// index by a phase-tracking loop (period = median spacing, refined by a least-squares fit of
// time against index), so timestamp jitter well below ±T/2 never moves a sample to another
// index and a dropped frame always shows as a missing index: samples around a dropped frame
// are never treated as contiguous. The run may bridge gaps of at most max_filled_gap missing
// frames, which are filled by linear interpolation at their grid times (the initializer only;
// the refiner uses the real samples at the real times). max_filled_gap = 0: gap-free runs only.
struct UniformRun {
  std::size_t first = 0;        // first real sample of the run
  std::size_t count = 0;        // real samples in the run
  std::size_t grid_length = 0;  // uniform samples (real + filled)
  std::size_t filled = 0;       // missing frames filled
  double sample_period_s = 0.0;
};
UniformRun longest_uniform_run(std::span<const double> time_s, std::size_t max_filled_gap = 0);

// Every maximal run of a series, in order (none without samples). The grid pass behind them
// is a tenth of a one-window identification: computed once, they serve every choice of a run.
std::vector<UniformRun> uniform_runs(std::span<const double> time_s, std::size_t max_filled_gap);
UniformRun longest_uniform_run(std::span<const UniformRun> runs);

// Among the runs at least min_length long, the one holding the most signal energy about the
// window's rest level (the last quarter's mean): a decay's information is at its start, so a
// long run late in the window may show nothing of a faster-decaying mode. Falls back to the
// longest run when none is long enough.
UniformRun strongest_uniform_run(std::span<const double> time_s, std::span<const double> values,
                                 std::size_t max_filled_gap, std::size_t min_length);
UniformRun strongest_uniform_run(std::span<const UniformRun> runs, std::span<const double> values,
                                 std::size_t min_length);

// The run's values on its uniform grid (grid_length values; missing frames interpolated).
std::vector<double> uniform_run_values(std::span<const double> time_s,
                                       std::span<const double> values, const UniformRun& run);

// Median sample spacing of a series (0 with fewer than two samples).
double median_sample_period(std::span<const double> time_s);

// The quantization step of a signal, when every change between consecutive samples is an
// integer multiple of the smallest one (encoder counts): that smallest change. Nothing for
// analog-looking data or when fewer than 10 changes are seen.
std::optional<double> detect_quantization_step(std::span<const double> values);

// Robust noise standard deviation from first differences (MAD / 0.6745 / √2). Overestimates
// when the signal changes much between samples; used only as a floor in checks.
double difference_noise_std(std::span<const double> values);

}  // namespace autoshaper::identification
