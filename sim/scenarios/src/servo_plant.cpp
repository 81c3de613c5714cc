#include "autoshaper/scenarios/servo_plant.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace autoshaper::scenarios {

bool ServoPlantOptions::is_valid(std::string* error) const {
  auto fail = [&](std::string m) {
    if (error) *error = std::move(m);
    return false;
  };
  if (!(std::isfinite(units_per_m) && units_per_m > 0.0))
    return fail(fmt::format("units_per_m must be > 0, got {}", units_per_m));
  if (!(std::isfinite(cycle_period_s) && cycle_period_s > 0.0))
    return fail(fmt::format("cycle_period_s must be > 0, got {}", cycle_period_s));
  if (!std::isfinite(initial_position)) return fail("initial_position must be finite");
  return mechanics.is_valid(error);
}

namespace {

ServoPlantOptions checked(ServoPlantOptions o) {
  std::string error;
  if (!o.is_valid(&error)) throw std::invalid_argument("servo plant: " + error);
  return o;
}

}  // namespace

ServoPlant::ServoPlant(ServoPlantOptions options)
    : options_(checked(std::move(options))),
      axis_(options_.mechanics, options_.initial_position / options_.units_per_m),
      poles_(
          closed_loop_poles(options_.mechanics, options_.initial_position / options_.units_per_m)) {
  double share = 0.0;
  for (const ClosedLoopPole& p : poles_)
    if (p.structural_mode >= 0) share += p.share;
  for (const ClosedLoopPole& p : poles_) {
    if (p.structural_mode < 0) continue;
    truth_.push_back(
        sim::ModeTruth{p.frequency_hz, p.damping_ratio, share > 0.0 ? p.share / share : 0.0});
  }
  segment_.from = segment_.to = position_ = options_.initial_position;
  previous_ = segment_;
}

ReferenceSample ServoPlant::Segment::at(double t_s, double m_per_unit) const {
  const double span = end_s - start_s;
  const double frac = span > 0.0 ? std::clamp((t_s - start_s) / span, 0.0, 1.0) : 1.0;
  ReferenceSample r;
  r.position_m = (from + frac * (to - from)) * m_per_unit;
  r.velocity_m_s = velocity * m_per_unit;
  r.acceleration_m_s2 = acceleration * m_per_unit;
  return r;
}

double ServoPlant::time_s() const noexcept {
  return static_cast<double>(steps_) * options_.cycle_period_s + extra_time_s_;
}

double ServoPlant::step(double target) {
  const double start = time_s();
  ++steps_;
  return advance(target, time_s() - start);
}

double ServoPlant::step_for(double target, double duration_s) {
  if (!(duration_s > 0.0)) return position();
  extra_time_s_ += duration_s;
  return advance(target, duration_s);
}

double ServoPlant::advance(double target, double duration_s) {
  Segment next;
  next.start_s = segment_.end_s;
  next.end_s = time_s();
  next.from = segment_.to;
  next.to = target;
  next.velocity = (target - next.from) / duration_s;
  // The drive's feedforward: the change of slope between two set-point ramps.
  next.acceleration = (next.velocity - segment_.velocity) / duration_s;
  previous_ = segment_;
  segment_ = next;
  const double m_per_unit = 1.0 / options_.units_per_m;
  // An integration step may straddle the previous ramp's end: it follows each ramp in its time.
  const ReferenceFunction reference = [this, m_per_unit](double t) {
    return (t < segment_.start_s ? previous_ : segment_).at(t, m_per_unit);
  };
  axis_.advance_to(segment_.end_s, reference);
  position_ = axis_.load_position_at(segment_.end_s, reference) * options_.units_per_m;
  return position_;
}

double ServoPlant::motor_position() const { return axis_.motor_position() * options_.units_per_m; }

}  // namespace autoshaper::scenarios
