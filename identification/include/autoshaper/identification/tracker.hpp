// Tracking of modes across moves. Each tracked mode is a Kalman filter on (ω_n, ζ) with a
// random-walk model: between moves the state may drift by a small relative amount (process
// noise), so old moves are forgotten slowly; consecutive estimates are combined by their
// covariances. A change (new payload) is detected by the normalized innovation squared
//   NIS = νᵀ (P + Q + R)⁻¹ ν,  ν = measured - tracked,
// which is χ²(2) when nothing changed: above change_threshold (99.9 %: 13.8) the track is reset
// to the new measurement at once, so a step of -30 % is followed on the very next move
// instead of being averaged away. Only gated (confident) estimates should be fed: an outlier
// that passes the gate would reset the track just the same, and the next move corrects it.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/identification/types.hpp"

namespace autoshaper::identification {

struct TrackerOptions {
  // Process noise per update: relative standard deviation of the change of ω_n and of ζ
  // expected between two moves (slow drift: temperature, position along the axis).
  double frequency_drift_per_update = 0.002;
  double damping_drift_per_update = 0.02;
  // NIS above this resets the track (χ²(2) quantile: 13.8 = 99.9 %, 9.2 = 99 %).
  double change_threshold = 13.8;
  // A measured mode is associated with the nearest track in |ln(f/f_track)| within this
  // (0.5: a factor 1.65); otherwise it starts a new track.
  double max_association_log_distance = 0.5;
  // At most this many tracks; the weakest (by last contribution) go first.
  std::size_t max_modes = 3;
  // A track not seen in this many consecutive updates is dropped.
  std::size_t max_missed_updates = 10;

  bool is_valid(std::string* error) const;
};

struct TrackedMode {
  ModeEstimate estimate;        // combined estimate (covariance of (ω_n, ζ) included)
  std::size_t updates = 0;      // measurements combined since the track started or reset
  std::size_t missed = 0;       // consecutive updates without a measurement
  bool changed = false;         // the last update detected a change and reset the track
  double last_nis = 0.0;        // NIS of the last measurement
};

class ModeTracker {
 public:
  explicit ModeTracker(TrackerOptions options = {});  // asserts valid options

  // Feeds the confident modes of one move (may be empty: every track misses one update).
  // Returns the tracks by contribution.
  const std::vector<TrackedMode>& update(std::span<const ModeEstimate> measured);
  const std::vector<TrackedMode>& modes() const { return tracks_; }
  // Whether any track was reset by the last update.
  bool changed() const;
  void reset() { tracks_.clear(); }

 private:
  TrackerOptions options_;
  std::vector<TrackedMode> tracks_;
};

}  // namespace autoshaper::identification
