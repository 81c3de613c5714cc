// The demo scenario: the reference host, the plugin and virtual axes in one process, in
// simulated time (lockstep, faster than real time) on the in-process bus, or over a real
// interface. Beside the axes on the bus the simulator runs two more copies of each machine
// on the same moves: without a shaper and with a ZVD tuned once at the initial frequency.
//
// Default: 2 axes at 1 kHz, one mode each (axis 1: 4 Hz, ζ 0.02; axis 2: 11 Hz, ζ 0.05),
// so that each row of the report is about one mode and the payload change (the first mode
// -30 % at move 10) shows on one axis while the other is the control. Moves alternate
// between 0 and 40 mm with a trapezoid profile (200 mm/s, 3000 mm/s²) and 2.5 s dwell.
//
// realistic_demo_options(): a plant that is NOT the identification's model on axis 1 (a servo
// axis with two load modes, friction and a servo tail), coloured encoder noise and TPDO jitter.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/scenarios/servo_axis.hpp"
#include "autoshaper/sim/plant.hpp"
#include "autoshaper/sim/profile.hpp"
#include "autoshaper/sim/residual.hpp"

namespace autoshaper::host {

struct DemoAxis {
  std::uint8_t node = 1;
  std::vector<sim::ModeSpec> modes;  // a sim::FlexiblePlant of these (unless servo is set)
  // Set: the machine is this servo axis (SI units; the demo's unit is the mm) and `modes` is
  // not used; its truth and the fixed ZVD's design are the closed loop's modes.
  std::optional<scenarios::AxisMechanics> servo = std::nullopt;
};

struct DemoOptions {
  std::vector<DemoAxis> axes{{1, {{4.0, 0.02, 1.0}}}, {2, {{11.0, 0.05, 1.0}}}};
  double cycle_period_s = 0.001;
  int moves = 20;
  int payload_change_move = 10;  // 0: none
  std::size_t payload_axis = 0;  // its first mode changes
  double payload_change = -0.3;
  double distance = 40.0;        // units (mm)
  sim::ProfileKind profile = sim::ProfileKind::trapezoid;
  sim::MoveLimits limits{200.0, 3000.0, 60000.0};
  double dwell_s = 2.5;
  double counts_per_unit = 1000.0;
  double noise_counts = 0.5;
  double noise_ar1_coefficient = 0.0;  // φ of AR(1) encoder noise (0: white)
  std::uint64_t seed = 7;
  sim::ResidualWindow window{0.6, 1.0};
  double shaper_duration_max_s = 0.6;  // plugin bound; also <= window.delay_s
  std::string plugin_path;
  // Extra fields merged into every axis of the plugin configuration (JSON object text).
  std::string plugin_axis_overrides;
  std::optional<std::string> iface;    // a SocketCAN interface instead of the in-process bus
  // Wall time allowed for the plugin's worker to catch up before each move.
  double worker_wait_s = 3.0;
  // In-process bus only: faults on the drives' frames from the program's start (applies_to
  // is what the plan says; the lockstep markers are always exempt), e.g. TPDO1s 5-13 ms late
  // in order (keep_order): they arrive bunched.
  std::optional<can_io::FaultPlan> drive_faults;
  // Extra fields of the configuration's "host" object (JSON object text), e.g.
  // {"max_reply_latency_s": 0.02, "max_missing_cycles": 30} for such a bus.
  std::string host_overrides;
};

struct DemoMove {
  int axis = 0;  // 1-based
  int move = 0;  // 1-based
  // The dominant mode (a FlexiblePlant's first; a servo axis' closed-loop mode with the largest
  // share), and the plugin's estimate with the largest contribution.
  double true_frequency_hz = 0.0;
  double estimated_frequency_hz = 0.0;  // NaN: no estimate yet
  double frequency_std_hz = 0.0;
  // Every mode: the truth (sorted by frequency) and the plugin's estimate as its status has it.
  std::vector<double> true_frequencies_hz;
  std::vector<double> estimated_frequencies_hz;
  std::vector<double> estimated_frequency_std_hz;
  std::string shaper = "none";
  double shaper_duration_s = 0.0;
  double residual_vibration_percent = 0.0;            // autoshaper, % of the unshaped move's
  double unshaped_residual_vibration_percent = 100.0;  // by definition
  double fixed_zvd_residual_vibration_percent = 0.0;
  double unshaped_residual_rms_units = 0.0;
};

struct DemoResult {
  std::vector<DemoMove> moves;
  int payload_change_move = 0;
  int payload_axis = 0;                      // 1-based; 0: no change
  std::string plugin;                        // "autoshaper 0.1.0, ABI 1.0"
  std::vector<double> max_target_step_counts;  // per axis, over the whole run
  std::vector<double> max_shaped_step_counts;
  std::string bus;                           // "in-process" or the interface
  double simulated_s = 0.0;
  double wall_s = 0.0;
  std::string events;                        // the plugin's event log (JSON lines)
  // Per axis: positions handed to the plugin, the most in one cycle, and the enabled cycles
  // whose SYNC got no reply (share).
  std::vector<std::uint64_t> measurements;
  std::vector<std::uint64_t> max_measurements_per_cycle;
  std::vector<double> missing_feedback_share;
  std::string final_status;                  // the plugin's status_json() at the end
};

// The realistic scenario (`autoshaper demo --scenario realistic`): axis 1 a servo axis (2 kg
// motor, 30 Hz PI velocity loop, 4 Hz position loop with 60 % velocity and 30 % acceleration
// feedforward: the following error decays with real poles; Coulomb friction with stiction) with
// two load bodies (6 and 2 kg) locked at 5.5 and 14 Hz (closed loop: 5.46 and 13.85 Hz); axis 2 the default 11 Hz FlexiblePlant as the control;
// AR(1) encoder noise (φ 0.6); TPDO1s on the in-process bus 0-0.2 ms late (uniform); no payload
// change.
DemoOptions realistic_demo_options();

// Throws HostError (plugin, bring-up, bus) or shaping::InvalidArgument (options).
DemoResult run_demo(const DemoOptions& options, std::ostream* progress = nullptr);

// The rows of one axis (1-based), in move order.
std::vector<DemoMove> axis_moves(const DemoResult& result, int axis);

// The per-move table a person reads.
void print_demo_table(const DemoResult& result, std::ostream& out);
// {"moves": [...], "payload_change_move": N, ...}
std::string demo_json(const DemoResult& result);

}  // namespace autoshaper::host
