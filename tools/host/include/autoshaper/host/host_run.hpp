// A whole run of the reference host over any channel: bring-up, the move program, the end;
// and the one owner of "stop every axis" (AxesStopper), reached from the end of every run,
// from a fault, and from any exception after bring-up started (its destructor).
//
//   HostCycle cycle(config, channel, &plugin);
//   RunOutcome r = run_host(cycle, channel, program, [&] { wait(); return now(); }, settings);
//
// The stop: at the orderly end of a run (program done, duration over, Ctrl-C) every enabled
// axis is halted with its target held, then disable operation (0x07) and shutdown (0x06);
// after a fault or an error, quick stop (0x02) then disable voltage (0x00). Then NMT as
// configured (host.end_nmt). The cycles go on (SYNC, RPDOs) until every drive confirmed or
// its timeouts ran out.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/program.hpp"

namespace autoshaper::host {

// Waits for the next cycle slot and returns the time to pass to HostCycle::cycle().
using CycleWait = std::function<std::chrono::nanoseconds()>;

enum class StopKind : std::uint8_t { orderly, fault };

struct StopReport {
  bool done = false;       // stop() ran
  StopKind kind = StopKind::orderly;
  bool all_off = false;    // every drive confirmed (or had never been driven)
  std::uint64_t cycles = 0;
  std::vector<std::uint8_t> incomplete_nodes;  // a step timed out (fell back to 0x00)
};

class AxesStopper {
 public:
  // after_cycle (may be empty) runs after each of the stop's cycles, e.g. to drain events.
  AxesStopper(HostCycle& cycle, can_io::CanChannel& channel, CycleWait wait,
              std::function<void()> after_cycle = {});
  // An exception unwinding through the run: the fault path (never throws).
  ~AxesStopper();
  AxesStopper(const AxesStopper&) = delete;
  AxesStopper& operator=(const AxesStopper&) = delete;

  // Stops every axis (see the header) and sends the configured NMT command. The first call
  // does it; later calls return the same report.
  const StopReport& stop(StopKind kind) noexcept;
  const StopReport& report() const { return report_; }

 private:
  HostCycle& cycle_;
  can_io::CanChannel& channel_;
  CycleWait wait_;
  std::function<void()> after_cycle_;
  StopReport report_;
};

enum class RunStage : std::uint8_t {
  bring_up,       // each cycle of the bring-up
  enabled,        // every axis enabled, before the program starts
  program_start,  // the program planned
  running,        // each cycle of the run
  ending,         // the run's end reached, before the stop
};

struct RunSettings {
  double duration_s = 0.0;  // > 0: end after this long; else at the program's end (or never)
  std::chrono::nanoseconds bring_up_limit = std::chrono::seconds(10);  // in cycle time
  const std::atomic<bool>* interrupt = nullptr;  // Ctrl-C: end the run (orderly)
  std::function<void()> after_cycle;           // e.g. hand the master's events on
  std::function<void(RunStage)> on_stage;      // tests inject failures here (may throw)
};

struct RunOutcome {
  bool bring_up_failed = false;
  std::vector<std::string> bring_up_errors;  // one line per failed axis, or the time limit
  bool fault = false;                        // the master stopped an axis while running
  bool interrupted = false;
  std::vector<bool> fault_stopped;           // per axis: stopped by the master
  std::vector<bool> heartbeat_lost_at_stop;
  double fault_time_s = 0.0;                 // since the run started
  std::uint64_t cycles = 0;                  // cycles of the run (after bring-up)
  StopReport stop;
};

// Checks the program against the configuration before anything is sent: every program
// axis's node is configured and listed once, and every move's end lies inside the drive's
// INTEGER32 position range at the axis's counts_per_unit. Throws HostError naming the field.
void validate_program(const MoveProgram& program, const HostConfig& config);

// The run (see the header). A failed bring-up, a fault and Ctrl-C end it with every axis
// stopped; an exception (a throwing on_stage, or HostCycle::start_program) stops every
// axis (fault path) before it leaves.
RunOutcome run_host(HostCycle& cycle, can_io::CanChannel& channel,
                    const std::optional<MoveProgram>& program, const CycleWait& wait,
                    const RunSettings& settings);

}  // namespace autoshaper::host
