// The configuration the demo and the fault-scenario runner give the host and the plugin
// (internal to the host library): one axis per DemoAxis with its node, the counts per unit and
// the shaper duration bound, each merged with the caller's plugin axis overrides.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "autoshaper/host/config.hpp"
#include "autoshaper/host/demo.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::host::detail {

// The plugin axis overrides: a JSON object, or empty text for none. Throws
// shaping::InvalidArgument naming `who` (e.g. "demo") for anything else.
inline nlohmann::json axis_overrides(const std::string& text, const char* who) {
  if (text.empty()) return nlohmann::json::object();
  nlohmann::json overrides = nlohmann::json::parse(text, nullptr, false);
  if (overrides.is_discarded() || !overrides.is_object())
    throw shaping::InvalidArgument(std::string(who) + ": plugin axis overrides must be a JSON object");
  return overrides;
}

// host: the configuration's "host" object (cycle period, heartbeat...).
inline HostConfig scenario_config(nlohmann::json host, const std::vector<DemoAxis>& axes, double counts_per_unit,
                                  double shaper_duration_max_s, const nlohmann::json& overrides) {
  nlohmann::json cfg;
  cfg["host"] = std::move(host);
  cfg["axes"] = nlohmann::json::array();
  for (const DemoAxis& a : axes) {
    nlohmann::json ax = {{"node_id", a.node},
                         {"counts_per_unit", counts_per_unit},
                         {"bounds", {{"duration_max_s", shaper_duration_max_s}}}};
    ax.merge_patch(overrides);
    cfg["axes"].push_back(std::move(ax));
  }
  return parse_host_config(cfg.dump());
}

}  // namespace autoshaper::host::detail
