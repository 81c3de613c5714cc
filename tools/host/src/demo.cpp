#include "autoshaper/host/demo.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <ostream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/fault_scenario.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/lockstep_channel.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"
#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/streaming.hpp"
#include "scenario_config.hpp"
#include "status_json.hpp"

namespace autoshaper::host {
namespace {

using nlohmann::json;
using std::chrono::nanoseconds;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void validate(const DemoOptions& o) {
  auto bad = [](const std::string& m) { throw shaping::InvalidArgument("demo: " + m); };
  if (o.axes.empty()) bad("at least one axis is needed");
  if (o.moves < 1) bad(fmt::format("moves must be >= 1, got {}", o.moves));
  if (o.payload_change_move < 0) bad("payload_change_move must be >= 0");
  if (o.payload_change_move > 0 && o.payload_axis >= o.axes.size())
    bad(fmt::format("payload axis {} does not exist", o.payload_axis + 1));
  if (!(o.distance > 0.0)) bad("distance must be > 0");
  if (!(o.dwell_s >= o.window.delay_s + o.window.length_s))
    bad(fmt::format("dwell_s ({}) must cover the residual window ({} + {} s)", o.dwell_s,
                    o.window.delay_s, o.window.length_s));
  if (!(o.shaper_duration_max_s <= o.window.delay_s))
    bad("shaper_duration_max_s must not exceed the residual window's delay");
  if (o.plugin_path.empty()) bad("no plugin path");
  if (o.payload_change_move > 0 && o.axes[o.payload_axis].servo)
    bad("the payload change acts on a FlexiblePlant's mode, not on a servo axis (payload_change_move 0)");
  if (!(o.noise_ar1_coefficient >= 0.0 && o.noise_ar1_coefficient < 1.0))
    bad(fmt::format("noise_ar1_coefficient must be in [0, 1), got {}", o.noise_ar1_coefficient));
}

// One copy of an axis' machine at rest at 0.
Machine make_machine(const DemoAxis& a, double cycle_period_s) {
  if (a.servo) {
    scenarios::ServoPlantOptions so;
    so.mechanics = *a.servo;
    so.units_per_m = 1000.0;  // the demo's unit is the mm
    so.cycle_period_s = cycle_period_s;
    try {
      return Machine(scenarios::ServoPlant(so));
    } catch (const std::invalid_argument& e) {
      throw shaping::InvalidArgument(std::string("demo: ") + e.what());
    }
  }
  sim::PlantOptions po;
  po.modes = a.modes;
  po.cycle_period_s = cycle_period_s;
  return Machine(sim::FlexiblePlant(po));
}

// The row's truth: a FlexiblePlant's first mode (as the demo always reported it), a servo
// axis' closed-loop mode with the largest share.
double dominant_truth_hz(const Machine& m) {
  const std::vector<sim::ModeTruth> t = m.truth();
  if (t.empty()) return kNaN;
  if (!m.is_servo()) return t[0].frequency_hz;
  return std::max_element(t.begin(), t.end(), [](const sim::ModeTruth& a, const sim::ModeTruth& b) {
           return a.gain < b.gain;
         })->frequency_hz;
}

json axis_status(const std::string& status, std::size_t axis) {
  if (status.empty()) return json::object();
  const json j = json::parse(status, nullptr, false);
  if (j.is_discarded() || !j.contains("axes") || !j["axes"].is_array() || j["axes"].size() <= axis)
    return json::object();
  return j["axes"][axis];
}

using detail::number_or;

struct AxisRun {
  std::unique_ptr<VirtualAxis> bus_axis;
  std::unique_ptr<Machine> unshaped, fixed;
  std::unique_ptr<shaping::DiscreteShaper> zvd;
  std::unique_ptr<shaping::StreamingShaper> zvd_stream;
  sim::ResidualMeter m_auto, m_unshaped, m_fixed;
  // Each machine as it would go on without this move (target held at the move's start): the
  // ringing left by earlier moves, subtracted so that a move is judged by what it causes.
  std::unique_ptr<Machine> free_auto, free_unshaped, free_fixed;
  double move_start = 0.0;
  int move = 0;  // in progress on the sims' timeline
  int waited_for = 0;
  DemoMove row;
  bool row_open = false;
};

}  // namespace

DemoOptions realistic_demo_options() {
  scenarios::AxisMechanics m;
  m.motor_mass_kg = 2.0;
  // Coulomb friction with a stiction peak: the motor sticks and breaks away at the end of a move.
  m.friction = scenarios::FrictionModel{.coulomb_n = 1.0,
                                        .static_n = 1.5,
                                        .stribeck_velocity_m_s = 2e-3,
                                        .smoothing_velocity_m_s = 1e-3,
                                        .viscous_n_s_per_m = 5.0};
  // Two load bodies, locked at 5.5 and 14 Hz; the closed loop has them at 5.46 Hz (ζ 0.018) and
  // 13.85 Hz (ζ 0.028): that is the truth.
  m.modes = {scenarios::FlexibleMode{.mass_kg = 6.0, .frequency_hz = 5.5, .damping_ratio = 0.02, .weight = 1.0},
             scenarios::FlexibleMode{.mass_kg = 2.0, .frequency_hz = 14.0, .damping_ratio = 0.02, .weight = 0.6}};
  // A soft servo for a heavy axis: 30 Hz velocity loop, 4 Hz position loop.
  m.servo = scenarios::ServoGains::tuned(m.total_mass_kg(), 30.0, 4.0);
  // Partial feedforward: the motor lags during the move and catches up after it with the
  // closed loop's real poles (the servo tail: −29.9/s and −60.8/s, 38 % and 3 % of the load's
  // response to an acceleration step, beside 56 % and 3.5 % for the two modes).
  m.servo.velocity_feedforward = 0.6;
  m.servo.acceleration_feedforward = 0.3;
  DemoOptions o;
  o.axes = {DemoAxis{1, {}, m}, DemoAxis{2, {{11.0, 0.05, 1.0}}, std::nullopt}};
  o.payload_change_move = 0;
  o.noise_ar1_coefficient = 0.6;
  // TPDO1s 0-0.2 ms late, uniformly (an ordinary bus and adapter), kept in order.
  can_io::FaultPlan p;
  p.applies_to = can_io::standard_id_mask(0x180, 0x780);  // every node's TPDO1
  p.jitter = std::chrono::microseconds(200);
  p.keep_order = true;
  o.drive_faults = p;
  // As `--tpdo-jitter-ms 0.2` sets the host: replies matched up to 5 ms beyond the worst
  // latency, the gaps the bunching leaves not taken for lost TPDOs.
  o.host_overrides = R"({"max_reply_latency_s": 0.0052, "max_missing_cycles": 11})";
  return o;
}

DemoResult run_demo(const DemoOptions& o, std::ostream* progress) {
  validate(o);
  const auto wall_start = std::chrono::steady_clock::now();
  const double T = o.cycle_period_s;
  const nanoseconds period(static_cast<std::int64_t>(std::llround(T * 1e9)));

  // Configuration: the host's part and the plugin's.
  const HostConfig host_config =
      detail::scenario_config([&] {
        nlohmann::json h = {{"cycle_period_s", T}, {"heartbeat_ms", 100}};
        h.merge_patch(detail::axis_overrides(o.host_overrides, "demo (host overrides)"));
        return h;
      }(), o.axes, o.counts_per_unit,
                              o.shaper_duration_max_s, detail::axis_overrides(o.plugin_axis_overrides, "demo"));

  DemoResult result;
  result.payload_change_move = o.payload_change_move;
  result.payload_axis = o.payload_change_move > 0 ? static_cast<int>(o.payload_axis) + 1 : 0;
  PluginLibrary library(o.plugin_path);
  result.plugin = library.describe();
  PluginInstance plugin(library, host_config.plugin_config_json);
  plugin.activate(T);

  // The bus: two sides taking turns in simulated time.
  auto clock = std::make_shared<can_io::ManualClock>();
  std::unique_ptr<can_io::InProcessBus> bus;
  std::unique_ptr<can_io::SocketCanChannel> host_socket, drive_socket;
  can_io::CanChannel* host_raw = nullptr;
  can_io::CanChannel* drive_raw = nullptr;
  can_io::InProcessEndpoint* drive_ep = nullptr;
  if (o.iface) {
    try {
      host_socket = std::make_unique<can_io::SocketCanChannel>(*o.iface);
      drive_socket = std::make_unique<can_io::SocketCanChannel>(*o.iface);
    } catch (const std::system_error& e) {
      throw HostError(fmt::format("interface '{}': {}", *o.iface, e.what()));
    }
    host_raw = host_socket.get();
    drive_raw = drive_socket.get();
    result.bus = *o.iface;
  } else {
    can_io::BusOptions bo;
    bo.clock = clock;
    bus = std::make_unique<can_io::InProcessBus>(bo);
    can_io::EndpointOptions eo;
    eo.receive_capacity = 8192;
    host_raw = &bus->add_endpoint("host", eo);
    drive_ep = &bus->add_endpoint("drives", eo);
    drive_raw = drive_ep;
    result.bus = "in-process";
  }
  LockstepChannel host_channel(*host_raw, *clock, kLockstepMarkerHost, kLockstepMarkerDrives);
  LockstepChannel drive_channel(*drive_raw, *clock, kLockstepMarkerDrives, kLockstepMarkerHost);

  std::vector<AxisRun> runs(o.axes.size());
  std::vector<VirtualAxis*> bus_axes;
  for (std::size_t i = 0; i < o.axes.size(); ++i) {
    sim::PlantOptions po;
    po.modes = o.axes[i].modes;
    po.cycle_period_s = T;
    VirtualAxisOptions vo;
    vo.node = o.axes[i].node;
    vo.plant = po;
    vo.encoder = sim::EncoderOptions{o.counts_per_unit, o.noise_counts, o.seed + i};
    vo.encoder.noise_ar1_coefficient = o.noise_ar1_coefficient;
    AxisRun& r = runs[i];
    r.unshaped = std::make_unique<Machine>(make_machine(o.axes[i], T));
    r.fixed = std::make_unique<Machine>(*r.unshaped);
    if (o.axes[i].servo) vo.servo = scenarios::ServoPlantOptions{*o.axes[i].servo, 1000.0, T, 0.0};
    r.bus_axis = std::make_unique<VirtualAxis>(vo);
    std::vector<shaping::Shaper> zvds;
    shaping::DiscretizationOptions dopt;
    // The fixed ZVD: designed once for the machine's modes at the start (a servo axis': the
    // closed loop's, as a commissioning measurement would give them).
    for (const sim::ModeTruth& m : r.unshaped->truth()) {
      const auto mode = shaping::Mode::from_hz(m.frequency_hz, m.damping_ratio);
      zvds.push_back(shaping::zvd_shaper(mode));
      dopt.design_modes.push_back(mode);
    }
    dopt.derivative_order = 1;
    r.zvd = std::make_unique<shaping::DiscreteShaper>(shaping::convolve_all(zvds), T, dopt);
    r.zvd_stream = std::make_unique<shaping::StreamingShaper>(r.zvd->length_samples() + 1, 0.0);
    r.zvd_stream->set_shaper(r.zvd.get());
    bus_axes.push_back(r.bus_axis.get());
  }
  VirtualAxisRunner drives(drive_channel, bus_axes);
  HostCycle host(host_config, host_channel, &plugin);

  nanoseconds now{0};
  auto turn = [&] {
    clock->set(now);
    host.cycle(now);
    std::error_code ec;
    host_channel.send_marker(ec);
    if (!drive_channel.wait_for_peer(std::chrono::milliseconds(2000), ec))
      throw HostError(fmt::format("bus {}: the drives did not receive the host's frames ({})", result.bus,
                                  ec ? ec.message() : "timeout"));
    drives.poll(now);
    drive_channel.send_marker(ec);
    if (!host_channel.wait_for_peer(std::chrono::milliseconds(2000), ec))
      throw HostError(fmt::format("bus {}: the host did not receive the drives' frames ({})", result.bus,
                                  ec ? ec.message() : "timeout"));
    now += period;
  };

  // Bring-up through the CiA 402 master.
  drives.power_on(now);
  host.bring_up(now);
  const nanoseconds bring_up_deadline = now + std::chrono::seconds(10);
  while (!host.master().all_enabled()) {
    for (std::size_t i = 0; i < host.axis_count(); ++i) {
      const std::string why = host.master().bring_up_error(i);
      if (!why.empty()) throw HostError("bring-up failed: " + why);
    }
    if (now > bring_up_deadline) throw HostError("bring-up did not finish within 10 s (simulated)");
    turn();
  }
  if (progress) *progress << fmt::format("{} axes enabled after {:.3f} s (simulated) on {}\n", host.axis_count(),
                                         static_cast<double>(now.count()) * 1e-9, result.bus);

  // The program: back and forth.
  MoveProgram program;
  program.start_delay_s = 0.5;
  for (const DemoAxis& a : o.axes) {
    AxisProgram ap;
    ap.node_id = a.node;
    for (int k = 0; k < o.moves; ++k)
      ap.moves.push_back(ProgramMove{k % 2 == 0 ? o.distance : 0.0, o.profile, o.limits, o.dwell_s});
    program.axes.push_back(ap);
  }
  host.start_program(program);
  if (o.drive_faults) {
    if (!bus) throw shaping::InvalidArgument("demo: drive_faults need the in-process bus");
    can_io::FaultPlan plan = *o.drive_faults;
    if (plan.applies_to.id == can_io::kAcceptAll.id && plan.applies_to.mask == can_io::kAcceptAll.mask &&
        plan.applies_to.invert == can_io::kAcceptAll.invert)
      plan.applies_to = not_lockstep_markers();
    bus->set_faults(*drive_ep, plan);
  }
  const nanoseconds program_start = now;
  ProgramPlayer player(program, std::vector<double>(o.axes.size(), 0.0));

  auto wait_for_worker = [&](std::size_t i, int completed) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(o.worker_wait_s);
    for (;;) {
      const json a = axis_status(plugin.status_json(), i);
      if (!a.contains("identified_moves")) return;  // a plugin without a tuner
      const double done = number_or(a, "identified_moves", 0) + number_or(a, "unidentified_moves", 0);
      if (done >= completed) return;
      if (std::chrono::steady_clock::now() > deadline) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  };
  auto close_row = [&](AxisRun& r) {
    if (!r.row_open) return;
    const auto u = r.m_unshaped.result();
    r.row.unshaped_residual_rms_units = u.rms;
    r.row.residual_vibration_percent = sim::residual_percent(r.m_auto.result(), u);
    r.row.fixed_zvd_residual_vibration_percent = sim::residual_percent(r.m_fixed.result(), u);
    result.moves.push_back(r.row);
    if (progress)
      *progress << fmt::format("axis {} move {:2}: {:6.2f} Hz true, shaper {}, {:5.1f} % (fixed ZVD {:5.1f} %)\n",
                               r.row.axis, r.row.move, r.row.true_frequency_hz, r.row.shaper,
                               r.row.residual_vibration_percent, r.row.fixed_zvd_residual_vibration_percent);
    r.row_open = false;
  };

  const bool tuner = axis_status(plugin.status_json(), 0).contains("identified_moves");
  const double end_s = player.end_s();
  for (;;) {
    const double t = static_cast<double>((now - program_start).count()) * 1e-9;
    if (t >= end_s) break;
    for (std::size_t i = 0; i < runs.size(); ++i) {
      AxisRun& r = runs[i];
      const auto& moves = player.moves(i);
      // Let the worker finish with the moves so far before the next one starts (simulated
      // time runs much faster than its thread).
      const std::size_t next = static_cast<std::size_t>(r.move);
      if (next < moves.size() && r.waited_for <= r.move && t >= moves[next].start_s - 0.1) {
        wait_for_worker(i, r.move);
        r.waited_for = r.move + 1;
      }
      const double target = player.target(i, t);
      const PlannedMove* m = player.current(i);
      if (m && m->number != r.move) {
        close_row(r);
        r.move = m->number;
        if (o.payload_change_move > 0 && r.move == o.payload_change_move && i == o.payload_axis) {
          const double f = r.unshaped->flexible()->truth(0).frequency_hz * (1.0 + o.payload_change);
          r.bus_axis->plant().set_frequency_hz(0, f);
          r.unshaped->flexible()->set_frequency_hz(0, f);
          r.fixed->flexible()->set_frequency_hz(0, f);
        }
        r.move_start = m->profile.start();
        r.free_auto = std::make_unique<Machine>(r.bus_axis->machine());
        r.free_unshaped = std::make_unique<Machine>(*r.unshaped);
        r.free_fixed = std::make_unique<Machine>(*r.fixed);
        result.events += plugin.take_events();
        // The plugin's status is a snapshot its worker refreshes: give it a moment to show the
        // shaper the real-time path adopted during the dwell.
        if (tuner) std::this_thread::sleep_for(std::chrono::milliseconds(15));
        const json a = axis_status(plugin.status_json(), i);
        DemoMove row;
        row.axis = static_cast<int>(i) + 1;
        row.move = r.move;
        row.true_frequency_hz = dominant_truth_hz(r.bus_axis->machine());
        for (const sim::ModeTruth& mode : r.bus_axis->machine().truth())
          row.true_frequencies_hz.push_back(mode.frequency_hz);
        row.estimated_frequency_hz = kNaN;
        if (a.contains("estimate")) {
          const detail::DominantMode d = detail::dominant_mode(a["estimate"]);
          if (d.found) {
            row.estimated_frequency_hz = d.frequency_hz;
            row.frequency_std_hz = d.frequency_std_hz;
          }
          if (a["estimate"].is_array()) {
            std::vector<std::pair<double, double>> est;
            for (const json& e : a["estimate"])
              est.emplace_back(number_or(e, "frequency_hz", kNaN), number_or(e, "frequency_std_hz", kNaN));
            std::sort(est.begin(), est.end());
            for (const auto& [f, sd] : est) {
              row.estimated_frequencies_hz.push_back(f);
              row.estimated_frequency_std_hz.push_back(sd);
            }
          }
        }
        if (a.contains("shaper") && a["shaper"].is_object()) {
          const json& s = a["shaper"];
          if (s.contains("description") && s["description"].is_string())
            row.shaper = s["description"].get<std::string>();
          row.shaper_duration_s = number_or(s, "duration_s", 0.0);
        }
        r.row = row;
        r.row_open = true;
        r.m_auto.begin(m->profile.end());
        r.m_unshaped.begin(m->profile.end());
        r.m_fixed.begin(m->profile.end());
      }
      const double yu = r.unshaped->step(target);
      const double yf = r.fixed->step(r.zvd_stream->step(target));
      if (m) {
        // Superposition: this move's own response is the machine's minus its free response.
        const double fu = r.free_unshaped->step(r.move_start) - r.move_start;
        const double ff = r.free_fixed->step(r.move_start) - r.move_start;
        if (o.window.contains(t - m->end_s)) {
          r.m_unshaped.add(yu - fu);
          r.m_fixed.add(yf - ff);
        }
        // The axis on the bus runs two cycles behind: the target computed now goes out after
        // this SYNC and becomes its set-point at the next one (CSP). Its free copy was taken
        // at the same cycle and steps with it.
        const double fa = r.free_auto->position() - r.move_start;
        if (o.window.contains(t - m->end_s - 2.0 * T)) r.m_auto.add(r.bus_axis->machine().position() - fa);
        r.free_auto->step(r.move_start);
      }
    }
    turn();
  }
  for (AxisRun& r : runs) close_row(r);
  std::sort(result.moves.begin(), result.moves.end(), [](const DemoMove& a, const DemoMove& b) {
    return a.axis != b.axis ? a.axis < b.axis : a.move < b.move;
  });
  for (std::size_t i = 0; i < host.axis_count(); ++i) {
    result.max_target_step_counts.push_back(host.axis(i).max_target_step_counts);
    result.max_shaped_step_counts.push_back(host.axis(i).max_shaped_step_counts);
    result.measurements.push_back(host.axis(i).measurements);
    result.max_measurements_per_cycle.push_back(host.axis(i).max_measurements_per_cycle);
    result.missing_feedback_share.push_back(host.axis(i).missing_feedback_share());
  }
  // Stop cleanly: quick stop, a few cycles for it to go out.
  host.quick_stop_all();
  for (int k = 0; k < 5; ++k) turn();
  plugin.deactivate();  // the worker has taken every sample: the status is final
  result.final_status = plugin.status_json();
  result.events += plugin.take_events();
  result.simulated_s = static_cast<double>(now.count()) * 1e-9;
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return result;
}

std::vector<DemoMove> axis_moves(const DemoResult& result, int axis) {
  std::vector<DemoMove> out;
  for (const DemoMove& m : result.moves)
    if (m.axis == axis) out.push_back(m);
  return out;
}

void print_demo_table(const DemoResult& r, std::ostream& out) {
  out << fmt::format("plugin {}, bus {}, {:.1f} s simulated in {:.1f} s\n", r.plugin, r.bus, r.simulated_s,
                     r.wall_s);
  out << "residual vibration: RMS of the load position error each move causes, 0.6 to 1.6 s after\n"
         "its profile ends, in % of the same move without a shaper; fixed ZVD: designed once for the\n"
         "initial frequency\n";
  out << fmt::format("{:>4} {:>4} {:>8} {:>17} {:<28} {:>7} {:>10} {:>9} {:>9}\n", "axis", "move",
                     "true Hz", "estimate Hz", "shaper", "dur s", "autoshaper", "fixed ZVD", "unshaped");
  for (const DemoMove& m : r.moves) {
    const std::string est = std::isnan(m.estimated_frequency_hz)
                                ? std::string("-")
                                : fmt::format("{:.3f} ± {:.3f}", m.estimated_frequency_hz, m.frequency_std_hz);
    std::string shaper = m.shaper.size() > 28 ? m.shaper.substr(0, 27) + "~" : m.shaper;
    out << fmt::format("{:>4} {:>4} {:>8.3f} {:>17} {:<28} {:>7.3f} {:>9.1f}% {:>8.1f}% {:>8.1f}%{}\n", m.axis,
                       m.move, m.true_frequency_hz, est, shaper, m.shaper_duration_s,
                       m.residual_vibration_percent, m.fixed_zvd_residual_vibration_percent,
                       m.unshaped_residual_vibration_percent,
                       m.move == r.payload_change_move && m.axis == r.payload_axis ? "  <- payload change" : "");
  }
  for (std::size_t i = 0; i < r.max_shaped_step_counts.size(); ++i)
    out << fmt::format("axis {}: largest step per cycle: target {:.0f} counts, shaped target {:.0f} counts\n",
                       i + 1, r.max_target_step_counts[i], r.max_shaped_step_counts[i]);
}

std::string demo_json(const DemoResult& r) {
  json moves = json::array();
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  for (const DemoMove& m : r.moves) {
    moves.push_back({{"axis", m.axis},
                     {"move", m.move},
                     {"true_frequency_hz", num(m.true_frequency_hz)},
                     {"estimated_frequency_hz", num(m.estimated_frequency_hz)},
                     {"true_frequencies_hz", m.true_frequencies_hz},
                     {"estimated_frequencies_hz", m.estimated_frequencies_hz},
                     {"frequency_std_hz", num(m.frequency_std_hz)},
                     {"shaper", m.shaper},
                     {"shaper_duration_s", num(m.shaper_duration_s)},
                     {"residual_vibration_percent", num(m.residual_vibration_percent)},
                     {"unshaped_residual_vibration_percent", num(m.unshaped_residual_vibration_percent)},
                     {"fixed_zvd_residual_vibration_percent", num(m.fixed_zvd_residual_vibration_percent)},
                     {"unshaped_residual_rms_units", num(m.unshaped_residual_rms_units)}});
  }
  json j = {{"moves", moves},
            {"payload_change_move", r.payload_change_move},
            {"payload_change_axis", r.payload_axis},
            {"plugin", r.plugin},
            {"bus", r.bus},
            {"simulated_s", r.simulated_s},
            {"max_target_step_counts", r.max_target_step_counts},
            {"max_shaped_step_counts", r.max_shaped_step_counts}};
  return j.dump(2);
}

}  // namespace autoshaper::host
