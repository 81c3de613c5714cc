// The named scenarios. Positions in metres; the logs carry 1 µm counts (1000 per mm) unless
// a scenario says otherwise.
#include <functional>

#include "autoshaper/scenarios/scenario.hpp"
#include "detail.hpp"

namespace autoshaper::scenarios {
namespace {

// One axis: a 2 kg motor, one 8 kg modal body locked at `hz`, a servo tuned at 80 Hz velocity /
// 15 Hz position bandwidth with full feedforward; 50 mm trapezoid moves back and forth.
AxisScenario base_axis(double hz = 35.0, double zeta = 0.02) {
  AxisScenario a;
  a.mechanics.motor_mass_kg = 2.0;
  a.mechanics.modes = {FlexibleMode{.mass_kg = 8.0, .frequency_hz = hz, .damping_ratio = zeta}};
  a.mechanics.servo = ServoGains::tuned(a.mechanics.total_mass_kg(), 80.0, 15.0);
  a.measurement.white_noise_m = 0.2e-6;
  return a;
}

void retune(AxisScenario& a, double velocity_hz = 80.0, double position_hz = 15.0) {
  const ServoGains old = a.mechanics.servo;
  a.mechanics.servo = ServoGains::tuned(a.mechanics.total_mass_kg(), velocity_hz, position_hz);
  a.mechanics.servo.velocity_feedforward = old.velocity_feedforward;
  a.mechanics.servo.acceleration_feedforward = old.acceleration_feedforward;
  a.mechanics.servo.force_limit_n = old.force_limit_n;
}

Scenario single(std::string name, std::string description, AxisScenario axis) {
  Scenario s;
  s.name = std::move(name);
  s.description = std::move(description);
  s.axes = {std::move(axis)};
  return s;
}

struct Entry {
  std::string_view name;
  std::string_view description;
  std::function<Scenario()> make;
};

const std::vector<Entry>& entries() {
  static const std::vector<Entry> list = [] {
    std::vector<Entry> e;
    auto add = [&](std::string_view name, std::string_view description,
                   std::function<void(Scenario&)> edit) {
      e.push_back({name, description, [name, description, edit] {
                     Scenario s = single(std::string(name), std::string(description), base_axis());
                     edit(s);
                     return s;
                   }});
    };
    add("clean-baseline",
        "one axis, 35 Hz load mode (ζ 0.02) in a servo loop with feedforward, 1 µm encoder, "
        "constant 100 µs TPDO latency",
        [](Scenario&) {});
    add("calibration-noisy-encoder",
        "the baseline with 3 µm white noise: the servo's tail sinks under the noise (a calibration "
        "row)",
        [](Scenario& s) { s.axes[0].measurement.white_noise_m = 3e-6; });
    add("tpdo-jitter", "the baseline with TPDO receive times 60-200 µs after SYNC (uniform)",
        [](Scenario& s) {
          s.bus.tpdo_latency_min_s = 60e-6;
          s.bus.tpdo_latency_max_s = 200e-6;
        });
    add("tpdo-jitter-no-sync",
        "the TPDO jitter of tpdo-jitter in a capture without the SYNC frames (a logger that filters on the node's PDOs)",
        [](Scenario& s) {
          s.bus.tpdo_latency_min_s = 60e-6;
          s.bus.tpdo_latency_max_s = 200e-6;
          s.bus.capture_sync = false;
        });
    add("host-batching-1ms",
        "the baseline captured by an adapter that timestamps on the host in 1 ms batches",
        [](Scenario& s) { s.bus.host_batch_s = 1e-3; });
    add("ar1-noise-phi-0.1", "the baseline with AR(1) measurement noise, φ = 0.1, σ = 2 µm",
        [](Scenario& s) {
          s.axes[0].measurement.ar1_noise_m = 2e-6;
          s.axes[0].measurement.ar1_phi = 0.1;
        });
    add("ar1-noise-phi-0.6", "the baseline with AR(1) measurement noise, φ = 0.6, σ = 2 µm",
        [](Scenario& s) {
          s.axes[0].measurement.ar1_noise_m = 2e-6;
          s.axes[0].measurement.ar1_phi = 0.6;
        });
    add("floor-vibration-50hz",
        "the baseline with a persistent 50 Hz floor vibration at 1 % of the residual vibration",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          const detail::MovePlan plan = detail::plan_moves(a.motion, s.seed, 0);
          a.measurement.floor_vibration_m =
              0.01 * detail::first_move_residual(a, plan, s.bus.sync_period_s);
          a.measurement.floor_vibration_hz = 50.0;
        });
    add("servo-no-feedforward",
        "35 Hz mode in a servo loop without feedforward and a 3 Hz position loop: slow real poles "
        "in the decay",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          a.mechanics.servo.velocity_feedforward = 0.0;
          a.mechanics.servo.acceleration_feedforward = 0.0;
          retune(a, 80.0, 3.0);
          a.motion.rest_s = 2.5;
        });
    add("three-modes-4-15-60hz", "three load modes locked at 4, 15 and 60 Hz (ζ 0.02, 0.015, 0.01)",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          a.mechanics.modes = {
              FlexibleMode{
                  .mass_kg = 4.0, .frequency_hz = 4.0, .damping_ratio = 0.02, .weight = 1.0},
              FlexibleMode{
                  .mass_kg = 3.0, .frequency_hz = 15.0, .damping_ratio = 0.015, .weight = 1.0},
              FlexibleMode{
                  .mass_kg = 2.0, .frequency_hz = 60.0, .damping_ratio = 0.01, .weight = 1.0}};
          retune(a);
          a.motion.limits = {0.2, 2.0, 200.0};
          a.motion.rest_s = 4.0;
        });
    add("close-modes-8pct", "two load modes 8 % apart, locked at 20 and 21.6 Hz (ζ 0.01 each)",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          a.mechanics.modes = {
              FlexibleMode{.mass_kg = 4.0, .frequency_hz = 20.0, .damping_ratio = 0.01},
              FlexibleMode{.mass_kg = 4.0, .frequency_hz = 21.6, .damping_ratio = 0.01}};
          retune(a);
          a.motion.rest_s = 3.0;
        });
    add("position-0.2pct",
        "the 35 Hz mode 0.2 % higher at the far end of a 100 mm travel (linear in position)",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          a.mechanics.modes[0].frequency_slope_per_m = 0.002 / 0.1;
          a.motion.targets_m = {0.1, 0.0};
        });
    add("position-15pct",
        "the 35 Hz mode 15 % higher at the far end of a 100 mm travel (linear in position)",
        [](Scenario& s) {
          AxisScenario& a = s.axes[0];
          a.mechanics.modes[0].frequency_slope_per_m = 0.15 / 0.1;
          a.motion.targets_m = {0.1, 0.0};
        });
    add("hardening-2pct",
        "the baseline with a mildly hardening coupling: about 2 % higher frequency at the first "
        "ringing amplitude",
        [](Scenario& s) { s.axes[0].mechanics.modes[0].hardening_per_m2 = 1.1e7; });
    add("backlash-10um", "the baseline with 10 µm of backlash in the load coupling",
        [](Scenario& s) { s.axes[0].mechanics.modes[0].backlash_m = 10e-6; });
    add("sync-4khz-long", "4 kHz SYNC (250 µs), 40 moves, no TPDO2; a long log", [](Scenario& s) {
      s.bus.sync_period_s = 250e-6;
      s.bus.rpdo_latency_s = 20e-6;
      s.bus.tpdo_latency_min_s = 40e-6;
      s.bus.tpdo_latency_max_s = 60e-6;
      AxisScenario& a = s.axes[0];
      a.following_error_pdo = false;
      a.sample_offset_s = 10e-6;
      a.motion.move_count = 40;
      a.motion.rest_s = 1.5;
    });
    e.push_back({"two-interfaces",
                 "two buses in one log (candump -L any): can0 node 1 with a 35 Hz mode, can1 node "
                 "1 with a 22 Hz mode",
                 [] {
                   Scenario s;
                   s.name = "two-interfaces";
                   s.description =
                       "two buses in one log (candump -L any): can0 node 1 with a 35 Hz mode, can1 "
                       "node 1 with a 22 Hz mode";
                   AxisScenario a = base_axis(35.0), b = base_axis(22.0, 0.03);
                   b.interface = "can1";
                   b.motion.targets_m = {0.03, 0.0};
                   b.motion.rest_s = 2.5;
                   b.motion.lead_in_s = 0.8;
                   s.axes = {a, b};
                   return s;
                 }});
    e.push_back(
        {"everything-together",
         "4 axes on one bus at 2 ms SYNC: S-curves, random targets, friction, drift, AR(1) noise, "
         "50 Hz floor, "
         "two modes each, SYNC jitter, 50-250 µs TPDO latency, 2 % loss",
         [] {
           Scenario s;
           s.name = "everything-together";
           s.bus.sync_period_s = 2e-3;
           s.bus.sync_jitter_s = 20e-6;
           s.bus.tpdo_latency_min_s = 50e-6;
           s.bus.tpdo_latency_max_s = 250e-6;
           s.bus.capture_loss_probability = 0.02;
           s.bus.sync_counter_overflow = 240;
           const double hz[4][2] = {{18.0, 47.0}, {12.0, 33.0}, {25.0, 40.0}, {9.0, 28.0}};
           for (int n = 0; n < 4; ++n) {
             AxisScenario a = base_axis();
             a.node = n + 1;
             a.mechanics.modes = {
                 FlexibleMode{.mass_kg = 5.0, .frequency_hz = hz[n][0], .damping_ratio = 0.02},
                 FlexibleMode{.mass_kg = 4.0,
                              .frequency_hz = hz[n][1],
                              .damping_ratio = 0.015,
                              .weight = 1.5}};
             a.mechanics.friction = {.coulomb_n = 15.0, .static_n = 20.0, .viscous_n_s_per_m = 8.0};
             retune(a);
             a.motion.profile = sim::ProfileKind::s_curve;
             a.motion.limits = {0.25, 4.0, 200.0};
             a.motion.random_targets = true;
             a.motion.travel_min_m = 0.0;
             a.motion.travel_max_m = 0.2;
             a.motion.min_distance_m = 0.02;
             a.motion.move_count = 12;
             a.motion.rest_s = 2.0 + 0.3 * n;
             a.motion.lead_in_s = 0.5 + 0.2 * n;
             a.tpdo_extra_latency_s = 20e-6 * n;  // the drives answer at their own pace
             a.measurement.white_noise_m = 0.3e-6;
             a.measurement.ar1_noise_m = 1e-6;
             a.measurement.ar1_phi = 0.5;
             a.measurement.floor_vibration_m = 0.5e-6;
             a.measurement.drift_m_per_s = 0.5e-6;
             a.measurement.drift_wander_m = 2e-6;
             s.axes.push_back(a);
           }
           return s;
         }});
    e.push_back({"no-mode-noise",
                 "a rigid axis (no flexible mode), well-damped servo, 1 µm noise: must be refused",
                 [] {
                   Scenario s;
                   s.name = "no-mode-noise";
                   AxisScenario a = base_axis();
                   a.mechanics.motor_mass_kg = 10.0;
                   a.mechanics.modes.clear();
                   retune(a, 80.0, 10.0);
                   a.measurement.white_noise_m = 1e-6;
                   s.axes = {a};
                   s.expect_refusal = true;
                   return s;
                 }});
    add("no-mode-overdamped",
        "the load coupling overdamped (locked ζ = 1.5): no ringing mode, must be refused",
        [](Scenario& s) {
          s.axes[0].mechanics.modes[0].damping_ratio = 1.5;
          s.axes[0].mechanics.modes[0].expected_identifiable = false;
          s.expect_refusal = true;
        });
    return e;
  }();
  return list;
}

}  // namespace

const std::vector<ScenarioInfo>& scenario_list() {
  static const std::vector<ScenarioInfo> list = [] {
    std::vector<ScenarioInfo> l;
    for (const Entry& e : entries()) l.push_back({e.name, e.description});
    return l;
  }();
  return list;
}

std::optional<Scenario> make_scenario(std::string_view name, std::uint64_t seed) {
  for (const Entry& e : entries()) {
    if (e.name != name) continue;
    Scenario s = e.make();
    s.name = std::string(e.name);
    s.description = std::string(e.description);
    s.seed = seed;
    return s;
  }
  return std::nullopt;
}

}  // namespace autoshaper::scenarios
