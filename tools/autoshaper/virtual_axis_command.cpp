// autoshaper virtual-axis: simulated CiA 402 drives with flexible modes on a SocketCAN
// interface, until Ctrl-C.
#include <poll.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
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

// The flags of a drive variant (issue 12: drives that are not the host's own), as given.
struct DriveFlags {
  std::string pdo_defaults = "host";
  double sdo_latency_ms = 0.0, enable_delay_ms = 0.0;
  bool no_interpolation_period = false, no_following_error_mapping = false, no_heartbeat_consumer = false;
  std::string vendor_id = "0", product_code = "0";
};

// A duration flag in milliseconds within [0, max_ms].
std::chrono::nanoseconds milliseconds_flag(const std::string& flag, double ms, double max_ms) {
  if (!(ms >= 0.0 && ms <= max_ms))
    throw UsageError(fmt::format("{} must be in [0, {}] ms, got {}", flag, max_ms, ms));
  return std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(ms * 1e6)));
}

// An UNSIGNED32 flag, decimal or 0x hexadecimal.
std::uint32_t u32_flag(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  unsigned long long v = 0;
  try {
    if (text.empty() || text[0] == '-' || text[0] == '+') throw std::invalid_argument(text);
    v = std::stoull(text, &used, 0);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || v > 0xFFFFFFFFull)
    throw UsageError(fmt::format("{} must be an UNSIGNED32 (0..4294967295, or 0x hexadecimal), got '{}'", flag, text));
  return static_cast<std::uint32_t>(v);
}

can_io::Cia402DriveOptions drive_options(const DriveFlags& f) {
  can_io::Cia402DriveOptions d;
  if (f.pdo_defaults == "cia402") d.cia402_default_mapping = true;
  else if (f.pdo_defaults != "host")
    throw UsageError(fmt::format("--pdo-defaults must be 'host' or 'cia402', got '{}'", f.pdo_defaults));
  d.sdo_latency = milliseconds_flag("--sdo-latency-ms", f.sdo_latency_ms, 10000.0);
  d.enable_delay = milliseconds_flag("--enable-delay-ms", f.enable_delay_ms, 60000.0);
  d.has_interpolation_period = !f.no_interpolation_period;
  d.following_error_mappable = !f.no_following_error_mapping;
  d.has_heartbeat_consumer = !f.no_heartbeat_consumer;
  d.vendor_id = u32_flag("--vendor-id", f.vendor_id);
  d.product_code = u32_flag("--product-code", f.product_code);
  return d;
}

// What the drive is, from its options: the line a script (and a user) can check.
std::string drive_line(std::uint8_t node, const can_io::Cia402DriveOptions& d) {
  const auto ms = [](std::chrono::nanoseconds t) { return std::chrono::duration<double, std::milli>(t).count(); };
  return fmt::format(
      "drive: node {}, PDO defaults {}, SDO answers after {:g} ms, operation enabled {:g} ms after "
      "enable operation, 0x60C2 {}, 0x60F4 {}, 0x1016 {}, vendor-ID 0x{:08X}, product code 0x{:08X}",
      node,
      d.cia402_default_mapping ? "CiA 402 (RPDO1 = controlword, TPDO1 = statusword)"
                               : "host layout (RPDO1 = controlword + target, TPDO1 = statusword + position, TPDO2 = following error)",
      ms(d.sdo_latency), ms(d.enable_delay), d.has_interpolation_period ? "present" : "absent",
      d.following_error_mappable ? "mappable" : "not mappable", d.has_heartbeat_consumer ? "present" : "absent",
      d.vendor_id, d.product_code);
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
    bool sync_steps_one_cycle = false;
    DriveFlags drive;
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
  cmd->add_flag("--sync-steps-one-cycle", o->sync_steps_one_cycle,
                "every SYNC steps the plant by exactly --cycle-period, whatever the time between SYNCs\n"
                "(default: the plant runs in real time, by the SYNCs' receive times); for a master\n"
                "whose cycles come late and whose clock is one period per cycle");
  cmd->add_option("--residual-window", o->residual_window,
                  "DELAY_S,LENGTH_S: where each move's residual vibration is measured (from the\n"
                  "simulated truth, what earlier moves still ring taken out), in seconds after the\n"
                  "move's start; printed as 'node N: move K residual ...' (default 0.6,1.0)")
      ->delimiter(',')
      ->expected(2);
  cmd->add_option("--duration", o->duration_s, "stop after this many seconds (default: until Ctrl-C)");
  // Variants of real drives (issue 12), all off by default: the host's own layout, fast.
  cmd->add_option("--pdo-defaults", o->drive.pdo_defaults,
                  "the PDO mapping after reset communication: 'host' (the host's layout, default) or\n"
                  "'cia402' (the CiA 402 default: RPDO1 = controlword, TPDO1 = statusword, no TPDO2)");
  cmd->add_option("--sdo-latency-ms", o->drive.sdo_latency_ms, "every SDO reply goes out this late, ms (default 0)");
  cmd->add_option("--enable-delay-ms", o->drive.enable_delay_ms,
                  "switched on -> operation enabled takes this long, ms (brake, commutation; default 0)");
  cmd->add_flag("--no-60c2", o->drive.no_interpolation_period,
                "no interpolation period object 0x60C2 (SDO abort 0x06020000)");
  cmd->add_flag("--no-60f4-mapping", o->drive.no_following_error_mapping,
                "0x60F4 (following error) cannot be mapped into a PDO (SDO abort 0x06040041)");
  cmd->add_flag("--no-1016", o->drive.no_heartbeat_consumer, "no heartbeat consumer object 0x1016");
  cmd->add_option("--vendor-id", o->drive.vendor_id, "0x1018:01, decimal or 0x hexadecimal (default 0)");
  cmd->add_option("--product-code", o->drive.product_code, "0x1018:02, decimal or 0x hexadecimal (default 0)");
  cmd->callback([o, &run] {
    run = [o] {
      if (o->node < 1 || o->node > 127) throw UsageError(fmt::format("--node must be in 1..127, got {}", o->node));
      host::VirtualAxisOptions vo;
      vo.node = static_cast<std::uint8_t>(o->node);
      vo.drive = drive_options(o->drive);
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
      vo.sync_steps_one_cycle = o->sync_steps_one_cycle;
      host::VirtualAxis axis(vo);  // validates (shaping::InvalidArgument -> exit 2)
      // Before the interface is opened: what was asked for, even where the interface is wrong.
      std::cout << drive_line(vo.node, vo.drive) << std::endl;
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
