// autoshaper sensitivity: how the residual vibration of one or more shapers grows when the
// plant's frequency or damping is not the one they were designed for (Fig. 1 and 2 of the
// seed), as a table, CSV, JSON and a plot.
#include <cstdio>
#include <fstream>
#include <memory>

#include <fmt/format.h>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/tools/plot.hpp"
#include "autoshaper/tools/report.hpp"
#include "commands.hpp"

namespace autoshaper::cli {
namespace {

struct SensitivityOptions {
  std::vector<std::string> shapers{"zv", "zvd", "zvdd", "zvddd"};
  double frequency_hz = 0.0;
  double damping = 0.0;
  double plant_damping = 0.0;
  double from_ratio = 0.5;
  double to_ratio = 1.5;
  std::size_t points = 501;
  double tolerance = 0.05;
  double sample_period_s = 0.0;
  std::string csv;
  std::string plot;
  bool json = false;
};

struct Analysed {
  tools::ShaperReport report;
  std::vector<shaping::SensitivityPoint> curve;
  std::vector<double> damping_axis, v_over_damping;
  double dv_dratio = 0.0;  // ω_m dV/dω at the design point: (25), per unit of ratio
  double dv_dzeta = 0.0;
};

const char* kPalette[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
                          "#e377c2", "#17becf"};

int run_sensitivity(const SensitivityOptions& o, const CLI::App& cmd) {
  const shaping::Mode design = shaping::Mode::from_hz(require_positive("--frequency-hz", o.frequency_hz),
                                                      require_damping("--damping", o.damping));
  const double plant_zeta = cmd.count("--plant-damping") > 0
                                ? require_damping("--plant-damping", o.plant_damping)
                                : design.damping_ratio;
  require_positive("--from-ratio", o.from_ratio);
  require_positive("--to-ratio", o.to_ratio);
  if (o.to_ratio > 100.0) {
    throw UsageError(fmt::format("--to-ratio must be at most 100 (a band of 100 × the design frequency), got {}",
                                 o.to_ratio));
  }
  if (o.to_ratio <= o.from_ratio) {
    throw UsageError(fmt::format("--to-ratio ({}) must be above --from-ratio ({})", o.to_ratio, o.from_ratio));
  }
  if (o.points < 2 || o.points > 1000000) {
    throw UsageError(fmt::format("--points must be in 2..1000000, got {}", o.points));
  }
  if (!(o.tolerance > 0.0 && o.tolerance < 1.0)) {
    throw UsageError(fmt::format("--vibration-tolerance must be in (0, 1), got {}", o.tolerance));
  }
  if (o.shapers.empty()) throw UsageError("--shaper needs at least one shaper");
  if (!o.plot.empty() && !tools::is_plot_path(o.plot)) {
    throw UsageError(fmt::format("--plot: '{}' must end in .png or .svg", o.plot));
  }
  std::optional<double> period;
  if (cmd.count("--sample-period-s") > 0) period = require_sampled("--sample-period-s", o.sample_period_s, design);

  std::vector<Analysed> all;
  for (const std::string& name : o.shapers) {
    const shaping::ShaperType type = shaping::shaper_type_from_string(name);
    shaping::Shaper s = shaping::design_shaper(type, design, o.tolerance);
    if (period) s = shaping::discretize(s, *period, {.design_modes = {design}});
    Analysed a{tools::make_report(name, design, s, o.tolerance, period), {}, {}, {}, 0.0, 0.0};
    a.curve = shaping::sensitivity_curve(s, design.natural_frequency_rad_s, plant_zeta, o.from_ratio,
                                         o.to_ratio, o.points);
    const shaping::Mode plant{design.natural_frequency_rad_s, plant_zeta};
    a.dv_dratio = design.natural_frequency_rad_s * shaping::residual_vibration_domega(s, plant);
    a.dv_dzeta = shaping::residual_vibration_dzeta(s, plant);
    const double zeta_hi = std::min(0.95, std::max(0.2, 2.5 * design.damping_ratio));
    for (int i = 0; i <= 200; ++i) {
      const double z = zeta_hi * i / 200.0;
      a.damping_axis.push_back(z);
      a.v_over_damping.push_back(shaping::residual_vibration(s, {design.natural_frequency_rad_s, z}));
    }
    all.push_back(std::move(a));
  }

  // C and S (3)-(4) weigh each impulse by e^{ζωt_i}: for a damped plant far above the design
  // frequency they overflow a double while V (12), scaled by e^{-ζωt_N}, stays finite. JSON and
  // CSV would carry null or inf for them (exit 0): refused, saying where.
  if (o.json || !o.csv.empty()) {
    for (const Analysed& a : all) {
      for (const auto& p : a.curve) {
        if (std::isfinite(p.c) && std::isfinite(p.s)) continue;
        const double zwt = plant_zeta * p.frequency_ratio * design.natural_frequency_rad_s * a.report.shaper.duration_s();
        throw UsageError(fmt::format(
            "{}: C and S (the e^(ζωt)-weighted sums of (3)-(4)) overflow at frequency ratio {:.6g} with plant "
            "damping {:g} (ζω·t_N = {:.4g}; V stays finite): lower --to-ratio or --plant-damping for --json and --csv",
            a.report.kind, p.frequency_ratio, plant_zeta, zwt));
      }
    }
  }

  auto v_at = [&](const Analysed& a, double ratio) {
    return shaping::residual_vibration(a.report.shaper, {ratio * design.natural_frequency_rad_s, plant_zeta});
  };

  if (o.json) {
    nlohmann::json shapers = nlohmann::json::array();
    for (const Analysed& a : all) {
      nlohmann::json j = tools::to_json(a.report);
      nlohmann::json ratio = nlohmann::json::array(), v = nlohmann::json::array(),
                     c = nlohmann::json::array(), s = nlohmann::json::array();
      for (const auto& p : a.curve) {
        ratio.push_back(p.frequency_ratio);
        v.push_back(p.v);
        c.push_back(p.c);
        s.push_back(p.s);
      }
      j["curve"] = {{"frequency_ratio", ratio}, {"residual_vibration", v}, {"c", c}, {"s", s}};
      j["dv_dfrequency_ratio"] = a.dv_dratio;
      j["dv_ddamping_ratio"] = a.dv_dzeta;
      shapers.push_back(j);
    }
    std::puts(nlohmann::json({{"frequency_hz", design.frequency_hz()},
                              {"damping_ratio", design.damping_ratio},
                              {"plant_damping_ratio", plant_zeta},
                              {"shapers", shapers}})
                  .dump(2)
                  .c_str());
  } else {
    std::printf("Sensitivity at %.6g Hz, design damping %.4g, plant damping %.4g\n",
                design.frequency_hz(), design.damping_ratio, plant_zeta);
    std::printf("%-8s %4s %10s %17s %8s %8s %8s %8s %12s %10s\n", "shaper", "imp", "duration_s",
                fmt::format("band V<={:.3g}%", 100 * o.tolerance).c_str(), "V@0.7", "V@0.9", "V@1.1",
                "V@1.3", "ω_m·dV/dω", "dV/dζ");
    for (const Analysed& a : all) {
      const std::string band = a.report.band ? fmt::format("{:.4f}-{:.4f}", a.report.band->low_ratio,
                                                           a.report.band->high_ratio)
                                             : std::string("none");
      std::printf("%-8s %4zu %10.5f %17s %7.2f%% %7.2f%% %7.2f%% %7.2f%% %12.5f %10.5f\n",
                  a.report.kind.c_str(), a.report.shaper.size(), a.report.shaper.duration_s(),
                  band.c_str(), 100 * v_at(a, 0.7), 100 * v_at(a, 0.9), 100 * v_at(a, 1.1),
                  100 * v_at(a, 1.3), a.dv_dratio, a.dv_dzeta);
    }
  }

  if (!o.csv.empty()) {
    std::ofstream out(o.csv);
    if (!out) throw UsageError(fmt::format("--csv: cannot write '{}'", o.csv));
    out << "frequency_ratio";
    for (const Analysed& a : all) out << "," << a.report.kind << "_v," << a.report.kind << "_c," << a.report.kind << "_s";
    out << "\n";
    for (std::size_t i = 0; i < o.points; ++i) {
      out << fmt::format("{:.10g}", all.front().curve[i].frequency_ratio);
      for (const Analysed& a : all) {
        out << fmt::format(",{:.10g},{:.10g},{:.10g}", a.curve[i].v, a.curve[i].c, a.curve[i].s);
      }
      out << "\n";
    }
    if (!out) throw UsageError(fmt::format("--csv: error writing '{}'", o.csv));
  }

  if (!o.plot.empty()) {
    tools::Figure fig;
    fig.title = fmt::format("Sensitivity of shapers designed for {:.4g} Hz, ζ = {:.3g} (plant ζ = {:.3g})",
                            design.frequency_hz(), design.damping_ratio, plant_zeta);
    tools::Panel freq{"Residual vibration against frequency error (Fig. 1)", "ω_n / ω_m",
                      "V  [% of unshaped]", {}, 0.0, std::nullopt, o.from_ratio, o.to_ratio,
                      {100 * o.tolerance}, {1.0}, false};
    for (std::size_t k = 0; k < all.size(); ++k) {
      tools::Series s{fmt::format("{} ({:.3g} s)", all[k].report.kind, all[k].report.shaper.duration_s()),
                      {}, {}, "lines", kPalette[k % 8], 2.0, false};
      for (const auto& p : all[k].curve) {
        s.x.push_back(p.frequency_ratio);
        s.y.push_back(100 * p.v);
      }
      freq.series.push_back(std::move(s));
    }
    fig.panels.push_back(std::move(freq));
    if (all.size() == 1) {
      tools::Panel cs{fmt::format("C, S and V of the {} shaper (Fig. 2)", all[0].report.kind), "ω_n / ω_m",
                      "", {}, std::nullopt, std::nullopt, o.from_ratio, o.to_ratio, {0.0}, {1.0}, false};
      tools::Series c{"C (3)", {}, {}, "lines", "black", 1.5, false};
      tools::Series s{"S (4)", {}, {}, "lines", "black", 1.5, true};
      tools::Series v{"V (12)", {}, {}, "lines", "#d62728", 3.0, false};
      for (const auto& p : all[0].curve) {
        c.x.push_back(p.frequency_ratio);
        c.y.push_back(p.c);
        s.x.push_back(p.frequency_ratio);
        s.y.push_back(p.s);
        v.x.push_back(p.frequency_ratio);
        v.y.push_back(p.v);
      }
      cs.series = {std::move(c), std::move(s), std::move(v)};
      fig.panels.push_back(std::move(cs));
    }
    tools::Panel damp{"Residual vibration at ω_m against the plant's damping ratio", "plant ζ",
                      "V  [% of unshaped]", {}, 0.0, std::nullopt, 0.0, std::nullopt,
                      {100 * o.tolerance}, {design.damping_ratio}, false};
    for (std::size_t k = 0; k < all.size(); ++k) {
      tools::Series s{all[k].report.kind, all[k].damping_axis, {}, "lines", kPalette[k % 8], 2.0, false};
      for (double v : all[k].v_over_damping) s.y.push_back(100 * v);
      damp.series.push_back(std::move(s));
    }
    fig.panels.push_back(std::move(damp));
    tools::render(fig, o.plot);
    if (!o.json) std::printf("plot written to %s\n", o.plot.c_str());
  }
  return tools::kExitOk;
}

}  // namespace

void add_sensitivity_command(CLI::App& app, Runner& run) {
  auto o = std::make_shared<SensitivityOptions>();
  CLI::App* cmd = app.add_subcommand("sensitivity", "Residual vibration against modelling errors");
  cmd->add_option("--shaper", o->shapers, "Shapers to compare, comma-separated (zv,zvd,...)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--frequency-hz", o->frequency_hz, "Design frequency [Hz]")->required();
  cmd->add_option("--damping", o->damping, "Design damping ratio, 0 <= ζ < 1")->required();
  cmd->add_option("--plant-damping", o->plant_damping,
                  "Damping ratio of the plant the curves are drawn for (default: the design's)");
  cmd->add_option("--from-ratio", o->from_ratio, "Lowest ω_n/ω_m")->capture_default_str();
  cmd->add_option("--to-ratio", o->to_ratio, "Highest ω_n/ω_m")->capture_default_str();
  cmd->add_option("--points", o->points, "Points on each curve")->capture_default_str();
  cmd->add_option("--vibration-tolerance", o->tolerance, "Tolerance for EI shapers and bands")
      ->capture_default_str();
  cmd->add_option("--sample-period-s", o->sample_period_s, "Analyse the shapers on this cycle [s]");
  cmd->add_option("--csv", o->csv, "Write the curves as CSV to this file");
  cmd->add_option("--plot", o->plot, "Write a plot to this .png or .svg file");
  cmd->add_flag("--json", o->json, "Print JSON (curves included) instead of a table");
  cmd->callback([&run, o, cmd] { run = [o, cmd] { return run_sensitivity(*o, *cmd); }; });
}

}  // namespace autoshaper::cli
