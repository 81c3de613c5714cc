// autoshaper design: one shaper for one mode, as a table or JSON.
#include <cstdio>
#include <memory>

#include <fmt/format.h>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

struct DesignOptions {
  std::string shaper = "zvd";
  double frequency_hz = 0.0;
  double damping = 0.0;
  double tolerance = 0.05;
  double sample_period_s = 0.0;
  bool json = false;
};

int run_design(const DesignOptions& o, const CLI::App& cmd) {
  const shaping::ShaperType type = shaping::shaper_type_from_string(o.shaper);
  const shaping::Mode mode = shaping::Mode::from_hz(require_positive("--frequency-hz", o.frequency_hz),
                                                    require_damping("--damping", o.damping));
  if (!(o.tolerance > 0.0 && o.tolerance < 1.0)) {
    throw UsageError(fmt::format("--vibration-tolerance must be in (0, 1), got {}", o.tolerance));
  }
  shaping::Shaper shaper = shaping::design_shaper(type, mode, o.tolerance);
  std::optional<double> period, rounded;
  if (cmd.count("--sample-period-s") > 0) {
    period = require_positive("--sample-period-s", o.sample_period_s);
    rounded = shaping::residual_vibration(shaping::round_to_samples(shaper, *period), mode);
    shaper = shaping::discretize(shaper, *period, {.design_modes = {mode}});
  }
  const tools::ShaperReport report = tools::make_report(std::string(shaping::to_string(type)), mode,
                                                        std::move(shaper), o.tolerance, period, rounded);
  if (o.json) {
    std::puts(tools::to_json(report).dump(2).c_str());
  } else {
    std::fputs(tools::to_text(report).c_str(), stdout);
  }
  return tools::kExitOk;
}

}  // namespace

void add_design_command(CLI::App& app, Runner& run) {
  auto o = std::make_shared<DesignOptions>();
  CLI::App* cmd = app.add_subcommand("design", "Design a shaper for one mode (closed form)");
  cmd->add_option("--shaper", o->shaper, "zv, zvd, zvdd, zvddd, mzv, ei, 2hei, 3hei")
      ->capture_default_str();
  cmd->add_option("--frequency-hz", o->frequency_hz, "Natural frequency of the mode [Hz]")->required();
  cmd->add_option("--damping", o->damping, "Damping ratio of the mode, 0 <= ζ < 1")->required();
  cmd->add_option("--vibration-tolerance", o->tolerance,
                  "Tolerance for the EI family and for the reported band (fraction)")
      ->capture_default_str();
  cmd->add_option("--sample-period-s", o->sample_period_s,
                  "Servo cycle period: put the impulses on this grid [s]");
  cmd->add_flag("--json", o->json, "Print JSON instead of a table");
  cmd->callback([&run, o, cmd] { run = [o, cmd] { return run_design(*o, *cmd); }; });
}

}  // namespace autoshaper::cli
