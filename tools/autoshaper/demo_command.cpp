// autoshaper demo: host + plugin + virtual axes, three variants side by side.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "autoshaper/host/demo.hpp"
#include "autoshaper/tools/plot.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

void write_plot(const host::DemoResult& r, const host::DemoOptions& o, const std::string& path) {
  tools::Figure fig;
  fig.title = fmt::format(
      "Residual vibration caused by each move, % of the same move unshaped (< 0.1 % drawn at 0.1 %)");
  int axes = 0;
  for (const auto& m : r.moves) axes = std::max(axes, m.axis);
  for (int a = 1; a <= axes; ++a) {
    tools::Panel p;
    std::string modes;
    const host::DemoAxis& axis = o.axes[static_cast<std::size_t>(a - 1)];
    for (const auto& m : axis.modes)
      modes += fmt::format("{}{:g} Hz, ζ {:g}", modes.empty() ? "" : " + ", m.frequency_hz, m.damping_ratio);
    modes = "mode " + modes;
    if (axis.servo) {  // the closed loop's modes, as the first move's row has them
      modes = "servo axis, closed-loop modes ";
      for (const auto& m : r.moves) {
        if (m.axis != a) continue;
        for (std::size_t k = 0; k < m.true_frequencies_hz.size(); ++k)
          modes += fmt::format("{}{:.2f} Hz", k == 0 ? "" : " + ", m.true_frequencies_hz[k]);
        break;
      }
    }
    const bool changed = r.payload_change_move > 0 && static_cast<std::size_t>(a - 1) == o.payload_axis;
    p.title = fmt::format("axis {} (node {}): {}{}", a, o.axes[static_cast<std::size_t>(a - 1)].node, modes,
                          changed ? fmt::format(", mode {:+.0f} % at move {} (vertical line)",
                                                100 * o.payload_change, r.payload_change_move)
                                  : "");
    p.x_label = "move";
    p.y_label = "% of unshaped (dashed: 5 %)";
    p.log_y = true;
    p.y_min = 0.1;
    p.y_max = 200;
    tools::Series none{"no shaper", {}, {}, "linespoints", "#888888", 2.0, true};
    tools::Series fixed{"ZVD fixed at 1st f", {}, {}, "linespoints", "#d62728", 2.0, false};
    tools::Series adaptive{"autoshaper", {}, {}, "linespoints", "#1f77b4", 2.5, false};
    for (const auto& m : r.moves) {
      if (m.axis != a) continue;
      const double x = m.move;
      none.x.push_back(x);
      none.y.push_back(m.unshaped_residual_vibration_percent);
      fixed.x.push_back(x);
      fixed.y.push_back(std::max(0.1, m.fixed_zvd_residual_vibration_percent));
      adaptive.x.push_back(x);
      adaptive.y.push_back(std::max(0.1, m.residual_vibration_percent));
    }
    p.series = {none, fixed, adaptive};
    p.horizontal_lines = {5.0};  // the 5 % tolerance
    if (changed) p.vertical_lines = {r.payload_change_move - 0.5};
    p.x_min = 0.5;
    p.x_max = o.moves + 0.5;
    fig.panels.push_back(p);
  }
  tools::render(fig, path);
}

}  // namespace

void add_demo_command(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand(
      "demo",
      "Host + plugin + virtual axes in one process (in-process bus, simulated time) or over --iface:\n"
      "2 axes at 1 kHz (axis 1: 4 Hz, zeta 0.02; axis 2: 11 Hz, zeta 0.05), no shaper at first,\n"
      "the first mode -30 % at move 10; compares no shaper, a fixed ZVD and autoshaper.\n"
      "--scenario realistic: axis 1 a servo axis (motor, PI velocity loop, position loop with partial\n"
      "feedforward, friction with stiction) with two load modes (closed loop 5.46 and 13.85 Hz),\n"
      "AR(1) encoder noise (phi 0.6), TPDO1s 0-0.2 ms late; no payload change.");
  struct Opts {
    std::string iface, plot, plugin, scenario = "default";
    bool json = false;
    int moves = 20;
    int payload_move = 10;
    double payload_change = -30.0;
    double noise = 0.5;
    std::uint64_t seed = 7;
    double tpdo_delay_ms = 0.0, tpdo_jitter_ms = 0.0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--scenario", o->scenario,
                  "default (modes that are the identification's model) or realistic (see above)")
      ->check(CLI::IsMember({"default", "realistic"}));
  auto* payload_opt = cmd->add_option("--payload-move", o->payload_move,
                                      "move at which the payload changes (0: never; default 10, realistic: 0)");
  auto* noise_opt = cmd->add_option("--noise-counts", o->noise, "encoder noise sigma in counts (default 0.5)");
  cmd->add_option("--seed", o->seed, "seed of the encoder noise (default 7; axis i uses seed + i)");
  cmd->add_option("--iface", o->iface, "run over this SocketCAN interface (e.g. vcan0) in lockstep");
  cmd->add_flag("--json", o->json, "print the per-move results as JSON");
  cmd->add_option("--plot", o->plot, "write the report plot (.png or .svg)");
  cmd->add_option("--moves", o->moves, "number of moves per axis (default 20)");
  cmd->add_option("--payload-change", o->payload_change, "change of axis 1's first mode, % (default -30)");
  cmd->add_option("--plugin", o->plugin, "the plugin library (default: the one built with this command)");
  cmd->add_option("--tpdo-delay-ms", o->tpdo_delay_ms,
                  "in-process bus: the drives' TPDO1s this late (in order, so they arrive bunched; default 0)");
  cmd->add_option("--tpdo-jitter-ms", o->tpdo_jitter_ms, "... plus a uniform 0..this (default 0; realistic: 0.2)");
  cmd->callback([o, &run, payload_opt, noise_opt] {
    const bool payload_given = payload_opt->count() > 0, noise_given = noise_opt->count() > 0;
    run = [o, payload_given, noise_given] {
      const bool realistic = o->scenario == "realistic";
      host::DemoOptions d = realistic ? host::realistic_demo_options() : host::DemoOptions{};
      if (realistic && !payload_given) o->payload_move = 0;
      if (realistic && !noise_given) o->noise = d.noise_counts;
      if (o->moves < 1 || o->moves > 1000) throw UsageError(fmt::format("--moves must be in [1, 1000], got {}", o->moves));
      d.moves = o->moves;
      if (o->payload_move < 0) throw UsageError("--payload-move must be >= 0");
      d.payload_change_move = o->payload_move;
      // A mode moved far beyond the simulated machine's band killed the demo at the change.
      const double change = require_finite("--payload-change", o->payload_change);
      if (!(change >= -90.0 && change <= 300.0))
        throw UsageError(fmt::format("--payload-change must be in [-90, 300] %, got {}", change));
      d.payload_change = change / 100.0;
      if (realistic && d.payload_change_move > 0)
        throw UsageError("--scenario realistic: the payload change needs a FlexiblePlant axis (--payload-move 0)");
      if (d.payload_change <= -0.9) throw UsageError("--payload-change must be > -90 %");
      if (!std::isfinite(o->noise) || o->noise < 0) throw UsageError("--noise-counts must be >= 0");
      d.noise_counts = o->noise;
      d.seed = o->seed;
      if (!o->iface.empty()) d.iface = o->iface;
      if (!(o->tpdo_delay_ms >= 0 && o->tpdo_delay_ms <= 100) || !(o->tpdo_jitter_ms >= 0 && o->tpdo_jitter_ms <= 100))
        throw UsageError("--tpdo-delay-ms and --tpdo-jitter-ms must be in [0, 100]");
      if (d.iface) {  // a real bus has its own timing
        d.drive_faults.reset();
        d.host_overrides.clear();
      }
      if (o->tpdo_delay_ms + o->tpdo_jitter_ms > 0) {
        if (d.iface) throw UsageError("--tpdo-delay-ms needs the in-process bus (no --iface)");
        can_io::FaultPlan p;
        p.applies_to = can_io::standard_id_mask(0x180, 0x780);  // every node's TPDO1
        p.delay = std::chrono::nanoseconds(std::llround(o->tpdo_delay_ms * 1e6));
        p.jitter = std::chrono::nanoseconds(std::llround(o->tpdo_jitter_ms * 1e6));
        p.keep_order = true;
        d.drive_faults = p;
        // The host must know the bus is late: replies matched to SYNCs up to 5 ms beyond the
        // worst latency, and the gaps bunching leaves not taken for lost TPDOs.
        const double worst_ms = o->tpdo_delay_ms + o->tpdo_jitter_ms;
        d.host_overrides = fmt::format(R"({{"max_reply_latency_s": {}, "max_missing_cycles": {}}})",
                                       (worst_ms + 5.0) * 1e-3,
                                       static_cast<int>(std::ceil(o->tpdo_jitter_ms + 1.0)) * 4 + 3);
      }
      if (!o->plot.empty() && !tools::is_plot_path(o->plot))
        throw UsageError(fmt::format("--plot '{}': the file must end in .png or .svg", o->plot));
      d.plugin_path = o->plugin;
#ifdef AUTOSHAPER_DEFAULT_PLUGIN
      if (d.plugin_path.empty()) d.plugin_path = AUTOSHAPER_DEFAULT_PLUGIN;
#endif
      if (d.plugin_path.empty()) throw UsageError("no plugin was built with this command: give --plugin PATH");
      std::ostringstream progress;
      const host::DemoResult r = host::run_demo(d, o->json ? nullptr : &std::cerr);
      if (o->json) {
        std::cout << host::demo_json(r) << "\n";
      } else {
        host::print_demo_table(r, std::cout);
      }
      if (!o->plot.empty()) {
        write_plot(r, d, o->plot);
        if (!o->json) std::cout << "plot: " << o->plot << "\n";
      }
      return tools::kExitOk;
    };
  });
}

}  // namespace autoshaper::cli
