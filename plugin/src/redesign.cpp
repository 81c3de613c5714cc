#include "autoshaper/plugin/redesign.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <numbers>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::plugin {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

shaping::DiscreteShaper discretize_for(const shaping::Shaper& shaper, double cycle_period_s,
                                       std::span<const shaping::Mode> modes) {
  shaping::DiscretizationOptions o;
  o.design_modes.assign(modes.begin(), modes.end());
  return shaping::DiscreteShaper(shaper, cycle_period_s, o);
}

}  // namespace

UncertaintyBand uncertainty_band(const identification::ModeEstimate& e, double drift_margin) {
  const double w = kTwoPi * e.frequency_hz;
  const double sw = kTwoPi * e.frequency_std_hz;
  UncertaintyBand b;
  b.omega_lo_rad_s = std::max(1e-3 * w, w * (1.0 - drift_margin) - 3.0 * sw);
  b.omega_hi_rad_s = w * (1.0 + drift_margin) + 3.0 * sw;
  b.zeta_lo = std::max(0.0, e.damping_ratio * (1.0 - drift_margin) - 3.0 * e.damping_ratio_std);
  b.zeta_hi = std::min(0.95, e.damping_ratio * (1.0 + drift_margin) + 3.0 * e.damping_ratio_std);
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
                            std::span<const shaping::Mode> previous) {
  DesignOutcome out;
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
  // Largest change at once, against the nearest previous design mode.
  if (!previous.empty()) {
    for (const auto& m : shaped) {
      double best = 0.0, best_dist = 1e300;
      for (const auto& p : previous) {
        const double d = std::abs(std::log(m.frequency_hz / p.frequency_hz()));
        if (d < best_dist) best_dist = d, best = p.frequency_hz();
      }
      const double change = std::abs(m.frequency_hz / best - 1.0);
      if (change > bounds.max_change_ratio) {
        out.reason = "change_too_large";
        out.detail = fmt::format("{:.4g} Hz is {:.1f} % from the shaper's {:.4g} Hz, limit {:.1f} %",
                                 m.frequency_hz, 100.0 * change, best,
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
      const shaping::Mode mode = shaping::Mode::from_hz(m.frequency_hz, m.damping_ratio);
      const std::span<const identification::ModeEstimate> one(&m, 1);
      std::optional<shaping::Shaper> chosen;
      int chosen_n = 0;
      double best_v = 1.0;
      for (int n = 0; n <= 3; ++n) {
        shaping::Shaper s = shaping::zv_dn_shaper(mode, n);
        if (s.duration_s() > bounds.duration_max_s) break;
        const std::span<const shaping::Mode> dm(&mode, 1);
        const double v = worst_vibration(discretize_for(s, cycle_period_s, dm).as_shaper(), one,
                                         config.drift_margin);
        best_v = std::min(best_v, v);
        if (v <= config.tolerance) {
          chosen = std::move(s);
          chosen_n = n;
          break;
        }
      }
      if (!chosen) {
        const UncertaintyBand b = uncertainty_band(m, config.drift_margin);
        out.reason = "no_shaper_within_tolerance";
        out.detail = fmt::format(
            "{:.4g} Hz ± {:.2g} Hz (band {:.4g}..{:.4g} Hz, ζ {:.3g}..{:.3g}): best worst-case V "
            "{:.1f} % > tolerance {:.1f} % within duration_max_s {} s",
            m.frequency_hz, m.frequency_std_hz, b.omega_lo_rad_s / kTwoPi,
            b.omega_hi_rad_s / kTwoPi, b.zeta_lo, b.zeta_hi, 100.0 * best_v,
            100.0 * config.tolerance, bounds.duration_max_s);
        return out;
      }
      static constexpr const char* kNames[] = {"zv", "zvd", "zvdd", "zvddd"};
      description += fmt::format("{}{}@{:.4g}Hz", description.empty() ? "" : "*",
                                 kNames[chosen_n], m.frequency_hz);
      parts.push_back(std::move(*chosen));
      design_modes.push_back(mode);
    }
    shaping::Shaper combined = shaping::convolve_all(parts);
    if (combined.duration_s() > bounds.duration_max_s) {
      out.reason = "too_long";
      out.detail = fmt::format("{} lasts {:.4g} s > duration_max_s {} s", description,
                               combined.duration_s(), bounds.duration_max_s);
      return out;
    }
    shaping::DiscreteShaper discrete = discretize_for(combined, cycle_period_s, design_modes);
    const double v = worst_vibration(discrete.as_shaper(), shaped, config.drift_margin);
    if (v > config.tolerance) {
      out.reason = "no_shaper_within_tolerance";
      out.detail = fmt::format("{} on the cycle leaves {:.1f} % > {:.1f} %", description,
                               100.0 * v, 100.0 * config.tolerance);
      return out;
    }
    out.design = Design{std::move(combined), std::move(discrete), std::move(design_modes),
                        description, v};
  } catch (const std::exception& e) {
    out.reason = "discretization_failed";
    out.detail = e.what();
  }
  return out;
}

}  // namespace autoshaper::plugin
