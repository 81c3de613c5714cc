#include "autoshaper/sim/drift.hpp"

#include <charconv>
#include <cmath>

#include <fmt/format.h>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::sim {
namespace {

double parse_number(std::string_view text, std::string_view spec, std::string_view what) {
  std::string s(text);
  if (!s.empty() && s.front() == '+') s.erase(0, 1);
  double v = 0.0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || ptr != s.data() + s.size() || s.empty() || !std::isfinite(v))
    throw shaping::InvalidArgument(
        fmt::format("drift '{}': {} '{}' is not a number", spec, what, text));
  return v;
}

std::string_view strip_suffix(std::string_view s, std::string_view suffix) {
  if (s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix)
    s.remove_suffix(suffix.size());
  return s;
}

}  // namespace

bool FrequencyDrift::is_valid(std::string* error) const {
  auto fail = [&](std::string m) {
    if (error) *error = std::move(m);
    return false;
  };
  if (!std::isfinite(relative_change) || relative_change <= -1.0)
    return fail(fmt::format("relative change must be > -100 %, got {}", relative_change));
  if (at_time_s.has_value() == at_move.has_value())
    return fail("exactly one of a start time or a start move is needed");
  if (at_time_s && (!std::isfinite(*at_time_s) || *at_time_s < 0.0))
    return fail(fmt::format("start time must be >= 0 s, got {}", *at_time_s));
  if (at_move && *at_move < 1) return fail(fmt::format("start move must be >= 1, got {}", *at_move));
  if (!std::isfinite(ramp_s) || ramp_s < 0.0)
    return fail(fmt::format("ramp must be >= 0 s, got {}", ramp_s));
  return true;
}

FrequencyDrift parse_drift(std::string_view spec) {
  FrequencyDrift d;
  std::string_view rest = spec;
  if (auto colon = rest.find(':'); colon != std::string_view::npos) {
    const double m = parse_number(rest.substr(0, colon), spec, "mode");
    if (m < 1 || m > 64 || m != std::floor(m))
      throw shaping::InvalidArgument(fmt::format("drift '{}': mode must be 1, 2, ... 64", spec));
    d.mode = static_cast<std::size_t>(m) - 1;
    rest.remove_prefix(colon + 1);
  }
  const auto at = rest.find('@');
  if (at == std::string_view::npos)
    throw shaping::InvalidArgument(fmt::format(
        "drift '{}': expected [MODE:]CHANGE@WHEN[+RAMP], e.g. -30%@move10 or 2:+5%@20s+10s", spec));
  std::string_view change = rest.substr(0, at);
  std::string_view when = rest.substr(at + 1);
  const bool percent = !change.empty() && change.back() == '%';
  if (percent) change.remove_suffix(1);
  d.relative_change = parse_number(change, spec, "change") * (percent ? 0.01 : 1.0);
  std::string_view ramp;
  if (auto plus = when.find('+'); plus != std::string_view::npos) {
    ramp = when.substr(plus + 1);
    when = when.substr(0, plus);
    d.ramp_s = parse_number(strip_suffix(ramp, "s"), spec, "ramp");
  }
  if (when.substr(0, 4) == "move") {
    const double m = parse_number(when.substr(4), spec, "move");
    // Checked before the cast: 3e9 is no int (the cast was UB and said "got -2147483648").
    if (m != std::floor(m) || m < 1 || m > 1e9)
      throw shaping::InvalidArgument(
          fmt::format("drift '{}': move must be a whole number in 1..1000000000, got {}", spec, m));
    d.at_move = static_cast<int>(m);
  } else {
    d.at_time_s = parse_number(strip_suffix(when, "s"), spec, "time");
  }
  std::string error;
  if (!d.is_valid(&error)) throw shaping::InvalidArgument(fmt::format("drift '{}': {}", spec, error));
  return d;
}

std::string to_string(const FrequencyDrift& d) {
  std::string when = d.at_move ? fmt::format("move {}", *d.at_move)
                               : fmt::format("t = {} s", d.at_time_s.value_or(0.0));
  std::string how = d.ramp_s > 0.0 ? fmt::format("ramp over {} s", d.ramp_s) : "step";
  return fmt::format("mode {}: frequency {:+.1f} % at {} ({})", d.mode + 1,
                     100.0 * d.relative_change, when, how);
}

DriftSchedule::DriftSchedule(std::vector<FrequencyDrift> drifts, const FlexiblePlant& plant)
    : drifts_(std::move(drifts)) {
  for (const FrequencyDrift& d : drifts_) {
    std::string error;
    if (!d.is_valid(&error)) throw shaping::InvalidArgument("drift: " + error);
    if (d.mode >= plant.mode_count())
      throw shaping::InvalidArgument(fmt::format("drift names mode {} but the plant has {} mode(s)",
                                                 d.mode + 1, plant.mode_count()));
    active_.push_back(Active{d, 0.0, std::nullopt, false});
  }
}

bool DriftSchedule::update(FlexiblePlant& plant, double time_s, int move) {
  bool changed = false;
  for (Active& a : active_) {
    if (a.done) continue;
    if (!a.started_s) {
      const bool due = a.drift.at_move ? move >= *a.drift.at_move : time_s >= *a.drift.at_time_s;
      if (!due) continue;
      a.started_s = time_s;
      a.base_hz = plant.truth(a.drift.mode).frequency_hz;
    }
    double progress = 1.0;
    if (a.drift.ramp_s > 0.0) progress = std::min(1.0, (time_s - *a.started_s) / a.drift.ramp_s);
    plant.set_frequency_hz(a.drift.mode, a.base_hz * (1.0 + a.drift.relative_change * progress));
    changed = true;
    if (progress >= 1.0) a.done = true;
  }
  return changed;
}

bool MoveCounter::update(double target) noexcept {
  if (!started_) {
    started_ = true;
    held_ = target;
    still_ = rest_cycles_;
    return false;
  }
  if (std::abs(target - held_) <= tolerance_) {
    if (still_ < rest_cycles_) ++still_;
    if (still_ >= rest_cycles_) resting_ = true;
    return false;
  }
  held_ = target;
  const bool starts = resting_;
  still_ = 0;
  resting_ = false;
  if (starts) ++moves_;
  return starts;
}

}  // namespace autoshaper::sim
