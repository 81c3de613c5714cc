// What the commands print: shaper reports as JSON (snake_case keys with units) and as text.
#pragma once

#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::tools {

// Documented exit codes of the autoshaper command.
enum ExitCode : int {
  kExitOk = 0,
  kExitInternal = 1,       // a bug or an environment failure (e.g. gnuplot missing)
  kExitBadInput = 2,       // a bad flag, value, file or line
  kExitNoConfidence = 3,   // identify: the data support no confident estimate
  kExitAxesStopped = 4,    // host: the CiA 402 master stopped an axis (heartbeat, EMCY, ...)
  // host: the program completed but the tuning could not work: an axis went without position
  // feedback in more than host.max_missing_feedback_share of its cycles, or an auto /
  // recommend axis that moved was never identified.
  kExitNoFeedback = 5,
};

// `text` safe to print on a terminal: control characters (ESC, BEL, CR, ...; C1 controls
// in UTF-8 too) shown as \xNN, so an interface name or a CSV header from a file cannot move
// the cursor, retitle the window or ring the bell. Newlines stay when keep_newlines.
std::string printable(std::string_view text, bool keep_newlines = true);

struct ShaperReport {
  std::string kind;                   // "zvd", "ei", "numeric", ...
  shaping::Mode design;               // the mode it was designed for
  shaping::Shaper shaper;             // as applied (discretized when a sample period is given)
  std::optional<double> sample_period_s;
  double residual_vibration = 0.0;    // V at the design mode, of `shaper`
  std::optional<double> rounded_residual_vibration;  // plain rounding, for comparison
  std::optional<shaping::InsensitivityBand> band;    // V <= tolerance around ω_m
  double vibration_tolerance = 0.05;
};

// Builds the report of `shaper` designed for `design` (band at `tolerance`).
ShaperReport make_report(std::string kind, const shaping::Mode& design, shaping::Shaper shaper,
                         double tolerance, std::optional<double> sample_period_s = std::nullopt,
                         std::optional<double> rounded_residual = std::nullopt);

// {"shaper", "frequency_hz", "damping_ratio", "impulses": [{"time_s", "amplitude"}],
//  "duration_s", "residual_vibration", ...}
nlohmann::json to_json(const ShaperReport& report);

// A readable table.
std::string to_text(const ShaperReport& report);

}  // namespace autoshaper::tools
