#include "autoshaper/host/host_run.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include <fmt/format.h>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {

using std::chrono::nanoseconds;

AxesStopper::AxesStopper(HostCycle& cycle, can_io::CanChannel& channel, CycleWait wait,
                         std::function<void()> after_cycle)
    : cycle_(cycle), channel_(channel), wait_(std::move(wait)), after_cycle_(std::move(after_cycle)) {}

AxesStopper::~AxesStopper() { stop(StopKind::fault); }

const StopReport& AxesStopper::stop(StopKind kind) noexcept {
  if (report_.done) return report_;
  report_.done = true;
  report_.kind = kind;
  can_io::Cia402Master& master = cycle_.master();
  const nanoseconds period = master.options().cycle_period;
  // The longest way to `off`: every step of the path timing out, then disable voltage.
  nanoseconds longest{0};
  for (std::size_t i = 0; i < cycle_.axis_count(); ++i) {
    const can_io::Cia402Timeouts& t = master.timeouts(i);
    longest = std::max(longest, t.halt + t.disable_operation + t.quick_stop + 2 * t.shutdown);
  }
  const std::uint64_t max_cycles = static_cast<std::uint64_t>(longest / period) + 10;
  try {
    nanoseconds now = wait_();
    for (std::size_t i = 0; i < cycle_.axis_count(); ++i) {
      if (kind == StopKind::orderly) {
        master.shut_down(i, now);
      } else {
        master.disable(i, now);
      }
    }
    while (!master.all_off() && report_.cycles < max_cycles) {
      cycle_.cycle(now);
      if (after_cycle_) after_cycle_();
      ++report_.cycles;
      now = wait_();
    }
    cycle_.cycle(now);  // the final controlword goes out once more
  } catch (...) {
    // The pacing failed (the bus is gone): nothing more can reach the drives.
  }
  report_.all_off = master.all_off();
  for (std::size_t i = 0; i < cycle_.axis_count(); ++i) {
    const can_io::AxisPhase p = master.axis(i).phase;
    const bool unconfirmed =
        p != can_io::AxisPhase::off && p != can_io::AxisPhase::idle && p != can_io::AxisPhase::failed;
    if (master.shutdown_incomplete(i) || unconfirmed)
      report_.incomplete_nodes.push_back(cycle_.config().axes[i].node_id);
  }
  const EndNmt end = cycle_.config().end_nmt;
  if (end != EndNmt::none) {
    const auto command =
        end == EndNmt::stop ? can_io::NmtCommand::stop : can_io::NmtCommand::enter_pre_operational;
    for (const HostAxis& a : cycle_.config().axes) {
      std::error_code ec;
      channel_.send(can_io::encode_nmt({command, a.node_id}), ec);
    }
  }
  return report_;
}

void validate_program(const MoveProgram& program, const HostConfig& config) {
  constexpr double lo = std::numeric_limits<std::int32_t>::min();
  constexpr double hi = std::numeric_limits<std::int32_t>::max();
  std::set<std::uint8_t> seen;
  for (std::size_t p = 0; p < program.axes.size(); ++p) {
    const AxisProgram& ap = program.axes[p];
    const auto it = std::find_if(config.axes.begin(), config.axes.end(),
                                 [&](const HostAxis& a) { return a.node_id == ap.node_id; });
    if (it == config.axes.end())
      throw HostError(fmt::format("program: axes[{}].node_id: node {} is not in the configuration",
                                  p, ap.node_id));
    if (!seen.insert(ap.node_id).second)
      throw HostError(fmt::format("program: axes[{}].node_id: node {} is listed twice", p,
                                  ap.node_id));
    for (std::size_t k = 0; k < ap.moves.size(); ++k) {
      const double counts = std::round(ap.moves[k].to * it->counts_per_unit);
      if (counts >= lo && counts <= hi) continue;
      throw HostError(fmt::format(
          "program: axes[{}].moves[{}].to: {} is {} counts at {} counts per unit, outside the "
          "drive's INTEGER32 position range [{}, {}] (0x607A)",
          p, k, ap.moves[k].to, counts, it->counts_per_unit, lo, hi));
    }
  }
}

RunOutcome run_host(HostCycle& cycle, can_io::CanChannel& channel,
                    const std::optional<MoveProgram>& program, const CycleWait& wait,
                    const RunSettings& settings) {
  RunOutcome r;
  const std::size_t n = cycle.axis_count();
  r.fault_stopped.assign(n, false);
  r.heartbeat_lost_at_stop.assign(n, false);
  if (program) validate_program(*program, cycle.config());
  can_io::Cia402Master& master = cycle.master();
  const nanoseconds period = master.options().cycle_period;
  auto stage = [&](RunStage s) {
    if (settings.on_stage) settings.on_stage(s);
  };
  auto interrupted = [&] { return settings.interrupt && settings.interrupt->load(); };
  auto one_cycle = [&](nanoseconds now) {
    cycle.cycle(now);
    if (settings.after_cycle) settings.after_cycle();
  };

  AxesStopper stopper(cycle, channel, wait, settings.after_cycle);  // from here on, every way out stops the axes
  cycle.bring_up(wait());
  const std::uint64_t bring_up_cycles = static_cast<std::uint64_t>(settings.bring_up_limit / period);
  for (std::uint64_t k = 0; !interrupted() && !master.all_enabled(); ++k) {
    one_cycle(wait());
    stage(RunStage::bring_up);
    for (std::size_t i = 0; i < n; ++i) {
      const std::string why = master.bring_up_error(i);
      if (!why.empty()) r.bring_up_errors.push_back(why);
    }
    if (r.bring_up_errors.empty() && k >= bring_up_cycles)
      r.bring_up_errors.push_back(fmt::format("bring-up did not finish within {:.3g} s",
                                              std::chrono::duration<double>(settings.bring_up_limit).count()));
    if (!r.bring_up_errors.empty()) {
      r.bring_up_failed = true;
      r.stop = stopper.stop(StopKind::fault);
      return r;
    }
  }
  if (interrupted()) {
    r.interrupted = true;
    r.stop = stopper.stop(StopKind::orderly);
    return r;
  }
  stage(RunStage::enabled);
  if (program) {
    cycle.start_program(*program);
    stage(RunStage::program_start);
  }
  const std::uint64_t duration_cycles =
      settings.duration_s > 0 ? static_cast<std::uint64_t>(std::llround(settings.duration_s / 
                                                                         (static_cast<double>(period.count()) * 1e-9)))
                              : 0;
  while (!interrupted()) {
    one_cycle(wait());
    ++r.cycles;
    stage(RunStage::running);
    // A fault on one axis breaks a coordinated program: stop them all and end the run. No
    // axis is re-enabled by the host (a restart after a fault must be a deliberate act).
    if (!master.all_enabled()) {
      r.fault = true;
      r.fault_time_s = static_cast<double>(r.cycles) * static_cast<double>(period.count()) * 1e-9;
      for (std::size_t i = 0; i < n; ++i) {
        if (master.axis(i).enabled()) continue;
        r.fault_stopped[i] = true;
        r.heartbeat_lost_at_stop[i] = master.axis(i).heartbeat_lost;
      }
      break;
    }
    if (program && duration_cycles == 0 && cycle.program_finished()) break;
    if (duration_cycles > 0 && r.cycles >= duration_cycles) break;
  }
  r.interrupted = !r.fault && interrupted();
  if (!r.fault) stage(RunStage::ending);
  r.stop = stopper.stop(r.fault ? StopKind::fault : StopKind::orderly);
  return r;
}

}  // namespace autoshaper::host
