// autoshaper host: the reference CAN motion host. Loads the plugin, brings the drives up
// through the CiA 402 master, runs a move program at the SYNC period, logs the bus (candump)
// and the plugin's events (JSON lines); Ctrl-C stops the axes cleanly.
#include <pthread.h>
#include <time.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>

#include <fmt/format.h>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"
#include "autoshaper/host/realtime.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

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

}  // namespace

void add_host_command(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand(
      "host",
      "The reference host: loads the plugin, brings up the configured CiA 402 drives (CSP) on a\n"
      "SocketCAN interface, runs a move program at the SYNC period; Ctrl-C stops cleanly.");
  struct Opts {
    std::string iface, config, plugin, program, log, events;
    double duration_s = 0.0;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--iface", o->iface, "SocketCAN interface, e.g. vcan0 or can0")->required();
  cmd->add_option("--config", o->config, "configuration (JSON: the plugin's, plus an optional \"host\" object)")->required();
  cmd->add_option("--plugin", o->plugin, "the plugin library (libautoshaper_plugin.so)")->required();
  cmd->add_option("--program", o->program, "move program (JSON); without one the axes hold");
  cmd->add_option("--log", o->log, "candump log of the bus (events go to LOG.events.jsonl)");
  cmd->add_option("--events", o->events, "the plugin's event log, JSON lines");
  cmd->add_option("--duration", o->duration_s, "stop after this many seconds (default: at the program's end)");
  cmd->callback([o, &run] {
    run = [o] {
      const host::HostConfig config = host::load_host_config(o->config);
      std::optional<host::MoveProgram> program;
      if (!o->program.empty()) program = host::load_program(o->program);
      host::PluginLibrary library(o->plugin);
      std::cout << "plugin: " << library.describe() << " from " << o->plugin << "\n";
      host::PluginInstance plugin(library, config.plugin_config_json);

      can_io::SocketCanChannel channel(o->iface);
      std::unique_ptr<can_io::SocketCanChannel> log_channel;
      std::ofstream log_file, event_file;
      if (!o->log.empty()) {
        log_file.open(o->log);
        if (!log_file) throw host::HostError(fmt::format("--log '{}': cannot write", o->log));
        log_channel = std::make_unique<can_io::SocketCanChannel>(o->iface);
      }
      const std::string events_path = !o->events.empty() ? o->events : (o->log.empty() ? "" : o->log + ".events.jsonl");
      if (!events_path.empty()) {
        event_file.open(events_path);
        if (!event_file) throw host::HostError(fmt::format("events '{}': cannot write", events_path));
      }
      host::HostCycle cycle(config, channel, &plugin);

      std::signal(SIGINT, on_host_signal);
      std::signal(SIGTERM, on_host_signal);
      const host::RealtimeReport rt = host::request_realtime(config.realtime_priority);
      std::cout << rt.summary() << "\n";
      plugin.activate(config.cycle_period_s);

      // The logger: a non-real-time thread with its own socket (which sees every frame of the
      // bus, the host's own included) and the plugin's event log.
      std::atomic<bool> logger_stop{false};
      std::thread logger([&] {
        can_io::CandumpWriter writer(log_file);
        auto last_events = std::chrono::steady_clock::now();
        while (!logger_stop.load()) {
          if (log_channel) {
            can_io::ReceivedFrame rx;
            std::error_code ec;
            while (log_channel->receive(rx, ec)) writer.write(o->iface, rx);
          }
          if (event_file.is_open() && std::chrono::steady_clock::now() - last_events > std::chrono::milliseconds(100)) {
            event_file << plugin.take_events();
            event_file.flush();
            last_events = std::chrono::steady_clock::now();
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(2));
        }
        if (event_file.is_open()) event_file << plugin.take_events();
      });

      const long period_ns = std::lround(config.cycle_period_s * 1e9);
      timespec next{};
      clock_gettime(CLOCK_MONOTONIC, &next);
      std::uint64_t cycles = 0, late = 0;
      long worst_late_ns = 0;
      auto wait_next = [&] {
        add_ns(next, period_ns);
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
        timespec woke{};
        clock_gettime(CLOCK_MONOTONIC, &woke);
        const long lateness = (woke.tv_sec - next.tv_sec) * 1000000000L + (woke.tv_nsec - next.tv_nsec);
        if (lateness > period_ns / 2) ++late;
        worst_late_ns = std::max(worst_late_ns, lateness);
      };
      int exit_code = tools::kExitOk;
      cycle.bring_up(realtime_now());
      const auto bring_up_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      bool failed = false;
      while (!g_stop.load() && !cycle.master().all_enabled()) {
        wait_next();
        cycle.cycle(realtime_now());
        for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
          const std::string why = cycle.master().bring_up_error(i);
          if (!why.empty()) {
            std::cerr << "bring-up failed: " << why << "\n";
            failed = true;
          }
        }
        if (std::chrono::steady_clock::now() > bring_up_deadline) {
          std::cerr << "bring-up did not finish within 10 s\n";
          failed = true;
        }
        if (failed) break;
      }
      if (!failed && !g_stop.load()) {
        std::cout << fmt::format("{} axes enabled\n", cycle.axis_count());
        const auto now0 = realtime_now();
        if (program) cycle.start_program(*program, now0);
        const auto start = std::chrono::steady_clock::now();
        while (!g_stop.load()) {
          wait_next();
          const auto now = realtime_now();
          cycle.cycle(now);
          ++cycles;
          if (program && o->duration_s <= 0 && cycle.program_finished(now)) break;
          if (o->duration_s > 0 &&
              std::chrono::steady_clock::now() - start > std::chrono::duration<double>(o->duration_s))
            break;
        }
        std::cout << (g_stop.load() ? "interrupted: " : "done: ") << "stopping the axes\n";
      } else {
        exit_code = failed ? tools::kExitInternal : tools::kExitOk;
      }
      // Clean stop: quick stop (targets held) for a few cycles, NMT stop, close.
      cycle.quick_stop_all();
      for (int k = 0; k < 50; ++k) {
        wait_next();
        cycle.cycle(realtime_now());
      }
      for (const host::HostAxis& a : config.axes) {
        can_io::CanFrame nmt;
        nmt.id = 0x000;
        nmt.len = 2;
        nmt.data[0] = 0x02;  // stop remote node
        nmt.data[1] = a.node_id;
        std::error_code ec;
        channel.send(nmt, ec);
      }
      plugin.deactivate();
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      logger_stop.store(true);
      logger.join();
      for (std::size_t i = 0; i < cycle.axis_count(); ++i) {
        const auto& d = cycle.axis(i);
        std::cout << fmt::format("axis {} (node {}): last target {:.0f} counts, shaped {:.0f}, plugin errors {}, "
                                 "largest step target {:.0f} / shaped {:.0f} counts\n",
                                 i + 1, config.axes[i].node_id, d.target_counts, d.shaped_counts, d.plugin_errors,
                                 d.max_target_step_counts, d.max_shaped_step_counts);
      }
      std::cout << fmt::format("{} cycles, {} late by more than half a period, worst {:.1f} us\n", cycles, late,
                               static_cast<double>(worst_late_ns) * 1e-3);
      return exit_code;
    };
  });
}

}  // namespace autoshaper::cli
