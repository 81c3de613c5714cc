// The reference host's cycle: a Cia402Master over a CanChannel, the plugin between the move
// program and the RPDOs. Each cycle: take the TPDOs that arrived (every measured position with
// the time of the SYNC it was sampled at, several when replies arrive bunched), compute each axis's target from the program, let the plugin shape it, send
// SYNC and the RPDOs. The cycle allocates nothing, takes no lock of its own and never
// throws; everything that allocates happens in the constructor and start_program().
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/cia402_channel.hpp"
#include "autoshaper/can_io/cia402_master.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"

namespace autoshaper::host {

struct AxisCycleData {
  double target_counts = 0.0;   // the program's target
  double shaped_counts = 0.0;   // what the plugin made of it
  std::int32_t sent_counts = 0;  // the RPDO's target
  double measured_counts = 0.0;  // unwrapped: continuous across the int32 wrap of 0x6064
  bool measurement_fresh = false;
  // Positions handed to the plugin this cycle (replies that arrived bunched: several), each
  // with its SYNC's time; and in all, over the enabled cycles.
  std::uint32_t measurements_this_cycle = 0;
  std::uint64_t measurements = 0;
  std::uint64_t max_measurements_per_cycle = 0;
  // An old (ABI 1.0) plugin takes one measurement a cycle: the rest wait here, oldest first.
  std::uint64_t measurements_queued_max = 0;
  std::uint64_t measurements_dropped = 0;  // the host's queue for an old plugin was full
  int move = 0;                 // the program's move in progress (1-based; 0 before)
  int plugin_result = 0;        // of the last process() call
  std::uint64_t plugin_errors = 0;
  double max_target_step_counts = 0.0;  // largest |Δ target| per cycle so far
  double max_shaped_step_counts = 0.0;  // largest |Δ shaped target| per cycle so far
  std::uint64_t cycles = 0;  // cycles in which this axis was enabled and these fields updated
  // Share of the enabled cycles whose SYNC got no position (lost replies), 0..1.
  double missing_feedback_share() const noexcept {
    return cycles == 0 ? 0.0
                       : static_cast<double>(cycles > measurements ? cycles - measurements : 0) /
                             static_cast<double>(cycles);
  }
};

class HostCycle {
 public:
  // plugin may be null (targets pass unshaped). Throws HostError when the master refuses the
  // configuration or the plugin's axis count differs from the configuration's.
  HostCycle(const HostConfig& config, can_io::CanChannel& channel, PluginInstance* plugin);

  can_io::Cia402Master& master() { return master_; }
  const HostConfig& config() const { return config_; }
  std::size_t axis_count() const { return config_.axes.size(); }
  const AxisCycleData& axis(std::size_t i) const { return data_[i]; }

  void bring_up(std::chrono::nanoseconds now) { master_.bring_up_all(now); }
  // Between cycles during bring-up and shutdown.
  void poll(std::chrono::nanoseconds now) noexcept { runner_.poll(now); }

  // Plans the program (allocates) from where each axis is commanded to be: the last target of
  // an axis that is cycling, the master's held target of one that is not (both equal the
  // actual position right after bring-up), so that a new program starts without a jump.
  // Program axes are matched to configured axes by node id; configured axes without a program
  // hold their position. Throws HostError for a program axis whose node is not configured, and
  // for a move whose end lies outside the drive's INTEGER32 position range (0x607A): the host
  // does not know whether the drive wraps set-points (position range limit 0x607B) or stops at
  // its limits, so it refuses rather than send a set-point the drive may read 2^32 counts away.
  //
  // Program time advances one cycle period per cycle(), not with the clock: a cycle that comes
  // late (the host stalled and skipped SYNC slots) delays the program instead of making its
  // set-point jump by the motion of the missed periods. The drive, which interpolates between
  // set-points one SYNC period apart, never sees more than the program's per-period step.
  void start_program(const MoveProgram& program);
  // An axis that stopped (left operation enabled) while the program ran is taken out of it:
  // after recovery it holds the master's target until the next start_program(), instead of
  // jumping to where the program has got to meanwhile.
  bool suspended(std::size_t i) const { return suspended_[i]; }
  // After a stop the plugin's history still holds the targets from before it. Until the
  // plugin's output has settled on the hold target (its history at rest there), the hold
  // target goes out unshaped, so the first RPDOs after recovery do not jump.
  bool settling(std::size_t i) const { return settling_[i]; }
  bool program_finished() const noexcept;
  const ProgramPlayer* player() const { return player_.get(); }
  // The program axis of configured axis i, or -1.
  int program_axis(std::size_t i) const { return program_axis_[i]; }
  // Program time: cycles since start_program times the cycle period (seconds).
  double program_time_s() const noexcept;

  // One cycle at `now` (see above). Before start_program the axes hold.
  void cycle(std::chrono::nanoseconds now) noexcept;

  // Quick stop for all axes (the targets are held).
  void quick_stop_all() noexcept;

 private:
  HostConfig config_;
  can_io::Cia402Master master_;
  can_io::Cia402ChannelRunner runner_;
  PluginInstance* plugin_;
  std::vector<AxisCycleData> data_;
  std::vector<std::uint64_t> tpdo_seen_;
  std::vector<double> hold_counts_;
  std::vector<bool> started_;  // the plugin saw this axis's first cycle
  // The drive's position (0x6064, INTEGER32) wraps from INT32_MAX to INT32_MIN on a modular
  // counter: the measurement the plugin sees is unwrapped by the modular difference of
  // consecutive TPDO values, so it stays continuous.
  std::vector<std::int64_t> unwrapped_counts_;
  std::vector<std::int32_t> last_raw_counts_;
  std::vector<bool> have_raw_;
  std::vector<bool> suspended_;
  std::vector<bool> settling_;
  std::vector<unsigned> settled_cycles_;
  // Per axis: the measurements of this cycle, and (old plugin) those still to hand over.
  static constexpr std::size_t kMeasurementCapacity = AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE;
  struct MeasurementQueue {
    std::array<autoshaper_measurement, kMeasurementCapacity> items{};
    std::size_t head = 0, count = 0;
  };
  std::vector<MeasurementQueue> pending_;
  bool several_measurements_ = false;  // the plugin has process_measurements (ABI >= 1.1)
  std::unique_ptr<ProgramPlayer> player_;
  std::vector<int> program_axis_;
  std::uint64_t program_cycles_ = 0;  // cycles since start_program
};

}  // namespace autoshaper::host
