// autoshaper virtual-axis: simulated CiA 402 drives with flexible modes on a SocketCAN
// interface, until Ctrl-C.
#include <poll.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <iostream>
#include <memory>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/can_io/socketcan_channel.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_stop_signal(int) { g_stop.store(true); }

sim::ModeSpec parse_mode(const std::string& text) {
  sim::ModeSpec m;
  double values[3] = {0, 0, 1.0};
  std::size_t n = 0, pos = 0;
  while (pos <= text.size() && n < 4) {
    const std::size_t comma = text.find(',', pos);
    const std::string part = text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    if (n >= 3) throw UsageError(fmt::format("--mode '{}': expected F_HZ,ZETA[,GAIN]", text));
    try {
      std::size_t used = 0;
      values[n] = std::stod(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw UsageError(fmt::format("--mode '{}': '{}' is not a number (expected F_HZ,ZETA[,GAIN])", text, part));
    }
    ++n;
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  if (n < 2) throw UsageError(fmt::format("--mode '{}': expected F_HZ,ZETA[,GAIN]", text));
  m.frequency_hz = require_positive("--mode frequency", values[0]);
  m.damping_ratio = require_damping("--mode damping", values[1]);
  m.gain = require_positive("--mode gain", values[2]);
  return m;
}

std::string truth_line(const host::VirtualAxis& a) {
  std::string s = fmt::format("node {}: move {}, t = {:.3f} s:", a.drive().node(), a.moves(), a.plant().time_s());
  for (std::size_t i = 0; i < a.plant().mode_count(); ++i) {
    const auto& t = a.plant().truth(i);
    s += fmt::format(" mode {} {:.4f} Hz zeta {:.4f} gain {:.3f};", i + 1, t.frequency_hz, t.damping_ratio, t.gain);
  }
  return s;
}

}  // namespace

void add_virtual_axis_command(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand(
      "virtual-axis",
      "A simulated CiA 402 drive (CSP) whose load is a sum of flexible modes, on a SocketCAN\n"
      "interface; prints the truth it simulates (and again whenever a drift changes it).");
  struct Opts {
    std::string iface;
    int node = 1;
    std::vector<std::string> modes, drifts;
    double counts_per_unit = 1000.0, noise_counts = 0.0, cycle_period_s = 0.001, duration_s = 0.0;
    std::vector<double> residual_window{0.6, 1.0};
    std::uint64_t seed = 1;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--iface", o->iface, "SocketCAN interface, e.g. vcan0")->required();
  cmd->add_option("--node", o->node, "CANopen node id 1..127 (default 1)");
  cmd->add_option("--mode", o->modes, "a mode F_HZ,ZETA[,GAIN] (repeat for several; gains are normalized)")->required();
  cmd->add_option("--drift", o->drifts,
                  "[MODE:]CHANGE@WHEN[+RAMP], e.g. -30%@move10 (a payload change) or 2:+5%@20s+10s (a ramp)");
  cmd->add_option("--counts-per-unit", o->counts_per_unit, "encoder counts per unit (default 1000)");
  cmd->add_option("--noise-counts", o->noise_counts, "Gaussian encoder noise sigma, counts (default 0)");
  cmd->add_option("--cycle-period", o->cycle_period_s, "SYNC period the plant steps by, s (default 0.001)");
  cmd->add_option("--seed", o->seed, "noise generator seed");
  cmd->add_option("--residual-window", o->residual_window,
                  "DELAY_S,LENGTH_S: where each move's residual vibration is measured (from the\n"
                  "simulated truth, what earlier moves still ring taken out), in seconds after the\n"
                  "move's start; printed as 'node N: move K residual ...' (default 0.6,1.0)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--duration", o->duration_s, "stop after this many seconds (default: until Ctrl-C)");
  cmd->callback([o, &run] {
    run = [o] {
      if (o->node < 1 || o->node > 127) throw UsageError(fmt::format("--node must be in 1..127, got {}", o->node));
      host::VirtualAxisOptions vo;
      vo.node = static_cast<std::uint8_t>(o->node);
      vo.plant.modes.clear();
      for (const auto& m : o->modes) vo.plant.modes.push_back(parse_mode(m));
      vo.plant.cycle_period_s = require_positive("--cycle-period", o->cycle_period_s);
      vo.encoder = sim::EncoderOptions{require_positive("--counts-per-unit", o->counts_per_unit),
                                       o->noise_counts, o->seed};
      for (const auto& d : o->drifts) vo.drifts.push_back(sim::parse_drift(d));
      vo.residual_window.delay_s = require_finite("--residual-window delay", o->residual_window[0]);
      if (vo.residual_window.delay_s < 0.0)
        throw UsageError(fmt::format("--residual-window delay must be >= 0, got {}", vo.residual_window.delay_s));
      vo.residual_window.length_s = require_positive("--residual-window length", o->residual_window[1]);
      host::VirtualAxis axis(vo);  // validates (shaping::InvalidArgument -> exit 2)
      can_io::SocketCanChannel channel(o->iface);
      host::VirtualAxisRunner runner(channel, {&axis});
      std::signal(SIGINT, on_stop_signal);
      std::signal(SIGTERM, on_stop_signal);
      auto realtime_now = [] {
        return std::chrono::duration_cast<std::chrono::nanoseconds>(
            std::chrono::system_clock::now().time_since_epoch());
      };
      std::cout << fmt::format("virtual axis on {}, {} counts/unit, noise {} counts\n", o->iface,
                               o->counts_per_unit, o->noise_counts);
      for (const auto& d : vo.drifts) std::cout << "drift: " << sim::to_string(d) << "\n";
      std::cout << truth_line(axis) << std::endl;
      runner.power_on(realtime_now());
      const auto start = std::chrono::steady_clock::now();
      int moves = 0;
      while (!g_stop.load()) {
        pollfd p{channel.native_handle(), POLLIN, 0};
        ::poll(&p, 1, 10);
        runner.poll(realtime_now());
        if (axis.take_truth_changed() || axis.moves() != moves) {
          moves = axis.moves();
          std::cout << truth_line(axis) << std::endl;
        }
        if (const auto r = axis.take_move_residual())
          std::cout << fmt::format("node {}: move {} residual vibration rms {:.6g} units, peak-to-peak {:.6g} "
                                   "({:g}-{:g} s after its start)",
                                   o->node, r->move, r->vibration.rms, r->vibration.peak_to_peak,
                                   vo.residual_window.delay_s, vo.residual_window.delay_s + vo.residual_window.length_s)
                    << std::endl;
        if (o->duration_s > 0 &&
            std::chrono::steady_clock::now() - start > std::chrono::duration<double>(o->duration_s))
          break;
      }
      const can_io::Cia402Drive& drive = axis.drive();
      std::cout << fmt::format("stopped: {} SYNCs, {} RPDOs, {} SDO requests, {} heartbeats; NMT {}, drive {} "
                               "(statusword 0x{:04X})\n",
                               drive.stats().syncs, drive.stats().rpdos, drive.stats().sdo_requests,
                               drive.stats().heartbeats_sent, can_io::to_string(drive.nmt_state()),
                               can_io::to_string(drive.state()), drive.statusword());
      return tools::kExitOk;
    };
  });
}

}  // namespace autoshaper::cli
