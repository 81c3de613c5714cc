// The host's configuration file: the plugin's JSON configuration (docs/plugin.md) with an
// optional "host" object the host takes out before handing the rest to the plugin:
//
//   { "host": { "cycle_period_s": 0.001, "heartbeat_ms": 100, "realtime_priority": 80,
//               "max_missing_cycles": 3, "sample_offset_s": 0, "max_reply_latency_s": 0,
//               "max_missing_feedback_share": 0.05 },
//     "axes": [ { "node_id": 1, "counts_per_unit": 1000, ... }, ... ], ... }
//
// The host reads each axis's node_id and counts_per_unit (user units -> drive counts for the
// move program), and takes out each axis's optional "drive" object (the drive's own needs):
//
//   "drive": { "eds": "vendor.eds" (or "dcf": "axis1.dcf"; relative to the configuration
//              file), "vendor_id": 0x..., "product_code": ... (checked against 0x1018),
//              "sdo_timeout_s": 0.5, "sdo_retries": 2,
//              "timeouts_s": { "boot": 2, "first_tpdo": 1, "fault_reset": 1, "shutdown": 1,
//                              "switch_on": 1, "enable_operation": 2, "halt": 0.2,
//                              "disable_operation": 1, "quick_stop": 2 },
//              "pdo": { "rpdo1": { "cob_id": 517, "transmission_type": 1,
//                                  "entries": ["0x6040/16", "0x607A/32"] },
//                       "tpdo1": { "entries": ["0x6041/16", "0x6064/32"] },
//                       "tpdo2": { "entries": ["0x60F4/32", "0x606C/32"] } (or false: off) } }
//              (each PDO on top of the host's default for the node, entries checked against
//              the EDS)
//
// Everything else is the plugin's to validate. "host"."end_nmt" says what the host does to
// the nodes after the drives are disabled at the end of a run: "stop" (default),
// "pre_operational" or "none".
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/can_io/cia402_master.hpp"
#include "autoshaper/can_io/eds.hpp"

namespace autoshaper::host {

struct HostAxis {
  std::uint8_t node_id = 1;
  double counts_per_unit = 1.0;
  // From the axis's "drive" object; empty: the master's defaults (500 ms, 2 resends; the
  // timeouts of can_io::Cia402Timeouts).
  std::optional<can_io::SdoClientOptions> sdo;
  std::optional<can_io::Cia402Timeouts> timeouts;
  // The drive's EDS or DCF: the host writes 0x60C2 only where it exists and maps TPDO2
  // (0x60F4) only where it is PDO-mappable.
  std::optional<can_io::EdsFile> eds;
  std::optional<std::uint32_t> vendor_id;
  std::optional<std::uint32_t> product_code;
  // An explicit "pdo" mapping (on top of PdoMapping::default_for the node), checked against
  // the EDS when there is one; empty: the host's default. Either way a TPDO2 left at the
  // default (0x60F4) is off where the EDS says 0x60F4 cannot be mapped.
  std::optional<can_io::PdoMapping> pdo;
};

// What the host does to the nodes at the end of a run, after the drives are disabled.
enum class EndNmt : std::uint8_t { stop, pre_operational, none };

struct HostConfig {
  double cycle_period_s = 0.001;  // SYNC period, also 0x60C2
  std::uint16_t heartbeat_ms = 100;
  int realtime_priority = 80;     // SCHED_FIFO priority asked for (1..99)
  unsigned max_missing_cycles = 3;  // cycles without TPDO1 before an axis is stopped
  // A measurement's time is its SYNC's plus this (the drive's latch delay), see DESIGN.md.
  double sample_offset_s = 0.0;
  // A position reply later than this after its SYNC is taken as lost (the next reply answers
  // the next SYNC); 0: one cycle period. Above the bus's worst reply latency.
  double max_reply_latency_s = 0.0;
  // The run's verdict (exit code 5) when an enabled axis went without a fresh position in
  // more than this share of its cycles.
  double max_missing_feedback_share = 0.05;
  EndNmt end_nmt = EndNmt::stop;
  // The host's heartbeat (0x700 + host_node_id) and each drive's consumer of it (0x1016); 0:
  // off (the default until it has been tried on the VM tests).
  std::uint8_t host_node_id = 0;
  std::uint16_t host_heartbeat_ms = 100;
  std::uint16_t host_heartbeat_timeout_ms = 300;
  std::vector<HostAxis> axes;
  std::string plugin_config_json;  // the document without "host"
};

// Throws HostError: "config: not valid JSON: ..." or "config: axes[1].node_id: ...".
// `base_dir`: where relative "eds"/"dcf" paths start (load_host_config: the file's directory).
HostConfig parse_host_config(std::string_view json, const std::string& base_dir = ".");
// Reads the file first ("config 'PATH': cannot read: ...").
HostConfig load_host_config(const std::string& path);

}  // namespace autoshaper::host
