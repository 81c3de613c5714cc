#include "autoshaper/host/config.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <utility>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::host {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& where, const std::string& path, const std::string& what) {
  throw HostError(fmt::format("{}: {}: {}", where, path, what));
}

json parse_json(std::string_view text, const std::string& where) {
  try {
    return json::parse(text.begin(), text.end());
  } catch (const json::parse_error& e) {
    throw HostError(fmt::format("{}: not valid JSON: {}", where, e.what()));
  } catch (const json::exception& e) {
    // e.g. 1e400: out_of_range.406, which named neither the file nor the problem.
    throw HostError(fmt::format("{}: not valid JSON: {}", where, e.what()));
  }
}

double number(const json& j, const std::string& where, const std::string& path) {
  if (!j.is_number()) fail(where, path, fmt::format("must be a number, got {}", j.type_name()));
  const double v = j.get<double>();
  if (!std::isfinite(v)) fail(where, path, "must be finite");
  return v;
}

double positive(const json& j, const std::string& where, const std::string& path) {
  const double v = number(j, where, path);
  if (!(v > 0.0)) fail(where, path, fmt::format("must be > 0, got {}", v));
  return v;
}

long integer(const json& j, const std::string& where, const std::string& path, long lo, long hi) {
  if (!j.is_number_integer())
    fail(where, path, fmt::format("must be an integer, got {}", j.dump()));
  // An unsigned above LONG_MAX (2^64 - 1) read as a long said "got -1".
  if (j.is_number_unsigned() && j.get<std::uint64_t>() > static_cast<std::uint64_t>(hi))
    fail(where, path, fmt::format("must be in [{}, {}], got {}", lo, hi, j.dump()));
  const long v = j.get<long>();
  if (v < lo || v > hi) fail(where, path, fmt::format("must be in [{}, {}], got {}", lo, hi, v));
  return v;
}

std::string read_file(const std::string& path, const std::string& what) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw HostError(fmt::format("{} '{}': is a directory", what, path));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw HostError(fmt::format("{} '{}': cannot read the file", what, path));
  // Bounded: /dev/zero or a huge file is refused at the limit instead of filling the memory.
  constexpr std::size_t kMaxBytes = 16u << 20;
  std::string text;
  char buf[65536];
  while (in.read(buf, sizeof buf) || in.gcount() > 0) {
    text.append(buf, static_cast<std::size_t>(in.gcount()));
    if (text.size() > kMaxBytes)
      throw HostError(fmt::format("{} '{}': larger than {} MiB", what, path, kMaxBytes >> 20));
  }
  return text;
}

std::chrono::nanoseconds seconds_field(const json& j, const std::string& where,
                                       const std::string& path, double hi_s) {
  const double v = positive(j, where, path);
  if (v > hi_s) fail(where, path, fmt::format("must be at most {} s, got {}", hi_s, v));
  return std::chrono::nanoseconds(std::llround(v * 1e9));
}

// A PDO entry "0x6064/32" or "0x6041:00/16": the object (hexadecimal index, sub-index 0 when
// left out) and its bits.
can_io::PdoEntry pdo_entry(const json& j, const std::string& where, const std::string& path) {
  const std::string text = j.is_string() ? j.get<std::string>() : "";
  unsigned index = 0, sub = 0, bits = 0;
  char tail = 0;
  // sscanf's %x takes a sign and leading blanks: those are refused first.
  const bool plain = !text.empty() && text.find_first_of("+- \t") == std::string::npos;
  bool ok = false;
  if (plain) {
    ok = std::sscanf(text.c_str(), "%x:%x/%u%c", &index, &sub, &bits, &tail) == 3;
    if (!ok) {
      sub = 0;
      ok = std::sscanf(text.c_str(), "%x/%u%c", &index, &bits, &tail) == 2;
    }
  }
  if (!ok || index > 0xFFFF || sub > 0xFF)
    fail(where, path, fmt::format("must be \"INDEX[:SUB]/BITS\" in hexadecimal, e.g. \"0x6064/32\", got {}", j.dump()));
  if (bits != 8 && bits != 16 && bits != 32)
    fail(where, path, fmt::format("{}: an entry has 8, 16 or 32 bits, got {}", text, bits));
  return {static_cast<std::uint16_t>(index), static_cast<std::uint8_t>(sub), static_cast<std::uint8_t>(bits)};
}

// One PDO of an explicit "pdo" mapping: {"cob_id": 389, "transmission_type": 1, "entries":
// [...]}; what is left out keeps `pdo`'s (the host's default for the node). false: the PDO is
// not used (TPDO2 only).
void parse_pdo(const json& j, const std::string& where, const std::string& path, can_io::PdoConfig& pdo,
               bool may_be_off) {
  if (may_be_off && j.is_boolean() && !j.get<bool>()) {
    pdo.enabled = false;
    pdo.count = 0;
    return;
  }
  if (!j.is_object()) fail(where, path, may_be_off ? "must be an object or false" : "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string p = path + "." + it.key();
    if (it.key() == "cob_id") {
      pdo.cob_id = static_cast<std::uint32_t>(integer(*it, where, p, 1, 0x7FF));
    } else if (it.key() == "transmission_type") {
      pdo.transmission_type = static_cast<std::uint8_t>(integer(*it, where, p, 0, 255));
    } else if (it.key() == "entries") {
      if (!it->is_array() || it->empty() || it->size() > can_io::kMaxPdoEntries)
        fail(where, p, fmt::format("must be an array of 1 to {} entries", can_io::kMaxPdoEntries));
      pdo.count = 0;
      for (std::size_t k = 0; k < it->size(); ++k)
        pdo.entries[pdo.count++] = pdo_entry((*it)[k], where, fmt::format("{}[{}]", p, k));
    } else {
      fail(where, p, "unknown field (expected cob_id, transmission_type, entries)");
    }
  }
  pdo.enabled = true;
  std::string error;
  if (!pdo.is_valid(&error)) fail(where, path, error);
}

// An explicit "pdo" mapping: {"rpdo1": {...}, "tpdo1": {...}, "tpdo2": {...} or false}, each
// on top of the host's default (PdoMapping::default_for). What the cycle needs is checked here,
// before anything is sent (the master checks it again, and the COB-IDs across axes).
can_io::PdoMapping parse_pdo_mapping(const json& j, const std::string& where, const std::string& path,
                                     std::uint8_t node) {
  if (!j.is_object()) fail(where, path, "must be an object");
  can_io::PdoMapping m = can_io::PdoMapping::default_for(node);
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string p = path + "." + it.key();
    if (it.key() == "rpdo1") parse_pdo(*it, where, p, m.rpdo1, false);
    else if (it.key() == "tpdo1") parse_pdo(*it, where, p, m.tpdo1, false);
    else if (it.key() == "tpdo2") parse_pdo(*it, where, p, m.tpdo2, true);
    else fail(where, p, "unknown field (expected rpdo1, tpdo1, tpdo2)");
  }
  if (m.rpdo1.find(0x6040) < 0 || m.rpdo1.find(0x607A) < 0)
    fail(where, path + ".rpdo1", "must map the controlword 0x6040 and the target 0x607A");
  if (m.tpdo1.find(0x6041) < 0 || m.tpdo1.find(0x6064) < 0)
    fail(where, path + ".tpdo1", "must map the statusword 0x6041 and the position 0x6064");
  for (const auto& [name, pdo] : {std::pair{"rpdo1", &m.rpdo1}, std::pair{"tpdo1", &m.tpdo1}})
    if (pdo->transmission_type != 1)
      fail(where, fmt::format("{}.{}.transmission_type", path, name),
           fmt::format("must be 1 (every SYNC: the cyclic set-point and its position), got {}", pdo->transmission_type));
  return m;
}

// Each entry of an explicit mapping against the drive's EDS: the object exists, may be
// mapped, and has the entry's size. A TPDO2 left at the host's default is not checked: it is
// left off where the EDS cannot map 0x60F4 (host_cycle.cpp), as without "pdo".
void check_pdo_against_eds(const can_io::PdoMapping& m, std::uint8_t node, const can_io::EdsFile& eds,
                           const std::string& where, const std::string& path) {
  const std::pair<const char*, const can_io::PdoConfig*> pdos[] = {
      {"rpdo1", &m.rpdo1}, {"tpdo1", &m.tpdo1}, {"tpdo2", &m.tpdo2}};
  for (const auto& [name, pdo] : pdos) {
    if (pdo == &m.tpdo2 && m.tpdo2 == can_io::PdoMapping::default_for(node).tpdo2) continue;
    for (std::size_t k = 0; k < pdo->count; ++k) {
      const can_io::PdoEntry& e = pdo->entries[k];
      const std::string p = fmt::format("{}.{}.entries[{}]", path, name, k);
      const can_io::EdsEntry* d = eds.find(e.index, e.subindex);
      if (!d) fail(where, p, fmt::format("0x{:04X}:{:02X} is not in {}", e.index, e.subindex, eds.name));
      if (!d->pdo_mappable)
        fail(where, p, fmt::format("0x{:04X}:{:02X} ({}) cannot be mapped into a PDO, says {}", e.index, e.subindex,
                                   d->name, eds.name));
      if (d->size_bytes() != 0 && d->size_bytes() * 8 != e.bits)
        fail(where, p, fmt::format("0x{:04X}:{:02X} ({}) has {} bits in {}, the entry {}", e.index, e.subindex,
                                   d->name, d->size_bytes() * 8, eds.name, e.bits));
    }
  }
}

// An axis's "drive" object (see config.hpp).
void parse_drive(const json& d, const std::string& where, const std::string& path, HostAxis& a,
                 const std::string& base_dir) {
  if (!d.is_object()) fail(where, path, "must be an object");
  if (d.contains("eds") && d.contains("dcf")) fail(where, path, "give \"eds\" or \"dcf\", not both");
  for (auto it = d.begin(); it != d.end(); ++it) {
    const std::string p = path + "." + it.key();
    if (it.key() == "eds" || it.key() == "dcf") {
      if (!it->is_string() || it->get<std::string>().empty()) fail(where, p, "must be a file name");
      const std::filesystem::path file = it->get<std::string>();
      const std::filesystem::path full = file.is_absolute() ? file : std::filesystem::path(base_dir) / file;
      try {
        a.eds = can_io::load_eds(full.string());
      } catch (const can_io::EdsError& e) {
        fail(where, p, e.what());
      }
    } else if (it.key() == "vendor_id" || it.key() == "product_code") {
      const auto v = static_cast<std::uint32_t>(integer(*it, where, p, 0, 0xFFFFFFFFL));
      (it.key() == "vendor_id" ? a.vendor_id : a.product_code) = v;
    } else if (it.key() == "sdo_timeout_s") {
      if (!a.sdo) a.sdo = can_io::SdoClientOptions{};
      a.sdo->timeout = seconds_field(*it, where, p, 60.0);
    } else if (it.key() == "sdo_retries") {
      if (!a.sdo) a.sdo = can_io::SdoClientOptions{};
      a.sdo->retries = static_cast<unsigned>(integer(*it, where, p, 0, 10));
    } else if (it.key() == "timeouts_s") {
      if (!it->is_object()) fail(where, p, "must be an object");
      can_io::Cia402Timeouts t;
      const std::pair<const char*, std::chrono::nanoseconds can_io::Cia402Timeouts::*> fields[] = {
          {"boot", &can_io::Cia402Timeouts::boot},
          {"first_tpdo", &can_io::Cia402Timeouts::first_tpdo},
          {"fault_reset", &can_io::Cia402Timeouts::fault_reset},
          {"shutdown", &can_io::Cia402Timeouts::shutdown},
          {"switch_on", &can_io::Cia402Timeouts::switch_on},
          {"enable_operation", &can_io::Cia402Timeouts::enable_operation},
          {"halt", &can_io::Cia402Timeouts::halt},
          {"disable_operation", &can_io::Cia402Timeouts::disable_operation},
          {"quick_stop", &can_io::Cia402Timeouts::quick_stop}};
      for (auto f = it->begin(); f != it->end(); ++f) {
        bool known = false;
        for (const auto& [name, member] : fields) {
          if (f.key() != name) continue;
          t.*member = seconds_field(*f, where, p + "." + f.key(), 600.0);
          known = true;
        }
        if (!known)
          fail(where, p + "." + f.key(),
               "unknown field (expected boot, first_tpdo, fault_reset, shutdown, switch_on, "
               "enable_operation, halt, disable_operation, quick_stop)");
      }
      a.timeouts = t;
    } else if (it.key() == "pdo") {
      a.pdo = parse_pdo_mapping(*it, where, p, a.node_id);
    } else {
      fail(where, p,
           "unknown field (expected eds, dcf, vendor_id, product_code, sdo_timeout_s, sdo_retries, "
           "timeouts_s, pdo)");
    }
  }
  if (a.pdo && a.eds) check_pdo_against_eds(*a.pdo, a.node_id, *a.eds, where, path + ".pdo");
}

}  // namespace

HostConfig parse_host_config(std::string_view text, const std::string& base_dir) {
  const std::string where = "config";
  json doc = parse_json(text, where);
  if (!doc.is_object()) fail(where, "(top level)", "must be an object");
  HostConfig c;
  if (doc.contains("host")) {
    const json& h = doc["host"];
    if (!h.is_object()) fail(where, "host", "must be an object");
    for (auto it = h.begin(); it != h.end(); ++it) {
      const std::string p = "host." + it.key();
      if (it.key() == "cycle_period_s") {
        c.cycle_period_s = positive(*it, where, p);
        if (c.cycle_period_s > 0.1 || c.cycle_period_s < 1e-4)
          fail(where, p, fmt::format("must be in [0.0001, 0.1] s, got {}", c.cycle_period_s));
      } else if (it.key() == "heartbeat_ms") {
        c.heartbeat_ms = static_cast<std::uint16_t>(integer(*it, where, p, 0, 65535));
      } else if (it.key() == "max_missing_cycles") {
        c.max_missing_cycles = static_cast<unsigned>(integer(*it, where, p, 1, 1000));
      } else if (it.key() == "realtime_priority") {
        c.realtime_priority = static_cast<int>(integer(*it, where, p, 1, 99));
      } else if (it.key() == "sample_offset_s" || it.key() == "max_reply_latency_s" ||
                 it.key() == "max_missing_feedback_share") {
        if (!it->is_number()) fail(where, p, "must be a number");
        const double v = it->get<double>();
        const double hi = 1.0;
        const double lo = it.key() == "sample_offset_s" ? -1.0 : 0.0;
        if (!(v >= lo && v <= hi)) fail(where, p, fmt::format("must be in [{}, {}], got {}", lo, hi, v));
        if (it.key() == "sample_offset_s") c.sample_offset_s = v;
        else if (it.key() == "max_reply_latency_s") c.max_reply_latency_s = v;
        else c.max_missing_feedback_share = v;
      } else if (it.key() == "host_node_id") {
        c.host_node_id = static_cast<std::uint8_t>(integer(*it, where, p, 0, 127));
      } else if (it.key() == "host_heartbeat_ms") {
        c.host_heartbeat_ms = static_cast<std::uint16_t>(integer(*it, where, p, 1, 65535));
      } else if (it.key() == "host_heartbeat_timeout_ms") {
        c.host_heartbeat_timeout_ms = static_cast<std::uint16_t>(integer(*it, where, p, 1, 65535));
      } else if (it.key() == "end_nmt") {
        const std::string v = it->is_string() ? it->get<std::string>() : "";
        if (v == "stop") c.end_nmt = EndNmt::stop;
        else if (v == "pre_operational") c.end_nmt = EndNmt::pre_operational;
        else if (v == "none") c.end_nmt = EndNmt::none;
        else fail(where, p, fmt::format("must be \"stop\", \"pre_operational\" or \"none\", got {}", it->dump()));
      } else {
        fail(where, p, "unknown field (expected cycle_period_s, heartbeat_ms, max_missing_cycles, realtime_priority, "
                       "sample_offset_s, max_reply_latency_s, max_missing_feedback_share, end_nmt, host_node_id, host_heartbeat_ms, "
                       "host_heartbeat_timeout_ms)");
      }
    }
    doc.erase("host");
  }
  if (!doc.contains("axes") || !doc["axes"].is_array() || doc["axes"].empty())
    fail(where, "axes", "must be a non-empty array of axes");
  json& axes = doc["axes"];
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const std::string p = fmt::format("axes[{}]", i);
    if (!axes[i].is_object()) fail(where, p, "must be an object");
    if (!axes[i].contains("node_id")) fail(where, p + ".node_id", "required");
    HostAxis a;
    a.node_id = static_cast<std::uint8_t>(integer(axes[i]["node_id"], where, p + ".node_id", 1, 127));
    if (axes[i].contains("counts_per_unit"))
      a.counts_per_unit = positive(axes[i]["counts_per_unit"], where, p + ".counts_per_unit");
    if (axes[i].contains("drive")) {
      parse_drive(axes[i]["drive"], where, p + ".drive", a, base_dir);
      axes[i].erase("drive");  // the host's, not the plugin's
    }
    for (const HostAxis& other : c.axes)
      if (other.node_id == a.node_id)
        fail(where, p + ".node_id", fmt::format("node {} is configured twice", a.node_id));
    c.axes.push_back(a);
  }
  c.plugin_config_json = doc.dump();
  return c;
}

HostConfig load_host_config(const std::string& path) {
  const std::string text = read_file(path, "config");
  try {
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    return parse_host_config(text, dir.empty() ? "." : dir.string());
  } catch (const HostError& e) {
    throw HostError(fmt::format("'{}': {}", path, e.what()));
  }
}

MoveProgram parse_program(std::string_view text) {
  const std::string where = "program";
  const json doc = parse_json(text, where);
  if (!doc.is_object()) fail(where, "(top level)", "must be an object");
  MoveProgram prog;
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    if (it.key() == "repeat") {
      prog.repeat = static_cast<int>(integer(*it, where, "repeat", 1, 1000000));
    } else if (it.key() == "start_delay_s") {
      prog.start_delay_s = number(*it, where, "start_delay_s");
      if (prog.start_delay_s < 0) fail(where, "start_delay_s", "must be >= 0");
    } else if (it.key() != "axes") {
      fail(where, it.key(), "unknown field (expected axes, repeat, start_delay_s)");
    }
  }
  if (!doc.contains("axes") || !doc["axes"].is_array() || doc["axes"].empty())
    fail(where, "axes", "must be a non-empty array");
  const json& axes = doc["axes"];
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const std::string p = fmt::format("axes[{}]", i);
    const json& a = axes[i];
    if (!a.is_object()) fail(where, p, "must be an object");
    AxisProgram ap;
    if (!a.contains("node_id")) fail(where, p + ".node_id", "required");
    ap.node_id = static_cast<std::uint8_t>(integer(a["node_id"], where, p + ".node_id", 1, 127));
    if (!a.contains("moves") || !a["moves"].is_array() || a["moves"].empty())
      fail(where, p + ".moves", "must be a non-empty array");
    for (std::size_t k = 0; k < a["moves"].size(); ++k) {
      const std::string mp = fmt::format("{}.moves[{}]", p, k);
      const json& m = a["moves"][k];
      if (!m.is_object()) fail(where, mp, "must be an object");
      ProgramMove move;
      for (auto it = m.begin(); it != m.end(); ++it) {
        const std::string fp = mp + "." + it.key();
        const std::string& key = it.key();
        if (key == "to") move.to = number(*it, where, fp);
        else if (key == "velocity") move.limits.velocity = positive(*it, where, fp);
        else if (key == "acceleration") move.limits.acceleration = positive(*it, where, fp);
        else if (key == "jerk") move.limits.jerk = positive(*it, where, fp);
        else if (key == "dwell_s") {
          move.dwell_s = number(*it, where, fp);
          if (move.dwell_s < 0) fail(where, fp, "must be >= 0");
        } else if (key == "profile") {
          if (!it->is_string()) fail(where, fp, "must be \"trapezoid\" or \"s-curve\"");
          try {
            move.profile = sim::profile_kind_from_string(it->get<std::string>());
          } catch (const shaping::InvalidArgument& e) {
            fail(where, fp, e.what());
          }
        } else {
          fail(where, fp, "unknown field (expected to, profile, velocity, acceleration, jerk, dwell_s)");
        }
      }
      if (!m.contains("to")) fail(where, mp + ".to", "required");
      ap.moves.push_back(move);
    }
    prog.axes.push_back(std::move(ap));
  }
  return prog;
}

MoveProgram load_program(const std::string& path) {
  const std::string text = read_file(path, "program");
  try {
    return parse_program(text);
  } catch (const HostError& e) {
    throw HostError(fmt::format("'{}': {}", path, e.what()));
  }
}

ProgramPlayer::ProgramPlayer(const MoveProgram& program, const std::vector<double>& start_positions) {
  if (start_positions.size() != program.axes.size())
    throw HostError("program: one start position per axis is needed");
  for (std::size_t i = 0; i < program.axes.size(); ++i) {
    Axis axis;
    axis.start_position = start_positions[i];
    double position = start_positions[i];
    double t = program.start_delay_s;
    int number = 0;
    for (int r = 0; r < program.repeat; ++r) {
      for (const ProgramMove& m : program.axes[i].moves) {
        sim::PointToPointMove profile(position, m.to, m.profile, m.limits);
        const double end = t + profile.duration_s();
        axis.moves.push_back(PlannedMove{++number, t, end, end + m.dwell_s, profile});
        t = end + m.dwell_s;
        position = m.to;
      }
    }
    end_s_ = std::max(end_s_, t);
    axes_.push_back(std::move(axis));
  }
}

double ProgramPlayer::target(std::size_t i, double t) noexcept {
  Axis& a = axes_[i];
  while (a.cursor < a.moves.size() && t >= a.moves[a.cursor].start_s) ++a.cursor;
  if (a.cursor == 0) return a.start_position;
  const PlannedMove& m = a.moves[a.cursor - 1];
  return m.profile.position(t - m.start_s);
}

const PlannedMove* ProgramPlayer::current(std::size_t i) const noexcept {
  const Axis& a = axes_[i];
  return a.cursor == 0 ? nullptr : &a.moves[a.cursor - 1];
}

}  // namespace autoshaper::host
