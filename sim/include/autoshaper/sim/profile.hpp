// Point-to-point move profiles, sampled per cycle: a trapezoid (velocity and acceleration
// limited) and an S-curve (also jerk limited). Both start and end at rest.
//
// The S-curve is the trapezoid averaged over a sliding window of T_j = a_max / j_max: its
// acceleration is the trapezoid's rectangular pulse smoothed into a trapezoid whose slopes are
// exactly ±j_max, the averages of a velocity <= v_max and an acceleration <= a_max stay within
// them, and distance and end point are kept. When the cruise is shorter than T_j the window
// doubles (the acceleration then swings from +a to -a inside it). It takes T_j longer than
// the trapezoid, which is not time-optimal (ruckig is) but is simple, exact and closed-form.
#pragma once

#include <string>
#include <string_view>

namespace autoshaper::sim {

enum class ProfileKind { trapezoid, s_curve };
std::string_view to_string(ProfileKind kind);
// "trapezoid" or "s-curve" (also "s_curve", "scurve"); throws shaping::InvalidArgument.
ProfileKind profile_kind_from_string(std::string_view name);

struct MoveLimits {
  double velocity = 100.0;       // units/s, > 0
  double acceleration = 1000.0;  // units/s², > 0
  double jerk = 20000.0;         // units/s³, > 0 (S-curve only)
  bool is_valid(ProfileKind kind, std::string* error) const;
};

class PointToPointMove {
 public:
  // Throws shaping::InvalidArgument when the limits are not valid or a position not finite.
  PointToPointMove(double start, double end, ProfileKind kind, MoveLimits limits);

  // Position at t seconds after the start (start before 0, end after duration_s()).
  double position(double t) const noexcept;
  double duration_s() const noexcept { return duration_s_; }
  double start() const noexcept { return start_; }
  double end() const noexcept { return end_; }
  ProfileKind kind() const noexcept { return kind_; }

 private:
  double trapezoid(double t) const noexcept;           // signed distance from start
  double trapezoid_integral(double t) const noexcept;  // ∫_0^t trapezoid

  double start_, end_;
  ProfileKind kind_;
  double sign_ = 1.0;
  double accel_ = 0.0, peak_velocity_ = 0.0;
  double t_accel_ = 0.0, t_cruise_ = 0.0, t_trap_ = 0.0;
  double window_s_ = 0.0;  // T_j for the S-curve, 0 for the trapezoid
  double duration_s_ = 0.0;
};

}  // namespace autoshaper::sim
