#include "autoshaper/plugin/config.hpp"

#include <fmt/format.h>

#include <cmath>
#include <exception>
#include <initializer_list>
#include <nlohmann/json.hpp>

#include "autoshaper/shaping/designs.hpp"

namespace autoshaper::plugin {
namespace {

using nlohmann::json;

// A validation failure at a field path.
struct ConfigError {
  std::string message;
};

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw ConfigError{fmt::format("{}: {}", path, what)};
}

std::string type_name(const json& j) { return j.type_name(); }

void reject_unknown(const json& obj, const std::string& path,
                    std::initializer_list<std::string_view> known) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool ok = false;
    for (std::string_view k : known) ok = ok || it.key() == k;
    if (!ok) {
      std::string list;
      for (std::string_view k : known) list += fmt::format("{}{}", list.empty() ? "" : ", ", k);
      fail(path.empty() ? it.key() : path + "." + it.key(),
           fmt::format("unknown field (expected one of: {})", list));
    }
  }
}

const json& require_object(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, fmt::format("must be an object, got {}", type_name(j)));
  return j;
}

std::string join(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : fmt::format("{}.{}", path, key);
}

double number(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, fmt::format("must be a number, got {}", type_name(j)));
  const double v = j.get<double>();
  if (!std::isfinite(v)) fail(path, "must be finite");
  return v;
}

// Reads obj[key] into out when present, checking lo < v (or <=) and v <= hi.
void read_number(const json& obj, const std::string& path, std::string_view key, double& out,
                 double lo, bool lo_inclusive, double hi) {
  const auto it = obj.find(std::string(key));
  if (it == obj.end()) return;
  const std::string p = join(path, key);
  const double v = number(*it, p);
  if (lo_inclusive ? !(v >= lo) : !(v > lo))
    fail(p, fmt::format("must be {} {}, got {}", lo_inclusive ? ">=" : ">", lo, v));
  if (!(v <= hi)) fail(p, fmt::format("must be <= {}, got {}", hi, v));
  out = v;
}

void read_int(const json& obj, const std::string& path, std::string_view key, int& out, int lo,
              int hi) {
  const auto it = obj.find(std::string(key));
  if (it == obj.end()) return;
  const std::string p = join(path, key);
  if (!it->is_number_integer())
    fail(p, fmt::format("must be an integer, got {}", type_name(*it)));
  const auto v = it->get<std::int64_t>();
  if (v < lo || v > hi) fail(p, fmt::format("must be in [{}, {}], got {}", lo, hi, v));
  out = static_cast<int>(v);
}

std::string read_string(const json& j, const std::string& path) {
  if (!j.is_string()) fail(path, fmt::format("must be a string, got {}", type_name(j)));
  return j.get<std::string>();
}

shaping::Shaper parse_shaper(const json& j, const std::string& path,
                             std::vector<shaping::Mode>* design_modes) {
  if (j.is_null()) return shaping::Shaper();
  if (j.is_string()) {
    if (j.get<std::string>() == "none") return shaping::Shaper();
    fail(path, "must be \"none\", null or an object");
  }
  require_object(j, path);
  try {
    if (j.contains("impulses")) {
      reject_unknown(j, path, {"impulses"});
      const json& list = j["impulses"];
      const std::string lp = join(path, "impulses");
      if (!list.is_array() || list.empty() || list.size() > 64)
        fail(lp, "must be an array of 1 to 64 impulses");
      std::vector<shaping::Impulse> impulses;
      for (std::size_t i = 0; i < list.size(); ++i) {
        const std::string ip = fmt::format("{}[{}]", lp, i);
        require_object(list[i], ip);
        reject_unknown(list[i], ip, {"time_s", "amplitude"});
        if (!list[i].contains("time_s") || !list[i].contains("amplitude"))
          fail(ip, "needs time_s and amplitude");
        impulses.push_back({number(list[i]["time_s"], join(ip, "time_s")),
                            number(list[i]["amplitude"], join(ip, "amplitude"))});
      }
      return shaping::Shaper("configured", std::move(impulses));  // limits: check_limits()
    }
    reject_unknown(j, path, {"type", "frequency_hz", "damping_ratio"});
    if (!j.contains("type") || !j.contains("frequency_hz"))
      fail(path, "needs type and frequency_hz (or impulses)");
    const std::string type = read_string(j["type"], join(path, "type"));
    shaping::ShaperType st{};
    try {
      st = shaping::shaper_type_from_string(type);
    } catch (const std::exception& e) {
      fail(join(path, "type"), e.what());
    }
    const double f = number(j["frequency_hz"], join(path, "frequency_hz"));
    if (!(f > 0.0)) fail(join(path, "frequency_hz"), fmt::format("must be > 0, got {}", f));
    double z = 0.0;
    if (j.contains("damping_ratio")) {
      z = number(j["damping_ratio"], join(path, "damping_ratio"));
      if (!(z >= 0.0 && z < 1.0))
        fail(join(path, "damping_ratio"), fmt::format("must be in [0, 1), got {}", z));
    }
    const shaping::Mode mode = shaping::Mode::from_hz(f, z);
    design_modes->assign(1, mode);
    return shaping::design_shaper(st, mode);
  } catch (const shaping::InvalidArgument& e) {
    fail(path, e.what());
  }
}

// Empty when `shaper` keeps the axis's amplitude and step-overshoot limits, else why not.
std::string shaper_limit_violation(const shaping::Shaper& shaper, const AxisConfig& a) {
  double sum = 0.0;
  for (std::size_t i = 0; i < shaper.impulses().size(); ++i) {
    const double amp = shaper.impulses()[i].amplitude;
    if (!(std::abs(amp) <= a.max_impulse_amplitude))
      return fmt::format("impulse {} has amplitude {}, beyond max_impulse_amplitude ({})", i, amp,
                         a.max_impulse_amplitude);
    sum += amp;
    if (!(sum >= -a.max_step_overshoot && sum <= 1.0 + a.max_step_overshoot))
      return fmt::format("a unit step reaches {} after impulse {}, beyond max_step_overshoot ({})",
                         sum, i, a.max_step_overshoot);
  }
  return {};
}

AxisConfig parse_axis(const json& j, const std::string& path, std::size_t index) {
  require_object(j, path);
  reject_unknown(j, path,
                 {"name", "node_id", "counts_per_unit", "signal", "initial_shaper", "tolerance",
                  "bounds", "mode", "drift_margin", "swap", "verification", "identification",
                  "target_resolution", "max_impulse_amplitude", "max_step_overshoot"});
  AxisConfig a;
  a.name = fmt::format("axis{}", index);
  if (j.contains("name")) a.name = read_string(j["name"], join(path, "name"));
  if (a.name.size() > 64) fail(join(path, "name"), "at most 64 characters");
  if (!j.contains("node_id")) fail(join(path, "node_id"), "required");
  read_int(j, path, "node_id", a.node_id, 1, 127);
  read_number(j, path, "counts_per_unit", a.counts_per_unit, 0.0, false, 1e12);
  if (j.contains("signal")) {
    const std::string s = read_string(j["signal"], join(path, "signal"));
    if (s == "position") a.signal = SignalKind::position;
    else if (s == "following_error") a.signal = SignalKind::following_error;
    else fail(join(path, "signal"), fmt::format("must be position or following_error, got \"{}\"", s));
  }
  read_number(j, path, "max_impulse_amplitude", a.max_impulse_amplitude, 1.0, true, 100.0);
  read_number(j, path, "max_step_overshoot", a.max_step_overshoot, 0.0, true, 100.0);
  if (j.contains("initial_shaper")) {
    shaping::Shaper s = parse_shaper(j["initial_shaper"], join(path, "initial_shaper"),
                                     &a.initial_shaper_modes);
    if (s.size() > 1) a.initial_shaper = std::move(s);
    else a.initial_shaper_modes.clear();
  }
  read_number(j, path, "target_resolution", a.target_resolution, 0.0, true, 1e9);
  read_number(j, path, "tolerance", a.tolerance, 0.0, false, 0.5);
  if (j.contains("bounds")) {
    const std::string p = join(path, "bounds");
    const json& b = require_object(j["bounds"], p);
    reject_unknown(b, p, {"frequency_min_hz", "frequency_max_hz", "duration_max_s",
                          "max_change_ratio"});
    read_number(b, p, "frequency_min_hz", a.bounds.frequency_min_hz, 0.0, false, 1e5);
    read_number(b, p, "frequency_max_hz", a.bounds.frequency_max_hz, 0.0, false, 1e5);
    read_number(b, p, "duration_max_s", a.bounds.duration_max_s, 0.0, false, 10.0);
    read_number(b, p, "max_change_ratio", a.bounds.max_change_ratio, 0.0, false, 100.0);
    if (!(a.bounds.frequency_max_hz > a.bounds.frequency_min_hz))
      fail(join(p, "frequency_max_hz"), fmt::format("must be > frequency_min_hz ({})",
                                                    a.bounds.frequency_min_hz));
  }
  if (j.contains("mode")) {
    const std::string m = read_string(j["mode"], join(path, "mode"));
    const auto mode = tuning_mode_from_string(m);
    if (!mode) fail(join(path, "mode"), fmt::format("must be auto, recommend or fixed, got \"{}\"", m));
    a.mode = *mode;
  }
  read_number(j, path, "drift_margin", a.drift_margin, 0.0, true, 1.0);
  if (j.contains("swap")) {
    const std::string p = join(path, "swap");
    const json& s = require_object(j["swap"], p);
    reject_unknown(s, p, {"rest_tolerance", "max_wait_s", "crossfade_s"});
    read_number(s, p, "rest_tolerance", a.swap.rest_tolerance, 0.0, true, 1e12);
    read_number(s, p, "max_wait_s", a.swap.max_wait_s, 0.0, true, 3600.0);
    read_number(s, p, "crossfade_s", a.swap.crossfade_s, 0.0, true, 60.0);
  }
  if (j.contains("verification")) {
    const std::string p = join(path, "verification");
    const json& v = require_object(j["verification"], p);
    reject_unknown(v, p, {"moves", "margin"});
    read_int(v, p, "moves", a.verification.moves, 0, 100);
    read_number(v, p, "margin", a.verification.margin, 0.0, true, 100.0);
  }
  if (j.contains("identification")) {
    const std::string p = join(path, "identification");
    const json& v = require_object(j["identification"], p);
    reject_unknown(v, p, {"window_s", "min_window_s", "max_modes", "min_contribution",
                          "min_run_samples", "min_run_s"});
    read_int(v, p, "min_run_samples", a.identification.min_run_samples, 8, 1000000);
    read_number(v, p, "min_run_s", a.identification.min_run_s, 0.0, true, 60.0);
    read_number(v, p, "window_s", a.identification.window_s, 0.0, false, 60.0);
    read_number(v, p, "min_window_s", a.identification.min_window_s, 0.0, false, 60.0);
    read_int(v, p, "max_modes", a.identification.max_modes, 1, 3);
    read_number(v, p, "min_contribution", a.identification.min_contribution, 0.0, true, 1.0);
    if (!(a.identification.window_s > a.identification.min_window_s))
      fail(join(p, "window_s"), fmt::format("must be > min_window_s ({})",
                                            a.identification.min_window_s));
  }
  if (a.initial_shaper) {
    const std::string why = shaper_limit_violation(*a.initial_shaper, a);
    if (!why.empty()) fail(join(path, "initial_shaper"), why);
  }
  if (a.initial_shaper && a.initial_shaper->duration_s() > a.bounds.duration_max_s)
    fail(join(path, "initial_shaper"),
         fmt::format("lasts {} s, longer than bounds.duration_max_s ({} s)",
                     a.initial_shaper->duration_s(), a.bounds.duration_max_s));
  return a;
}

PluginConfig parse_document(const json& root) {
  require_object(root, "(root)");
  reject_unknown(root, "", {"axes", "ring_capacity", "worker_period_s", "event_capacity"});
  PluginConfig c;
  if (!root.contains("axes")) fail("axes", "required");
  const json& axes = root["axes"];
  if (!axes.is_array() || axes.empty() || axes.size() > 256)
    fail("axes", "must be an array of 1 to 256 axes");
  for (std::size_t i = 0; i < axes.size(); ++i)
    c.axes.push_back(parse_axis(axes[i], fmt::format("axes[{}]", i), i));
  for (std::size_t i = 0; i < c.axes.size(); ++i)
    for (std::size_t k = 0; k < i; ++k)
      if (c.axes[i].node_id == c.axes[k].node_id)
        fail(fmt::format("axes[{}].node_id", i),
             fmt::format("{} is already used by axes[{}]", c.axes[i].node_id, k));
  if (root.contains("ring_capacity")) {
    int v = 0;
    read_int(root, "", "ring_capacity", v, 64, 1 << 22);
    if ((v & (v - 1)) != 0) fail("ring_capacity", fmt::format("must be a power of two, got {}", v));
    c.ring_capacity = static_cast<std::uint32_t>(v);
  }
  // Rings are allocated up front (64 bytes a sample at most): refuse what cannot be meant.
  if (static_cast<double>(c.ring_capacity) * 64.0 * static_cast<double>(c.axes.size()) > 1073741824.0)
    fail("ring_capacity", fmt::format("{} samples × {} axes would take more than 1 GiB",
                                      c.ring_capacity, c.axes.size()));
  read_number(root, "", "worker_period_s", c.worker_period_s, kMinWorkerPeriodS, true, 1.0);
  if (root.contains("event_capacity")) {
    int v = 0;
    read_int(root, "", "event_capacity", v, 16, 1 << 20);
    c.event_capacity = static_cast<std::uint32_t>(v);
  }
  return c;
}

}  // namespace

std::string_view to_string(TuningMode mode) {
  switch (mode) {
    case TuningMode::automatic: return "auto";
    case TuningMode::recommend: return "recommend";
    case TuningMode::fixed: return "fixed";
  }
  return "auto";
}

std::optional<TuningMode> tuning_mode_from_string(std::string_view name) {
  if (name == "auto") return TuningMode::automatic;
  if (name == "recommend") return TuningMode::recommend;
  if (name == "fixed") return TuningMode::fixed;
  return std::nullopt;
}

bool PluginConfig::is_valid(std::string* error) const {
  auto bad = [&](std::string msg) {
    if (error) *error = std::move(msg);
    return false;
  };
  if (axes.empty() || axes.size() > 256) return bad("axes: must hold 1 to 256 axes");
  if (ring_capacity < 64 || (ring_capacity & (ring_capacity - 1)) != 0)
    return bad("ring_capacity: must be a power of two >= 64");
  if (!(worker_period_s >= kMinWorkerPeriodS && worker_period_s <= 1.0))
    return bad(fmt::format("worker_period_s: must be in [{}, 1]", kMinWorkerPeriodS));
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const AxisConfig& a = axes[i];
    const std::string p = fmt::format("axes[{}]", i);
    if (a.node_id < 1 || a.node_id > 127) return bad(p + ".node_id: must be in [1, 127]");
    if (!(a.counts_per_unit > 0.0)) return bad(p + ".counts_per_unit: must be > 0");
    if (!(a.tolerance > 0.0 && a.tolerance <= 0.5)) return bad(p + ".tolerance: must be in (0, 0.5]");
    if (!(a.bounds.frequency_min_hz > 0.0) ||
        !(a.bounds.frequency_max_hz > a.bounds.frequency_min_hz))
      return bad(fmt::format("{}.bounds.frequency_max_hz: must be > frequency_min_hz ({})", p,
                             a.bounds.frequency_min_hz));
    if (!(a.bounds.duration_max_s > 0.0 && a.bounds.duration_max_s <= 10.0))
      return bad(p + ".bounds.duration_max_s: must be in (0, 10]");
    if (!(a.bounds.max_change_ratio > 0.0)) return bad(p + ".bounds.max_change_ratio: must be > 0");
    if (!(a.max_impulse_amplitude >= 1.0) || !(a.max_step_overshoot >= 0.0))
      return bad(p + ".max_impulse_amplitude: must be >= 1 (max_step_overshoot >= 0)");
    if (a.initial_shaper) {
      const std::string why = shaper_limit_violation(*a.initial_shaper, a);
      if (!why.empty()) return bad(p + ".initial_shaper: " + why);
    }
    if (!(a.drift_margin >= 0.0 && a.drift_margin <= 1.0))
      return bad(p + ".drift_margin: must be in [0, 1]");
    if (!(a.identification.window_s > a.identification.min_window_s &&
          a.identification.min_window_s > 0.0))
      return bad(p + ".identification.window_s: must be > min_window_s > 0");
  }
  return true;
}

std::optional<PluginConfig> parse_config(std::string_view text, std::string* error) {
  try {
    const json root = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
    if (root.is_discarded()) {
      // Parse again with exceptions for the position of the error.
      try {
        const json again = json::parse(text.begin(), text.end());
        (void)again;
      } catch (const json::parse_error& e) {
        if (error) *error = fmt::format("(root): not valid JSON: {}", e.what());
        return std::nullopt;
      }
      if (error) *error = "(root): not valid JSON";
      return std::nullopt;
    }
    PluginConfig c = parse_document(root);
    std::string why;
    if (!c.is_valid(&why)) {
      if (error) *error = why;
      return std::nullopt;
    }
    return c;
  } catch (const ConfigError& e) {
    if (error) *error = e.message;
  } catch (const std::exception& e) {
    if (error) *error = fmt::format("(root): {}", e.what());
  } catch (...) {
    if (error) *error = "(root): unreadable configuration";
  }
  return std::nullopt;
}

}  // namespace autoshaper::plugin
