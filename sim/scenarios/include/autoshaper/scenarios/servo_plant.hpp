// A ServoAxis behind a virtual drive, with the interface of sim::FlexiblePlant: one step() per
// cycle in user units (mm), the target taken as linear between two set-points (the drive
// interpolates CSP), the servo's acceleration feedforward from the set-points' second
// difference (as scenarios::GridReference gives it). The truth is the closed loop's: the
// lightly damped pole pairs that belong to the load's modes, not the locked frequencies.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "autoshaper/scenarios/servo_axis.hpp"
#include "autoshaper/sim/plant.hpp"

namespace autoshaper::scenarios {

struct ServoPlantOptions {
  AxisMechanics mechanics;        // SI units (m, kg, N)
  double units_per_m = 1000.0;    // user units per metre (1000: mm), > 0
  double cycle_period_s = 1e-3;   // one step() advances this much, > 0
  double initial_position = 0.0;  // user units: motor, load and target at rest here
  bool is_valid(std::string* error) const;
};

class ServoPlant {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit ServoPlant(ServoPlantOptions options);

  // Advances one cycle (or `duration_s` > 0): the target moves linearly from the previous one to
  // `target` (user units); returns the load position at the end (user units).
  double step(double target);
  double step_for(double target, double duration_s);

  double position() const noexcept { return position_; }  // the load, user units
  double motor_position() const;
  double target() const noexcept { return segment_.to; }
  double time_s() const noexcept;
  double cycle_period_s() const noexcept { return options_.cycle_period_s; }

  // The load's modes as the closed loop has them at the axis' initial position (each structural
  // mode's pole pair, sorted by frequency; gain: its share of the load's response to an
  // acceleration step, normalized over these modes). Modes the servo damps beyond ζ 0.9 drop out.
  const std::vector<sim::ModeTruth>& truth() const noexcept { return truth_; }
  std::size_t mode_count() const noexcept { return truth_.size(); }
  // Every closed-loop pole, the servo's real ones too.
  const std::vector<ClosedLoopPole>& poles() const noexcept { return poles_; }
  const ServoPlantOptions& options() const noexcept { return options_; }

 private:
  // The set-point ramp over [start_s, end_s] (user units), with the feedforward acceleration
  // of the drive over it.
  struct Segment {
    double start_s = 0.0, end_s = 0.0;
    double from = 0.0, to = 0.0;
    double velocity = 0.0, acceleration = 0.0;
    ReferenceSample at(double t_s, double m_per_unit) const;
  };
  double advance(double target, double duration_s);

  ServoPlantOptions options_;
  ServoAxis axis_;
  std::vector<ClosedLoopPole> poles_;
  std::vector<sim::ModeTruth> truth_;
  Segment previous_, segment_;
  double position_ = 0.0;
  std::uint64_t steps_ = 0;
  double extra_time_s_ = 0.0;
};

}  // namespace autoshaper::scenarios
