#include "autoshaper/plugin/redesign.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <numbers>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/robust_design.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::plugin {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// Design (c) and EI aim at tolerance × (1 - this): room for placing the impulses on the cycle.
constexpr double kCycleMargin = 0.005;

// "nonlinear mode: frequency spans 4.0-4.3 Hz over the window, beyond the shapers'
// insensitivity: " for each amplitude-dependent mode, as the start of a refusal's detail.
std::string nonlinear_note(std::span<const identification::ModeEstimate> modes) {
  std::string note;
  for (const auto& m : modes)
    if (m.amplitude_dependent)
      note += fmt::format("nonlinear mode: frequency spans {:.3g}-{:.3g} Hz over the window, "
                          "beyond the shapers' insensitivity: ",
                          m.band_lo_hz, m.band_hi_hz);
  return note;
}

shaping::DiscreteShaper discretize_for(const shaping::Shaper& shaper, double cycle_period_s,
                                       std::span<const shaping::Mode> modes) {
  shaping::DiscretizationOptions o;
  o.design_modes.assign(modes.begin(), modes.end());
  return shaping::DiscreteShaper(shaper, cycle_period_s, o);
}

// "insensitivity@4.2Hz", "zvd@4Hz*ei@11Hz" (a convolution: one family per mode), or
// "joint-insensitivity@4Hz+11Hz" (one design for all modes).
std::string describe(const std::string& family,
                     std::span<const identification::ModeEstimate> modes) {
  std::vector<std::string> parts;
  for (std::size_t start = 0;;) {
    const std::size_t star = family.find('*', start);
    parts.push_back(family.substr(start, star - start));
    if (star == std::string::npos) break;
    start = star + 1;
  }
  std::string out;
  if (parts.size() == modes.size()) {
    for (std::size_t i = 0; i < modes.size(); ++i)
      out += fmt::format("{}{}@{:.4g}Hz", i ? "*" : "", parts[i], modes[i].frequency_hz);
    return out;
  }
  out = family + "@";
  for (std::size_t i = 0; i < modes.size(); ++i)
    out += fmt::format("{}{:.4g}Hz", i ? "+" : "", modes[i].frequency_hz);
  return out;
}

}  // namespace

std::vector<std::size_t> pair_with_previous(std::span<const identification::ModeEstimate> modes,
                                            std::span<const shaping::Mode> previous) {
  struct Pair {
    double distance;
    std::size_t mode, prev;
  };
  std::vector<Pair> pairs;
  pairs.reserve(modes.size() * previous.size());
  for (std::size_t i = 0; i < modes.size(); ++i)
    for (std::size_t j = 0; j < previous.size(); ++j)
      pairs.push_back({std::abs(std::log(modes[i].frequency_hz / previous[j].frequency_hz())), i, j});
  // Closest first; ties by index, so the pairing does not depend on the sort's whims.
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    if (a.distance != b.distance) return a.distance < b.distance;
    return a.mode != b.mode ? a.mode < b.mode : a.prev < b.prev;
  });
  std::vector<std::size_t> partner(modes.size(), kNoPartner);
  std::vector<bool> taken(previous.size(), false);
  for (const Pair& p : pairs) {
    if (partner[p.mode] != kNoPartner || taken[p.prev] || !std::isfinite(p.distance)) continue;
    partner[p.mode] = p.prev;
    taken[p.prev] = true;
  }
  return partner;
}

double design_frequency_std_hz(const identification::ModeEstimate& e) {
  if (!e.amplitude_dependent) return e.frequency_std_hz;
  // The band is of damped frequencies; the design works in undamped ones.
  const double bz = std::sqrt(std::max(1.0 - e.damping_ratio * e.damping_ratio, 1e-12));
  const double lo = (e.band_lo_hz - 3.0 * e.band_lo_std_hz) / bz;
  const double hi = (e.band_hi_hz + 3.0 * e.band_hi_std_hz) / bz;
  const double half = std::max(hi - e.frequency_hz, e.frequency_hz - lo);
  return std::max(e.frequency_std_hz, half / 3.0);
}

shaping::UncertainMode uncertain_mode(const identification::ModeEstimate& e) {
  return {shaping::Mode::from_hz(e.frequency_hz, e.damping_ratio), kTwoPi * design_frequency_std_hz(e),
          e.damping_ratio_std, !(e.amplitude_dependent || e.position_dependent)};
}

UncertaintyBand uncertainty_band(const identification::ModeEstimate& e, double drift_margin) {
  const double w = kTwoPi * e.frequency_hz;
  shaping::RobustDesignOptions o;
  o.sigma_multiplier = 3.0;
  o.frequency_drift_margin = drift_margin;
  const double dw = shaping::frequency_half_width_rad_s(uncertain_mode(e), o);
  UncertaintyBand b;
  b.omega_lo_rad_s = std::max(1e-3 * w, w - dw);
  b.omega_hi_rad_s = w + dw;
  b.zeta_lo = std::max(0.0, e.damping_ratio - 3.0 * e.damping_ratio_std);
  b.zeta_hi = std::min(0.99, e.damping_ratio + 3.0 * e.damping_ratio_std);
  return b;
}

double worst_vibration(const shaping::Shaper& shaper,
                       std::span<const identification::ModeEstimate> modes, double drift_margin) {
  double worst = 0.0;
  for (const auto& m : modes) {
    const UncertaintyBand b = uncertainty_band(m, drift_margin);
    worst = std::max(worst, shaping::worst_residual_vibration(shaper, b.omega_lo_rad_s,
                                                              b.omega_hi_rad_s, b.zeta_lo,
                                                              b.zeta_hi, 101, 5)
                                .v);
  }
  return worst;
}

shaping::DiscreteShaper discretize_configured(const shaping::Shaper& shaper,
                                              double cycle_period_s) {
  if (shaper.size() <= 1) return shaping::DiscreteShaper();
  shaping::DiscretizationOptions o;
  o.derivative_order = 0;  // no design mode known: keep ΣA and the centroid (linear split)
  return shaping::DiscreteShaper(shaper, cycle_period_s, o);
}

DesignOutcome design_shaper(std::span<const identification::ModeEstimate> modes,
                            const AxisConfig& config, double cycle_period_s,
                            std::span<const shaping::Mode> previous,
                            const RedesignContext& context) {
  DesignOutcome out;
  const double drift = context.drift_margin.value_or(config.drift_margin);
  const Bounds& bounds = config.bounds;
  std::vector<identification::ModeEstimate> shaped;
  for (const auto& m : modes) {
    if (m.frequency_hz >= bounds.frequency_min_hz && m.frequency_hz <= bounds.frequency_max_hz)
      shaped.push_back(m);
    else
      out.detail += fmt::format("{}mode at {:.4g} Hz outside [{}, {}] Hz not shaped",
                                out.detail.empty() ? "" : "; ", m.frequency_hz,
                                bounds.frequency_min_hz, bounds.frequency_max_hz);
  }
  if (shaped.empty()) {
    out.reason = "frequency_out_of_bounds";
    if (out.detail.empty()) out.detail = "no mode to shape";
    return out;
  }
  // Largest change at once: each estimate against the design mode of the shaper in use it
  // pairs with. An estimate left without a partner is a mode the shaper did not know (one that
  // the vibration of a stronger mode had hidden): new, not a change.
  if (!previous.empty()) {
    const std::vector<std::size_t> partner = pair_with_previous(shaped, previous);
    for (std::size_t i = 0; i < shaped.size(); ++i) {
      if (partner[i] == kNoPartner) continue;
      const double before = previous[partner[i]].frequency_hz();
      const double change = std::abs(shaped[i].frequency_hz / before - 1.0);
      if (change > bounds.max_change_ratio) {
        out.reason = "change_too_large";
        out.detail = fmt::format("{:.4g} Hz is {:.1f} % from the shaper's {:.4g} Hz, limit {:.1f} %",
                                 shaped[i].frequency_hz, 100.0 * change, before,
                                 100.0 * bounds.max_change_ratio);
        return out;
      }
    }
  }
  const double fs = 1.0 / cycle_period_s;
  std::vector<shaping::Shaper> parts;
  std::vector<shaping::Mode> design_modes;
  std::string description;
  try {
    for (const auto& m : shaped) {
      if (m.frequency_hz >= 0.45 * fs) {
        out.reason = "frequency_out_of_bounds";
        out.detail = fmt::format("{:.4g} Hz is above 0.45 × the cycle rate ({:.4g} Hz)",
                                 m.frequency_hz, fs);
        return out;
      }
    }
    // The choice per mode is the shaping module's robust design (shortest ZV-D^n whose worst
    // V over the band stays under the tolerance, convolved over the modes).
    std::vector<shaping::UncertainMode> uncertain;
    for (const auto& m : shaped) {
      uncertain.push_back(uncertain_mode(m));
      design_modes.push_back(uncertain.back().estimate);
    }
    shaping::RobustDesignOptions ro;
    ro.vibration_tolerance = config.tolerance;
    ro.sigma_multiplier = 3.0;
    ro.frequency_drift_margin = drift;
    ro.max_derivatives = 3;
    ro.max_duration_s = bounds.duration_max_s;
    if (config.redesign.search == RedesignSearch::shortest) {
      shaping::ShortestDesignOptions so;
      so.band = ro;
      // Exactly the band: the tuner keeps the shaper while the estimates move by their noise
      // (AxisTuner::redesign), so no slack beyond it is needed against churn.
      so.design_margin = kCycleMargin;
      so.time_budget_s = config.redesign.time_budget_s;
      so.amplitude_lower_bound = config.redesign.negative_amplitudes ? -0.5 : 0.0;
      std::optional<shaping::ShortestDesign> shortest;
      try {
        shortest = shaping::design_shortest_shaper(uncertain, so, context.cache);
      } catch (const shaping::InvalidArgument&) {
        // Even ZV is too long: the ladder below says so in its words.
      }
      if (shortest) {
        auto alternatives_of = [&] {
          std::vector<DesignAlternative> alternatives;
          for (const shaping::DesignCandidate& c : shortest->candidates)
            alternatives.push_back({c.family, c.duration_s, c.worst_vibration, c.meets_tolerance, c.note});
          return alternatives;
        };
        // The shortest candidate that still meets the tolerance on the cycle.
        for (shaping::DesignCandidate& c : shortest->candidates) {
          shaping::check_candidate(c, shortest->bands, so);
          if (!c.meets_tolerance || c.duration_s > bounds.duration_max_s) continue;
          shaping::DiscreteShaper discrete = discretize_for(*c.shaper, cycle_period_s, design_modes);
          const double v = worst_vibration(discrete.as_shaper(), shaped, drift);
          if (v > config.tolerance) continue;
          out.design = Design{*c.shaper, std::move(discrete), design_modes,
                              describe(c.family, shaped), c.family, v, alternatives_of(),
                              shortest->elapsed_s, shortest->budget_exhausted};
          return out;
        }
      }
    }
    shaping::RobustDesign robust;
    try {
      robust = shaping::design_robust_shaper(uncertain, ro);
    } catch (const shaping::InvalidArgument& e) {
      out.reason = "too_long";
      out.detail = nonlinear_note(shaped) + e.what();
      return out;
    }
    if (!robust.meets_tolerance) {
      out.reason = "no_shaper_within_tolerance";
      out.detail = nonlinear_note(shaped) + robust.reason;
      return out;
    }
    static constexpr const char* kNames[] = {"zv", "zvd", "zvdd", "zvddd"};
    for (std::size_t i = 0; i < shaped.size(); ++i)
      description += fmt::format("{}{}@{:.4g}Hz", description.empty() ? "" : "*",
                                 kNames[std::clamp(robust.derivatives[i], 0, 3)],
                                 shaped[i].frequency_hz);
    parts.push_back(robust.shaper);
    shaping::Shaper combined = shaping::convolve_all(parts);
    if (combined.duration_s() > bounds.duration_max_s) {
      out.reason = "too_long";
      out.detail = fmt::format("{} lasts {:.4g} s > duration_max_s {} s", description,
                               combined.duration_s(), bounds.duration_max_s);
      return out;
    }
    shaping::DiscreteShaper discrete = discretize_for(combined, cycle_period_s, design_modes);
    const double v = worst_vibration(discrete.as_shaper(), shaped, drift);
    if (v > config.tolerance) {
      out.reason = "no_shaper_within_tolerance";
      out.detail = fmt::format("{} on the cycle leaves {:.1f} % > {:.1f} %", description,
                               100.0 * v, 100.0 * config.tolerance);
      return out;
    }
    out.design = Design{std::move(combined), std::move(discrete), std::move(design_modes),
                        description, robust.name(), v, {}, 0.0, false};
  } catch (const std::exception& e) {
    out.reason = "discretization_failed";
    out.detail = e.what();
  }
  return out;
}

}  // namespace autoshaper::plugin
