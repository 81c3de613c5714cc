// Plain value types shared by the identification module: input series, free-decay windows,
// the reasons a window is rejected, and the estimate of one flexible mode.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::identification {

// One signal sampled at its own timestamps (seconds, non-decreasing). Spacing may be irregular
// (bus jitter) and have gaps (dropped frames): every estimator here works at the real times.
struct TimeSeries {
  std::vector<double> time_s;
  std::vector<double> value;

  std::size_t size() const { return time_s.size(); }
  bool empty() const { return time_s.empty(); }
  void push_back(double t, double v) {
    time_s.push_back(t);
    value.push_back(v);
  }
};

// A whole recording held in memory (tests, small logs). Large logs are streamed through
// `StreamingIdentifier` instead, which keeps only the current window.
struct Recording {
  TimeSeries target;    // commanded position (tells where moves end and start)
  TimeSeries measured;  // measured load position, same units as the target
  // Optional second signal (following error, accelerometer), used when
  // IdentificationOptions::signal == Signal::secondary.
  std::optional<TimeSeries> secondary;
};

// A free decay: the measured signal from the end of one move (target at rest) to the start of
// the next, with the rest position subtracted. Times are absolute; the models use
// τ = time_s - start_s, so start_s is the decay's time origin.
struct FreeDecay {
  double start_s = 0.0;        // move end (first sample time of the target at rest)
  double end_s = 0.0;          // next move start, end of data, or start_s + max_window_s
  double rest_position = 0.0;  // target at rest, subtracted from value
  std::vector<double> time_s;  // absolute sample times, non-decreasing
  std::vector<double> value;   // measured - rest_position

  std::size_t size() const { return time_s.size(); }
  double duration_s() const { return time_s.empty() ? 0.0 : time_s.back() - start_s; }
};

enum class RejectionReason {
  too_short,       // shorter than min_window_s or fewer than min_samples samples
  too_many_gaps,   // no gap-free uniform run long enough for the initializer
  no_oscillation,  // no damped oscillation in band stands out of the noise
  clipped,         // the signal sits on a limit (saturated sensor or drive)
  disturbed,       // the vibration grows inside the window: not a free decay
  low_confidence,  // a mode was fitted but the confidence gate refused it
  inconsistent,    // disagrees with the other windows of the recording
  frozen,          // the measurement never changes: a frozen sensor or a stale value
  outlier,         // isolated samples far off the fitted decay (spikes): bad data
  invalid_samples, // a time or value is not finite, or the times go back
  nonlinear,       // the loud part fits a linear mode, the whole decay does not: the ringing
                   // changes with the amplitude (backlash, friction, a nonlinear coupling) or
                   // a slow motion under it is not modelled (a servo tail)
};

// snake_case name of a reason, as printed in --json output.
std::string_view to_string(RejectionReason reason);

struct RejectedWindow {
  double start_s = 0.0;
  RejectionReason reason = RejectionReason::too_short;
  std::string detail;  // human-readable: what was measured against which limit
};

inline constexpr std::size_t kRejectionReasonCount =
    static_cast<std::size_t>(RejectionReason::nonlinear) + 1;

// The rejected windows of a recording in bounded memory: every one counted by reason, the
// details of the earliest max_kept (in start time) kept. 100,000 short moves made 129 MB and
// 15 MB of JSON when every rejection was kept.
class RejectionLog {
 public:
  explicit RejectionLog(std::size_t max_kept = 100) : max_kept_(max_kept) {}

  void add(RejectedWindow window);
  std::size_t total() const { return total_; }
  std::size_t kept() const { return kept_.size(); }
  std::size_t left_out() const { return total_ - kept_.size(); }
  std::size_t count(RejectionReason reason) const {
    return by_reason_[static_cast<std::size_t>(reason)];
  }
  // The earliest kept window (nothing when none is kept).
  const RejectedWindow* earliest() const;
  // The kept windows in time order; the log keeps its counts.
  std::vector<RejectedWindow> take_kept();

 private:
  std::size_t max_kept_;
  std::size_t total_ = 0;
  std::array<std::size_t, kRejectionReasonCount> by_reason_{};
  std::vector<RejectedWindow> kept_;  // a max-heap by start_s: the latest on top
};

// One flexible mode identified with its uncertainty.
struct ModeEstimate {
  double frequency_hz = 0.0;       // undamped natural frequency ω_n / 2π
  double damping_ratio = 0.0;      // ζ
  double frequency_std_hz = 0.0;   // standard deviation of frequency_hz
  double damping_ratio_std = 0.0;  // standard deviation of ζ
  double amplitude = 0.0;          // vibration amplitude at the move end (measured units,
                                   // mean over the windows used)
  double contribution = 0.0;       // share of the fitted residual-vibration energy, 0..1
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  // of (ω_n [rad/s], ζ), widened as
                                                         // reported (quantization)
  // Amplitude-dependent mode (frequency rising with the amplitude: hardening, chirp_rad > 0;
  // falling: softening): the window's frequency moved over the decay. frequency_hz (and its
  // std, covariance) is then the design frequency, the geometric middle of the band, as the
  // undamped frequency whose damped frequency it is; the band is the instantaneous damped
  // frequency at the window's end and start (small and large amplitude).
  bool amplitude_dependent = false;
  double chirp_rad = 0.0;       // β: extra phase accumulated over the whole decay
  double chirp_std_rad = 0.0;
  double band_lo_hz = 0.0;      // 0 unless amplitude_dependent
  double band_hi_hz = 0.0;
  double band_lo_std_hz = 0.0;
  double band_hi_std_hz = 0.0;
  double small_amplitude_frequency_hz = 0.0;  // ω_0 / 2π of the backbone (the fit's ω_n)
  double small_amplitude_frequency_std_hz = 0.0;
  // Position-dependent mode (offline, several windows): its frequency follows the axis position
  // (the rest position of each window, measured units), linearly within the windows' σ. The band
  // is the line's frequency at the two ends of the travel seen; frequency_hz is the geometric
  // middle of the band widened by 2σ each side and frequency_std_hz a third of its half-width,
  // so that ±3σ covers it (what the redesign needs). ζ likewise (it may move with the position
  // too): damping_ratio is the middle of its line's range at the two ends widened by 2σ, and
  // damping_ratio_std a third of its half-width.
  // The window's two parts (large and small amplitude, see identify.cpp's amplitude_spread)
  // disagree beyond their σ by twice these: a nonlinearity (friction, backlash, a hardening
  // coupling) the linear σ does not cover, and added to it in quadrature. 0: they agree.
  double amplitude_spread_hz = 0.0;
  double amplitude_spread_damping = 0.0;
  // Of one window: that comparison before its 3σ test, signed (the whole decay's estimate
  // minus the loud part's, as a spread), with its σ; σ 0 when it was not made. Several windows
  // that each pass the test can fail it together: a bias that is the same in every window.
  double amplitude_split_hz = 0.0;
  double amplitude_split_hz_std = 0.0;
  double amplitude_split_damping = 0.0;
  double amplitude_split_damping_std = 0.0;
  bool position_dependent = false;
  double position_slope_hz_per_unit = 0.0;
  double position_slope_std_hz_per_unit = 0.0;
  double position_lo = 0.0;  // the travel the windows were taken over
  double position_hi = 0.0;
  double damping_slope_per_unit = 0.0;  // dζ/dx of the line
  double damping_slope_std_per_unit = 0.0;
  double damping_band_lo = 0.0;  // the line's ζ at the two ends (the lower, the higher)
  double damping_band_hi = 0.0;
  double damping_band_lo_std = 0.0;
  double damping_band_hi_std = 0.0;

  double natural_frequency_rad_s() const;
  shaping::Mode mode() const;
};

}  // namespace autoshaper::identification
