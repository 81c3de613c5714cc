// A move program: point-to-point moves per axis, played at the cycle.
//
//   { "repeat": 5, "start_delay_s": 0.2,
//     "axes": [ { "node_id": 1,
//                 "moves": [ { "to": 40, "profile": "trapezoid", "velocity": 200,
//                              "acceleration": 2000, "dwell_s": 2.0 },
//                            { "to": 0, "profile": "s-curve", "velocity": 200,
//                              "acceleration": 2000, "jerk": 40000, "dwell_s": 2.0 } ] } ] }
//
// Positions in user units (the axis's counts_per_unit converts), limits in units/s, /s², /s³.
// Each axis runs its own list; "repeat" plays the lists that many times.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/sim/profile.hpp"

namespace autoshaper::host {

struct ProgramMove {
  double to = 0.0;
  sim::ProfileKind profile = sim::ProfileKind::trapezoid;
  sim::MoveLimits limits;
  double dwell_s = 1.0;  // at rest after the profile ends, before the next move
};

struct AxisProgram {
  std::uint8_t node_id = 1;
  std::vector<ProgramMove> moves;
};

struct MoveProgram {
  std::vector<AxisProgram> axes;
  int repeat = 1;
  double start_delay_s = 0.2;  // at rest before the first move
};

// Throws HostError naming the field: "program: axes[0].moves[2].velocity: must be > 0".
MoveProgram parse_program(std::string_view json);
MoveProgram load_program(const std::string& path);

// One move as planned on an axis's timeline (seconds since the program started).
struct PlannedMove {
  int number = 0;          // 1-based
  double start_s = 0.0;
  double end_s = 0.0;      // the profile's end
  double next_start_s = 0.0;
  sim::PointToPointMove profile;
};

// Plans every move at construction (allocates); target() allocates nothing.
class ProgramPlayer {
 public:
  // start_positions: where each axis of `program` is when it starts (units).
  ProgramPlayer(const MoveProgram& program, const std::vector<double>& start_positions);

  std::size_t axis_count() const { return axes_.size(); }
  // The target at t seconds after the start; t must not decrease between calls for an axis.
  double target(std::size_t axis, double t) noexcept;
  // The move in progress (or dwelling after its end) at the last target() call; nullptr
  // before the first move.
  const PlannedMove* current(std::size_t axis) const noexcept;
  const std::vector<PlannedMove>& moves(std::size_t axis) const { return axes_[axis].moves; }
  double end_s() const noexcept { return end_s_; }
  bool finished(double t) const noexcept { return t >= end_s_; }

 private:
  struct Axis {
    std::vector<PlannedMove> moves;
    double start_position = 0.0;
    std::size_t cursor = 0;  // moves[cursor - 1] is current; 0: none yet
  };
  std::vector<Axis> axes_;
  double end_s_ = 0.0;
};

}  // namespace autoshaper::host
