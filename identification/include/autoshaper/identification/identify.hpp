// Identification of flexible modes (ω_n, ζ) with their uncertainty from free decays, and the
// confidence gate that decides whether the data support an estimate at all.
//
// Two callers:
//  - online (the plugin's worker thread): a DecaySegmenter cuts windows as moves end;
//    estimate_decay() gives each window's modes (or the reason there are none), and a
//    ModeTracker (tracker.hpp) follows them across moves.
//  - offline (the `identify` command): StreamingIdentifier consumes a whole recording sample by
//    sample in bounded memory and returns one IdentificationResult; identify(Recording) wraps it
//    for data already in memory.
//
// Pipeline per window: content checks (clipped, disturbed, gaps) -> matrix pencil on the
// longest gap-free run (no starting guess) -> Ceres refinement at the real timestamps ->
// covariance scaled by σ̂² (widened when encoder quantization dominates the noise) -> gate
// (and, when only the residual checks fail, a refit with an amplitude-dependent frequency).
// Offline, window estimates must agree (χ² test with a tolerance for real variation between
// moves); the agreeing windows (at most max_windows_in_fit, the strongest) are then refined
// jointly and gated again.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/identification/matrix_pencil.hpp"
#include "autoshaper/identification/refiner.hpp"
#include "autoshaper/identification/segmentation.hpp"
#include "autoshaper/identification/types.hpp"

namespace autoshaper::identification {

struct ConfidenceOptions {
  // F statistic of the fitted modes against the offset(+drift)-only model must exceed
  // f_per_log_samples·ln(N/2) (N samples fitted): 25 at N = 1000, where the 95th percentile on
  // pure noise was 5.4; the log tracks the growth of the best-of-many-frequencies statistic
  // on noise with N. The same threshold applies to each mode's own share.
  double f_per_log_samples = 4.0;
  // Each mode: std(ζ)/ζ at most this.
  double max_relative_damping_std = 0.3;
  // Each mode: 0 < ζ < max_damping_ratio.
  double max_damping_ratio = 0.5;
  // Each mode: damped cycles spanned by the window (f_d × duration) at least this.
  double min_cycles = 2.0;
  // Residual whiteness (portmanteau over whiteness_lags lags, 99.9 % χ² quantile). Skipped
  // when quantization dominates the noise (its error is not white).
  bool check_whiteness = true;
  std::size_t whiteness_lags = 10;
  // Residual RMS in the first quarter of a window over that in the last quarter at most this:
  // residuals that follow the vibration mean an unmodelled mode or a wrong model. Skipped
  // when quantization dominates (rounding error vanishes where the signal sits on one count).
  double max_residual_imbalance = 2.0;
  // Noise RMS measured on a quiet stretch, if known: the residual RMS may exceed it by at most
  // max_noise_floor_ratio.
  std::optional<double> noise_floor;
  double max_noise_floor_ratio = 1.5;
  // Agreement across windows: χ² of the window estimates about their weighted mean, each
  // variance inflated by (tolerance × value)² for real variation from move to move (position
  // along the axis), at the 99.9 % quantile; outlying windows are dropped as inconsistent and
  // at least half the confident windows must remain.
  double agreement_frequency_tolerance = 0.02;
  double agreement_damping_tolerance = 0.25;
  // Amplitude-dependent modes (hardening or softening: bearings, belts, gibs): a window whose
  // linear fit fails only the residual checks (whiteness, balance, noise floor) is refitted
  // with a phase chirp β on its strongest mode (DampedMode::chirp_rad). That fit must pass
  // every gate, β must be significant (F of the extra parameter above the mode threshold),
  // and the instantaneous frequency over the window may change by at most max_band_ratio
  // (beyond it the mode is not mildly nonlinear; a frequency doubling is refused).
  bool fit_amplitude_dependence = true;
  double max_band_ratio = 1.3;
  // A confident window is fitted again in two parts (large and small amplitude); where they
  // disagree beyond their σ, half the difference is added to σ in quadrature (friction,
  // backlash, a nonlinear coupling: a bias the linear σ does not see). Two more fits a window.
  bool check_amplitude_spread = true;

  bool is_valid(std::string* error) const;
};

enum class Signal { measured, secondary };

struct IdentificationOptions {
  int max_modes = 3;               // modes fitted at most (ordered by contribution)
  double min_frequency_hz = 0.5;   // band of interest
  double max_frequency_hz = 0.0;   // 0: 0.45 × the sample rate
  // Encoder resolution: the quantization step is 1 / counts_per_unit (measured units). Unset:
  // detected from the data (every sample change a multiple of the smallest).
  std::optional<double> counts_per_unit;
  Signal signal = Signal::measured;
  // Offline: the joint fit uses at most this many windows (the strongest); bounds memory.
  std::size_t max_windows_in_fit = 8;
  // The details of at most this many rejected windows are kept (the earliest); every rejection
  // is counted by reason (IdentificationResult::windows_rejected_total, rejections_by_reason).
  std::size_t max_rejected_windows_kept = 100;
  // Coloured noise (noise_model.hpp): a fit whose only failure is its whiteness check is
  // refitted with an AR(p) model of its residuals, p <= max_noise_order chosen by BIC
  // (generalized least squares; the gates then test the innovations). 0: noise is white.
  std::size_t max_noise_order = 4;
  SegmentationOptions segmentation;
  PencilOptions pencil;  // band, max_modes are taken from the fields above
  RefinerOptions refiner;
  ConfidenceOptions confidence;

  bool is_valid(std::string* error) const;
};

// A fitted component that is not a vibration mode: kept in the model (so the window is not
// refused for it), reported apart, never shaped.
enum class ComponentKind {
  persistent,  // does not decay over the window: a floor vibration, a fan, mains pick-up
  transient,   // damped beyond the mode gate: a servo loop's tail (real poles), settling
};
std::string_view to_string(ComponentKind kind);

struct Disturbance {
  ComponentKind kind = ComponentKind::persistent;
  DampedMode mode;         // as fitted
  double amplitude = 0.0;  // at the move end (measured units, mean over windows)
  double frequency_hz() const;
};

// The fit of one window, for plots and diagnostics.
struct FittedWindow {
  FreeDecay decay;
  std::vector<DampedMode> modes;  // as fitted (the jointly fitted modes offline)
  WindowCoefficients coefficients;
  double model(double time_s) const;  // fitted s(t) at an absolute time, same units as value
};

// Result for one free decay.
struct DecayEstimate {
  double start_s = 0.0;
  std::vector<ModeEstimate> modes;  // confident modes by contribution; empty: see reason
  std::optional<RejectedWindow> rejection;  // set when modes is empty
  double noise_std = 0.0;         // σ̂ of the residuals (of the innovations with coloured noise)
  ArNoise noise;                  // the noise model of the fit (white unless refitted)
  std::vector<Disturbance> disturbances;  // fitted components that are not modes
  double f_statistic = 0.0;       // of the fitted modes (0 when no fit)
  double f_threshold = 0.0;
  double quantization_step = 0.0;  // 0 when the data are not quantized (or unknown)
  bool quantization_limited = false;
  double uncertainty_widening = 1.0;  // factor applied to the standard deviations
  FittedWindow fit;                   // empty modes when nothing was fitted

  bool confident() const { return !modes.empty(); }
};

// A confident window's own estimate, where the axis stood (for laws in position, plots, and
// to see what each move said).
struct WindowEstimate {
  double start_s = 0.0;
  double rest_position = 0.0;
  std::vector<ModeEstimate> modes;
  std::size_t noise_order = 0;  // AR order of its noise model (0: white)
  bool consistent = true;       // agreed with the others (else listed as inconsistent too)
};

struct IdentificationResult {
  std::vector<ModeEstimate> modes;  // confident modes by contribution; empty: see reason
  std::string no_confidence_reason;
  std::size_t windows_seen = 0;
  std::size_t windows_used = 0;
  std::vector<RejectedWindow> windows_rejected;  // the earliest max_rejected_windows_kept
  std::size_t windows_rejected_total = 0;          // all of them, kept or not
  std::array<std::size_t, kRejectionReasonCount> rejections_by_reason{};
  // Windows cut at segmentation.max_window_samples (streaming; a note says so too).
  std::size_t windows_cut = 0;
  std::size_t moves = 0;
  double noise_std = 0.0;  // σ̂ of the joint fit's residuals (innovations with coloured noise)
  ArNoise noise;           // the joint fit's noise model
  std::vector<Disturbance> disturbances;  // the joint fit's components that are not modes
  double quantization_step = 0.0;
  bool quantization_limited = false;
  std::vector<std::string> notes;  // e.g. uncertainty widened for quantization
  std::vector<FittedWindow> fits;  // the windows of the final fit (at most max_windows_in_fit)
  std::vector<WindowEstimate> window_estimates;  // every confident window, in time order

  bool confident() const { return !modes.empty(); }
};

// Identifies one free decay (the online path). Options must be valid (assertion).
DecayEstimate estimate_decay(const FreeDecay& decay, const IdentificationOptions& options);

// Joint identification over several already segmented decays (checks, agreement, joint fit).
IdentificationResult identify_decays(std::span<const FreeDecay> decays,
                                     const IdentificationOptions& options);

// Streams a recording: push samples in time order (see DecaySegmenter), then finish().
// Memory: the current window (at most segmentation.max_window_samples), at most
// max_windows_in_fit windows, one small estimate per confident window and the details of at
// most max_rejected_windows_kept rejected ones.
class StreamingIdentifier {
 public:
  // Throws shaping::InvalidArgument when the options are not valid.
  explicit StreamingIdentifier(IdentificationOptions options = {});

  void push_target(double time_s, double target);
  // The signal selected by options.signal; the other is ignored.
  void push_measured(double time_s, double value);
  void push_secondary(double time_s, double value);

  // Closes the last window and returns the result. Call once.
  IdentificationResult finish();

  std::size_t windows_seen() const { return windows_seen_; }  // progress indication

 private:
  void drain();
  void add(FreeDecay&& decay);

  IdentificationOptions options_;
  DecaySegmenter segmenter_;
  std::size_t windows_seen_ = 0;
  std::vector<DecayEstimate> estimates_;  // confident windows (fit.decay emptied unless kept)
  RejectionLog rejected_;
  std::size_t segmenter_rejected_ = 0;
};

// Whole in-memory recording (wraps StreamingIdentifier).
IdentificationResult identify(const Recording& recording,
                              const IdentificationOptions& options = {});

}  // namespace autoshaper::identification
