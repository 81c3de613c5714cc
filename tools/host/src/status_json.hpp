// Reading the plugin's status and event JSON (internal to the host library): the demo and the
// fault-scenario runner both take numbers from it and pick the dominant mode of an estimate.
#pragma once

#include <limits>

#include <nlohmann/json.hpp>

namespace autoshaper::host::detail {

// j[key] when j is an object holding a number there, else fallback.
inline double number_or(const nlohmann::json& j, const char* key, double fallback) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

struct DominantMode {
  bool found = false;  // the array held at least one estimate
  double frequency_hz = std::numeric_limits<double>::quiet_NaN();
  double frequency_std_hz = std::numeric_limits<double>::quiet_NaN();
};

// The mode with the largest contribution of an array of estimates ({"frequency_hz",
// "frequency_std_hz", "contribution"}); not found when the array is empty or not an array. A
// field missing from the chosen estimate reads NaN.
inline DominantMode dominant_mode(const nlohmann::json& estimates) {
  DominantMode d;
  if (!estimates.is_array()) return d;
  double best = -1.0;
  for (const nlohmann::json& e : estimates) {
    const double c = number_or(e, "contribution", 0.0);
    if (c > best) {
      best = c;
      d.found = true;
      d.frequency_hz = number_or(e, "frequency_hz", std::numeric_limits<double>::quiet_NaN());
      d.frequency_std_hz = number_or(e, "frequency_std_hz", std::numeric_limits<double>::quiet_NaN());
    }
  }
  return d;
}

}  // namespace autoshaper::host::detail
