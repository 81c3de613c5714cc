#include "autoshaper/identification/tracker.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <fmt/format.h>
#include <numbers>

namespace autoshaper::identification {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// Largest damping ratio a tracked mode may have (an underdamped mode: ζ < 1).
const double kMaxDampingRatio = std::nextafter(1.0, 0.0);

// Covariance of (ω_n, ζ) of an estimate: the full matrix when present, else from the stds.
Eigen::Matrix2d covariance_of(const ModeEstimate& e) {
  if (e.covariance(0, 0) > 0.0 && e.covariance(1, 1) > 0.0) return e.covariance;
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  c(0, 0) = std::pow(kTwoPi * e.frequency_std_hz, 2);
  c(1, 1) = std::pow(e.damping_ratio_std, 2);
  return c;
}

void set_state(ModeEstimate& e, const Eigen::Vector2d& x, const Eigen::Matrix2d& p) {
  e.frequency_hz = x(0) / kTwoPi;
  e.damping_ratio = x(1);
  e.covariance = p;
  e.frequency_std_hz = std::sqrt(std::max(p(0, 0), 0.0)) / kTwoPi;
  e.damping_ratio_std = std::sqrt(std::max(p(1, 1), 0.0));
}

}  // namespace

bool TrackerOptions::is_valid(std::string* error) const {
  auto fail = [error](std::string m) {
    if (error) *error = std::move(m);
    return false;
  };
  if (!(frequency_drift_per_update >= 0.0) || !(damping_drift_per_update >= 0.0))
    return fail("tracker drift per update must be >= 0");
  if (!(change_threshold > 0.0))
    return fail(fmt::format("tracker.change_threshold must be > 0, got {}", change_threshold));
  if (!(max_association_log_distance > 0.0))
    return fail("tracker.max_association_log_distance must be > 0");
  if (max_modes < 1) return fail("tracker.max_modes must be >= 1");
  if (max_missed_updates < 1) return fail("tracker.max_missed_updates must be >= 1");
  return true;
}

ModeTracker::ModeTracker(TrackerOptions options) : options_(options) {
  assert(options_.is_valid(nullptr));
}

bool ModeTracker::changed() const {
  return std::any_of(tracks_.begin(), tracks_.end(), [](const TrackedMode& t) { return t.changed; });
}

const std::vector<TrackedMode>& ModeTracker::update(std::span<const ModeEstimate> measured) {
  for (TrackedMode& t : tracks_) t.changed = false;
  std::vector<bool> track_used(tracks_.size(), false);
  std::vector<bool> meas_used(measured.size(), false);
  // Greedy one-to-one association by log-frequency distance.
  for (;;) {
    double best = options_.max_association_log_distance;
    std::size_t bt = tracks_.size();
    std::size_t bm = measured.size();
    for (std::size_t t = 0; t < tracks_.size(); ++t) {
      if (track_used[t]) continue;
      for (std::size_t m = 0; m < measured.size(); ++m) {
        if (meas_used[m]) continue;
        const double d =
            std::abs(std::log(measured[m].frequency_hz / tracks_[t].estimate.frequency_hz));
        if (d <= best) {
          best = d;
          bt = t;
          bm = m;
        }
      }
    }
    if (bt == tracks_.size()) break;
    track_used[bt] = true;
    meas_used[bm] = true;
    TrackedMode& track = tracks_[bt];
    const ModeEstimate& z = measured[bm];
    const Eigen::Vector2d x(kTwoPi * track.estimate.frequency_hz, track.estimate.damping_ratio);
    const Eigen::Vector2d zv(kTwoPi * z.frequency_hz, z.damping_ratio);
    Eigen::Matrix2d q = Eigen::Matrix2d::Zero();
    q(0, 0) = std::pow(options_.frequency_drift_per_update * x(0), 2);
    q(1, 1) = std::pow(options_.damping_drift_per_update * x(1), 2);
    const Eigen::Matrix2d p_pred = track.estimate.covariance + q;
    const Eigen::Matrix2d r = covariance_of(z);
    const Eigen::Matrix2d s = p_pred + r;
    const Eigen::Vector2d nu = zv - x;
    const Eigen::LDLT<Eigen::Matrix2d> s_ldlt(s);
    track.last_nis = nu.dot(s_ldlt.solve(nu));
    track.missed = 0;
    const double amplitude = z.amplitude;
    const double contribution = z.contribution;
    if (!(track.last_nis <= options_.change_threshold)) {
      track.estimate = z;  // reset: follow the change at once
      track.estimate.covariance = r;
      track.updates = 1;
      track.changed = true;
    } else {
      const Eigen::Matrix2d k = s_ldlt.solve(p_pred.transpose()).transpose();  // P⁻ S⁻¹
      Eigen::Vector2d xn = x + k * nu;
      Eigen::Matrix2d pn = (Eigen::Matrix2d::Identity() - k) * p_pred;
      pn = 0.5 * (pn + pn.transpose());
      if (xn.allFinite() && xn(0) > 0.0 && pn.allFinite()) {
        // With ω and ζ strongly correlated the linear update can carry ζ out of [0, 1) (found
        // by fuzz_identify): project it back onto the physical range.
        xn(1) = std::clamp(xn(1), 0.0, kMaxDampingRatio);
        set_state(track.estimate, xn, pn);
        ++track.updates;
      } else {
        track.estimate = z;  // no usable combination: follow the measurement
        track.estimate.covariance = r;
        track.updates = 1;
        track.changed = true;
      }
    }
    track.estimate.amplitude = amplitude;
    track.estimate.contribution = contribution;
    // The band of an amplitude-dependent mode is that of the latest window (it depends on the
    // amplitude the move left, not on the history).
    track.estimate.amplitude_dependent = z.amplitude_dependent;
    track.estimate.chirp_rad = z.chirp_rad;
    track.estimate.chirp_std_rad = z.chirp_std_rad;
    track.estimate.band_lo_hz = z.band_lo_hz;
    track.estimate.band_hi_hz = z.band_hi_hz;
    track.estimate.band_lo_std_hz = z.band_lo_std_hz;
    track.estimate.band_hi_std_hz = z.band_hi_std_hz;
    track.estimate.small_amplitude_frequency_hz = z.small_amplitude_frequency_hz;
  }
  for (std::size_t t = 0; t < track_used.size(); ++t)
    if (!track_used[t]) ++tracks_[t].missed;
  for (std::size_t m = 0; m < measured.size(); ++m) {
    if (meas_used[m]) continue;
    TrackedMode t;
    t.estimate = measured[m];
    t.estimate.covariance = covariance_of(measured[m]);
    t.updates = 1;
    tracks_.push_back(t);
  }
  std::erase_if(tracks_, [&](const TrackedMode& t) { return t.missed >= options_.max_missed_updates; });
  std::sort(tracks_.begin(), tracks_.end(), [](const TrackedMode& a, const TrackedMode& b) {
    return a.estimate.contribution > b.estimate.contribution;
  });
  if (tracks_.size() > options_.max_modes) tracks_.resize(options_.max_modes);
  return tracks_;
}

}  // namespace autoshaper::identification
