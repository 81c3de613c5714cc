// A virtual CiA 402 axis: can_io's Cia402Drive with the simulated machine behind it (the
// flexible plant, an encoder, frequency drifts), and a runner that serves several of them on
// one CanChannel (SocketCAN or the in-process bus).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/cia402_channel.hpp"
#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/host/machine.hpp"
#include "autoshaper/scenarios/servo_plant.hpp"
#include "autoshaper/sim/drift.hpp"
#include "autoshaper/sim/plant.hpp"
#include "autoshaper/sim/residual.hpp"

namespace autoshaper::host {

struct VirtualAxisOptions {
  std::uint8_t node = 1;
  sim::PlantOptions plant;            // in user units; the cycle is the plant's step
  // Set: the machine is this servo axis instead of a FlexiblePlant of plant.modes (its cycle
  // and initial position are plant's); drifts need a FlexiblePlant.
  std::optional<scenarios::ServoPlantOptions> servo;
  sim::EncoderOptions encoder;        // counts_per_unit also converts the target
  std::vector<sim::FrequencyDrift> drifts;  // "at move" counts moves from the target stream
  // The drive's own options (variants of real drives: CiA 402 default mapping, slow SDO,
  // slow enable, no 0x60C2...); node and initial position are taken from the fields above.
  can_io::Cia402DriveOptions drive;
  // Where each move's residual vibration is measured, in seconds after the move's start (the
  // first cycle its target changed): the same instants for a shaped and an unshaped run of one
  // program, so that two runs can be compared move by move (sim/residual.hpp).
  sim::ResidualWindow residual_window;
  // True: every SYNC steps the plant by exactly one cycle, whatever the SYNCs' bus times (as
  // if the master ran on an RT kernel). For a master whose cycles come late, e.g. LinuxCNC's
  // servo thread in an emulated VM, whose own clock is one period per cycle.
  bool sync_steps_one_cycle = false;
};

// The residual vibration one move caused at the load, from the simulated truth (no encoder
// noise): the RMS over the window of the load position minus the end position, with what
// earlier moves still ring taken out (a copy of the machine left to ring with the target held).
struct MoveResidual {
  int move = 0;  // 1-based, as the drift schedule counts
  sim::ResidualVibration vibration;
};

class VirtualAxis {
 public:
  // Throws shaping::InvalidArgument for bad plant, servo, encoder or drift options.
  explicit VirtualAxis(VirtualAxisOptions options);

  can_io::Cia402Drive& drive() { return drive_; }
  const can_io::Cia402Drive& drive() const { return drive_; }
  // The FlexiblePlant (throws std::logic_error for a servo axis: use machine()).
  sim::FlexiblePlant& plant();
  const sim::FlexiblePlant& plant() const;
  Machine& machine() { return machine_; }
  const Machine& machine() const { return machine_; }
  // Moves seen so far (by the drift schedule's move counter).
  int moves() const { return counter_.moves(); }
  double counts_per_unit() const { return options_.encoder.counts_per_unit; }
  // True once after a drift changed a frequency (for logging the truth).
  bool take_truth_changed() { return std::exchange(truth_changed_, false); }
  // The set-point the plant got at its latest step (counts), and how many steps it made:
  // what a check for jumps at the machine looks at.
  std::int32_t last_setpoint_counts() const { return last_setpoint_; }
  std::uint64_t plant_steps() const { return plant_steps_; }
  // The residual vibration of a move, once, when its window is over; nothing for a move that
  // the next one cut short.
  std::optional<MoveResidual> take_move_residual() { return std::exchange(residual_, std::nullopt); }
  // The bus time of the SYNC about to be handled (its receive timestamp). The machine runs in
  // real time, whatever the host does: the plant advances by the time between SYNCs, the
  // set-point held where a SYNC came late (as a CSP drive holds its last target), so that each
  // position it reports belongs to its SYNC's time. SYNCs one period apart, as in simulated
  // time, step it by exactly one period each.
  void on_sync_time(std::chrono::nanoseconds bus_time) noexcept { sync_time_ = bus_time; }

 private:
  std::int32_t step(std::int32_t target_counts);
  static can_io::Cia402DriveOptions drive_options(const VirtualAxisOptions& o);
  static Machine make_machine(const VirtualAxisOptions& o);
  double advance(double target, std::chrono::nanoseconds since_previous_sync);
  void measure(double target, double response);
  std::chrono::nanoseconds period() const;  // the plant's cycle

  VirtualAxisOptions options_;
  Machine machine_;
  sim::Encoder encoder_;
  sim::DriftSchedule drifts_;
  sim::MoveCounter counter_;
  bool truth_changed_ = false;
  std::int32_t last_setpoint_ = 0;
  std::uint64_t plant_steps_ = 0;
  std::chrono::nanoseconds sync_time_{0}, last_sync_time_{0};
  bool stepped_ = false;
  // The move being measured: a freely ringing copy of the machine from its start, the meter,
  // and the time since the start.
  std::unique_ptr<Machine> ringing_;
  double previous_target_ = 0.0, held_target_ = 0.0, window_target_ = 0.0;
  sim::ResidualMeter meter_;
  std::chrono::nanoseconds time_in_move_{0};
  bool window_open_ = false;
  std::optional<MoveResidual> residual_;
  can_io::Cia402Drive drive_;
};

// Serves virtual axes on one channel: every received frame goes to every drive, heartbeats
// go out on poll().
class VirtualAxisRunner {
 public:
  VirtualAxisRunner(can_io::CanChannel& channel, std::vector<VirtualAxis*> axes);
  void power_on(std::chrono::nanoseconds now) noexcept;
  // Takes every pending frame; returns how many were handled.
  std::size_t poll(std::chrono::nanoseconds now) noexcept;
  can_io::ChannelSink& sink() { return sink_; }

 private:
  can_io::CanChannel& channel_;
  std::vector<VirtualAxis*> axes_;
  can_io::ChannelSink sink_;
};

}  // namespace autoshaper::host
