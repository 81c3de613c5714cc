// A virtual CiA 402 axis: can_io's Cia402Drive with the simulated machine behind it (the
// flexible plant, an encoder, frequency drifts), and a runner that serves several of them on
// one CanChannel (SocketCAN or the in-process bus).
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/cia402_channel.hpp"
#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/sim/drift.hpp"
#include "autoshaper/sim/plant.hpp"

namespace autoshaper::host {

struct VirtualAxisOptions {
  std::uint8_t node = 1;
  sim::PlantOptions plant;            // in user units; the cycle is the plant's step
  sim::EncoderOptions encoder;        // counts_per_unit also converts the target
  std::vector<sim::FrequencyDrift> drifts;  // "at move" counts moves from the target stream
  // The drive's own options (variants of real drives: CiA 402 default mapping, slow SDO,
  // slow enable, no 0x60C2...); node and initial position are taken from the fields above.
  can_io::Cia402DriveOptions drive;
};

class VirtualAxis {
 public:
  // Throws shaping::InvalidArgument for bad plant, encoder or drift options.
  explicit VirtualAxis(VirtualAxisOptions options);

  can_io::Cia402Drive& drive() { return drive_; }
  const can_io::Cia402Drive& drive() const { return drive_; }
  sim::FlexiblePlant& plant() { return plant_; }
  const sim::FlexiblePlant& plant() const { return plant_; }
  // Moves seen so far (by the drift schedule's move counter).
  int moves() const { return counter_.moves(); }
  double counts_per_unit() const { return options_.encoder.counts_per_unit; }
  // True once after a drift changed a frequency (for logging the truth).
  bool take_truth_changed() { return std::exchange(truth_changed_, false); }
  // The set-point the plant got at its latest step (counts), and how many steps it made:
  // what a check for jumps at the machine looks at.
  std::int32_t last_setpoint_counts() const { return last_setpoint_; }
  std::uint64_t plant_steps() const { return plant_steps_; }

 private:
  std::int32_t step(std::int32_t target_counts);
  static can_io::Cia402DriveOptions drive_options(const VirtualAxisOptions& o);

  VirtualAxisOptions options_;
  sim::FlexiblePlant plant_;
  sim::Encoder encoder_;
  sim::DriftSchedule drifts_;
  sim::MoveCounter counter_;
  bool truth_changed_ = false;
  std::int32_t last_setpoint_ = 0;
  std::uint64_t plant_steps_ = 0;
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
