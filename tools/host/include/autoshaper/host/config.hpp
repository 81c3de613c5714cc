// The host's configuration file: the plugin's JSON configuration (docs/plugin.md) with an
// optional "host" object the host takes out before handing the rest to the plugin:
//
//   { "host": { "cycle_period_s": 0.001, "heartbeat_ms": 100, "realtime_priority": 80,
//               "max_missing_cycles": 3 },
//     "axes": [ { "node_id": 1, "counts_per_unit": 1000, ... }, ... ], ... }
//
// The host reads each axis's node_id and counts_per_unit (user units -> drive counts for the
// move program); everything else is the plugin's to validate.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace autoshaper::host {

struct HostAxis {
  std::uint8_t node_id = 1;
  double counts_per_unit = 1.0;
};

struct HostConfig {
  double cycle_period_s = 0.001;  // SYNC period, also 0x60C2
  std::uint16_t heartbeat_ms = 100;
  int realtime_priority = 80;     // SCHED_FIFO priority asked for (1..99)
  unsigned max_missing_cycles = 3;  // cycles without TPDO1 before an axis is stopped
  std::vector<HostAxis> axes;
  std::string plugin_config_json;  // the document without "host"
};

// Throws HostError: "config: not valid JSON: ..." or "config: axes[1].node_id: ...".
HostConfig parse_host_config(std::string_view json);
// Reads the file first ("config 'PATH': cannot read: ...").
HostConfig load_host_config(const std::string& path);

}  // namespace autoshaper::host
