#include "autoshaper/sim/profile.hpp"

#include <cmath>

#include <fmt/format.h>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::sim {

std::string_view to_string(ProfileKind kind) {
  return kind == ProfileKind::trapezoid ? "trapezoid" : "s-curve";
}

ProfileKind profile_kind_from_string(std::string_view name) {
  if (name == "trapezoid" || name == "trapezoidal") return ProfileKind::trapezoid;
  if (name == "s-curve" || name == "s_curve" || name == "scurve") return ProfileKind::s_curve;
  throw shaping::InvalidArgument(
      fmt::format("unknown profile '{}': expected 'trapezoid' or 's-curve'", name));
}

bool MoveLimits::is_valid(ProfileKind kind, std::string* error) const {
  auto bad = [&](const char* field, double v) {
    if (error) *error = fmt::format("{} must be finite and > 0, got {}", field, v);
    return false;
  };
  if (!std::isfinite(velocity) || velocity <= 0.0) return bad("velocity", velocity);
  if (!std::isfinite(acceleration) || acceleration <= 0.0) return bad("acceleration", acceleration);
  if (kind == ProfileKind::s_curve && (!std::isfinite(jerk) || jerk <= 0.0)) return bad("jerk", jerk);
  return true;
}

PointToPointMove::PointToPointMove(double start, double end, ProfileKind kind, MoveLimits limits)
    : start_(start), end_(end), kind_(kind) {
  std::string error;
  if (!limits.is_valid(kind, &error)) throw shaping::InvalidArgument("move: " + error);
  if (!std::isfinite(start) || !std::isfinite(end))
    throw shaping::InvalidArgument("move: start and end must be finite");
  const double distance = std::abs(end - start);
  sign_ = end >= start ? 1.0 : -1.0;
  accel_ = limits.acceleration;
  if (distance > 0.0) {
    peak_velocity_ = std::min(limits.velocity, std::sqrt(distance * accel_));
    t_accel_ = peak_velocity_ / accel_;
    t_cruise_ = (distance - peak_velocity_ * t_accel_) / peak_velocity_;
    if (t_cruise_ < 0.0) t_cruise_ = 0.0;
  }
  t_trap_ = 2.0 * t_accel_ + t_cruise_;
  if (kind == ProfileKind::s_curve && distance > 0.0) {
    // The averaged jerk is (a(t) - a(t - T_j)) / T_j: a/T_j while the +a and -a pulses are at
    // least T_j apart, 2a/T_j when a short cruise lets the window span both.
    window_s_ = limits.acceleration / limits.jerk;
    if (t_cruise_ < window_s_) window_s_ *= 2.0;
  }
  duration_s_ = t_trap_ + window_s_;
}

double PointToPointMove::trapezoid(double t) const noexcept {
  if (t <= 0.0) return 0.0;
  const double a = accel_, v = peak_velocity_, ta = t_accel_;
  if (t < ta) return 0.5 * a * t * t;
  const double d_a = 0.5 * a * ta * ta;
  if (t < ta + t_cruise_) return d_a + v * (t - ta);
  const double d_c = d_a + v * t_cruise_;
  if (t < t_trap_) {
    const double s = t - ta - t_cruise_;
    return d_c + v * s - 0.5 * a * s * s;
  }
  return 2.0 * d_a + v * t_cruise_;
}

double PointToPointMove::trapezoid_integral(double t) const noexcept {
  // ∫ of the piecewise quadratic, segment by segment.
  if (t <= 0.0) return 0.0;
  const double a = accel_, v = peak_velocity_, ta = t_accel_, tc = t_cruise_;
  const double d_a = 0.5 * a * ta * ta;
  const double d_c = d_a + v * tc;
  const double total = 2.0 * d_a + v * tc;
  double sum = 0.0;
  double s = std::min(t, ta);
  sum += a * s * s * s / 6.0;
  if (t <= ta) return sum;
  s = std::min(t - ta, tc);
  sum += d_a * s + 0.5 * v * s * s;
  if (t <= ta + tc) return sum;
  s = std::min(t - ta - tc, ta);
  sum += d_c * s + 0.5 * v * s * s - a * s * s * s / 6.0;
  if (t <= t_trap_) return sum;
  return sum + total * (t - t_trap_);
}

double PointToPointMove::position(double t) const noexcept {
  if (t <= 0.0) return start_;
  if (t >= duration_s_) return end_;
  double d;
  if (window_s_ > 0.0) {
    d = (trapezoid_integral(t) - trapezoid_integral(t - window_s_)) / window_s_;
  } else {
    d = trapezoid(t);
  }
  return start_ + sign_ * d;
}

}  // namespace autoshaper::sim
