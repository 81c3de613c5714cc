#include "autoshaper/tools/report.hpp"

#include <numbers>

#include <fmt/format.h>

namespace autoshaper::tools {

std::string printable(std::string_view text, bool keep_newlines) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c == '\n' && keep_newlines) {
      out += '\n';
    } else if (c < 0x20 || c == 0x7f) {
      out += fmt::format("\\x{:02x}", c);
    } else if (c == 0xc2 && i + 1 < text.size() &&
               static_cast<unsigned char>(text[i + 1]) >= 0x80 &&
               static_cast<unsigned char>(text[i + 1]) <= 0x9f) {
      out += fmt::format("\\xc2\\x{:02x}", static_cast<unsigned char>(text[++i]));
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}


ShaperReport make_report(std::string kind, const shaping::Mode& design, shaping::Shaper shaper,
                         double tolerance, std::optional<double> sample_period_s,
                         std::optional<double> rounded_residual) {
  ShaperReport r{std::move(kind), design, std::move(shaper), sample_period_s, 0.0,
                 rounded_residual, std::nullopt, tolerance};
  r.residual_vibration = shaping::residual_vibration(r.shaper, design);
  r.band = shaping::insensitivity_band(r.shaper, design, tolerance);
  return r;
}

nlohmann::json to_json(const ShaperReport& r) {
  nlohmann::json impulses = nlohmann::json::array();
  for (const shaping::Impulse& p : r.shaper.impulses()) {
    impulses.push_back({{"time_s", p.time_s}, {"amplitude", p.amplitude}});
  }
  nlohmann::json j = {{"shaper", r.kind},
                      {"frequency_hz", r.design.frequency_hz()},
                      {"damping_ratio", r.design.damping_ratio},
                      {"impulses", impulses},
                      {"duration_s", r.shaper.duration_s()},
                      {"residual_vibration", r.residual_vibration},
                      {"vibration_tolerance", r.vibration_tolerance}};
  if (r.sample_period_s) j["sample_period_s"] = *r.sample_period_s;
  if (r.rounded_residual_vibration) j["rounded_residual_vibration"] = *r.rounded_residual_vibration;
  if (r.band) {
    j["insensitive_band_low_ratio"] = r.band->low_ratio;
    j["insensitive_band_high_ratio"] = r.band->high_ratio;
  } else {
    j["insensitive_band_low_ratio"] = nullptr;
    j["insensitive_band_high_ratio"] = nullptr;
  }
  return j;
}

std::string to_text(const ShaperReport& r) {
  const double period = 2.0 * std::numbers::pi / r.design.damped_frequency_rad_s();
  std::string out = fmt::format("{} shaper for {:.6g} Hz, damping ratio {:.4g} (ω = {:.6g} rad/s)\n",
                                r.kind, r.design.frequency_hz(), r.design.damping_ratio,
                                r.design.natural_frequency_rad_s);
  if (r.sample_period_s) out += fmt::format("on a {:.6g} s cycle\n", *r.sample_period_s);
  out += fmt::format("  {:>3}  {:>12}  {:>12}\n", "#", "time [s]", "amplitude");
  std::size_t i = 1;
  for (const shaping::Impulse& p : r.shaper.impulses()) {
    out += fmt::format("  {:>3}  {:>12.6f}  {:>12.6f}\n", i++, p.time_s, p.amplitude);
  }
  out += fmt::format("duration {:.6g} s ({:.3f} damped periods)\n", r.shaper.duration_s(),
                     r.shaper.duration_s() / period);
  out += fmt::format("residual vibration at the design mode: {:.4f} %\n", 100 * r.residual_vibration);
  if (r.rounded_residual_vibration) {
    out += fmt::format("  (times merely rounded to the cycle would leave {:.4f} %)\n",
                       100 * *r.rounded_residual_vibration);
  }
  if (r.band) {
    out += fmt::format("V <= {:.3g} % for ω/ω_m in {:.4f} .. {:.4f} (width {:.4f})\n",
                       100 * r.vibration_tolerance, r.band->low_ratio, r.band->high_ratio,
                       r.band->width_ratio());
  } else {
    out += fmt::format("V exceeds {:.3g} % at the design mode itself\n", 100 * r.vibration_tolerance);
  }
  return out;
}

}  // namespace autoshaper::tools
