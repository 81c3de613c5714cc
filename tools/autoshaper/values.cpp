#include "values.hpp"

#include <charconv>
#include <cmath>
#include <cstring>
#include <numbers>
#include <optional>
#include <set>
#include <vector>

#include <fmt/format.h>

namespace autoshaper::cli {
namespace {

// A whole field of digits in `base`, at most `max`; nothing for a sign, a space or overflow.
std::optional<std::uint64_t> parse_digits(const std::string& text, int base, std::uint64_t max) {
  std::uint64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v, base);
  if (text.empty() || ec != std::errc() || ptr != end || v > max) return std::nullopt;
  return v;
}

std::vector<double> numbers_of(const std::string& spec, const std::string& list) {
  std::vector<double> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t comma = std::min(list.find(',', start), list.size());
    const std::string field = list.substr(start, comma - start);
    std::size_t used = 0;
    double v = 0.0;
    try {
      v = std::stod(field, &used);
    } catch (const std::logic_error&) {
      used = 0;
    }
    if (used == 0 || used != field.size() || !std::isfinite(v)) {
      throw UsageError(fmt::format("--constraints '{}': '{}' is not a finite number", spec, field));
    }
    out.push_back(v);
    start = comma + 1;
  }
  return out;
}

}  // namespace

double require_finite(const std::string& flag, double value) {
  if (!std::isfinite(value)) throw UsageError(fmt::format("{} must be a finite number, got {}", flag, value));
  return value;
}

double require_positive(const std::string& flag, double value) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw UsageError(fmt::format("{} must be finite and > 0, got {}", flag, value));
  }
  return value;
}

// A sample period that can carry the mode: shorter than half its period (Nyquist). A longer
// one put the whole shaper on one sample: a 1-impulse "shaper" with V = 100 %, exit 0.
double require_sampled(const std::string& flag, double period_s, const shaping::Mode& mode) {
  require_positive(flag, period_s);
  const double half_period_s = 0.5 / mode.frequency_hz();
  if (!(period_s < half_period_s)) {
    throw UsageError(fmt::format("{} ({} s) must be shorter than half the period of the {} Hz mode ({} s)",
                                 flag, period_s, mode.frequency_hz(), half_period_s));
  }
  return period_s;
}

double require_damping(const std::string& flag, double value) {
  if (!std::isfinite(value) || value < 0.0 || value >= 1.0) {
    throw UsageError(fmt::format("{} must be in [0, 1), got {}", flag, value));
  }
  return value;
}

SignalSpec parse_signal(const std::string& text, int node) {
  if (text == "position") return {0x180u + static_cast<std::uint32_t>(node), 2, "i32", 1.0};
  if (text == "following-error") return {0x280u + static_cast<std::uint32_t>(node), 0, "i32", 1.0};
  // ID:OFFSET:TYPE[:SCALE]
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= text.size(); ++i) {
    if (i == text.size() || text[i] == ':') {
      parts.push_back(text.substr(start, i - start));
      start = i + 1;
    }
  }
  const std::string usage = fmt::format(
      "--signal '{}': expected position, following-error or ID:OFFSET:TYPE[:SCALE] "
      "(e.g. 181:2:i32 or 381:0:i16:0.001; TYPE one of i8 u8 i16 u16 i32 u32 f32)", text);
  if (parts.size() < 3 || parts.size() > 4) throw UsageError(usage);
  SignalSpec s;
  // Digits only: std::stoul took "-4" (wrapping to a huge offset that read before the frame's
  // data) and "100000183" (truncated to 0x183 by the cast to 32 bits).
  const auto cob_id = parse_digits(parts[0], 16, 0x7FF);
  if (!cob_id) {
    throw UsageError(fmt::format("--signal '{}': COB-ID '{}' must be hexadecimal digits 0 to 7FF",
                                 text, parts[0]));
  }
  s.cob_id = static_cast<std::uint32_t>(*cob_id);
  const auto offset = parse_digits(parts[1], 10, 7);
  if (!offset) {
    throw UsageError(
        fmt::format("--signal '{}': byte offset '{}' must be a decimal number 0 to 7", text, parts[1]));
  }
  s.offset = static_cast<std::size_t>(*offset);
  s.type = parts[2];
  if (parts.size() == 4) {
    const char* begin = parts[3].data();
    const char* end = begin + parts[3].size();
    const auto [ptr, ec] = std::from_chars(begin, end, s.scale);
    if (parts[3].empty() || ec != std::errc() || ptr != end || !std::isfinite(s.scale) ||
        s.scale == 0.0)
      throw UsageError(usage);
  }
  static const std::set<std::string> kTypes{"i8", "u8", "i16", "u16", "i32", "u32", "f32"};
  if (!kTypes.contains(s.type)) throw UsageError(usage);
  if (s.offset + s.size() > 8) {
    throw UsageError(fmt::format("--signal '{}': bytes {}..{} do not fit a classic frame", text,
                                 s.offset, s.offset + s.size() - 1));
  }
  return s;
}

double extract(const can_io::CanFrame& f, const SignalSpec& s) {
  std::uint32_t raw = 0;
  for (std::size_t i = 0; i < s.size(); ++i) raw |= static_cast<std::uint32_t>(f.data[s.offset + i]) << (8 * i);
  double v = 0.0;
  if (s.type == "i8") v = static_cast<std::int8_t>(raw);
  else if (s.type == "u8" || s.type == "u16" || s.type == "u32") v = raw;
  else if (s.type == "i16") v = static_cast<std::int16_t>(raw);
  else if (s.type == "i32") v = static_cast<std::int32_t>(raw);
  else {
    float x;
    std::memcpy(&x, &raw, sizeof x);
    v = x;
  }
  return v * s.scale;
}

// zero-derivatives:F,Z,P | zero-vibration-derivatives:F,Z,P |
// insensitivity:F,Z,LO,HI,VTOL[,ZLO,ZHI]
shaping::ModeConstraint parse_constraint(const std::string& spec) {
  const std::size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::vector<double> v =
      colon == std::string::npos ? std::vector<double>{} : numbers_of(spec, spec.substr(colon + 1));
  auto mode = [&] {
    const double f = require_positive(fmt::format("--constraints '{}': frequency", spec), v[0]);
    // 1e308 Hz is finite but its ω is not (fuzz).
    if (!std::isfinite(2.0 * std::numbers::pi * f)) {
      throw UsageError(fmt::format("--constraints '{}': frequency {} Hz is out of range", spec, f));
    }
    return shaping::Mode::from_hz(f, require_damping(fmt::format("--constraints '{}': damping", spec), v[1]));
  };
  auto order = [&] {
    if (v[2] < 0 || v[2] > 8 || v[2] != std::floor(v[2])) {
      throw UsageError(fmt::format("--constraints '{}': derivative order must be a whole number 0..8", spec));
    }
    return static_cast<int>(v[2]);
  };
  if (kind == "zero-derivatives" && v.size() == 3) {
    return shaping::ModeConstraint::zero_derivatives(mode(), order());
  }
  if (kind == "zero-vibration-derivatives" && v.size() == 3) {
    return shaping::ModeConstraint::zero_vibration_derivatives(mode(), order());
  }
  if (kind == "insensitivity" && (v.size() == 5 || v.size() == 7)) {
    shaping::ModeConstraint c = shaping::ModeConstraint::specified_insensitivity(mode(), v[2], v[3], v[4]);
    if (v.size() == 7) {
      c.damping_lo = require_damping(fmt::format("--constraints '{}': lowest damping", spec), v[5]);
      c.damping_hi = require_damping(fmt::format("--constraints '{}': highest damping", spec), v[6]);
    }
    return c;
  }
  throw UsageError(fmt::format(
      "--constraints '{}': expected zero-derivatives:F_HZ,ZETA,P, zero-vibration-derivatives:F_HZ,ZETA,P "
      "or insensitivity:F_HZ,ZETA,LO_RATIO,HI_RATIO,V_TOL[,ZETA_LO,ZETA_HI]", spec));
}

}  // namespace autoshaper::cli
