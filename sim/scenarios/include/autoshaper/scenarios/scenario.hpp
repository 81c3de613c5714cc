// Realistic scenarios for testing identification: one or more servo axes (servo_axis.hpp) on
// one or more CAN buses, what a real capture of them looks like (candump log), and the truth
// an identifier should find.
//
// A scenario is a plain value: axes (mechanics, moves, measurement), bus and capture timing, a
// seed. generate() plays it: the host computes each axis's target on the nominal SYNC grid and
// sends it in RPDO1 (0x200+n: controlword u16, target i32) after each SYNC (0x080); the drive
// interpolates the targets linearly (drive_delay_cycles SYNC periods behind), samples its load
// position AT the SYNC it receives (plus a constant offset) and answers with TPDO1 (0x180+n:
// statusword u16, position actual i32) and TPDO2 (0x280+n: following error i32) after a jittered
// latency. The frames are serialized on each bus by CAN arbitration (lowest id first) and logged
// with the receive time, optionally rounded up to the host adapter's batch and with frames lost.
//
// All randomness comes from the scenario's seed through std::mt19937_64 streams, one per
// purpose (so the same seed gives the same log byte for byte).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "autoshaper/scenarios/servo_axis.hpp"
#include "autoshaper/sim/profile.hpp"

namespace autoshaper::scenarios {

// The moves of one axis. Positions in metres.
struct MotionProgram {
  sim::ProfileKind profile = sim::ProfileKind::trapezoid;
  sim::MoveLimits limits{0.2, 4.0, 400.0};  // m/s, m/s², m/s³
  int move_count = 10;                      // >= 0
  // Fixed targets, visited in turn (the axis starts at start_position_m). Ignored when
  // random_targets is set.
  std::vector<double> targets_m{0.05, 0.0};
  double start_position_m = 0.0;
  bool random_targets = false;  // uniform in [travel_min_m, travel_max_m]
  double travel_min_m = 0.0;
  double travel_max_m = 0.1;
  double min_distance_m = 0.01;  // random targets at least this far from the last
  double rest_s = 2.0;           // from the end of one profile to the start of the next
  double lead_in_s = 0.5;        // at rest before the first move
  double tail_s = 1.0;           // after the last rest
};

// What the drive's position measurement adds to the load position. Metres.
struct MeasurementModel {
  double resolution_m = 1e-6;      // one encoder count (> 0); counts = round(y / resolution)
  double white_noise_m = 0.0;      // σ of white Gaussian noise
  double ar1_noise_m = 0.0;        // stationary σ of AR(1) noise e_k = φ e_{k−1} + w_k
  double ar1_phi = 0.0;            // φ in (−1, 1), per SYNC sample
  double floor_vibration_m = 0.0;  // amplitude of a persistent sinusoid (floor, hum)
  double floor_vibration_hz = 50.0;
  double drift_m_per_s = 0.0;   // slow linear drift (thermal)
  double drift_wander_m = 0.0;  // amplitude of a slow sinusoidal wander
  double drift_wander_period_s = 60.0;
};

struct AxisScenario {
  std::string interface = "can0";  // the bus it is on
  int node = 1;                    // CANopen node id, 1..127 (unique per interface)
  AxisMechanics mechanics;
  MotionProgram motion;
  MeasurementModel measurement;
  bool following_error_pdo = true;    // also send TPDO2
  double sample_offset_s = 20e-6;     // the drive latches its position this long after SYNC
  double tpdo_extra_latency_s = 0.0;  // this drive answers this much later than the bus's range
  // SYNC periods between the SYNC whose RPDO carried a target and the instant the drive's
  // interpolated set-point reaches it (0..4; CSP drives apply a target at the next SYNC: 1).
  int drive_delay_cycles = 1;
};

// Bus and capture timing, the same for every interface (each has its own SYNC stream).
struct BusTiming {
  double sync_period_s = 1e-3;            // in [2.5e-4, 0.04]
  double sync_jitter_s = 0.0;             // σ of the master's SYNC send time (Gaussian, ±3σ)
  double interface_offset_s = 30e-6;      // SYNC of interface i sent i × this after interface 0's
  double tpdo_latency_min_s = 100e-6;     // TPDO ready this long after SYNC reception ...
  double tpdo_latency_max_s = 100e-6;     // ... uniform up to this
  double rpdo_latency_s = 30e-6;          // the host's RPDOs ready this long after its SYNC
  double bitrate_bps = 1e6;               // frame durations and arbitration
  double host_batch_s = 0.0;              // > 0: receive stamps rounded up to multiples of this
  double capture_loss_probability = 0.0;  // each frame missing from the log, in [0, 0.5]
  int sync_counter_overflow = 0;          // 0: SYNC without data; 2..240: a counter byte 1..N
  // false: the capture leaves the SYNC frames out (a logger filtering on the nodes' PDOs, an
  // adapter that hides them); the drives still sample at each SYNC.
  bool capture_sync = true;
  std::int64_t epoch_s = 1765000000;      // Unix time of the first SYNC (log timestamps)
};

struct Scenario {
  std::string name;
  std::string description;  // one line
  std::uint64_t seed = 1;
  std::vector<AxisScenario> axes;
  BusTiming bus;
  // Whether an identifier must refuse every axis (no identifiable mode).
  bool expect_refusal = false;

  double duration_s() const;  // from the first SYNC to the last
  // Names the bad field: "axis 2 (can0 node 3): mode 1: mass_kg must be > 0, got 0".
  bool is_valid(std::string* error) const;
};

// ---------------------------------------------------------------------------- truth

struct PositionPoint {
  double position_m = 0.0;
  double frequency_hz = 0.0;
  double damping_ratio = 0.0;
};

// A closed-loop mode of the load position.
struct ModeTruth {
  double frequency_hz = 0.0;  // at the axis's first rest position
  double damping_ratio = 0.0;
  double share = 0.0;  // ClosedLoopPole::share
  // Rough ringing amplitude one acceleration step of the move limits excites (m): the pole's
  // step amplitude × motion.limits.acceleration. Compared with the measurement noise floor.
  double amplitude_m = 0.0;
  int structural_mode = -1;  // -1: a servo-loop pole pair
  bool identifiable = false;
  std::string note;  // why not identifiable, or which nonlinearity affects it
  // When the mode moves with the axis position: the law over the rest positions the moves
  // visit, and its range. Empty / equal to frequency_hz otherwise.
  std::vector<PositionPoint> position_law;
  double frequency_min_hz = 0.0;
  double frequency_max_hz = 0.0;
};

struct RealPoleTruth {
  double rate_per_s = 0.0;  // −λ
  double share = 0.0;
};

struct NodeTruth {
  std::string interface;
  int node = 0;
  double counts_per_unit = 1000.0;  // counts per mm (the unit of the log's positions is mm)
  std::vector<ModeTruth> modes;     // closed-loop pairs, by frequency
  std::vector<RealPoleTruth> real_poles;
  std::vector<std::string> nonlinearities;  // "backlash 10 µm", "friction", "hardening", ...
  double residual_amplitude_m = 0.0;        // peak load deviation 0.1-1 s after the first move
  // sqrt(q²/12 + σ_white² + σ_AR²): what a mode's amplitude must stand out from (m).
  double noise_floor_m = 0.0;
  bool identifiable() const;
};

struct ScenarioTruth {
  std::string name;
  std::string description;
  std::uint64_t seed = 0;
  bool expect_refusal = false;
  double sync_period_s = 0.0;
  double duration_s = 0.0;
  std::vector<NodeTruth> nodes;
};

// The truth of a scenario (eigenvalues of each axis's linearized closed loop; a short noise-free
// simulation of the first move for the residual amplitude). Throws std::invalid_argument for
// an invalid scenario.
ScenarioTruth compute_truth(const Scenario& scenario);
nlohmann::json to_json(const ScenarioTruth& truth);

// ---------------------------------------------------------------------------- generation

enum class FrameKind { sync, rpdo1, tpdo1, tpdo2 };

// One frame as the bus carried it and the capture saw it.
struct CapturedFrame {
  std::string_view interface;
  FrameKind kind = FrameKind::sync;
  int node = 0;                  // 0 for SYNC
  std::uint64_t cycle = 0;       // SYNC index
  double sync_time_s = 0.0;      // when this cycle's SYNC was on the bus (since the first)
  double sample_time_s = 0.0;    // TPDOs: when the drive latched the value
  double bus_time_s = 0.0;       // end of the frame on the bus (the true receive time)
  std::int64_t logged_ns = 0;    // the log's timestamp (Unix ns), after batching
  bool lost = false;             // missing from the log
  double load_position_m = 0.0;  // TPDO1: the true load position at sample_time_s
  std::uint8_t data[8]{};
  std::uint8_t len = 0;
};

struct GenerationStats {
  std::uint64_t sync_cycles = 0;
  std::uint64_t frames = 0;       // on the buses
  std::uint64_t frames_lost = 0;  // not in the log
  std::uint64_t lines_written = 0;
  double duration_s = 0.0;
};

// Plays the scenario and hands every frame, in log order, to `sink` (lost ones too, marked).
// Throws std::invalid_argument for an invalid scenario.
GenerationStats generate(const Scenario& scenario,
                         const std::function<void(const CapturedFrame&)>& sink);

// Writes the candump log (`candump -l` format: "(sec.usec) iface id#data", the interface names
// as in `candump -L any`) with can_io's writer.
GenerationStats write_candump(const Scenario& scenario, std::ostream& out);

// ---------------------------------------------------------------------------- library

struct ScenarioInfo {
  std::string_view name;
  std::string_view description;
};

// The named scenarios, in a fixed order.
const std::vector<ScenarioInfo>& scenario_list();
// The scenario `name` with `seed`; nullopt for an unknown name.
std::optional<Scenario> make_scenario(std::string_view name, std::uint64_t seed);

}  // namespace autoshaper::scenarios
