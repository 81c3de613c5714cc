// Fault scenarios: the demo's wiring (HostCycle + the plugin + virtual CiA 402 axes on the
// in-process bus, lockstep in simulated time) with a schedule of faults, and a record of what a
// safety engineer checks afterwards:
//  - every shaped target finite; the largest per-cycle step of the shaped target and of the
//    set-point the machine (plant) gets, against the largest step of the program's target, also
//    across stop and recovery;
//  - each axis's phase over time (enabled / stopped / bringing up / failed);
//  - the master's events and the plugin's JSON-lines events;
//  - every shaper the plugin published from an identification, its estimate against the
//    plant's true frequency, and whether the shaper's design band covered the truth.
//
// Faults are scheduled at simulated times (seconds since the program started) as actions on
// the scenario: bus faults (FaultPlan on the host's or the drives' endpoint; the plans must not
// apply to the lockstep markers 0x7F0/0x7F1, see kNotLockstepMarkers), bus-off and restart, a
// drive fault (EMCY), a heartbeat that stops. With auto_recover the runner does what an
// operator's recovery logic would: an axis that stopped is recovered (Cia402Master::recover,
// or a new bring-up) once the bus is back, and when every axis runs again and those still on
// the program are at rest, the program is restarted from where the axes are.
//
// Memory: the record's size does not grow with the run's length except for the bounded lists
// (phase changes, master events, event lines, swaps: each capped by max_records).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "autoshaper/can_io/cia402_master.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/host/demo.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"

namespace autoshaper::host {

// Every frame except the lockstep markers (an inverted mask filter on 0x7F0/0x7F1).
can_io::CanFilter not_lockstep_markers() noexcept;

class FaultScenario;

struct ScheduledAction {
  double at_s = 0.0;  // simulated seconds since the program started
  std::string what;   // for the record: "drop 10 % of the drives' frames"
  std::function<void(FaultScenario&)> act;
};

struct FaultScenarioOptions {
  std::vector<DemoAxis> axes{{1, {{4.0, 0.02, 1.0}}}, {2, {{11.0, 0.05, 1.0}}}};
  double cycle_period_s = 0.001;
  double duration_s = 60.0;  // simulated program time
  double distance = 40.0;    // moves alternate between 0 and this (units)
  sim::ProfileKind profile = sim::ProfileKind::trapezoid;
  sim::MoveLimits limits{200.0, 3000.0, 60000.0};
  double dwell_s = 2.5;
  double counts_per_unit = 1000.0;
  double noise_counts = 0.5;
  std::uint64_t seed = 7;             // encoders and the bus's fault generator
  double shaper_duration_max_s = 0.6;
  std::string plugin_path;
  std::string plugin_axis_overrides;  // JSON object merged into every axis
  std::uint16_t heartbeat_ms = 100;
  unsigned max_missing_cycles = 3;
  // Payload change as in the demo: the first mode of payload_axis changes by payload_change at
  // its program move payload_change_move (counted from the first program; 0: none).
  int payload_change_move = 0;
  std::size_t payload_axis = 0;
  double payload_change = -0.3;
  std::vector<ScheduledAction> schedule;
  bool auto_recover = true;
  double recover_delay_s = 0.5;  // after a stop (or a failed attempt), wait this long
  // Wall time allowed for the plugin's worker to catch up before each move (simulated time
  // runs much faster than its thread).
  double worker_wait_s = 0.5;
  // Sample the heap in use (mallinfo2) every this many simulated seconds after warm-up (0: off).
  double memory_sample_period_s = 0.0;
  double memory_warmup_s = 0.0;
  std::size_t max_records = 2000;  // cap of each list in the result
};

struct AxisFaultSummary {
  std::uint64_t cycles = 0;          // host cycles while enabled
  std::uint64_t cycles_not_enabled = 0;
  std::uint64_t nonfinite_shaped = 0;
  std::uint64_t plugin_errors = 0;
  double max_target_step_counts = 0.0;    // program target, per cycle, while enabled
  double max_shaped_step_counts = 0.0;    // what went out in RPDO1, per cycle, while enabled
  // The plant's input, per step, over the whole run except the first steps after each
  // recovery, which are max_resume_step_counts: from a quick stop the axis resumes from the
  // target its drive held (a jump there would be a stale shaper history or a resume at the
  // measured position); after a fault or a new bring-up it resumes, as CiA 402 has it, at
  // the measured position, and in this simulation (the drive's motor does not coast while
  // disabled, the position is the load's) the step is then the load's deflection.
  double max_setpoint_step_counts = 0.0;
  double max_resume_step_counts = 0.0;
  // At those first steps: |set-point - the measured position| (0 when the axis resumed where
  // it was measured, as after a fault; the deflection when it resumed from the held target).
  double max_resume_offset_counts = 0.0;
  std::uint64_t stopping_events = 0;  // master events that stopped this axis (or all axes)
  int stops = 0;       // enabled -> not enabled
  int recoveries = 0;  // back to enabled after a stop
  double stopped_s = 0.0;
  double first_stop_s = -1.0;   // scenario time of the first stop (negative: none)
  double last_enable_s = -1.0;  // scenario time it last became enabled
};

struct PhaseChange {
  double time_s = 0.0;
  int axis = 0;  // 0-based
  can_io::AxisPhase phase = can_io::AxisPhase::idle;
};

struct MasterEventRecord {
  double time_s = 0.0;
  can_io::Cia402EventKind kind{};
  int axis = -1;
  bool stopped = false;
  std::string text;
};

struct SwapRecord {
  double time_s = 0.0;
  int axis = 0;
  std::uint32_t shaper_id = 0;
  std::string shaper;
  bool rollback = false;  // a rollback publish (no new estimate)
  double estimate_hz = 0.0;  // the tracked estimate it was designed from (NaN: none seen)
  double estimate_std_hz = 0.0;
  double true_hz = 0.0;      // the plant's nearest mode at the time
  double allowed_error_hz = 0.0;  // 3 σ + the drift margin (the band the design covers)
  bool covered = false;      // |estimate - truth| <= allowed_error_hz
};

struct MemorySample {
  double time_s = 0.0;
  std::size_t heap_in_use_bytes = 0;
};

struct FaultScenarioResult {
  std::vector<AxisFaultSummary> axes;
  std::vector<PhaseChange> phases;
  std::vector<MasterEventRecord> master_events;
  std::map<can_io::Cia402EventKind, std::uint64_t> master_event_counts;
  std::map<std::string, std::uint64_t> plugin_event_counts;  // by "event"
  std::string plugin_events;  // JSON lines, at most max_records of them
  std::vector<SwapRecord> swaps;
  std::uint64_t publishes_uncovered = 0;  // publishes whose estimate missed the truth
  std::vector<std::string> actions;       // "12.000 s: drop ..." as applied
  std::vector<MemorySample> memory;
  std::string final_status;               // the plugin's status_json() at the end
  can_io::BusStats bus;
  can_io::Cia402MasterStats master;
  can_io::ChannelStats host_channel, drive_channel;
  std::uint64_t drive_syncs = 0;  // SYNCs the first drive handled
  std::uint64_t max_syncs_per_turn = 0;  // most SYNCs the first drive handled in one cycle
  std::uint64_t lockstep_dropped = 0;
  int program_restarts = 0;
  int program_moves = 0;  // moves started, summed over axes and programs
  double simulated_s = 0.0;
  double wall_s = 0.0;

  std::uint64_t master_count(can_io::Cia402EventKind kind) const;
  std::uint64_t plugin_count(const std::string& event) const;
};

// One scenario run. Construct, optionally adjust the schedule, run().
class FaultScenario {
 public:
  // Throws shaping::InvalidArgument (options) or HostError (plugin, bring-up).
  explicit FaultScenario(FaultScenarioOptions options);
  ~FaultScenario();
  FaultScenario(const FaultScenario&) = delete;
  FaultScenario& operator=(const FaultScenario&) = delete;

  FaultScenarioResult run(std::ostream* progress = nullptr);

  // For the scheduled actions.
  can_io::InProcessBus& bus();
  can_io::InProcessEndpoint& host_endpoint();
  can_io::InProcessEndpoint& drive_endpoint();
  std::size_t axis_count() const;
  VirtualAxis& axis(std::size_t i);
  HostCycle& host();
  can_io::Cia402Master& master();
  PluginInstance& plugin();
  // Faults on the frames of one side, the lockstep markers exempt (applies_to is narrowed to
  // not_lockstep_markers() when it is accept-all).
  void set_drive_faults(can_io::FaultPlan plan);
  void set_host_faults(can_io::FaultPlan plan);
  void clear_faults();
  // The drive of axis i stops sending heartbeats (its other frames go on), or resumes.
  void stop_heartbeat(std::size_t i);
  void resume_heartbeat();
  // EMCY + fault on the drive of axis i (cleared by the master's fault reset unless persistent).
  void raise_drive_fault(std::size_t i, std::uint16_t code, bool persistent = false);
  void clear_drive_fault(std::size_t i);
  // Pauses or resumes automatic recovery (a fault that is still there).
  void hold_recovery(bool hold) { hold_recovery_ = hold; }
  std::chrono::nanoseconds now() const { return now_; }
  double program_time_s() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::chrono::nanoseconds now_{0};
  bool hold_recovery_ = false;
};

// The soak's faults: one every 40-100 simulated seconds from 20 s on, drawn (seeded) from the
// campaign's list, each with its recovery: TPDO1 loss 1 % or 10 % for 5-20 s, a 100 ms burst,
// TPDO1 delayed 2 ms + 1 ms jitter, duplicated and reordered frames on either side, a drive's
// heartbeat gone for 1-3 s (recovery held meanwhile), an EMCY, bus-off for 100 ms, the host's
// transmit queue full for 50 ms; every plan cleared 10 s before the end.
std::vector<ScheduledAction> random_bus_faults(double duration_s, std::uint64_t seed);

}  // namespace autoshaper::host
