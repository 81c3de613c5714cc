#include "autoshaper/shaping/robust_design.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {

bool RobustDesignOptions::is_valid(std::string* error) const {
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (!(vibration_tolerance > 0.0 && vibration_tolerance < 1.0)) {
    return fail(fmt::format("vibration_tolerance must be in (0, 1), got {}", vibration_tolerance));
  }
  if (!(std::isfinite(sigma_multiplier) && sigma_multiplier >= 0.0)) {
    return fail(fmt::format("sigma_multiplier must be finite and >= 0, got {}", sigma_multiplier));
  }
  if (!(std::isfinite(frequency_drift_margin) && frequency_drift_margin >= 0.0 &&
        frequency_drift_margin < 1.0)) {
    return fail(fmt::format("frequency_drift_margin must be in [0, 1), got {}", frequency_drift_margin));
  }
  if (max_derivatives < 0 || max_derivatives > 8) {
    return fail(fmt::format("max_derivatives must be in 0..8, got {}", max_derivatives));
  }
  if (!(max_duration_s > 0.0)) return fail(fmt::format("max_duration_s must be > 0, got {}", max_duration_s));
  if (frequency_points < 2 || damping_points < 1) {
    return fail("the band grid needs at least 2 frequencies and 1 damping ratio");
  }
  return true;
}

std::string RobustDesign::name() const {
  static const char* kNames[] = {"zv", "zvd", "zvdd", "zvddd"};
  std::string out;
  for (int d : derivatives) {
    if (!out.empty()) out += "*";
    out += d < 4 ? kNames[d] : fmt::format("zv-d{}", d);
  }
  return out.empty() ? "none" : out;
}

double frequency_half_width_rad_s(const UncertainMode& m, const RobustDesignOptions& options) {
  const double spread = options.sigma_multiplier * m.frequency_std_rad_s;
  const double drift = options.frequency_drift_margin * m.estimate.natural_frequency_rad_s;
  return m.frequency_std_is_random ? std::hypot(spread, drift) : spread + drift;
}

RobustDesign design_robust_shaper(std::span<const UncertainMode> modes,
                                  const RobustDesignOptions& options) {
  std::string error;
  if (!options.is_valid(&error)) throw InvalidArgument(error);
  RobustDesign out;
  out.meets_tolerance = true;
  std::vector<Shaper> factors;
  double duration = 0.0;
  for (std::size_t i = 0; i < modes.size(); ++i) {
    const UncertainMode& m = modes[i];
    validate_mode(m.estimate, fmt::format("mode {}", i + 1));
    if (!(std::isfinite(m.frequency_std_rad_s) && m.frequency_std_rad_s >= 0.0 &&
          std::isfinite(m.damping_std) && m.damping_std >= 0.0)) {
      throw InvalidArgument(fmt::format("mode {}: standard deviations must be finite and >= 0", i + 1));
    }
    const double w = m.estimate.natural_frequency_rad_s;
    const double dw = frequency_half_width_rad_s(m, options);
    const double w_lo = std::max(w - dw, 1e-3 * w), w_hi = w + dw;
    const double z_lo = std::max(0.0, m.estimate.damping_ratio - options.sigma_multiplier * m.damping_std);
    const double z_hi = std::min(0.99, m.estimate.damping_ratio + options.sigma_multiplier * m.damping_std);
    int chosen = -1;
    double chosen_worst = 0.0;
    for (int n = 0; n <= options.max_derivatives; ++n) {
      const Shaper s = zv_dn_shaper(m.estimate, n);
      if (duration + s.duration_s() > options.max_duration_s * (1 + 1e-12)) break;
      const double worst = worst_residual_vibration(s, w_lo, w_hi, z_lo, z_hi, options.frequency_points,
                                                    options.damping_points).v;
      chosen = n;
      chosen_worst = worst;
      if (worst <= options.vibration_tolerance) break;
    }
    if (chosen < 0) {
      throw InvalidArgument(fmt::format(
          "mode {} ({:.4g} Hz): even a ZV shaper ({:.4g} s) exceeds the longest allowed duration "
          "({:.4g} s)", i + 1, m.estimate.frequency_hz(), zv_shaper(m.estimate).duration_s(),
          options.max_duration_s - duration));
    }
    if (chosen_worst > options.vibration_tolerance && out.meets_tolerance) {
      out.meets_tolerance = false;
      out.reason = fmt::format(
          "mode {} ({:.4g} Hz): the most robust shaper allowed ({}) leaves up to {:.2f} % over "
          "its uncertainty band, above the {:.2f} % tolerance",
          i + 1, m.estimate.frequency_hz(), zv_dn_shaper(m.estimate, chosen).name(),
          100 * chosen_worst, 100 * options.vibration_tolerance);
    }
    factors.push_back(zv_dn_shaper(m.estimate, chosen));
    duration += factors.back().duration_s();
    out.derivatives.push_back(chosen);
    out.worst_vibration.push_back(chosen_worst);
  }
  out.shaper = convolve_all(factors);
  return out;
}

}  // namespace autoshaper::shaping
