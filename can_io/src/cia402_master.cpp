#include "autoshaper/can_io/cia402_master.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>
#include <set>
#include <utility>
#include <stdexcept>

namespace autoshaper::can_io {

using namespace cia402;
using std::chrono::nanoseconds;

namespace {

constexpr std::uint32_t kCanErrBusOff = 0x40;  // CAN_ERR_BUSOFF

double to_ms(nanoseconds t) { return static_cast<double>(t.count()) * 1e-6; }

bool allowed_object(std::uint16_t index, bool receive, std::uint8_t& bits) {
  if (receive) {
    switch (index) {
      case kControlword:
        bits = 16;
        return true;
      case kTargetPosition:
        bits = 32;
        return true;
      case kModesOfOperation:
        bits = 8;
        return true;
      default:
        return false;
    }
  }
  switch (index) {
    case kStatusword:
      bits = 16;
      return true;
    case kPositionActual:
    case kFollowingError:
    case kVelocityActual:
      bits = 32;
      return true;
    case kModesOfOperationDisplay:
      bits = 8;
      return true;
    case kErrorCode:
      bits = 16;
      return true;
    default:
      return false;
  }
}

bool check_pdo(const PdoConfig& pdo, std::string_view name, bool receive, std::uint8_t node,
               std::string* error) {
  auto fail = [&](std::string m) {
    if (error) *error = fmt::format("axis node {}: {}: {}", node, name, m);
    return false;
  };
  std::string e;
  if (!pdo.is_valid(&e)) return fail(e);
  for (const auto& entry : pdo.mapped()) {
    std::uint8_t bits = 0;
    if (!allowed_object(entry.index, receive, bits) || entry.subindex != 0) {
      return fail(
          fmt::format("object 0x{:04X}:{:02X} cannot be mapped here", entry.index, entry.subindex));
    }
    if (bits != entry.bits) {
      return fail(fmt::format("object 0x{:04X} mapped with {} bits, it has {}", entry.index,
                              entry.bits, bits));
    }
  }
  return true;
}

bool waiting_for_state(AxisPhase p) {
  switch (p) {
    case AxisPhase::fault_reset_low:
    case AxisPhase::fault_reset_high:
    case AxisPhase::disabling:
    case AxisPhase::shutting_down:
    case AxisPhase::switching_on:
    case AxisPhase::enabling:
      return true;
    default:
      return false;
  }
}

bool shutting_down_phase(AxisPhase p) {
  switch (p) {
    case AxisPhase::halting:
    case AxisPhase::disabling_operation:
    case AxisPhase::switching_off:
    case AxisPhase::quick_stopping:
    case AxisPhase::disabling_voltage:
    case AxisPhase::off:
      return true;
    default:
      return false;
  }
}

bool orderly_shutdown_phase(AxisPhase p) {
  return p == AxisPhase::halting || p == AxisPhase::disabling_operation ||
         p == AxisPhase::switching_off;
}

bool bringing_up_phase(AxisPhase p) {
  return p != AxisPhase::idle && p != AxisPhase::enabled && p != AxisPhase::stopped &&
         p != AxisPhase::failed && !shutting_down_phase(p);
}

nanoseconds phase_timeout(const Cia402Timeouts& t, AxisPhase p) {
  switch (p) {
    case AxisPhase::resetting:
      return t.boot;
    case AxisPhase::waiting_position:
      return t.first_tpdo;
    case AxisPhase::fault_reset_low:
    case AxisPhase::fault_reset_high:
      return t.fault_reset;
    case AxisPhase::disabling:
    case AxisPhase::shutting_down:
    case AxisPhase::switching_off:
    case AxisPhase::disabling_voltage:
      return t.shutdown;
    case AxisPhase::switching_on:
      return t.switch_on;
    case AxisPhase::enabling:
      return t.enable_operation;
    case AxisPhase::halting:
      return t.halt;
    case AxisPhase::disabling_operation:
      return t.disable_operation;
    case AxisPhase::quick_stopping:
      return t.quick_stop;
    default:
      return t.enable_operation;  // SDO steps have the SDO client's own timeouts
  }
}

std::uint16_t phase_controlword(AxisPhase p) {
  switch (p) {
    case AxisPhase::fault_reset_low:
      return kCwDisableVoltage;
    case AxisPhase::fault_reset_high:
      return kCwFaultReset;
    case AxisPhase::disabling:
      return kCwDisableVoltage;
    case AxisPhase::shutting_down:
      return kCwShutdown;
    case AxisPhase::switching_on:
      return kCwSwitchOn;
    case AxisPhase::enabling:
      return kCwEnableOperation;
    case AxisPhase::enabled:
      return kCwEnableOperation;
    case AxisPhase::halting:
      return kCwEnableOperation | kCwHalt;
    case AxisPhase::disabling_operation:
      return kCwSwitchOn;
    case AxisPhase::switching_off:
      return kCwShutdown;
    case AxisPhase::disabling_voltage:
      return kCwDisableVoltage;
    default:
      return kCwQuickStop;  // stopped, failed, quick_stopping: quick stop, target held
  }
}

Cia402State phase_goal(AxisPhase p) {
  switch (p) {
    case AxisPhase::disabling:
    case AxisPhase::disabling_voltage:
      return Cia402State::switch_on_disabled;
    case AxisPhase::disabling_operation:
      return Cia402State::switched_on;
    case AxisPhase::switching_off:
      return Cia402State::ready_to_switch_on;
    case AxisPhase::quick_stopping:
      return Cia402State::quick_stop_active;
    case AxisPhase::shutting_down:
      return Cia402State::ready_to_switch_on;
    case AxisPhase::switching_on:
      return Cia402State::switched_on;
    case AxisPhase::enabling:
      return Cia402State::operation_enabled;
    default:
      return Cia402State::unknown;
  }
}

bool is_fault(Cia402State s) {
  return s == Cia402State::fault || s == Cia402State::fault_reaction_active;
}

// The power stage is off: nothing the host sends can move the axis until it enables it again.
bool power_off(Cia402State s) {
  return s == Cia402State::switch_on_disabled || s == Cia402State::not_ready_to_switch_on ||
         s == Cia402State::fault;
}

}  // namespace

std::string_view to_string(AxisPhase p) noexcept {
  switch (p) {
    case AxisPhase::idle:
      return "idle";
    case AxisPhase::resetting:
      return "NMT reset communication (waiting for boot-up)";
    case AxisPhase::configuring:
      return "SDO configuration in pre-operational";
    case AxisPhase::checking_mode:
      return "NMT start and check of 0x6061";
    case AxisPhase::waiting_position:
      return "waiting for the first TPDO1";
    case AxisPhase::fault_reset_low:
      return "fault reset (bit 7 low)";
    case AxisPhase::fault_reset_high:
      return "fault reset (controlword 0x80)";
    case AxisPhase::disabling:
      return "controlword 0x00 (disable voltage)";
    case AxisPhase::shutting_down:
      return "controlword 0x06 (shutdown)";
    case AxisPhase::switching_on:
      return "controlword 0x07 (switch on)";
    case AxisPhase::enabling:
      return "controlword 0x0F (enable operation)";
    case AxisPhase::enabled:
      return "enabled";
    case AxisPhase::stopped:
      return "stopped";
    case AxisPhase::failed:
      return "failed";
    case AxisPhase::halting:
      return "controlword 0x010F (halt, target held)";
    case AxisPhase::disabling_operation:
      return "controlword 0x07 (disable operation)";
    case AxisPhase::switching_off:
      return "controlword 0x06 (shutdown, end of the run)";
    case AxisPhase::quick_stopping:
      return "controlword 0x02 (quick stop)";
    case AxisPhase::disabling_voltage:
      return "controlword 0x00 (disable voltage, end of the run)";
    case AxisPhase::off:
      return "off";
  }
  return "unknown phase";
}

std::string_view to_string(Cia402EventKind k) noexcept {
  switch (k) {
    case Cia402EventKind::axis_enabled:
      return "axis enabled";
    case Cia402EventKind::bring_up_failed:
      return "bring-up failed";
    case Cia402EventKind::heartbeat_lost:
      return "heartbeat lost";
    case Cia402EventKind::nmt_state_changed:
      return "NMT state changed";
    case Cia402EventKind::emcy:
      return "EMCY";
    case Cia402EventKind::emcy_reset:
      return "EMCY error reset";
    case Cia402EventKind::drive_fault:
      return "drive fault";
    case Cia402EventKind::drive_state_changed:
      return "drive left operation enabled";
    case Cia402EventKind::tpdo_missing:
      return "TPDO1 missing";
    case Cia402EventKind::wrong_length_pdo:
      return "wrong-length PDO";
    case Cia402EventKind::unknown_cob_id:
      return "unknown COB-ID";
    case Cia402EventKind::bus_off:
      return "bus-off";
    case Cia402EventKind::channel_error:
      return "channel error";
    case Cia402EventKind::malformed_frame:
      return "malformed frame";
    case Cia402EventKind::configuration_skipped:
      return "configuration step skipped";
  }
  return "unknown event";
}

std::string describe(const Cia402Event& e) {
  const std::string where =
      e.axis >= 0 ? fmt::format("node {} (axis {})", e.node, e.axis) : std::string("bus");
  const std::string stop =
      e.stopped ? (e.axis >= 0 ? "; axis quick-stopped" : "; all axes quick-stopped") : "";
  switch (e.kind) {
    case Cia402EventKind::axis_enabled:
      return fmt::format("{}: operation enabled", where);
    case Cia402EventKind::bring_up_failed:
      return fmt::format("{}: bring-up failed (see bring_up_error){}", where, stop);
    case Cia402EventKind::heartbeat_lost:
      return fmt::format("{}: heartbeat lost{}", where, stop);
    case Cia402EventKind::nmt_state_changed:
      return fmt::format("{}: heartbeat reports NMT state {}{}", where, to_string(e.nmt_state),
                         stop);
    case Cia402EventKind::emcy:
      return fmt::format("{}: EMCY 0x{:04X} ({}), error register 0x{:02X}, vendor {:02X}{}", where,
                         e.code, emcy_class_name(e.code), e.error_register,
                         fmt::join(e.vendor, " "), stop);
    case Cia402EventKind::emcy_reset:
      return fmt::format("{}: EMCY 0x0000, drive error reset", where);
    case Cia402EventKind::drive_fault:
      return fmt::format("{}: statusword 0x{:04X} shows a fault{}", where, e.code, stop);
    case Cia402EventKind::drive_state_changed:
      return fmt::format("{}: drive left operation enabled (statusword 0x{:04X}: {}){}", where,
                         e.code, to_string(decode_statusword(e.code)), stop);
    case Cia402EventKind::tpdo_missing:
      return fmt::format("{}: no TPDO1 for {} cycles{}", where, e.count, stop);
    case Cia402EventKind::wrong_length_pdo:
      return fmt::format("{}: PDO COB-ID 0x{:03X} with {} bytes, mapping has {} ({} so far)", where,
                         e.cob_id, e.length, e.expected_length, e.count);
    case Cia402EventKind::unknown_cob_id:
      return fmt::format("{}: frame with unknown COB-ID 0x{:03X} ({} bytes; {} unknown so far)",
                         where, e.cob_id, e.length, e.count);
    case Cia402EventKind::bus_off:
      return fmt::format("{}: bus-off{}", where, stop);
    case Cia402EventKind::channel_error:
      return fmt::format("{}: channel error: {}{}", where, e.error.message(), stop);
    case Cia402EventKind::malformed_frame:
      return fmt::format("{}: malformed frame COB-ID 0x{:03X} with {} bytes, expected {}{}", where,
                         e.cob_id, e.length, e.expected_length, stop);
    case Cia402EventKind::configuration_skipped:
      if (e.code == kTpdo2Mapping)
        return fmt::format(
            "{}: warning: TPDO2 (following error 0x60F4) not mapped, the drive refused it: "
            "abort 0x{:08X} ({}); running without it",
            where, e.count, sdo_abort_name(static_cast<std::uint32_t>(e.count)));
      return fmt::format(
          "{}: warning: optional object 0x{:04X}:{:02X} skipped: abort 0x{:08X} ({})", where,
          e.code, e.length, e.count, sdo_abort_name(static_cast<std::uint32_t>(e.count)));
  }
  return fmt::format("{}: {}", where, to_string(e.kind));
}

// ---------------------------------------------------------------------------------------------

bool Cia402Timeouts::is_valid(std::string* error) const {
  const std::pair<const char*, nanoseconds> fields[] = {
      {"boot", boot},
      {"first_tpdo", first_tpdo},
      {"fault_reset", fault_reset},
      {"shutdown", shutdown},
      {"switch_on", switch_on},
      {"enable_operation", enable_operation},
      {"halt", halt},
      {"disable_operation", disable_operation},
      {"quick_stop", quick_stop}};
  for (const auto& [name, value] : fields) {
    if (value <= nanoseconds{0}) {
      if (error) *error = fmt::format("{} must be positive, got {} ns", name, value.count());
      return false;
    }
  }
  return true;
}

bool Cia402Master::validate(const Cia402MasterOptions& o, const std::vector<Cia402AxisConfig>& axes,
                            std::string* error) {
  auto fail = [&](std::string m) {
    if (error) *error = std::move(m);
    return false;
  };
  InterpolationPeriod ip;
  if (!to_interpolation_period(o.cycle_period, ip)) {
    return fail(
        fmt::format("cycle_period {} ns cannot be written to 0x60C2 (n x 10^e s with n "
                    "<= 255)",
                    o.cycle_period.count()));
  }
  if (o.sync_cob_id == 0 || o.sync_cob_id > kStandardIdMask) {
    return fail(fmt::format("sync_cob_id 0x{:X} is not an 11-bit COB-ID", o.sync_cob_id));
  }
  if (o.sync_counter_overflow == 1 || o.sync_counter_overflow > 240) {
    return fail(fmt::format("sync_counter_overflow {} must be 0 (no counter) or 2..240",
                            o.sync_counter_overflow));
  }
  if (o.sdo.timeout <= nanoseconds{0}) return fail("sdo.timeout must be positive");
  {
    std::string e;
    if (!o.timeouts.is_valid(&e)) return fail("timeouts." + e);
  }
  if (o.event_capacity == 0) return fail("event_capacity must be at least 1");
  if (o.host_node_id > 127) return fail(fmt::format("host_node_id {} is not 0..127", o.host_node_id));
  if (o.host_node_id != 0 && (o.host_heartbeat_ms == 0 || o.host_heartbeat_timeout_ms <= o.host_heartbeat_ms))
    return fail("host heartbeat: host_heartbeat_ms must be > 0 and below host_heartbeat_timeout_ms");
  if (axes.empty()) return fail("no axes configured");
  std::set<std::uint32_t> ids = {kNmtCobId, o.sync_cob_id};
  if (o.host_node_id != 0) ids.insert(kHeartbeatBase + o.host_node_id);
  auto claim = [&](std::uint32_t id, std::uint8_t node, std::string_view what) {
    if (!ids.insert(id).second) {
      if (error) {
        *error = fmt::format("axis node {}: {} COB-ID 0x{:03X} is already used", node, what, id);
      }
      return false;
    }
    return true;
  };
  for (const auto& a : axes) {
    if (!valid_node_id(a.node)) return fail(fmt::format("node id {} is not 1..127", a.node));
    if (a.sdo && a.sdo->timeout <= nanoseconds{0})
      return fail(fmt::format("axis node {}: sdo.timeout must be positive", a.node));
    std::string e;
    if (a.timeouts && !a.timeouts->is_valid(&e))
      return fail(fmt::format("axis node {}: timeouts.{}", a.node, e));
    if (!claim(kEmcyBase + a.node, a.node, "EMCY") ||
        !claim(kSdoReplyBase + a.node, a.node, "SDO reply") ||
        !claim(kSdoRequestBase + a.node, a.node, "SDO request") ||
        !claim(kHeartbeatBase + a.node, a.node, "heartbeat")) {
      return false;
    }
  }
  for (const auto& a : axes) {
    const PdoMapping m = a.mapping.value_or(PdoMapping::default_for(a.node));
    if (!check_pdo(m.rpdo1, "RPDO1", true, a.node, error) ||
        !check_pdo(m.tpdo1, "TPDO1", false, a.node, error)) {
      return false;
    }
    if (m.tpdo2.enabled && !check_pdo(m.tpdo2, "TPDO2", false, a.node, error)) return false;
    if (!m.rpdo1.enabled || m.rpdo1.find(kControlword) < 0 || m.rpdo1.find(kTargetPosition) < 0) {
      return fail(
          fmt::format("axis node {}: RPDO1 must be enabled and map 0x6040 and 0x607A", a.node));
    }
    if (!m.tpdo1.enabled || m.tpdo1.find(kStatusword) < 0 || m.tpdo1.find(kPositionActual) < 0) {
      return fail(
          fmt::format("axis node {}: TPDO1 must be enabled and map 0x6041 and 0x6064", a.node));
    }
    if (m.rpdo1.transmission_type != 1 || m.tpdo1.transmission_type != 1) {
      return fail(
          fmt::format("axis node {}: RPDO1 and TPDO1 must use transmission type 1 "
                      "(every SYNC)",
                      a.node));
    }
    if (!claim(m.rpdo1.cob_id, a.node, "RPDO1") || !claim(m.tpdo1.cob_id, a.node, "TPDO1")) {
      return false;
    }
    if (m.tpdo2.enabled && !claim(m.tpdo2.cob_id, a.node, "TPDO2")) return false;
  }
  return true;
}

Cia402Master::Cia402Master(Cia402MasterOptions options, std::vector<Cia402AxisConfig> axes)
    : options_(options) {
  std::string error;
  if (!validate(options_, axes, &error)) {
    throw std::invalid_argument("Cia402Master: " + error);
  }
  to_interpolation_period(options_.cycle_period, interpolation_);
  axes_.reserve(axes.size());
  for (auto& c : axes) {
    Axis a(c, c.mapping.value_or(PdoMapping::default_for(c.node)), options_.sdo, options_.timeouts);
    a.state.node = c.node;
    a.positions.resize(std::max<std::size_t>(options_.position_queue_capacity, 1));
    a.heartbeat_timeout = c.heartbeat_timeout.count() > 0
                              ? c.heartbeat_timeout
                              : std::chrono::milliseconds(3 * c.heartbeat_producer_ms);
    auto& s = a.steps;
    if (c.check_device_type)
      s.push_back({false, kDeviceType, 0, 402, 4, "device type: profile 402", false, 0, 0xFFFF});
    if (c.vendor_id)
      s.push_back({false, kIdentity, 1, *c.vendor_id, 4, "identity: vendor-ID", false, 0, ~0u});
    if (c.product_code)
      s.push_back({false, kIdentity, 2, *c.product_code, 4, "identity: product code", false, 0, ~0u});
    s.push_back({true, kModesOfOperation, 0,
                 static_cast<std::uint8_t>(kModeCyclicSynchronousPosition), 1,
                 "modes of operation = 8 (CSP)"});
    // Optional in CiA 402: a drive without it interpolates on the SYNC period it measures.
    if (c.interpolation_period) {
      s.push_back({true, kInterpolationPeriod, 1, interpolation_.value, 1,
                   "interpolation period value", true});
      s.push_back({true, kInterpolationPeriod, 2, static_cast<std::uint8_t>(interpolation_.index),
                   1, "interpolation period index (power of ten)", true});
    }
    s.push_back(
        {true, kProducerHeartbeat, 0, c.heartbeat_producer_ms, 2, "producer heartbeat time (ms)"});
    if (options_.host_node_id != 0)
      s.push_back({true, kConsumerHeartbeat, 1,
                   static_cast<std::uint32_t>(options_.host_node_id) << 16 |
                       options_.host_heartbeat_timeout_ms,
                   4, "consumer heartbeat time (the host's heartbeat)", true});
    if (c.mapping) {
      // CiA 301 order: disable the PDO, zero the count, the entries, the count, the
      // transmission type, enable.
      auto add_pdo = [&](const PdoConfig& p, std::uint16_t comm, std::uint16_t map,
                         std::uint8_t pdo) {
        s.push_back({true, comm, 1, p.cob_id | 0x80000000u, 4, "PDO COB-ID (disable)", false, pdo});
        s.push_back({true, map, 0, 0, 1, "PDO mapping count = 0", false, pdo});
        for (std::size_t k = 0; k < p.count; ++k) {
          s.push_back({true, map, static_cast<std::uint8_t>(k + 1), p.entries[k].mapping_value(), 4,
                       "PDO mapping entry", false, pdo});
        }
        s.push_back({true, map, 0, p.count, 1, "PDO mapping count", false, pdo});
        s.push_back({true, comm, 2, p.transmission_type, 1, "PDO transmission type", false, pdo});
        if (p.enabled) s.push_back({true, comm, 1, p.cob_id, 4, "PDO COB-ID (enable)", false, pdo});
      };
      add_pdo(a.mapping.rpdo1, kRpdo1Communication, kRpdo1Mapping, 1);
      add_pdo(a.mapping.tpdo1, kTpdo1Communication, kTpdo1Mapping, 2);
      add_pdo(a.mapping.tpdo2, kTpdo2Communication, kTpdo2Mapping, 3);
    }
    axes_.push_back(std::move(a));
  }
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    const Axis& a = axes_[i];
    const std::uint8_t n = a.config.node;
    auto route = [&](std::uint32_t id, Route r) {
      routes_[id] = static_cast<std::uint16_t>(static_cast<unsigned>(r) << 8 | i);
    };
    route(a.mapping.tpdo1.cob_id, Route::tpdo1);
    if (a.mapping.tpdo2.enabled) route(a.mapping.tpdo2.cob_id, Route::tpdo2);
    route(kEmcyBase + n, Route::emcy);
    route(kHeartbeatBase + n, Route::heartbeat);
    route(kSdoReplyBase + n, Route::sdo);
  }
  events_.resize(options_.event_capacity);
}

const Cia402AxisConfig& Cia402Master::axis_config(std::size_t i) const {
  assert(i < axes_.size());
  return axes_[i].config;
}

const Cia402AxisState& Cia402Master::axis(std::size_t i) const {
  assert(i < axes_.size());
  return axes_[i].state;
}

SdoClient& Cia402Master::sdo(std::size_t i) {
  assert(i < axes_.size());
  return axes_[i].sdo;
}

int Cia402Master::find_axis(std::uint8_t node) const {
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if (axes_[i].config.node == node) return static_cast<int>(i);
  }
  return -1;
}

bool Cia402Master::bringing_up(std::size_t i) const {
  assert(i < axes_.size());
  return bringing_up_phase(axes_[i].state.phase);
}

bool Cia402Master::any_bringing_up() const {
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    if (bringing_up(i)) return true;
  }
  return false;
}

bool Cia402Master::all_enabled() const {
  for (const auto& a : axes_) {
    if (a.state.phase != AxisPhase::enabled) return false;
  }
  return true;
}

void Cia402Master::enter(Axis& a, AxisPhase phase, nanoseconds now) noexcept {
  a.state.phase = phase;
  a.phase_cycles = 0;
  a.nmt_sent = false;
  a.deadline = now + phase_timeout(a.timeouts, phase);
}

void Cia402Master::bring_up(std::size_t i, nanoseconds now) {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  a.step = 0;
  a.failure = {};
  a.rpdo_active = false;
  a.nmt_started = false;
  a.boot_seen = false;
  a.sdo_started = false;
  a.host_target_set = false;
  a.keep_target = false;
  a.state.have_position = false;
  a.state.heartbeat_lost = false;
  a.state.missing_cycles = 0;
  if (!a.sdo.busy()) a.sdo.acknowledge();
  enter(a, options_.reset_communication ? AxisPhase::resetting : AxisPhase::configuring, now);
  if (!options_.reset_communication) a.nmt_sent = false;  // enter pre-operational goes out first
}

void Cia402Master::bring_up_all(nanoseconds now) {
  for (std::size_t i = 0; i < axes_.size(); ++i) bring_up(i, now);
}

bool Cia402Master::recover(std::size_t i, nanoseconds now) {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  if ((a.state.phase != AxisPhase::stopped && a.state.phase != AxisPhase::failed) ||
      !a.nmt_started || !a.state.have_position) {
    return false;
  }
  if (a.state.heartbeat_lost ||
      (a.state.heartbeat_seen && a.state.nmt_state != NmtState::operational)) {
    bring_up(i, now);  // the node is gone or left operational: start from NMT
    return true;
  }
  a.failure = {};
  a.state.missing_cycles = 0;
  start_enable_sequence(a, now);
  return true;
}

void Cia402Master::quick_stop(std::size_t i) noexcept {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  if (a.state.phase == AxisPhase::enabled) a.state.phase = AxisPhase::stopped;
}

void Cia402Master::end_off(Axis& a, std::uint16_t controlword) noexcept {
  a.state.phase = AxisPhase::off;
  a.off_controlword = controlword;
}

void Cia402Master::shut_down(std::size_t i, nanoseconds now) noexcept {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  if (shutting_down_phase(a.state.phase)) return;  // on its way already
  if (a.state.phase == AxisPhase::enabled) {
    a.keep_target = true;
    enter(a, AxisPhase::halting, now);
    return;
  }
  disable(i, now);
}

void Cia402Master::disable(std::size_t i, nanoseconds now) noexcept {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  const AxisPhase p = a.state.phase;
  if (p == AxisPhase::quick_stopping || p == AxisPhase::disabling_voltage || p == AxisPhase::off)
    return;
  if (!a.rpdo_active) {  // the master never sent it a controlword: nothing to undo
    if (a.sdo_started && a.sdo.busy()) a.sdo_started = false;  // a bring-up step: abandoned
    end_off(a, kCwDisableVoltage);
    return;
  }
  a.keep_target = true;
  if (p == AxisPhase::enabled || p == AxisPhase::stopped || orderly_shutdown_phase(p)) {
    enter(a, AxisPhase::quick_stopping, now);
  } else {
    enter(a, AxisPhase::disabling_voltage, now);  // enabling or failed: no motion to stop
  }
}

bool Cia402Master::all_off() const {
  for (const Axis& a : axes_) {
    const AxisPhase p = a.state.phase;
    if (p == AxisPhase::off || p == AxisPhase::idle) continue;
    if (!a.rpdo_active && !bringing_up_phase(p)) continue;
    return false;
  }
  return true;
}

bool Cia402Master::shutdown_incomplete(std::size_t i) const {
  assert(i < axes_.size());
  return axes_[i].shutdown_incomplete;
}

const Cia402Timeouts& Cia402Master::timeouts(std::size_t i) const {
  assert(i < axes_.size());
  return axes_[i].timeouts;
}

void Cia402Master::advance_shutdown(Axis& a, nanoseconds now) noexcept {
  const AxisPhase p = a.state.phase;
  const Cia402State s = a.state.drive_state;
  // Two RPDOs with the phase's controlword before its statusword counts: the first reply may
  // still show the state before it.
  const bool settled = a.phase_cycles >= 2;
  const bool late = now >= a.deadline;
  auto give_up = [&] {
    a.shutdown_incomplete = true;
    if (p == AxisPhase::disabling_voltage) {
      end_off(a, kCwDisableVoltage);
    } else {
      enter(a, AxisPhase::disabling_voltage, now);
    }
  };
  switch (p) {
    case AxisPhase::halting:
      if (settled && is_fault(s)) {
        enter(a, AxisPhase::disabling_voltage, now);
      } else if (late) {
        enter(a, AxisPhase::disabling_operation, now);
      }
      return;
    case AxisPhase::disabling_operation:
      if (!settled) return;
      if (s == Cia402State::switched_on || s == Cia402State::ready_to_switch_on) {
        enter(a, AxisPhase::switching_off, now);
      } else if (power_off(s)) {
        end_off(a, kCwDisableVoltage);
      } else if (late) {
        give_up();
      }
      return;
    case AxisPhase::switching_off:
      if (!settled) return;
      if (s == Cia402State::ready_to_switch_on) {
        end_off(a, kCwShutdown);
      } else if (power_off(s)) {
        end_off(a, kCwDisableVoltage);
      } else if (late) {
        give_up();
      }
      return;
    case AxisPhase::quick_stopping:
      if (!settled) return;
      if (s == Cia402State::quick_stop_active || power_off(s)) {
        enter(a, AxisPhase::disabling_voltage, now);
      } else if (late) {
        give_up();
      }
      return;
    case AxisPhase::disabling_voltage:
      if (!settled) return;
      if (power_off(s)) {
        end_off(a, kCwDisableVoltage);
      } else if (late) {
        give_up();
      }
      return;
    default:
      return;
  }
}

bool Cia402Master::is_cyclic_output(std::uint32_t cob_id) const noexcept {
  if (cob_id == options_.sync_cob_id) return true;
  for (const Axis& a : axes_)
    if (a.mapping.rpdo1.cob_id == cob_id) return true;
  return false;
}

bool Cia402Master::set_target(std::size_t i, std::int32_t target) noexcept {
  assert(i < axes_.size());
  Axis& a = axes_[i];
  if (a.state.phase != AxisPhase::enabled) return false;
  a.state.target_counts = target;
  a.host_target_set = true;
  return true;
}

void Cia402Master::start_enable_sequence(Axis& a, nanoseconds now) noexcept {
  // A drive in quick stop (or still enabled) holds the set-point it last had from us: resume
  // from that target. Taking the actual position instead would step the set-point by the
  // following error, or by the load's ringing where the position is measured on the load.
  // Any other state (fault, disabled) has let the set-point go: resume from where it is.
  const bool holds_our_setpoint = a.host_target_set &&
                                  (a.state.drive_state == Cia402State::quick_stop_active ||
                                   a.state.drive_state == Cia402State::operation_enabled);
  a.keep_target = holds_our_setpoint;
  if (!holds_our_setpoint) a.state.target_counts = a.state.position_counts;
  a.rpdo_active = true;
  switch (a.state.drive_state) {
    case Cia402State::fault:
    case Cia402State::fault_reaction_active:
      enter(a, AxisPhase::fault_reset_low, now);
      break;
    case Cia402State::quick_stop_active:
      enter(a, AxisPhase::disabling, now);
      break;
    default:
      enter(a, AxisPhase::shutting_down, now);
      break;
  }
}

bool Cia402Master::push(FrameSink& out, const CanFrame& f) noexcept {
  if (out.push(f)) return true;
  ++stats_.transmit_refused;
  return false;
}

void Cia402Master::fail(std::size_t i, nanoseconds now) noexcept {
  Axis& a = axes_[i];
  if (a.failure.phase == AxisPhase::idle) a.failure.phase = a.state.phase;
  a.failure.statusword = a.state.statusword;
  a.failure.have_statusword = a.state.tpdo1_received > 0;
  a.state.phase = AxisPhase::failed;
  Cia402Event e = axis_event(Cia402EventKind::bring_up_failed, i);
  e.time = now;
  e.error = make_error_code(CanopenErrc::bring_up_failed);
  e.stopped = a.rpdo_active;
  push_event(e);
}

void Cia402Master::advance(std::size_t i, nanoseconds now, FrameSink& out) noexcept {
  Axis& a = axes_[i];
  const std::uint8_t n = a.config.node;
  switch (a.state.phase) {
    case AxisPhase::resetting:
      if (!a.nmt_sent) {
        a.boot_seen = false;
        if (push(out, encode_nmt({NmtCommand::reset_communication, n}))) {
          a.nmt_sent = true;
          a.deadline = now + a.timeouts.boot;
        }
        return;
      }
      if (a.boot_seen) {
        enter(a, AxisPhase::configuring, now);
        a.nmt_sent = true;  // reset communication leaves the node in pre-operational
        break;              // start the first SDO at once
      }
      if (now >= a.deadline) fail(i, now);
      return;
    default:
      break;
  }
  switch (a.state.phase) {
    case AxisPhase::configuring: {
      if (!a.nmt_sent) {
        if (!push(out, encode_nmt({NmtCommand::enter_pre_operational, n}))) return;
        a.nmt_sent = true;
      }
      if (a.sdo_started) {
        switch (a.sdo.status()) {
          case SdoStatus::pending:
            return;
          case SdoStatus::failed: {
            const SdoResult r = a.sdo.result();
            a.sdo.acknowledge();
            a.sdo_started = false;
            if (skip_optional_step(i, r, now)) break;
            a.failure.phase = AxisPhase::configuring;
            a.failure.sdo_step = a.step;
            a.failure.sdo = r;
            a.failure.sdo_failed = true;
            fail(i, now);
            return;
          }
          default: {
            const SdoResult r = a.sdo.result();
            a.sdo.acknowledge();
            a.sdo_started = false;
            const SdoStep& done = a.steps[a.step];
            if (!done.write && (r.value & done.mask) != done.value) {
              a.failure.phase = AxisPhase::configuring;
              a.failure.sdo_step = a.step;
              a.failure.sdo = r;
              a.failure.check_mismatch = true;
              fail(i, now);
              return;
            }
            ++a.step;
            break;
          }
        }
      }
      if (a.sdo.busy()) return;  // the host's own transfer: wait for it
      if (a.step < a.steps.size()) {
        const SdoStep& s = a.steps[a.step];
        a.sdo_started = s.write ? a.sdo.write(s.index, s.subindex, s.value, s.size, now, out)
                                : a.sdo.read(s.index, s.subindex, now, out);
        return;
      }
      // Configured: NMT start, then confirm the mode.
      if (!push(out, encode_nmt({NmtCommand::start, n}))) return;
      enter(a, AxisPhase::checking_mode, now);
      a.nmt_started = true;
      // The drive answers SYNCs from the next one on: its replies are matched from there (an
      // earlier SYNC within the reply latency would shift every later sample's time).
      a.reply_sync = syncs_sent_;
      a.state.last_heartbeat = now;
      a.state.heartbeat_lost = false;
      a.sdo_started = a.sdo.read(kModesOfOperationDisplay, 0, now, out);
      return;
    }
    case AxisPhase::checking_mode: {
      if (!a.sdo_started) {
        a.sdo_started = a.sdo.read(kModesOfOperationDisplay, 0, now, out);
        return;
      }
      if (a.sdo.status() == SdoStatus::pending) return;
      const SdoResult r = a.sdo.result();
      a.sdo.acknowledge();
      a.sdo_started = false;
      if (r.error) {
        a.failure.phase = AxisPhase::checking_mode;
        a.failure.sdo = r;
        a.failure.sdo_failed = true;
        fail(i, now);
        return;
      }
      const auto mode = static_cast<std::int8_t>(r.value);
      if (mode != kModeCyclicSynchronousPosition) {
        a.failure.phase = AxisPhase::checking_mode;
        a.failure.mode_read = mode;
        a.failure.mode_mismatch = true;
        fail(i, now);
        return;
      }
      enter(a, AxisPhase::waiting_position, now);
      return;
    }
    case AxisPhase::waiting_position:
      if (a.state.have_position) {
        start_enable_sequence(a, now);
        return;
      }
      if (now >= a.deadline) fail(i, now);
      return;
    case AxisPhase::fault_reset_low:
      // Two cycles of bit 7 low, so that the drive latches it before the rising edge.
      if (a.phase_cycles >= 2) enter(a, AxisPhase::fault_reset_high, now);
      return;
    case AxisPhase::fault_reset_high:
      if (a.phase_cycles > 0 && !is_fault(a.state.drive_state) &&
          a.state.drive_state != Cia402State::unknown) {
        enter(a, AxisPhase::shutting_down, now);
        return;
      }
      if (now >= a.deadline) fail(i, now);
      return;
    case AxisPhase::halting:
    case AxisPhase::disabling_operation:
    case AxisPhase::switching_off:
    case AxisPhase::quick_stopping:
    case AxisPhase::disabling_voltage:
      advance_shutdown(a, now);
      return;
    case AxisPhase::disabling:
    case AxisPhase::shutting_down:
    case AxisPhase::switching_on:
    case AxisPhase::enabling: {
      const AxisPhase p = a.state.phase;
      if (a.phase_cycles > 0 && is_fault(a.state.drive_state)) {
        fail(i, now);
        return;
      }
      if (a.phase_cycles > 0 && a.state.drive_state == phase_goal(p)) {
        switch (p) {
          case AxisPhase::disabling:
            enter(a, AxisPhase::shutting_down, now);
            break;
          case AxisPhase::shutting_down:
            enter(a, AxisPhase::switching_on, now);
            break;
          case AxisPhase::switching_on:
            enter(a, AxisPhase::enabling, now);
            break;
          default: {
            enter(a, AxisPhase::enabled, now);
            if (!a.keep_target) a.state.target_counts = a.state.position_counts;
            a.keep_target = false;
            a.host_target_set = false;
            Cia402Event e = axis_event(Cia402EventKind::axis_enabled, i);
            e.time = now;
            e.code = a.state.statusword;
            push_event(e);
            break;
          }
        }
        return;
      }
      if (now >= a.deadline) fail(i, now);
      return;
    }
    default:
      return;
  }
}

bool Cia402Master::skip_optional_step(std::size_t i, const SdoResult& r, nanoseconds now) noexcept {
  Axis& a = axes_[i];
  const SdoStep& s = a.steps[a.step];
  const bool aborted = r.error == make_error_code(CanopenErrc::sdo_abort);
  const bool missing = aborted && (r.abort_code == sdo_abort::kNoObject ||
                                   r.abort_code == sdo_abort::kNoSubindex);
  // TPDO2 carries the following error only; a drive that cannot map it runs without it.
  const bool tpdo2_unmappable = aborted && s.pdo == 3 && r.abort_code == sdo_abort::kCannotMap;
  if (!(s.optional && missing) && !tpdo2_unmappable) return false;
  Cia402Event e = axis_event(Cia402EventKind::configuration_skipped, i);
  e.time = now;
  e.code = s.index;
  e.length = s.subindex;
  e.count = r.abort_code;
  push_event(e);
  if (tpdo2_unmappable) {
    // Its COB-ID was written invalid first (CiA 301 order): the PDO stays off.
    while (a.step < a.steps.size() && a.steps[a.step].pdo == 3) ++a.step;
    routes_[a.mapping.tpdo2.cob_id] = 0;
    a.mapping.tpdo2.enabled = false;
    return true;
  }
  ++a.step;
  return true;
}

void Cia402Master::monitor(std::size_t i, nanoseconds now) noexcept {
  Axis& a = axes_[i];
  if (!a.nmt_started || a.state.phase == AxisPhase::idle) return;
  if (a.config.heartbeat_producer_ms > 0 && !a.state.heartbeat_lost &&
      now - a.state.last_heartbeat > a.heartbeat_timeout) {
    a.state.heartbeat_lost = true;
    stop_axis(i, Cia402EventKind::heartbeat_lost, now);
  }
}

void Cia402Master::poll(nanoseconds now, FrameSink& out) noexcept {
  now_ = now;
  if (options_.host_node_id != 0 && now >= next_host_heartbeat_) {
    if (push(out, encode_heartbeat({options_.host_node_id, NmtState::operational}))) {
      const auto period = std::chrono::milliseconds(options_.host_heartbeat_ms);
      next_host_heartbeat_ = next_host_heartbeat_.count() == 0 || now - next_host_heartbeat_ > period
                                 ? now + period
                                 : next_host_heartbeat_ + period;
    }
  }
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    Axis& a = axes_[i];
    a.sdo.poll(now, out);
    advance(i, now, out);
    monitor(i, now);
  }
}

bool Cia402Master::cycle_due(nanoseconds now) const noexcept {
  return stats_.cycles == 0 || now >= next_cycle_;
}

CycleStatus Cia402Master::cycle(nanoseconds now, FrameSink& out) noexcept {
  const std::uint64_t refused_before = stats_.transmit_refused;
  // The SYNC schedule: one period after the previous cycle's slot, not after its actual time,
  // so that late calls do not accumulate drift; more than a period late starts a new schedule.
  if (stats_.cycles == 0 || now >= next_cycle_ + options_.cycle_period) {
    if (stats_.cycles != 0) ++stats_.cycle_overruns;
    next_cycle_ = now + options_.cycle_period;
  } else {
    next_cycle_ += options_.cycle_period;
  }
  poll(now, out);
  // TPDO1 bookkeeping for the SYNC of the previous cycle.
  if (stats_.cycles > 0) {
    for (std::size_t i = 0; i < axes_.size(); ++i) {
      Axis& a = axes_[i];
      if (!a.rpdo_active) continue;
      if (a.tpdo1_this_cycle) {
        a.tpdo1_this_cycle = false;
        continue;
      }
      ++a.state.missing_cycles;
      ++a.state.missing_total;
      if (options_.max_missing_cycles > 0 &&
          a.state.missing_cycles == options_.max_missing_cycles) {
        stop_axis(i, Cia402EventKind::tpdo_missing, now);
      }
    }
  }
  SyncMessage sync;
  if (options_.sync_counter_overflow >= 2) {
    sync_counter_ = static_cast<std::uint8_t>(
        sync_counter_ >= options_.sync_counter_overflow ? 1 : sync_counter_ + 1);
    sync.has_counter = true;
    sync.counter = sync_counter_;
  }
  push(out, encode_sync(sync, options_.sync_cob_id));
  syncs_[syncs_sent_ % kSyncHistory] = SyncRecord{now, now};
  ++syncs_sent_;
  for (auto& a : axes_) {
    a.tpdo1_this_cycle = false;
    if (!a.rpdo_active) continue;
    const AxisPhase p = a.state.phase;
    if (waiting_for_state(p) && !a.keep_target) a.state.target_counts = a.state.position_counts;
    a.state.controlword = p == AxisPhase::off ? a.off_controlword : phase_controlword(p);
    const PdoConfig& pdo = a.mapping.rpdo1;
    std::uint32_t values[kMaxPdoEntries] = {};
    for (std::size_t k = 0; k < pdo.count; ++k) {
      switch (pdo.entries[k].index) {
        case kControlword:
          values[k] = a.state.controlword;
          break;
        case kTargetPosition:
          values[k] = static_cast<std::uint32_t>(a.state.target_counts);
          break;
        case kModesOfOperation:
          values[k] = static_cast<std::uint8_t>(kModeCyclicSynchronousPosition);
          break;
        default:
          break;
      }
    }
    push(out, pack_pdo(pdo, std::span<const std::uint32_t>(values, pdo.count)));
    ++a.phase_cycles;
  }
  ++stats_.cycles;
  return stats_.transmit_refused == refused_before ? CycleStatus::ok
                                                   : CycleStatus::transmit_refused;
}

// ---------------------------------------------------------------------------------------------
// Receive side

void Cia402Master::on_frame(const ReceivedFrame& rx) noexcept {
  ++stats_.frames_received;
  if (rx.own) {
    // The transmit confirmation of a SYNC carries its transmit timestamp: the time the
    // drives' values of this cycle belong to.
    if (!rx.frame.error && !rx.frame.extended && rx.frame.id == options_.sync_cob_id)
      on_sync_echo(rx.timestamp);
    return;
  }
  const CanFrame& f = rx.frame;
  if (f.error) {
    ++stats_.error_frames;
    if ((f.id & kCanErrBusOff) != 0) on_bus_off(now_);
    return;
  }
  Route route = Route::none;
  std::size_t i = 0;
  if (!f.extended && !f.fd && !f.remote && f.id <= kStandardIdMask) {
    const std::uint16_t r = routes_[f.id];
    route = static_cast<Route>(r >> 8);
    i = r & 0xFFu;
  }
  switch (route) {
    case Route::tpdo1:
    case Route::tpdo2:
      on_tpdo(i, route, rx);
      return;
    case Route::emcy:
      on_emcy(i, f);
      return;
    case Route::heartbeat:
      on_heartbeat(i, f);
      return;
    case Route::sdo:
      if (f.len != 8) {
        ++stats_.malformed_frames;
      }
      axes_[i].sdo.on_frame(f);
      return;
    case Route::none:
      break;
  }
  ++stats_.unknown_cob_ids;
  if (last_unknown_report_ < nanoseconds{0} ||
      now_ - last_unknown_report_ >= options_.report_interval) {
    last_unknown_report_ = now_;
    Cia402Event e;
    e.kind = Cia402EventKind::unknown_cob_id;
    e.time = now_;
    e.cob_id = f.id;
    e.length = f.len;
    e.count = stats_.unknown_cob_ids;
    push_event(e);
  }
}

void Cia402Master::on_tpdo(std::size_t i, Route route, const ReceivedFrame& rx) noexcept {
  Axis& a = axes_[i];
  const bool first = route == Route::tpdo1;
  const PdoConfig& pdo = first ? a.mapping.tpdo1 : a.mapping.tpdo2;
  std::uint32_t values[kMaxPdoEntries] = {};
  const DecodeStatus s = unpack_pdo(pdo, rx.frame, values, first ? "TPDO1" : "TPDO2");
  if (!s) {
    ++a.state.wrong_length_pdos;
    ++stats_.wrong_length_pdos;
    if (a.last_length_report < nanoseconds{0} ||
        now_ - a.last_length_report >= options_.report_interval) {
      a.last_length_report = now_;
      Cia402Event e = axis_event(Cia402EventKind::wrong_length_pdo, i);
      e.time = now_;
      e.cob_id = rx.frame.id;
      e.length = rx.frame.len;
      e.expected_length = pdo.length_bytes();
      e.count = a.state.wrong_length_pdos;
      push_event(e);
    }
    return;
  }
  const nanoseconds t = rx.timestamp.count() != 0 ? rx.timestamp : now_;
  auto& st = a.state;
  for (std::size_t k = 0; k < pdo.count; ++k) {
    const PdoEntry& entry = pdo.entries[k];
    switch (entry.index) {
      case kStatusword:
        st.statusword = static_cast<std::uint16_t>(values[k]);
        st.drive_state = decode_statusword(st.statusword);
        break;
      case kPositionActual: {
        st.position_counts = sign_extend(values[k], entry.bits);
        st.position_time = t;
        st.have_position = true;
        std::uint64_t index = 0;
        if (!match_sync(a, t, index)) {
          ++st.unmatched_positions;
          break;
        }
        PositionSample p;
        p.position_counts = st.position_counts;
        p.sample_time = syncs_[index % kSyncHistory].time + options_.sample_offset;
        p.receive_time = t;
        p.sync_index = index;
        st.position_sample_time = p.sample_time;
        if (a.positions_count == a.positions.size()) {  // full: drop the oldest
          a.positions_head = (a.positions_head + 1) % a.positions.size();
          --a.positions_count;
          ++st.positions_dropped;
        }
        a.positions[(a.positions_head + a.positions_count) % a.positions.size()] = p;
        ++a.positions_count;
        break;
      }
      case kFollowingError:
        st.following_error_counts = sign_extend(values[k], entry.bits);
        st.following_error_time = t;
        break;
      case kVelocityActual:
        st.velocity_counts_s = sign_extend(values[k], entry.bits);
        break;
      default:
        break;
    }
  }
  if (first) {
    ++st.tpdo1_received;
    st.missing_cycles = 0;
    a.tpdo1_this_cycle = true;
  } else {
    ++st.tpdo2_received;
  }
  if (st.phase == AxisPhase::enabled && pdo.find(kStatusword) >= 0) {
    if (is_fault(st.drive_state)) {
      stop_axis(i, Cia402EventKind::drive_fault, now_);
    } else if (st.drive_state != Cia402State::operation_enabled) {
      stop_axis(i, Cia402EventKind::drive_state_changed, now_);
    }
  }
}

bool Cia402Master::match_sync(Axis& a, nanoseconds received, std::uint64_t& index) noexcept {
  if (syncs_sent_ == 0) return false;
  const nanoseconds latency =
      options_.max_reply_latency.count() > 0 ? options_.max_reply_latency : options_.cycle_period;
  std::uint64_t k = std::max(a.reply_sync,
                             syncs_sent_ > kSyncHistory ? syncs_sent_ - kSyncHistory : 0);
  // A SYNC whose reply is overdue lost it: the frame answers a later one.
  while (k < syncs_sent_ && syncs_[k % kSyncHistory].time + latency <= received) ++k;
  if (k >= syncs_sent_) return false;  // every SYNC answered: a duplicate
  index = k;
  a.reply_sync = k + 1;
  return true;
}

void Cia402Master::on_sync_echo(nanoseconds timestamp) noexcept {
  if (timestamp.count() == 0) return;
  // An echo later than the next SYNC's queueing belongs to that one (the earlier SYNC never
  // went out, e.g. dropped from a full transmit backlog).
  while (sync_echoes_ + 1 < syncs_sent_ &&
         syncs_[(sync_echoes_ + 1) % kSyncHistory].queued <= timestamp)
    ++sync_echoes_;
  if (syncs_sent_ > kSyncHistory && sync_echoes_ < syncs_sent_ - kSyncHistory)
    sync_echoes_ = syncs_sent_ - kSyncHistory;
  if (sync_echoes_ >= syncs_sent_) return;
  syncs_[sync_echoes_ % kSyncHistory].time = timestamp;
  ++sync_echoes_;
}

bool Cia402Master::pop_position(std::size_t axis, PositionSample& out) noexcept {
  if (axis >= axes_.size()) return false;
  Axis& a = axes_[axis];
  if (a.positions_count == 0) return false;
  out = a.positions[a.positions_head];
  a.positions_head = (a.positions_head + 1) % a.positions.size();
  --a.positions_count;
  return true;
}

std::optional<nanoseconds> Cia402Master::sync_time(std::uint64_t index) const noexcept {
  if (index >= syncs_sent_ || index + kSyncHistory < syncs_sent_) return std::nullopt;
  return syncs_[index % kSyncHistory].time;
}

void Cia402Master::report_malformed(std::size_t i, const CanFrame& f,
                                    const DecodeStatus& s) noexcept {
  ++stats_.malformed_frames;
  Cia402Event e = axis_event(Cia402EventKind::malformed_frame, i);
  e.time = now_;
  e.cob_id = f.id;
  e.length = f.len;
  e.expected_length = s.expected_min;
  // A malformed EMCY is still an emergency: stop (as stop_axis() does for an EMCY, keeping
  // this event's COB-ID and lengths).
  Axis& a = axes_[i];
  if (f.id == kEmcyBase + a.config.node) {
    e.code = a.state.statusword;
    e.nmt_state = a.state.nmt_state;
    if (a.state.phase == AxisPhase::enabled) {
      a.state.phase = AxisPhase::stopped;  // cycle() sends 0x02 with the target held
      e.stopped = true;
    } else if (a.state.phase == AxisPhase::stopped || a.state.phase == AxisPhase::failed) {
      e.stopped = a.rpdo_active;
    }
  }
  push_event(e);
}

void Cia402Master::on_emcy(std::size_t i, const CanFrame& f) noexcept {
  EmcyMessage m;
  const DecodeStatus s = decode_emcy(f, m);
  if (!s) {
    report_malformed(i, f, s);
    return;
  }
  Axis& a = axes_[i];
  if (m.error_code == 0) {
    Cia402Event e = axis_event(Cia402EventKind::emcy_reset, i);
    e.time = now_;
    push_event(e);
    return;
  }
  a.state.last_emcy_code = m.error_code;
  ++a.state.emcy_count;
  last_emcy_ = m;
  stop_axis(i, Cia402EventKind::emcy, now_);
}

void Cia402Master::on_heartbeat(std::size_t i, const CanFrame& f) noexcept {
  HeartbeatMessage m;
  const DecodeStatus s = decode_heartbeat(f, m);
  if (!s) {
    report_malformed(i, f, s);
    return;
  }
  Axis& a = axes_[i];
  const NmtState previous = a.state.nmt_state;
  a.state.heartbeat_seen = true;
  a.state.nmt_state = m.state;
  a.state.last_heartbeat = now_;
  a.state.heartbeat_lost = false;
  if (m.state == NmtState::boot_up) a.boot_seen = true;
  if (!a.nmt_started || a.state.phase == AxisPhase::checking_mode) return;
  if (m.state != NmtState::operational &&
      (previous == NmtState::operational || m.state == NmtState::boot_up)) {
    stop_axis(i, Cia402EventKind::nmt_state_changed, now_);
  }
}

// ---------------------------------------------------------------------------------------------
// Stopping and events

void Cia402Master::stop_axis(std::size_t i, Cia402EventKind reason, nanoseconds now) noexcept {
  Axis& a = axes_[i];
  bool stopped = false;
  Cia402Event e = axis_event(reason, i);
  e.time = now;
  e.code = a.state.statusword;
  e.nmt_state = a.state.nmt_state;
  e.count = a.state.missing_cycles;
  if (reason == Cia402EventKind::emcy) {
    e.code = last_emcy_.error_code;
    e.error_register = last_emcy_.error_register;
    e.vendor = last_emcy_.vendor;
  }
  const bool emergency_message =
      reason == Cia402EventKind::emcy || reason == Cia402EventKind::malformed_frame;
  if (a.state.phase == AxisPhase::enabled) {
    a.state.phase = AxisPhase::stopped;  // cycle() sends 0x02 with the target held
    stopped = true;
  } else if (bringing_up_phase(a.state.phase) && emergency_message) {
    // Drives repeat active errors after a reset: the bring-up's fault reset deals with a
    // fault, and a fault during the enable steps fails them. Report, do not abort.
  } else if (bringing_up_phase(a.state.phase)) {
    a.failure.phase = a.state.phase;
    a.failure.interrupted = true;
    a.failure.interrupted_by = reason;
    e.stopped = a.rpdo_active;
    push_event(e);
    fail(i, now);
    return;
  } else if (a.state.phase == AxisPhase::stopped || a.state.phase == AxisPhase::failed) {
    stopped = a.rpdo_active;  // already sending quick stop
  } else if (orderly_shutdown_phase(a.state.phase)) {
    disable(i, now);  // a fault while the run ends: the fault path from here
    stopped = true;
  }
  e.stopped = stopped;
  push_event(e);
}

void Cia402Master::stop_all(Cia402EventKind reason, nanoseconds now) noexcept {
  bool any = false;
  for (std::size_t i = 0; i < axes_.size(); ++i) {
    Axis& a = axes_[i];
    if (a.state.phase == AxisPhase::enabled) {
      a.state.phase = AxisPhase::stopped;
      any = true;
    } else if (bringing_up_phase(a.state.phase)) {
      a.failure.phase = a.state.phase;
      a.failure.interrupted = true;
      a.failure.interrupted_by = reason;
      fail(i, now);
      any = true;
    }
  }
  (void)any;
}

void Cia402Master::on_bus_off(nanoseconds now) noexcept {
  Cia402Event e;
  e.kind = Cia402EventKind::bus_off;
  e.time = now;
  e.stopped = true;
  push_event(e);
  stop_all(Cia402EventKind::bus_off, now);
}

void Cia402Master::on_channel_error(std::error_code error, nanoseconds now) noexcept {
  if (!error || error == std::errc::no_buffer_space || error == std::errc::operation_would_block) {
    return;  // busy: the runner resends next cycle
  }
  if (error == last_channel_error_ && last_channel_error_time_ >= nanoseconds{0} &&
      now - last_channel_error_time_ < options_.report_interval) {
    stop_all(Cia402EventKind::channel_error, now);
    return;
  }
  last_channel_error_ = error;
  last_channel_error_time_ = now;
  Cia402Event e;
  e.kind = Cia402EventKind::channel_error;
  e.time = now;
  e.error = error;
  e.stopped = true;
  push_event(e);
  stop_all(Cia402EventKind::channel_error, now);
}

Cia402Event Cia402Master::axis_event(Cia402EventKind kind, std::size_t i) const noexcept {
  Cia402Event e;
  e.kind = kind;
  e.axis = static_cast<int>(i);
  e.node = axes_[i].config.node;
  e.time = now_;
  return e;
}

void Cia402Master::push_event(const Cia402Event& e) noexcept {
  if (event_count_ == events_.size()) {
    ++stats_.events_dropped;
    return;
  }
  events_[(event_head_ + event_count_) % events_.size()] = e;
  ++event_count_;
}

bool Cia402Master::pop_event(Cia402Event& out) noexcept {
  if (event_count_ == 0) return false;
  out = events_[event_head_];
  event_head_ = (event_head_ + 1) % events_.size();
  --event_count_;
  return true;
}

std::string Cia402Master::explain(const Cia402Event& e) const {
  std::string text = describe(e);
  if (e.kind == Cia402EventKind::bring_up_failed && e.axis >= 0 &&
      static_cast<std::size_t>(e.axis) < axes_.size()) {
    const std::string why = bring_up_error(static_cast<std::size_t>(e.axis));
    if (!why.empty()) text += ": " + why;
  }
  return text;
}

std::string Cia402Master::bring_up_error(std::size_t i) const {
  assert(i < axes_.size());
  const Axis& a = axes_[i];
  if (a.state.phase != AxisPhase::failed) return {};
  const Failure& f = a.failure;
  const std::uint8_t n = a.config.node;
  const std::string sw = f.have_statusword ? fmt::format("statusword 0x{:04X}: {}", f.statusword,
                                                         to_string(decode_statusword(f.statusword)))
                                           : std::string("no statusword received");
  if (f.interrupted) {
    return fmt::format("node {}: bring-up interrupted during step '{}' by {}", n,
                       to_string(f.phase), to_string(f.interrupted_by));
  }
  switch (f.phase) {
    case AxisPhase::resetting:
      return fmt::format(
          "node {}: step '{}': no boot-up message within {} ms after NMT reset "
          "communication (the drive never answered)",
          n, to_string(f.phase), to_ms(a.timeouts.boot));
    case AxisPhase::configuring: {
      const SdoStep& s = a.steps[std::min(f.sdo_step, a.steps.size() - 1)];
      if (f.check_mismatch)
        return fmt::format(
            "node {}: step 'SDO read 0x{:04X}:{:02X} ({})': the drive has 0x{:X}, expected "
            "0x{:X} (mask 0x{:X}){}",
            n, s.index, s.subindex, s.what, f.sdo.value, s.value, s.mask,
            s.index == kDeviceType ? ": not a CiA 402 drive" : "");
      return fmt::format("node {}: step 'SDO {} 0x{:04X}:{:02X} ({})' failed: {}", n,
                         s.write ? "write" : "read", s.index, s.subindex, s.what,
                         describe(f.sdo, n));
    }
    case AxisPhase::checking_mode:
      if (f.mode_mismatch) {
        return fmt::format(
            "node {}: step 'check 0x6061 after NMT start': modes of operation "
            "display is {}, expected 8 (cyclic synchronous position)",
            n, f.mode_read);
      }
      return fmt::format("node {}: step 'check 0x6061 after NMT start' failed: {}", n,
                         describe(f.sdo, n));
    case AxisPhase::waiting_position:
      return fmt::format(
          "node {}: step '{}': no TPDO1 (COB-ID 0x{:03X}) within {} ms after NMT "
          "start",
          n, to_string(f.phase), a.mapping.tpdo1.cob_id, to_ms(a.timeouts.first_tpdo));
    case AxisPhase::fault_reset_low:
    case AxisPhase::fault_reset_high:
      return fmt::format("node {}: step '{}': the fault did not clear within {} ms ({})", n,
                         to_string(f.phase), to_ms(a.timeouts.fault_reset), sw);
    case AxisPhase::disabling:
    case AxisPhase::shutting_down:
    case AxisPhase::switching_on:
    case AxisPhase::enabling:
      if (f.have_statusword && is_fault(decode_statusword(f.statusword))) {
        return fmt::format("node {}: step '{}': the drive went to fault ({})", n,
                           to_string(f.phase), sw);
      }
      return fmt::format("node {}: step '{}': the drive did not reach '{}' within {} ms ({})", n,
                         to_string(f.phase), to_string(phase_goal(f.phase)),
                         to_ms(phase_timeout(a.timeouts, f.phase)), sw);
    default:
      return fmt::format("node {}: bring-up failed in step '{}'", n, to_string(f.phase));
  }
}

}  // namespace autoshaper::can_io
