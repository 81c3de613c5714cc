// The plugin's configuration: one JSON document, validated field by field. Every field has a
// default here; docs/plugin.md is the reference. Errors name the field path, e.g.
// `axes[1].bounds.frequency_max_hz: must be > frequency_min_hz (2)`.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::plugin {

enum class TuningMode { automatic, recommend, fixed };  // "auto", "recommend", "fixed"
enum class SignalKind { position, following_error };

std::string_view to_string(TuningMode mode);
std::optional<TuningMode> tuning_mode_from_string(std::string_view name);

struct Bounds {
  double frequency_min_hz = 0.5;   // estimates outside [min, max] are not shaped
  double frequency_max_hz = 200.0;
  double duration_max_s = 1.0;     // the longest shaper the axis may use (sizes the history)
  double max_change_ratio = 0.5;   // largest |f_new / f_old - 1| of one redesign
};

struct SwapOptions {
  double rest_tolerance = 0.0;  // targets within this of the newest count as at rest (units)
  double max_wait_s = 0.5;      // wait this long for rest before crossfading
  double crossfade_s = 0.1;     // crossfade length (at most; slower if the step bound bites)
};

struct VerificationOptions {
  int moves = 2;         // moves with a new shaper before it counts as good
  double margin = 0.25;  // roll back when residual vibration after > before × (1 + margin)
};

struct IdentificationSettings {
  double window_s = 2.0;         // free decay analysed after each move end (at most)
  double min_window_s = 0.3;     // shorter rests are not analysed
  // The shortest gap-free (uniformly sampled) run identification starts from, in samples;
  // min_run_s, when set (> 0), gives it in seconds instead (rounded up to whole cycles at
  // activate). At a 40 ms cycle the default 40 samples is 1.6 s of decay.
  int min_run_samples = 40;
  double min_run_s = 0.0;
  int max_modes = 3;             // modes identified per window
  double min_contribution = 0.05;  // modes with a smaller share of the vibration are not shaped
};

enum class RedesignSearch { shortest, ladder };  // "shortest", "ladder"

// How a redesign chooses (docs/plugin.md, "Redesign").
struct RedesignSettings {
  // shortest: the shortest of every family (ZV-D^n, MZV, EI family, design (c) for the band)
  // that keeps V under the tolerance; ladder: the shortest of ZV, ZVD, ZVDD, ZVDDD only.
  RedesignSearch search = RedesignSearch::shortest;
  // Budget of one redesign's numerical designs in seconds of the reference machine, counted as
  // work (shaping::ShortestDesignOptions::time_budget_s); the closed forms are the fallback.
  double time_budget_s = 0.015;
  // Allow design (c) amplitudes down to -0.5 (the command may overshoot); off: all >= 0.
  bool negative_amplitudes = false;
  // drift_margin: "floor" (default) uses max(drift_margin, the drift measured from the tracked
  // frequency's history); "fixed" uses drift_margin as it is.
  bool measured_drift = true;
};

struct AxisConfig {
  std::string name;              // for reports; default "axis<i>"
  int node_id = 1;               // CANopen node 1..127
  double counts_per_unit = 1.0;  // drive units per user unit (reports)
  SignalKind signal = SignalKind::position;
  // The shaper at start and after reset: none (identity) when unset.
  std::optional<shaping::Shaper> initial_shaper;
  // The mode a typed initial shaper was designed for ({"type", "frequency_hz", ...}): its
  // zero-vibration and derivative conditions are kept on the cycle exactly, as for a
  // redesign. Empty for an impulse list (no mode known: only ΣA and the centroid are kept).
  std::vector<shaping::Mode> initial_shaper_modes;
  // Smallest change of the shaped target that is a move (drive units): a shaper swapped at
  // rest changes the output by rounding (~1e-12 counts), which is no move. Half a count.
  double target_resolution = 0.5;
  // Limits on a configured impulse list (initial_shaper.impulses): every |amplitude| at most
  // max_impulse_amplitude, and a unit step shaped by it stays within
  // [-max_step_overshoot, 1 + max_step_overshoot] (the running sums of the amplitudes). A
  // list with amplitudes 1e6 and -999999 sums to 1 and turns a 1-count step into 1e6 counts.
  double max_impulse_amplitude = 2.0;
  double max_step_overshoot = 1.0;
  double tolerance = 0.05;       // largest residual vibration V over the uncertainty band
  Bounds bounds;
  TuningMode mode = TuningMode::automatic;
  double drift_margin = 0.05;    // relative widening of the ω band: √((3σ)² + (margin ω)²) (ζ: ±3σ)
  RedesignSettings redesign;
  SwapOptions swap;
  VerificationOptions verification;
  IdentificationSettings identification;
};

// Below this the idle worker spins (1 ns burnt a quarter of a core doing nothing).
inline constexpr double kMinWorkerPeriodS = 1e-4;
// The most memory activate() reserves for all axes together (rings, identification windows,
// shaper histories); a configuration needing more is refused with the size it would need.
inline constexpr double kMaxReservedBytes = 1073741824.0;  // 1 GiB

struct PluginConfig {
  std::vector<AxisConfig> axes;  // at least one, at most 256
  std::uint32_t ring_capacity = 16384;  // samples per axis between RT and worker (power of 2)
  double worker_period_s = 0.005;       // worker wake-up period, in [kMinWorkerPeriodS, 1]
  std::uint32_t event_capacity = 4096;  // events kept until take_events()

  bool is_valid(std::string* error) const;
};

// Parses and validates. Never throws: on failure returns nothing and sets *error (when not
// null) to a message that names the field.
std::optional<PluginConfig> parse_config(std::string_view json, std::string* error);

}  // namespace autoshaper::plugin
