// autoshaper design: one shaper for one mode, as a table or JSON.
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <memory>

#include <fmt/format.h>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/numerical_design.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/shaping/shortest_design.hpp"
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
  bool numeric = false;
  std::vector<std::string> constraints;
  int impulses = 0;
  bool negative_amplitudes = false;
  bool robust = false;
  double frequency_std_hz = 0.0;
  double damping_std = 0.0;
  double drift_margin = 0.05;
  double time_budget_s = 0.015;
};

int run_numeric(const DesignOptions& o, const CLI::App& cmd) {
  if (o.constraints.empty()) throw UsageError("--numeric needs at least one --constraints block");
  shaping::NumericalDesignOptions n;
  for (const std::string& spec : o.constraints) n.constraints.push_back(parse_constraint(spec));
  if (cmd.count("--impulses") > 0) {
    if (o.impulses < 2 || o.impulses > 12) throw UsageError(fmt::format("--impulses must be in 2..12, got {}", o.impulses));
    n.impulse_count = o.impulses;
  }
  if (o.negative_amplitudes) n.amplitude_lower_bound = -1.0;
  std::string error;
  if (!n.is_valid(&error)) throw UsageError(error);
  if (const auto refusal = shaping::numerical_design_refusal(n)) throw UsageError(fmt::format("--numeric: {}", *refusal));
  const shaping::NumericalDesignSummary summary = shaping::design_numerical(n);
  const shaping::Mode design = n.constraints.front().mode;
  shaping::Shaper shaper = summary.shaper;
  std::optional<double> period, rounded;
  if (cmd.count("--sample-period-s") > 0) {
    period = require_positive("--sample-period-s", o.sample_period_s);
    for (const auto& c : n.constraints) require_sampled("--sample-period-s", *period, c.mode);
    rounded = shaping::residual_vibration(shaping::round_to_samples(shaper, *period), design);
    std::vector<shaping::Mode> modes;
    for (const auto& c : n.constraints) modes.push_back(c.mode);
    shaper = shaping::discretize(shaper, *period, {.design_modes = modes});
  }
  const tools::ShaperReport report =
      tools::make_report("numeric", design, std::move(shaper), o.tolerance, period, rounded);
  if (o.json) {
    nlohmann::json j = tools::to_json(report);
    j["converged"] = summary.converged();
    j["constraint_violation"] = summary.constraint_violation;
    j["iterations"] = summary.iterations;
    j["message"] = summary.message;
    std::puts(j.dump(2).c_str());
  } else {
    std::fputs(tools::to_text(report).c_str(), stdout);
    std::printf("solver: %s\n", summary.brief_report().c_str());
  }
  if (!summary.converged()) {
    std::fprintf(stderr, "autoshaper design: the constraints could not be met: %s\n", summary.message.c_str());
    return tools::kExitBadInput;
  }
  return tools::kExitOk;
}

// --robust: what the plugin's redesign would choose for this estimate, and what it beat.
int run_robust(const DesignOptions& o, const CLI::App& cmd) {
  if (cmd.count("--frequency-hz") == 0) throw UsageError("--robust needs --frequency-hz");
  if (cmd.count("--damping") == 0) throw UsageError("--robust needs --damping");
  if (!(o.frequency_std_hz >= 0.0 && std::isfinite(o.frequency_std_hz)))
    throw UsageError(fmt::format("--frequency-std-hz must be finite and >= 0, got {}", o.frequency_std_hz));
  if (!(o.damping_std >= 0.0 && std::isfinite(o.damping_std)))
    throw UsageError(fmt::format("--damping-std must be finite and >= 0, got {}", o.damping_std));
  const shaping::Mode mode = shaping::Mode::from_hz(require_positive("--frequency-hz", o.frequency_hz),
                                                    require_damping("--damping", o.damping));
  const shaping::UncertainMode m{mode, 2.0 * std::numbers::pi * o.frequency_std_hz, o.damping_std};
  shaping::ShortestDesignOptions so;
  so.band.vibration_tolerance = o.tolerance;
  so.band.frequency_drift_margin = o.drift_margin;
  so.time_budget_s = o.time_budget_s < 0 ? std::numeric_limits<double>::infinity() : o.time_budget_s;
  so.amplitude_lower_bound = o.negative_amplitudes ? -0.5 : 0.0;
  so.evaluate_all = true;
  std::string error;
  if (!so.is_valid(&error)) throw UsageError(error);
  const shaping::ShortestDesign d = shaping::design_shortest_shaper(std::span(&m, 1), so);
  const shaping::ModeBand band = shaping::mode_band(m, so.band);
  const double period_s = 2.0 * std::numbers::pi / mode.damped_frequency_rad_s();
  auto periods = [&](double t) { return t / period_s; };
  if (o.json) {
    nlohmann::json j;
    j["frequency_hz"] = o.frequency_hz;
    j["frequency_std_hz"] = o.frequency_std_hz;
    j["damping_ratio"] = o.damping;
    j["damping_ratio_std"] = o.damping_std;
    j["drift_margin"] = o.drift_margin;
    j["vibration_tolerance"] = o.tolerance;
    j["band"] = {{"frequency_lo_hz", band.omega_lo_rad_s / (2 * std::numbers::pi)},
                 {"frequency_hi_hz", band.omega_hi_rad_s / (2 * std::numbers::pi)},
                 {"damping_ratio_lo", band.zeta_lo},
                 {"damping_ratio_hi", band.zeta_hi}};
    nlohmann::json impulses = nlohmann::json::array();
    for (const auto& p : d.shaper.impulses()) impulses.push_back({{"time_s", p.time_s}, {"amplitude", p.amplitude}});
    j["chosen"] = {{"family", d.family},
                   {"duration_s", d.shaper.duration_s()},
                   {"duration_periods", periods(d.shaper.duration_s())},
                   {"worst_vibration", d.worst_vibration},
                   {"meets_tolerance", d.meets_tolerance},
                   {"impulses", impulses}};
    j["ladder"] = {{"family", d.ladder.name()}, {"duration_s", d.ladder.shaper.duration_s()},
                   {"meets_tolerance", d.ladder.meets_tolerance}};
    nlohmann::json alts = nlohmann::json::array();
    for (const auto& c : d.candidates) {
      alts.push_back({{"family", c.family},
                      {"duration_s", std::isfinite(c.duration_s) ? nlohmann::json(c.duration_s) : nlohmann::json(nullptr)},
                      {"worst_vibration", std::isfinite(c.worst_vibration) ? nlohmann::json(c.worst_vibration) : nlohmann::json(nullptr)},
                      {"meets_tolerance", c.meets_tolerance},
                      {"note", c.note}});
    }
    j["alternatives"] = alts;
    j["design_time_s"] = d.elapsed_s;
    j["budget_exhausted"] = d.budget_exhausted;
    j["design_work"] = d.work;
    std::puts(j.dump(2).c_str());
  } else {
    std::printf("estimate %.6g Hz (σ %.3g Hz), ζ %.4g (σ %.3g), drift margin %.3g %%, tolerance %.3g %%\n",
                o.frequency_hz, o.frequency_std_hz, o.damping, o.damping_std, 100 * o.drift_margin,
                100 * o.tolerance);
    std::printf("band: %.6g - %.6g Hz, ζ %.4g - %.4g\n", band.omega_lo_rad_s / (2 * std::numbers::pi),
                band.omega_hi_rad_s / (2 * std::numbers::pi), band.zeta_lo, band.zeta_hi);
    std::printf("chosen: %s, %.6g s (%.3f damped periods), worst V %.3f %%%s\n", d.family.c_str(),
                d.shaper.duration_s(), periods(d.shaper.duration_s()), 100 * d.worst_vibration,
                d.meets_tolerance ? "" : (" -- NOT within tolerance: " + d.reason).c_str());
    for (const auto& p : d.shaper.impulses()) std::printf("  t %.6f s  A %.6f\n", p.time_s, p.amplitude);
    std::printf("alternatives (shortest meeting the tolerance first):\n");
    std::printf("  %-22s %12s %8s %9s  %s\n", "family", "duration_s", "periods", "worst_V_%", "");
    for (const auto& c : d.candidates) {
      std::printf("  %-22s %12.6g %8.3f %9.3f  %s%s\n", c.family.c_str(), c.duration_s, periods(c.duration_s),
                  100 * c.worst_vibration, c.meets_tolerance ? "meets" : "fails", c.note.empty() ? "" : (": " + c.note).c_str());
    }
    std::printf("ladder pick: %s, %.6g s (%.3f periods)\n", d.ladder.name().c_str(), d.ladder.shaper.duration_s(),
                periods(d.ladder.shaper.duration_s()));
    std::printf("design time: %.2f ms, work %.3g units%s\n", 1e3 * d.elapsed_s, static_cast<double>(d.work),
                d.budget_exhausted ? " (budget reached: the same on every machine)" : "");
  }
  return d.meets_tolerance ? tools::kExitOk : tools::kExitBadInput;
}

int run_design(const DesignOptions& o, const CLI::App& cmd) {
  if (o.robust) return run_robust(o, cmd);
  if (o.numeric) return run_numeric(o, cmd);
  if (!o.constraints.empty()) throw UsageError("--constraints goes with --numeric");
  // The shaper's name first: "--shaper ," said "--frequency-hz is required".
  const shaping::ShaperType type = shaping::shaper_type_from_string(o.shaper);
  if (cmd.count("--frequency-hz") == 0) throw UsageError("--frequency-hz is required");
  if (cmd.count("--damping") == 0) throw UsageError("--damping is required");
  const shaping::Mode mode = shaping::Mode::from_hz(require_positive("--frequency-hz", o.frequency_hz),
                                                    require_damping("--damping", o.damping));
  if (!(o.tolerance > 0.0 && o.tolerance < 1.0)) {
    throw UsageError(fmt::format("--vibration-tolerance must be in (0, 1), got {}", o.tolerance));
  }
  shaping::Shaper shaper = shaping::design_shaper(type, mode, o.tolerance);
  std::optional<double> period, rounded;
  if (cmd.count("--sample-period-s") > 0) {
    period = require_sampled("--sample-period-s", o.sample_period_s, mode);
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
  CLI::App* cmd = app.add_subcommand("design", "Design a shaper: closed form for one mode, or --numeric");
  cmd->add_option("--shaper", o->shaper, "zv, zvd, zvdd, zvddd, mzv, ei, 2hei, 3hei")
      ->capture_default_str();
  cmd->add_option("--frequency-hz", o->frequency_hz, "Natural frequency of the mode [Hz] (required)");
  cmd->add_option("--damping", o->damping, "Damping ratio of the mode, 0 <= ζ < 1 (required)");
  cmd->add_option("--vibration-tolerance", o->tolerance,
                  "Tolerance for the EI family and for the reported band (fraction)")
      ->capture_default_str();
  cmd->add_option("--sample-period-s", o->sample_period_s,
                  "Servo cycle period: put the impulses on this grid [s]");
  cmd->add_flag("--json", o->json, "Print JSON instead of a table");
  cmd->add_flag("--numeric", o->numeric, "Numerical design (Ceres) from --constraints blocks");
  cmd->add_option("--constraints", o->constraints,
                  "With --numeric, one block per mode: zero-derivatives:F_HZ,ZETA,P | "
                  "zero-vibration-derivatives:F_HZ,ZETA,P | "
                  "insensitivity:F_HZ,ZETA,LO_RATIO,HI_RATIO,V_TOL[,ZETA_LO,ZETA_HI]");
  cmd->add_option("--impulses", o->impulses, "With --numeric: number of impulses (default: automatic)");
  cmd->add_flag("--negative-amplitudes", o->negative_amplitudes,
                "With --numeric: allow amplitudes down to -1 (shorter, harder on the drive)");
  cmd->add_flag("--robust", o->robust,
                "The plugin's redesign: the shortest shaper of any family for the estimate's band, "
                "with the alternatives it beat");
  cmd->add_option("--frequency-std-hz", o->frequency_std_hz, "With --robust: σ of the frequency [Hz]")
      ->capture_default_str();
  cmd->add_option("--damping-std", o->damping_std, "With --robust: σ of the damping ratio")
      ->capture_default_str();
  cmd->add_option("--drift-margin", o->drift_margin,
                  "With --robust: relative widening of the band (its half-width: the root of (3σ)² + (margin × f)²)")
      ->capture_default_str();
  cmd->add_option("--time-budget-s", o->time_budget_s,
                  "With --robust: budget of the numerical designs [s of the reference machine, counted as work, as the plugin's redesign.time_budget_s]; negative: unlimited")
      ->capture_default_str();
  cmd->callback([&run, o, cmd] { run = [o, cmd] { return run_design(*o, *cmd); }; });
}

}  // namespace autoshaper::cli
