// autoshaper host: the reference CAN motion host. Loads the plugin, brings the drives up
// through the CiA 402 master, runs a move program at the SYNC period, logs the bus (candump)
// and the plugin's events (JSON lines); Ctrl-C stops the axes cleanly. The master's events
// (heartbeat lost, EMCY, missing TPDOs, wrong-length or unknown frames...) go from the cycle
// through a lock-free ring to the logger thread, which prints them and adds them to the event
// log. An axis the master stops ends the run: every axis is quick-stopped, none is re-enabled
// by the host (even when its drive comes back), and the exit code is 4.
#include <pthread.h>
#include <time.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/host_run.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/private_file.hpp"
#include "autoshaper/host/program.hpp"
#include "autoshaper/host/realtime.hpp"
#include "autoshaper/host/run_report.hpp"
#include "autoshaper/plugin/spsc_ring.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

static_assert(host::kRunExitNoFeedback == tools::kExitNoFeedback);

std::atomic<bool> g_stop{false};
extern "C" void on_host_signal(int) { g_stop.store(true); }

std::chrono::nanoseconds realtime_now() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

void add_ns(timespec& ts, long ns) {
  ts.tv_nsec += ns;
  while (ts.tv_nsec >= 1000000000L) {
    ts.tv_nsec -= 1000000000L;
    ++ts.tv_sec;
  }
}

std::string_view event_name(can_io::Cia402EventKind k) {
  using K = can_io::Cia402EventKind;
  switch (k) {
    case K::axis_enabled: return "axis_enabled";
    case K::bring_up_failed: return "bring_up_failed";
    case K::heartbeat_lost: return "heartbeat_lost";
    case K::nmt_state_changed: return "nmt_state_changed";
    case K::emcy: return "emcy";
    case K::emcy_reset: return "emcy_reset";
    case K::drive_fault: return "drive_fault";
    case K::drive_state_changed: return "drive_state_changed";
    case K::tpdo_missing: return "tpdo_missing";
    case K::wrong_length_pdo: return "wrong_length_pdo";
    case K::unknown_cob_id: return "unknown_cob_id";
    case K::bus_off: return "bus_off";
    case K::channel_error: return "channel_error";
    case K::malformed_frame: return "malformed_frame";
    case K::configuration_skipped: return "configuration_skipped";
  }
  return "unknown";
}

// One JSON line of the event log for a master event ("source": "master"; the plugin's own
// lines have no "source").
std::string event_json(const can_io::Cia402Event& e, std::chrono::nanoseconds t0) {
  using K = can_io::Cia402EventKind;
  nlohmann::json j;
  j["source"] = "master";
  j["event"] = event_name(e.kind);
  j["time_s"] = static_cast<double>((e.time - t0).count()) * 1e-9;
  j["axis"] = e.axis;
  if (e.axis >= 0) j["node"] = e.node;
  j["stopped"] = e.stopped;
  switch (e.kind) {
    case K::emcy:
      j["code"] = fmt::format("0x{:04X}", e.code);
      j["error_register"] = fmt::format("0x{:02X}", e.error_register);
      j["vendor"] = fmt::format("{:02X}", fmt::join(e.vendor, " "));
      break;
    case K::drive_fault:
    case K::drive_state_changed:
    case K::axis_enabled:
      j["statusword"] = fmt::format("0x{:04X}", e.code);
      break;
    case K::nmt_state_changed:
      j["nmt_state"] = std::string(can_io::to_string(e.nmt_state));
      break;
    case K::wrong_length_pdo:
    case K::unknown_cob_id:
    case K::malformed_frame:
      j["cob_id"] = fmt::format("0x{:03X}", e.cob_id);
      j["length"] = e.length;
      if (e.kind != K::unknown_cob_id) j["expected_length"] = e.expected_length;
      j["count"] = e.count;
      break;
    case K::tpdo_missing:
      j["count"] = e.count;
      break;
    case K::channel_error:
    case K::bring_up_failed:
      j["error"] = e.error.message();
      break;
    default:
      break;
  }
  j["detail"] = can_io::describe(e);
  return j.dump() + "\n";
}

}  // namespace

void add_host_command(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand(
      "host",
      "The reference host: loads the plugin, brings up the configured CiA 402 drives (CSP) on a\n"
      "SocketCAN interface, runs a move program at the SYNC period; Ctrl-C stops cleanly.");
  struct Opts {
    std::string iface, config, plugin, program, log, events, run_as;
    double duration_s = 0.0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--iface", o->iface, "SocketCAN interface, e.g. vcan0 or can0")->required();
  cmd->add_option("--config", o->config, "configuration (JSON: the plugin's, plus an optional \"host\" object)")->required();
  cmd->add_option("--plugin", o->plugin, "the plugin library (libautoshaper_plugin.so)")->required();
  cmd->add_option("--program", o->program, "move program (JSON); without one the axes hold");
  cmd->add_option("--log", o->log, "candump log of the bus (events go to LOG.events.jsonl)");
  cmd->add_option("--events", o->events, "the plugin's event log, JSON lines");
  cmd->add_option("--run-as", o->run_as,
                  "after the real-time set-up, drop root for this user (its groups; no capabilities kept)");
  cmd->add_option("--duration", o->duration_s, "stop after this many seconds (default: at the program's end)");
  cmd->callback([o, &run] {
    run = [o] {
      const host::HostConfig config = host::load_host_config(o->config);
      std::optional<host::MoveProgram> program;
      if (!o->program.empty()) program = host::load_program(o->program);
      // Before anything reaches a drive: a program for the wrong nodes, a node twice, a move
      // outside the drive's position range (issue 15 row 1).
      if (program) host::validate_program(*program, config);
      host::PluginLibrary library(o->plugin);
      std::cout << "plugin: " << library.describe() << " from " << o->plugin << "\n";
      host::PluginInstance plugin(library, config.plugin_config_json);

      // Own frames back (transmit confirmations): the SYNC's echo carries its transmit
      // timestamp, the time the drives' positions of that cycle belong to (docs/host.md, "Time
      // of a sample"). The master ignores the other echoes.
      can_io::SocketCanOptions channel_options;
      channel_options.receive_own = true;
      can_io::SocketCanChannel channel(o->iface, channel_options);
      std::unique_ptr<can_io::SocketCanChannel> log_channel;
      std::ofstream log_file, event_file;
      if (!o->log.empty()) {
        host::open_private_file(log_file, o->log, "--log");
        log_channel = std::make_unique<can_io::SocketCanChannel>(o->iface);
      }
      const std::string events_path = !o->events.empty() ? o->events : (o->log.empty() ? "" : o->log + ".events.jsonl");
      if (!events_path.empty()) {
        host::open_private_file(event_file, events_path, "events");
      }
      host::HostCycle cycle(config, channel, &plugin);
      can_io::Cia402Master& master = cycle.master();

      std::signal(SIGINT, on_host_signal);
      std::signal(SIGTERM, on_host_signal);
      // Before SCHED_FIFO (below): the plugin's worker thread starts here and must not inherit
      // the cycle's priority (at the same FIFO priority it would delay the cycle, and starve
      // every normal process on its CPU, while it identifies).
      plugin.activate(config.cycle_period_s);

      // The master's events: popped by the cycle (no allocation, no lock) into this ring,
      // formatted and written by the logger. A full ring is counted, never waited for.
      plugin::SpscRing<can_io::Cia402Event> master_events(1024);
      std::uint64_t master_events_lost = 0;
      auto drain_master_events = [&]() noexcept {
        can_io::Cia402Event e;
        while (master.pop_event(e)) {
          if (!master_events.try_push(e)) ++master_events_lost;
        }
      };
      const std::chrono::nanoseconds t0 = realtime_now();

      // The logger: a non-real-time thread with its own socket (which sees every frame of the
      // bus, the host's own included), the master's events and the plugin's event log.
      std::atomic<bool> logger_stop{false};
      std::thread logger([&] {
        can_io::CandumpWriter writer(log_file);
        auto last_events = std::chrono::steady_clock::now();
        auto take_master_events = [&] {
          can_io::Cia402Event e;
          while (master_events.try_pop(e)) {
            std::cout << "event: " + can_io::describe(e) + "\n" << std::flush;
            if (event_file.is_open()) event_file << event_json(e, t0);
          }
        };
        while (!logger_stop.load()) {
          if (log_channel) {
            can_io::ReceivedFrame rx;
            std::error_code ec;
            while (log_channel->receive(rx, ec)) writer.write(o->iface, rx);
          }
          take_master_events();
          if (event_file.is_open() && std::chrono::steady_clock::now() - last_events > std::chrono::milliseconds(100)) {
            // One time base: the plugin's lines on the host's (seconds since it started).
            event_file << host::rebase_plugin_events(plugin.take_events(), t0, realtime_now());
            event_file.flush();
            last_events = std::chrono::steady_clock::now();
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(2));
        }
        take_master_events();
        if (event_file.is_open()) event_file << host::rebase_plugin_events(plugin.take_events(), t0, realtime_now());
      });
      // Joined on every way out, an exception included (a joinable std::thread at unwinding
      // is std::terminate, with the drives left enabled: issue 15 row 1).
      struct JoinLogger {
        std::atomic<bool>& stop;
        std::thread& thread;
        ~JoinLogger() {
          stop.store(true);
          if (thread.joinable()) thread.join();
        }
      } join_logger{logger_stop, logger};

      // Only the cycle's thread gets SCHED_FIFO (the logger and the worker were started
      // before, so they keep the normal policy).
      const host::RealtimeReport rt = host::request_realtime(config.realtime_priority);
      std::cout << rt.summary() << "\n";
      if (!o->run_as.empty()) std::cout << host::drop_privileges(o->run_as) << "\n";

      const long period_ns = std::lround(config.cycle_period_s * 1e9);
      timespec next{};
      clock_gettime(CLOCK_MONOTONIC, &next);
      std::uint64_t cycles = 0, late = 0, skipped = 0;
      long worst_late_ns = 0;
      auto wait_next = [&] {
        add_ns(next, period_ns);
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
        timespec woke{};
        clock_gettime(CLOCK_MONOTONIC, &woke);
        const long lateness = (woke.tv_sec - next.tv_sec) * 1000000000L + (woke.tv_nsec - next.tv_nsec);
        if (lateness > period_ns / 2) ++late;
        worst_late_ns = std::max(worst_late_ns, lateness);
        // More than a period late: start the schedule afresh from now. Catching up instead
        // would put the missed SYNCs on the bus back to back, faster than any drive answers
        // (each then counts as a cycle without TPDO1).
        if (lateness > period_ns) {
          skipped += static_cast<std::uint64_t>(lateness / period_ns);
          next = woke;
        }
      };
      int exit_code = tools::kExitOk;
      // Bring-up, program, end and the stop of every axis (orderly, or quick stop + disable
      // after a fault or an exception): host::run_host owns it (host_run.hpp).
      host::RunSettings settings;
      settings.duration_s = o->duration_s;
      settings.interrupt = &g_stop;
      settings.after_cycle = drain_master_events;
      bool announced = false;
      settings.on_stage = [&](host::RunStage stage) {
        if (stage == host::RunStage::enabled && !announced) {
          announced = true;
          std::cout << fmt::format("{} axes enabled\n", cycle.axis_count()) << std::flush;
        }
      };
      const host::RunOutcome outcome = host::run_host(cycle, channel, program, [&] {
        wait_next();
        return realtime_now();
      }, settings);
      cycles = outcome.cycles;
      const bool failed = outcome.bring_up_failed;
      const bool fault = outcome.fault;
      const std::vector<bool>& fault_stopped = outcome.fault_stopped;
      const std::vector<bool>& heartbeat_lost_at_stop = outcome.heartbeat_lost_at_stop;
      for (const std::string& why : outcome.bring_up_errors) std::cerr << "bring-up failed: " << why << "\n";
      if (failed) {
        exit_code = tools::kExitInternal;
      } else if (fault) {
        exit_code = tools::kExitAxesStopped;
        std::string which;
        for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
          if (!fault_stopped[i]) continue;
          which += fmt::format("{}axis {} (node {})", which.empty() ? "" : ", ", i + 1, config.axes[i].node_id);
        }
        std::cout << fmt::format("fault: the master stopped {} ({:.3f} s into the run, see the events above); "
                                 "all axes quick-stopped and disabled, none is re-enabled\n",
                                 which, outcome.fault_time_s)
                  << std::flush;
      } else if (announced) {
        std::cout << (g_stop.load() ? "interrupted: " : "done: ")
                  << "stopping the axes (halt, disable operation, shutdown, then NMT)\n"
                  << std::flush;
      }
      if (!outcome.stop.incomplete_nodes.empty())
        std::cout << fmt::format("stop: node(s) {} did not confirm every step in time (disable voltage sent)\n",
                                 fmt::join(outcome.stop.incomplete_nodes, ", "));
      // What the run achieved (the plugin's status before it stops: its counts stay valid).
      const bool interrupted = g_stop.load();
      const bool ran = !failed;
      nlohmann::json plugin_status = nlohmann::json::parse(plugin.status_json(), nullptr, false);
      plugin.deactivate();
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      logger_stop.store(true);
      if (logger.joinable()) logger.join();
      std::vector<host::AxisRunInput> run_axes;
      for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
        host::AxisRunInput in;
        in.end = !ran || cycle.axis(i).cycles == 0 ? host::AxisEnd::not_started
                 : fault_stopped[i]                 ? host::AxisEnd::stopped_by_fault
                 : fault                            ? host::AxisEnd::stopped_with_others
                 : interrupted                      ? host::AxisEnd::interrupted
                                                    : host::AxisEnd::finished;
        in.cycles = cycle.axis(i).cycles;
        in.measurements = cycle.axis(i).measurements;
        in.moved = program && cycle.program_axis(i) >= 0 && !cycle.player()->moves(
                                                                  static_cast<std::size_t>(cycle.program_axis(i))).empty();
        in.tuning = false;
        if (plugin_status.is_object() && plugin_status.contains("axes") && plugin_status["axes"].size() > i) {
          const nlohmann::json& a = plugin_status["axes"][i];
          in.tuning = a.value("mode", std::string()) != "fixed";
          in.identified_moves = a.value("identified_moves", std::uint64_t{0});
          in.judged_moves = in.identified_moves + a.value("unidentified_moves", std::uint64_t{0});
        }
        run_axes.push_back(in);
      }
      // Only a run that got to its end is judged on feedback and identification (exit 5); a
      // fault (4), a failed bring-up (1) or Ctrl-C keep their meaning.
      const host::RunReport verdict =
          host::assess_run(run_axes, config.max_missing_feedback_share, exit_code);
      if (!interrupted) exit_code = verdict.exit_code;
      for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
        const auto& d = cycle.axis(i);
        const can_io::Cia402AxisState& s = master.axis(i);
        std::cout << fmt::format("axis {} (node {}): last target {:.0f} counts, shaped {:.0f}, plugin errors {}, "
                                 "largest step target {:.0f} / shaped {:.0f} counts\n",
                                 i + 1, config.axes[i].node_id, d.target_counts, d.shaped_counts, d.plugin_errors,
                                 d.max_target_step_counts, d.max_shaped_step_counts);
        std::cout << fmt::format("axis {} (node {}): {}; TPDO1 received {}, missed {} cycles, wrong-length PDOs {}, "
                                 "EMCY {} (last 0x{:04X}), heartbeat {}\n",
                                 i + 1, config.axes[i].node_id, to_string(s.phase), s.tpdo1_received, s.missing_total,
                                 s.wrong_length_pdos, s.emcy_count, s.last_emcy_code,
                                 s.heartbeat_lost ? "lost" : (s.heartbeat_seen ? "ok" : "not seen"));
        std::cout << fmt::format("axis {} (node {}): {}; positions to the plugin {} (up to {} in one cycle), "
                                 "SYNC-stamped\n",
                                 i + 1, config.axes[i].node_id, verdict.axes[i].summary, d.measurements,
                                 d.max_measurements_per_cycle);
        if (s.unmatched_positions > 0)
          std::cout << fmt::format("axis {} (node {}): {} position replies answered no SYNC (duplicates, or later than "
                                   "host.max_reply_latency_s = {:.4g} s: raise it on a late bus) and were not used\n",
                                   i + 1, config.axes[i].node_id, s.unmatched_positions,
                                   config.max_reply_latency_s > 0 ? config.max_reply_latency_s : config.cycle_period_s);
        if (heartbeat_lost_at_stop[i] && !s.heartbeat_lost)
          std::cout << fmt::format("axis {} (node {}): its heartbeat came back after the stop; the axis stays "
                                   "stopped (run the host again to move it)\n",
                                   i + 1, config.axes[i].node_id);
      }
      const can_io::Cia402MasterStats& ms = master.stats();
      const can_io::ChannelStats cs = channel.stats();
      std::cout << fmt::format("bus: {} frames received, {} unknown COB-IDs, {} wrong-length PDOs, {} malformed, "
                               "{} error frames, {} dropped by the socket, {} events dropped\n",
                               ms.frames_received, ms.unknown_cob_ids, ms.wrong_length_pdos, ms.malformed_frames,
                               ms.error_frames, cs.receive_dropped, ms.events_dropped + master_events_lost);
      std::cout << fmt::format("{} cycles, {} late by more than half a period, worst {:.1f} us, {} SYNC slots "
                               "skipped\n",
                               cycles, late, static_cast<double>(worst_late_ns) * 1e-3, skipped);
      if (!interrupted && ran && !fault) std::cout << verdict.verdict << "\n";
      if (event_file.is_open()) {
        nlohmann::json j;
        j["source"] = "host";
        j["event"] = "end";
        j["exit_code"] = exit_code;
        j["verdict"] = verdict.verdict;
        j["time_s"] = static_cast<double>((realtime_now() - t0).count()) * 1e-9;
        j["unknown_cob_ids"] = ms.unknown_cob_ids;
        j["wrong_length_pdos"] = ms.wrong_length_pdos;
        j["malformed_frames"] = ms.malformed_frames;
        j["receive_dropped"] = cs.receive_dropped;
        j["events_dropped"] = ms.events_dropped + master_events_lost;
        for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
          const can_io::Cia402AxisState& s = master.axis(i);
          j["axes"].push_back({{"node", config.axes[i].node_id},
                               {"phase", std::string(to_string(s.phase))},
                               {"status", std::string(to_string(verdict.axes[i].end))},
                               {"fault_stopped", static_cast<bool>(fault_stopped[i])},
                               {"missing_feedback_share", verdict.axes[i].missing_feedback_share},
                               {"feedback_missing", verdict.axes[i].feedback_missing},
                               {"never_identified", verdict.axes[i].never_identified},
                               {"positions", cycle.axis(i).measurements},
                               {"unmatched_positions", s.unmatched_positions},
                               {"tpdo1_received", s.tpdo1_received},
                               {"tpdo1_missed_cycles", s.missing_total},
                               {"wrong_length_pdos", s.wrong_length_pdos},
                               {"emcy_count", s.emcy_count}});
        }
        event_file << j.dump() << "\n";
      }
      return exit_code;
    };
  });
}

}  // namespace autoshaper::cli
