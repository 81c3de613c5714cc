// autoshaper soak: the demo's machine for N simulated minutes with random bus faults (seeded),
// the same run as the soak test (tests/reliability/soak_test.cpp), for a person to re-run.
#include <algorithm>
#include <cmath>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/fault_scenario.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {

void add_soak_command(CLI::App& app, Runner& run) {
  auto* cmd = app.add_subcommand(
      "soak",
      "The demo scenario (2 axes, payload change at move 10) for --minutes of simulated time on\n"
      "the in-process bus with random faults drawn from the bus fault campaign (seeded), each\n"
      "with its recovery. Prints what held; exit 1 when a check failed (NaN, a jump, a shaper\n"
      "from a damaged window, heap growth over 512 KiB after warm-up).");
  struct Opts {
    double minutes = 60.0;
    std::uint64_t seed = 20261213;
    bool json = false;
    std::string plugin;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--minutes", o->minutes, "simulated minutes (default 60)");
  cmd->add_option("--seed", o->seed, "seed of the fault schedule and the bus (default 20261213)");
  cmd->add_flag("--json", o->json, "print the summary as JSON");
  cmd->add_option("--plugin", o->plugin, "the plugin library (default: the one built with this command)");
  cmd->callback([o, &run] {
    run = [o] {
      if (!std::isfinite(o->minutes) || o->minutes < 1.0 || o->minutes > 24 * 60)
        throw UsageError(fmt::format("--minutes must be in [1, 1440], got {}", o->minutes));
      host::FaultScenarioOptions f;
      f.plugin_path = o->plugin;
#ifdef AUTOSHAPER_DEFAULT_PLUGIN
      if (f.plugin_path.empty()) f.plugin_path = AUTOSHAPER_DEFAULT_PLUGIN;
#endif
      if (f.plugin_path.empty()) throw UsageError("no plugin was built with this command: give --plugin PATH");
      f.duration_s = o->minutes * 60.0;
      f.seed = o->seed;
      f.payload_change_move = 10;
      f.schedule = host::random_bus_faults(f.duration_s, o->seed);
      f.memory_warmup_s = o->minutes >= 30 ? 600.0 : 60.0;
      f.memory_sample_period_s = o->minutes >= 30 ? 300.0 : 60.0;
      f.max_records = 100;
      host::FaultScenario s(f);
      const host::FaultScenarioResult r = s.run(o->json ? nullptr : &std::cerr);

      std::vector<std::string> failed;
      nlohmann::json axes = nlohmann::json::array();
      for (std::size_t i = 0; i < r.axes.size(); ++i) {
        const auto& a = r.axes[i];
        if (a.nonfinite_shaped > 0) failed.push_back(fmt::format("axis {}: {} non-finite targets", i + 1, a.nonfinite_shaped));
        if (a.max_shaped_step_counts > a.max_target_step_counts + 1.0)
          failed.push_back(fmt::format("axis {}: shaped target jumped by {} counts", i + 1, a.max_shaped_step_counts));
        if (a.max_setpoint_step_counts > 2.0 * a.max_target_step_counts + 1.0)
          failed.push_back(fmt::format("axis {}: set-point jumped by {} counts", i + 1, a.max_setpoint_step_counts));
        axes.push_back({{"axis", i + 1},
                        {"stops", a.stops},
                        {"recoveries", a.recoveries},
                        {"stopping_events", a.stopping_events},
                        {"max_target_step_counts", a.max_target_step_counts},
                        {"max_shaped_step_counts", a.max_shaped_step_counts},
                        {"max_setpoint_step_counts", a.max_setpoint_step_counts},
                        {"max_resume_step_counts", a.max_resume_step_counts}});
      }
      if (r.publishes_uncovered > 0)
        failed.push_back(fmt::format("{} shapers published from estimates that missed the truth", r.publishes_uncovered));
      nlohmann::json memory = nlohmann::json::array();
      for (const auto& m : r.memory) memory.push_back({{"time_s", m.time_s}, {"heap_in_use_bytes", m.heap_in_use_bytes}});
      if (r.memory.size() >= 2) {
        std::size_t hi = 0;
        for (const auto& m : r.memory) hi = std::max(hi, m.heap_in_use_bytes);
        if (hi > r.memory.front().heap_in_use_bytes + 512u * 1024u)
          failed.push_back(fmt::format("heap grew by {} bytes after warm-up", hi - r.memory.front().heap_in_use_bytes));
      }
      nlohmann::json master_events = nlohmann::json::object();
      for (const auto& [kind, n] : r.master_event_counts) master_events[std::string(can_io::to_string(kind))] = n;
      nlohmann::json j = {{"simulated_s", r.simulated_s},
                          {"wall_s", r.wall_s},
                          {"seed", o->seed},
                          {"fault_actions", f.schedule.size()},
                          {"program_restarts", r.program_restarts},
                          {"axes", axes},
                          {"master_events", master_events},
                          {"plugin_events", r.plugin_event_counts},
                          {"publishes_uncovered", r.publishes_uncovered},
                          {"memory", memory},
                          {"failed", failed}};
      if (o->json) {
        std::cout << j.dump(2) << "\n";
      } else {
        std::cout << fmt::format("{:.0f} s simulated in {:.1f} s, {} fault actions, {} program restarts\n",
                                 r.simulated_s, r.wall_s, f.schedule.size(), r.program_restarts);
        for (const auto& a : axes) std::cout << a.dump() << "\n";
        std::cout << "master events: " << master_events.dump() << "\n";
        std::cout << "plugin events: " << nlohmann::json(r.plugin_event_counts).dump() << "\n";
        std::cout << "heap in use:";
        for (const auto& m : r.memory)
          std::cout << fmt::format(" {:.0f}s={:.3f}MiB", m.time_s, static_cast<double>(m.heap_in_use_bytes) / 1048576.0);
        std::cout << "\n" << (failed.empty() ? "held\n" : "FAILED:\n");
        for (const auto& m : failed) std::cout << "  " << m << "\n";
      }
      return failed.empty() ? tools::kExitOk : tools::kExitInternal;
    };
  });
}

}  // namespace autoshaper::cli
