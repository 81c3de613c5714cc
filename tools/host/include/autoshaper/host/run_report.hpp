// What a host run achieved, per axis and as a whole: the exit code and the summary lines of
// `autoshaper host` come from here (docs/host.md, "Exit codes"), so that a run in which the
// plugin never saw usable data does not end with "done" and 0.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace autoshaper::host {

// The exit code of a finished run in which the tuning could not work (tools::kExitNoFeedback).
inline constexpr int kRunExitNoFeedback = 5;

// How an axis ended.
enum class AxisEnd {
  finished,             // the program (or --duration) ran to its end; then the host stopped it
  stopped_by_fault,     // the master stopped it (heartbeat, EMCY, missing TPDOs, bus-off...)
  stopped_with_others,  // the host stopped it because the master stopped another axis
  interrupted,          // Ctrl-C / SIGTERM
  not_started,          // bring-up failed or never finished
};
std::string_view to_string(AxisEnd end) noexcept;  // "finished", "stopped by a fault", ...

struct AxisRunInput {
  AxisEnd end = AxisEnd::finished;
  std::uint64_t cycles = 0;        // enabled cycles
  std::uint64_t measurements = 0;  // positions handed to the plugin
  bool tuning = true;              // the plugin's mode is auto or recommend
  bool moved = false;              // the program moved this axis
  std::uint64_t identified_moves = 0;
  std::uint64_t judged_moves = 0;  // identified + unidentified
};

struct AxisRunReport {
  AxisEnd end = AxisEnd::finished;
  double missing_feedback_share = 0.0;  // enabled cycles whose SYNC got no position
  bool feedback_missing = false;        // ... above the configured share
  bool never_identified = false;        // a tuning axis that moved, never identified
  std::string summary;  // "finished; feedback 99.8 % of cycles; 7 of 9 moves identified"
};

struct RunReport {
  std::vector<AxisRunReport> axes;
  int exit_code = 0;    // tools::kExit*
  std::string verdict;  // one line: "done", "fault: ...", "done, but ...: exit 5"
};

// fault / interrupted / bring-up failures keep their codes (4, 0, 1); a finished run is 5 when
// any axis's feedback was missing beyond max_missing_share or a tuning axis that moved was
// never identified.
RunReport assess_run(const std::vector<AxisRunInput>& axes, double max_missing_share,
                     int base_exit_code);

// The plugin's event lines (JSON, `time_s` since each axis's first sample, `time_ns` on the
// host's clock) put on the host's time base: time_s = (time_ns - t0) s, the plugin's own value
// kept as `axis_time_s`. Lines without time_ns get `now`'s. Lines that do not parse pass as
// they are.
std::string rebase_plugin_events(const std::string& lines, std::chrono::nanoseconds t0,
                                 std::chrono::nanoseconds now);

}  // namespace autoshaper::host
