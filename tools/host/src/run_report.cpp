#include "autoshaper/host/run_report.hpp"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

namespace autoshaper::host {

std::string_view to_string(AxisEnd end) noexcept {
  switch (end) {
    case AxisEnd::finished:
      return "finished";
    case AxisEnd::stopped_by_fault:
      return "stopped by a fault";
    case AxisEnd::stopped_with_others:
      return "stopped by another axis's fault";
    case AxisEnd::interrupted:
      return "interrupted";
    case AxisEnd::not_started:
      return "not started";
  }
  return "?";
}

RunReport assess_run(const std::vector<AxisRunInput>& axes, double max_missing_share,
                     int base_exit_code) {
  RunReport r;
  r.exit_code = base_exit_code;
  std::string why;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const AxisRunInput& in = axes[i];
    AxisRunReport a;
    a.end = in.end;
    if (in.cycles > 0) {
      const std::uint64_t missing = in.cycles > in.measurements ? in.cycles - in.measurements : 0;
      a.missing_feedback_share = static_cast<double>(missing) / static_cast<double>(in.cycles);
    }
    a.feedback_missing = in.cycles > 0 && a.missing_feedback_share > max_missing_share;
    a.never_identified = in.tuning && in.moved && in.identified_moves == 0;
    a.summary = fmt::format(
        "{}; position feedback in {:.1f} % of {} cycles{}", to_string(in.end),
        100.0 * (1.0 - a.missing_feedback_share), in.cycles,
        a.feedback_missing ? fmt::format(" (missing beyond {:.1f} %)", 100.0 * max_missing_share)
                           : "");
    if (in.tuning)
      a.summary += fmt::format("; {} of {} moves identified{}", in.identified_moves,
                               in.judged_moves, a.never_identified ? " (never identified)" : "");
    if (a.feedback_missing)
      why += fmt::format(
          "{}axis {}: position feedback missing in {:.1f} % of its cycles (limit {:.1f} %)",
          why.empty() ? "" : "; ", i + 1, 100.0 * a.missing_feedback_share,
          100.0 * max_missing_share);
    if (a.never_identified)
      why +=
          fmt::format("{}axis {}: the plugin never identified it", why.empty() ? "" : "; ", i + 1);
    r.axes.push_back(std::move(a));
  }
  if (base_exit_code == 0 && !why.empty()) {
    r.exit_code = kRunExitNoFeedback;
    r.verdict = fmt::format("done, but the tuning could not work: {} (exit {})", why, r.exit_code);
  } else if (base_exit_code == 0) {
    r.verdict = "done";
  } else {
    r.verdict = why.empty() ? fmt::format("exit {}", base_exit_code)
                            : fmt::format("exit {}; also: {}", base_exit_code, why);
  }
  return r;
}

std::string rebase_plugin_events(const std::string& lines, std::chrono::nanoseconds t0,
                                 std::chrono::nanoseconds now) {
  std::string out;
  std::size_t start = 0;
  while (start < lines.size()) {
    std::size_t end = lines.find('\n', start);
    if (end == std::string::npos) end = lines.size();
    const std::string line = lines.substr(start, end - start);
    start = end + 1;
    if (line.empty()) continue;
    nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) {
      out += line + "\n";
      continue;
    }
    std::int64_t ns = now.count();
    if (j.contains("time_ns") && j["time_ns"].is_number_integer())
      ns = j["time_ns"].get<std::int64_t>();
    if (j.contains("time_s")) j["axis_time_s"] = j["time_s"];
    j["time_s"] = static_cast<double>(ns - t0.count()) * 1e-9;
    out += j.dump() + "\n";
  }
  return out;
}

}  // namespace autoshaper::host
