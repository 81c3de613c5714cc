#include "autoshaper/can_io/cia402_drive.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace autoshaper::can_io {

using namespace cia402;
using std::chrono::nanoseconds;

Cia402Plant follow_target_plant() {
  return [](std::int32_t target) { return target; };
}

namespace {

// Size in bytes of an object the server knows, or 0.
struct ObjectInfo {
  std::uint8_t size = 0;
  bool writable = false;
  bool is_signed = false;
};

// Mappable objects and their sizes (bytes); 0 if not mappable in that direction.
std::uint8_t mappable_size(std::uint16_t index, std::uint8_t sub, bool receive) {
  if (sub != 0) return 0;
  if (receive) {
    switch (index) {
      case kControlword:
        return 2;
      case kTargetPosition:
        return 4;
      case kModesOfOperation:
        return 1;
      default:
        return 0;
    }
  }
  switch (index) {
    case kStatusword:
      return 2;
    case kPositionActual:
      return 4;
    case kFollowingError:
      return 4;
    case kVelocityActual:
      return 4;
    case kModesOfOperationDisplay:
      return 1;
    case kErrorCode:
      return 2;
    default:
      return 0;
  }
}

bool is_pdo_object(std::uint16_t index) {
  switch (index) {
    case kRpdo1Communication:
    case kRpdo1Mapping:
    case kTpdo1Communication:
    case kTpdo2Communication:
    case kTpdo1Mapping:
    case kTpdo2Mapping:
      return true;
    default:
      return false;
  }
}

// 0 or an abort code; fills info for an existing object.
std::uint32_t lookup(std::uint16_t index, std::uint8_t sub, ObjectInfo& info) {
  auto only_sub0 = [&](std::uint8_t size, bool writable, bool is_signed = false) -> std::uint32_t {
    if (sub != 0) return sdo_abort::kNoSubindex;
    info = {size, writable, is_signed};
    return 0;
  };
  switch (index) {
    case kDeviceType:
      return only_sub0(4, false);
    case kErrorRegister:
      return only_sub0(1, false);
    case kDeviceName:
    case kHardwareVersion:
    case kSoftwareVersion:
      return only_sub0(0, false);  // a string: served by on_sdo
    case kIdentity:
      if (sub > 4) return sdo_abort::kNoSubindex;
      info = {static_cast<std::uint8_t>(sub == 0 ? 1 : 4), false, false};
      return 0;
    case kProducerHeartbeat:
      return only_sub0(2, true);
    case kConsumerHeartbeat:
      if (sub > 1) return sdo_abort::kNoSubindex;
      info = {static_cast<std::uint8_t>(sub == 0 ? 1 : 4), sub == 1, false};
      return 0;
    case kErrorCode:
      return only_sub0(2, false);
    case kControlword:
      return only_sub0(2, true);
    case kStatusword:
      return only_sub0(2, false);
    case kModesOfOperation:
      return only_sub0(1, true, true);
    case kModesOfOperationDisplay:
      return only_sub0(1, false, true);
    case kPositionActual:
      return only_sub0(4, false, true);
    case kVelocityActual:
      return only_sub0(4, false, true);
    case kTargetPosition:
      return only_sub0(4, true, true);
    case kFollowingError:
      return only_sub0(4, false, true);
    case kInterpolationPeriod:
      if (sub == 0)
        info = {1, false, false};
      else if (sub == 1)
        info = {1, true, false};
      else if (sub == 2)
        info = {1, true, true};
      else
        return sdo_abort::kNoSubindex;
      return 0;
    case kRpdo1Communication:
    case kTpdo1Communication:
    case kTpdo2Communication:
      if (sub == 0)
        info = {1, false, false};
      else if (sub == 1)
        info = {4, true, false};
      else if (sub == 2)
        info = {1, true, false};
      else
        return sdo_abort::kNoSubindex;
      return 0;
    case kRpdo1Mapping:
    case kTpdo1Mapping:
    case kTpdo2Mapping:
      if (sub == 0)
        info = {1, true, false};
      else if (sub <= kMaxPdoEntries)
        info = {4, true, false};
      else
        return sdo_abort::kNoSubindex;
      return 0;
    default:
      return sdo_abort::kNoObject;
  }
}

}  // namespace

Cia402Drive::Cia402Drive(Cia402DriveOptions options, Cia402Plant plant)
    : options_(options), plant_(std::move(plant)) {
  assert(valid_node_id(options_.node));
  assert(plant_);
  position_ = previous_position_ = setpoint_ = target_ = options_.initial_position_counts;
  reset_communication();
  reset_application();
}

void Cia402Drive::reset_communication() noexcept {
  heartbeat_ms_ = options_.default_heartbeat_ms;
  mapping_ = PdoMapping::default_for(options_.node);
  if (options_.cia402_default_mapping) {
    // CiA 402: RPDO1 controlword, TPDO1 statusword; TPDO2 not used here: invalid and empty,
    // as an EDS of such a drive describes it (tests/host/data/cia402-default-drive.eds).
    mapping_.rpdo1 = make_pdo(kRpdo1Base + options_.node, {{kControlword, 0, 16}});
    mapping_.tpdo1 = make_pdo(kTpdo1Base + options_.node, {{kStatusword, 0, 16}});
    mapping_.tpdo2 = make_pdo(kTpdo2Base + options_.node, {});
    mapping_.tpdo2.enabled = false;
  }
  sdo_delayed_count_ = 0;
  consumer_ = 0;
  consumer_armed_ = false;
  tpdo1_sync_count_ = tpdo2_sync_count_ = 0;
}

void Cia402Drive::reset_application() noexcept {
  state_ = Cia402State::switch_on_disabled;
  controlword_ = pending_controlword_ = 0;
  rpdo_pending_ = false;
  mode_ = mode_display_ = 0;
  interpolation_ = {1, -3};
  setpoint_ = target_ = position_;
  velocity_ = 0;
  if (!fault_persistent_) {
    error_code_ = 0;
    error_register_ = 0;
  } else {
    state_ = Cia402State::fault;
  }
}

void Cia402Drive::boot(nanoseconds now, FrameSink& out) noexcept {
  powered_ = true;
  out.push(encode_heartbeat({options_.node, NmtState::boot_up}));
  nmt_ = NmtState::pre_operational;
  next_heartbeat_ = now + std::chrono::milliseconds(heartbeat_ms_);
}

void Cia402Drive::power_on(nanoseconds now, FrameSink& out) noexcept {
  now_ = now;
  reset_communication();
  reset_application();
  boot(now, out);
}

std::uint16_t Cia402Drive::statusword() const {
  std::uint16_t sw = statusword_pattern(state_) | kSwRemote;
  switch (state_) {
    case Cia402State::ready_to_switch_on:
    case Cia402State::switched_on:
    case Cia402State::quick_stop_active:
      sw |= kSwVoltageEnabled;
      break;
    case Cia402State::operation_enabled:
      sw |= kSwVoltageEnabled | kSwFollowingCommand;
      if (setpoint_ == position_) sw |= kSwTargetReached;
      break;
    default:
      break;
  }
  return sw;
}

void Cia402Drive::on_frame(const CanFrame& f, nanoseconds now, FrameSink& out) noexcept {
  now_ = now;
  if (!powered_ || f.extended || f.remote || f.fd || f.error) return;
  if (f.id == kNmtCobId) {
    on_nmt(f, now, out);
    return;
  }
  const std::uint32_t watched = consumer_ >> 16 & 0x7F;
  if (watched != 0 && (consumer_ & 0xFFFF) != 0 && f.id == kHeartbeatBase + watched && f.len == 1) {
    consumer_armed_ = true;
    consumer_seen_ = now;
  }
  if (nmt_ == NmtState::stopped) return;  // only NMT (and heartbeat production) when stopped
  if (f.id == kSdoRequestBase + options_.node) {
    on_sdo(f, out);
    return;
  }
  if (nmt_ != NmtState::operational) return;
  if (f.id == kSyncCobId) {
    SyncMessage sync;
    if (!decode_sync(f, sync)) {
      send_emcy(0x8240, static_cast<std::uint8_t>(error_register_ | 0x10), out);  // SYNC length
      return;
    }
    on_sync(now, out);
    return;
  }
  if (mapping_.rpdo1.enabled && f.id == mapping_.rpdo1.cob_id) on_rpdo(f, out);
}

void Cia402Drive::on_nmt(const CanFrame& f, nanoseconds now, FrameSink& out) noexcept {
  NmtMessage m;
  if (!decode_nmt(f, m)) return;
  if (m.node != 0 && m.node != options_.node) return;
  switch (m.command) {
    case NmtCommand::start:
      nmt_ = NmtState::operational;
      break;
    case NmtCommand::stop:
      nmt_ = NmtState::stopped;
      break;
    case NmtCommand::enter_pre_operational:
      nmt_ = NmtState::pre_operational;
      break;
    case NmtCommand::reset_node:
      reset_application();
      reset_communication();
      boot(now, out);
      break;
    case NmtCommand::reset_communication:
      reset_communication();
      boot(now, out);
      break;
  }
}

void Cia402Drive::poll(nanoseconds now, FrameSink& out) noexcept {
  now_ = now;
  // Slow SDO replies that are due, in order.
  std::size_t sent = 0;
  while (sent < sdo_delayed_count_ && sdo_delayed_[sent].due <= now) {
    if (powered_) out.push(sdo_delayed_[sent].frame);
    ++sent;
  }
  if (sent > 0) {
    std::copy(sdo_delayed_.begin() + static_cast<std::ptrdiff_t>(sent),
              sdo_delayed_.begin() + static_cast<std::ptrdiff_t>(sdo_delayed_count_),
              sdo_delayed_.begin());
    sdo_delayed_count_ -= sent;
  }
  finish_enable();
  if (consumer_armed_ && powered_ &&
      now - consumer_seen_ > std::chrono::milliseconds(consumer_ & 0xFFFF)) {
    consumer_armed_ = false;  // re-armed by the next heartbeat
    if (state_ == Cia402State::operation_enabled || state_ == Cia402State::quick_stop_active)
      raise_fault(0x8130, now, out);  // heartbeat error: the host is gone
  }
  if (state_ == Cia402State::fault_reaction_active) state_ = Cia402State::fault;
  if (fault_reset_emcy_ && powered_ && nmt_ != NmtState::stopped) {
    fault_reset_emcy_ = false;
    send_emcy(0x0000, 0, out);  // a reset by SDO in pre-operational: no SYNC to wait for
  }
  if (!powered_ || heartbeat_ms_ == 0) return;
  if (now >= next_heartbeat_) {
    if (out.push(encode_heartbeat({options_.node, nmt_}))) ++stats_.heartbeats_sent;
    next_heartbeat_ += std::chrono::milliseconds(heartbeat_ms_);
    if (next_heartbeat_ <= now) next_heartbeat_ = now + std::chrono::milliseconds(heartbeat_ms_);
  }
}

void Cia402Drive::send_emcy(std::uint16_t code, std::uint8_t reg, FrameSink& out) noexcept {
  EmcyMessage m;
  m.node = options_.node;
  m.error_code = code;
  m.error_register = reg;
  out.push(encode_emcy(m));
}

void Cia402Drive::raise_fault(std::uint16_t code, nanoseconds now, FrameSink& out,
                              bool persistent) noexcept {
  now_ = now;
  fault_persistent_ = persistent;
  error_code_ = code;
  std::uint8_t reg = 0x01;  // generic
  switch (code >> 12) {
    case 0x2:
      reg |= 0x02;
      break;  // current
    case 0x3:
      reg |= 0x04;
      break;  // voltage
    case 0x4:
      reg |= 0x08;
      break;  // temperature
    case 0x8:
      reg |= 0x10;
      break;  // communication
    default:
      break;
  }
  error_register_ = reg;
  state_ = Cia402State::fault_reaction_active;
  setpoint_ = position_;
  if (nmt_ != NmtState::stopped && powered_) send_emcy(code, reg, out);
}

void Cia402Drive::apply_controlword(std::uint16_t cw) noexcept {
  const bool reset_edge = (cw & kCwFaultReset) != 0 && (controlword_ & kCwFaultReset) == 0;
  controlword_ = cw;
  using S = Cia402State;
  if (state_ == S::fault_reaction_active) return;  // completes on the next SYNC / poll
  if (state_ == S::fault) {
    if (reset_edge && !fault_persistent_) {
      state_ = S::switch_on_disabled;
      error_code_ = 0;
      error_register_ = 0;
      fault_reset_emcy_ = true;
    }
    return;
  }
  if ((cw & kCwFaultReset) != 0) return;  // bit 7 set: no other transition
  const Cia402Command c = decode_controlword(cw);
  switch (state_) {
    case S::not_ready_to_switch_on:
      break;
    case S::switch_on_disabled:
      if (c == Cia402Command::shutdown) state_ = S::ready_to_switch_on;  // 2
      break;
    case S::ready_to_switch_on:
      if (c == Cia402Command::switch_on)
        state_ = S::switched_on;  // 3
      else if (c == Cia402Command::enable_operation && options_.enable_delay.count() > 0)
        state_ = S::switched_on;  // 3, then 4 after the delay
      else if (c == Cia402Command::enable_operation)
        state_ = S::operation_enabled;  // 3 + 4
      else if (c == Cia402Command::disable_voltage || c == Cia402Command::quick_stop)
        state_ = S::switch_on_disabled;  // 7
      break;
    case S::switched_on:
      if (c == Cia402Command::enable_operation && options_.enable_delay.count() > 0) {
        if (!enable_pending_) enable_asked_ = now_;  // 4 once the delay is over
        enable_pending_ = true;
      } else if (c == Cia402Command::enable_operation)
        state_ = S::operation_enabled;  // 4
      else if (c == Cia402Command::shutdown)
        state_ = S::ready_to_switch_on;  // 6
      else if (c == Cia402Command::disable_voltage || c == Cia402Command::quick_stop)
        state_ = S::switch_on_disabled;  // 10
      break;
    case S::operation_enabled:
      if (c == Cia402Command::switch_on)
        state_ = S::switched_on;  // 5
      else if (c == Cia402Command::shutdown)
        state_ = S::ready_to_switch_on;  // 8
      else if (c == Cia402Command::disable_voltage)
        state_ = S::switch_on_disabled;  // 9
      else if (c == Cia402Command::quick_stop)
        state_ = S::quick_stop_active;  // 11
      break;
    case S::quick_stop_active:
      if (c == Cia402Command::disable_voltage)
        state_ = S::switch_on_disabled;  // 12
      else if (c == Cia402Command::enable_operation)
        state_ = S::operation_enabled;  // 16
      break;
    default:
      break;
  }
  if (c != Cia402Command::enable_operation || state_ != S::switched_on) enable_pending_ = false;
  if (state_ != S::operation_enabled && state_ != S::quick_stop_active) setpoint_ = position_;
}

void Cia402Drive::finish_enable() noexcept {
  if (!enable_pending_ || state_ != Cia402State::switched_on) return;
  if (now_ - enable_asked_ < options_.enable_delay) return;
  enable_pending_ = false;
  state_ = Cia402State::operation_enabled;
  setpoint_ = target_ = position_;
}

void Cia402Drive::on_sync(nanoseconds now, FrameSink& out) noexcept {
  ++stats_.syncs;
  if (rpdo_pending_) {
    apply_controlword(pending_controlword_);
    rpdo_pending_ = false;
  }
  finish_enable();
  if (fault_reset_emcy_) {
    fault_reset_emcy_ = false;
    send_emcy(0x0000, 0, out);
  }
  if (state_ == Cia402State::fault_reaction_active) state_ = Cia402State::fault;
  previous_position_ = position_;
  switch (state_) {
    case Cia402State::operation_enabled:
      setpoint_ = target_;  // the target received after the previous SYNC
      position_ = plant_(setpoint_);
      if (options_.following_error_window_counts > 0) {
        const std::int64_t error = following_error_counts();  // modular, as the counter
        if ((error < 0 ? -error : error) > options_.following_error_window_counts) {
          raise_fault(0x8611, now, out);  // following error
          state_ = Cia402State::fault;    // the reaction is immediate in this model
        }
      }
      break;
    case Cia402State::quick_stop_active:
      position_ = plant_(setpoint_);  // hold the set-point where the quick stop found it
      break;
    default:
      setpoint_ = position_;
      break;
  }
  const double period_s = static_cast<double>(interpolation_.period().count()) * 1e-9;
  const double v =
      period_s > 0.0
          ? static_cast<double>(static_cast<std::int64_t>(position_) - previous_position_) /
                period_s
          : 0.0;
  velocity_ = static_cast<std::int32_t>(
      std::clamp(v, static_cast<double>(std::numeric_limits<std::int32_t>::min()),
                 static_cast<double>(std::numeric_limits<std::int32_t>::max())));
  send_tpdo(mapping_.tpdo1, tpdo1_sync_count_, out);
  send_tpdo(mapping_.tpdo2, tpdo2_sync_count_, out);
}

std::uint32_t Cia402Drive::object_raw(std::uint16_t index) const noexcept {
  switch (index) {
    case kStatusword:
      return statusword();
    case kPositionActual:
      return static_cast<std::uint32_t>(position_);
    case kFollowingError:
      return static_cast<std::uint32_t>(following_error_counts());
    case kVelocityActual:
      return static_cast<std::uint32_t>(velocity_);
    case kModesOfOperationDisplay:
      return static_cast<std::uint8_t>(mode_display_);
    case kErrorCode:
      return error_code_;
    default:
      return 0;
  }
}

void Cia402Drive::send_tpdo(const PdoConfig& pdo, std::uint32_t& counter, FrameSink& out) noexcept {
  if (!pdo.enabled || pdo.count == 0) return;
  if (++counter < pdo.transmission_type) return;
  counter = 0;
  std::uint32_t values[kMaxPdoEntries] = {};
  for (std::size_t i = 0; i < pdo.count; ++i) values[i] = object_raw(pdo.entries[i].index);
  out.push(pack_pdo(pdo, std::span<const std::uint32_t>(values, pdo.count)));
}

void Cia402Drive::on_rpdo(const CanFrame& f, FrameSink& out) noexcept {
  std::uint32_t values[kMaxPdoEntries] = {};
  const auto& pdo = mapping_.rpdo1;
  if (!unpack_pdo(pdo, f, std::span<std::uint32_t>(values, kMaxPdoEntries), "RPDO1")) {
    ++stats_.rpdo_length_errors;
    send_emcy(0x8210, static_cast<std::uint8_t>(error_register_ | 0x10), out);  // PDO length
    return;
  }
  ++stats_.rpdos;
  for (std::size_t i = 0; i < pdo.count; ++i) {
    switch (pdo.entries[i].index) {
      case kControlword:
        pending_controlword_ = static_cast<std::uint16_t>(values[i]);
        rpdo_pending_ = true;
        break;
      case kTargetPosition:
        target_ = static_cast<std::int32_t>(values[i]);
        break;
      case kModesOfOperation:
        mode_ = static_cast<std::int8_t>(values[i]);
        if (options_.confirm_mode) mode_display_ = mode_;
        break;
      default:
        break;
    }
  }
}

void Cia402Drive::on_sdo(const CanFrame& f, FrameSink& out) noexcept {
  ++stats_.sdo_requests;
  SdoMessage m;
  const std::uint8_t n = options_.node;
  if (!decode_sdo(f, n, true, m)) {
    // Not 8 bytes: answer with an abort naming whatever object the bytes name.
    const std::uint16_t index = f.len >= 3 ? get_le16(f.data.data() + 1) : 0;
    const std::uint8_t sub = f.len >= 4 ? f.data[3] : 0;
    send_sdo(encode_sdo_abort(n, false, index, sub, sdo_abort::kInvalidCommand), out);
    ++stats_.sdo_aborts_sent;
    return;
  }
  std::uint32_t abort = 0;
  if (m.kind != SdoKind::segment) upload_.active = false;  // a new request ends an upload
  switch (m.kind) {
    case SdoKind::upload_request: {
      const std::string_view text = string_object(m.index);
      if (m.subindex == 0 && text.size() > 4) {
        // Initiate a segmented upload, size indicated (0x41).
        CanFrame r = encode_sdo_upload_reply(n, m.index, m.subindex,
                                             static_cast<std::uint32_t>(text.size()), 4);
        r.data[0] = 0x41;
        upload_ = Upload{true, m.index, text, 0, false};
        send_sdo(r, out);
        return;
      }
      std::uint32_t value = 0;
      std::uint8_t size = 0;
      abort = read_object(m.index, m.subindex, value, size);
      if (abort == 0) {
        send_sdo(encode_sdo_upload_reply(n, m.index, m.subindex, value, size), out);
        return;
      }
      break;
    }
    case SdoKind::download_request:
      abort = write_object(m.index, m.subindex, m.value, m.size);
      if (abort == 0) {
        send_sdo(encode_sdo_download_reply(n, m.index, m.subindex), out);
        return;
      }
      break;
    case SdoKind::abort:
      upload_.active = false;
      return;  // the client ended the transfer
    case SdoKind::segment:
      if (upload_.active && (m.command >> 5) == 3) {
        on_upload_segment(m, out);
        return;
      }
      abort = sdo_abort::kInvalidCommand;  // no segmented upload open (downloads: expedited only)
      break;
    default:
      abort = sdo_abort::kInvalidCommand;  // segmented and block transfers are not served
      break;
  }
  send_sdo(encode_sdo_abort(n, false, m.index, m.subindex, abort), out);
  ++stats_.sdo_aborts_sent;
}

void Cia402Drive::on_upload_segment(const SdoMessage& m, FrameSink& out) noexcept {
  const std::uint8_t n = options_.node;
  const bool t = (m.command & 0x10) != 0;
  if (t != upload_.toggle) {
    upload_.active = false;
    send_sdo(encode_sdo_abort(n, false, upload_.index, 0, sdo_abort::kToggleBit), out);
    ++stats_.sdo_aborts_sent;
    return;
  }
  const std::size_t k = std::min<std::size_t>(7, upload_.bytes.size() - upload_.sent);
  const bool last = upload_.sent + k == upload_.bytes.size();
  CanFrame r;
  r.id = kSdoReplyBase + n;
  r.len = 8;
  r.data = {};
  r.data[0] = static_cast<std::uint8_t>((t ? 0x10 : 0x00) | (7 - k) << 1 | (last ? 1 : 0));
  for (std::size_t j = 0; j < k; ++j)
    r.data[1 + j] = static_cast<std::uint8_t>(upload_.bytes[upload_.sent + j]);
  upload_.sent += k;
  upload_.toggle = !upload_.toggle;
  if (last) upload_.active = false;
  send_sdo(r, out);
}

void Cia402Drive::send_sdo(const CanFrame& f, FrameSink& out) noexcept {
  if (options_.sdo_latency.count() <= 0) {
    out.push(f);
    return;
  }
  if (sdo_delayed_count_ == sdo_delayed_.size()) return;  // a flooding client: lost, as on a busy drive
  sdo_delayed_[sdo_delayed_count_++] = DelayedSdo{now_ + options_.sdo_latency, f};
}

std::string_view Cia402Drive::string_object(std::uint16_t index) const noexcept {
  switch (index) {
    case kDeviceName:
      return options_.device_name;
    case kHardwareVersion:
      return options_.hardware_version;
    case kSoftwareVersion:
      return options_.software_version;
    default:
      return {};
  }
}

std::uint32_t Cia402Drive::read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                       std::uint8_t& size) const noexcept {
  ObjectInfo info;
  if (index == kInterpolationPeriod && !options_.has_interpolation_period)
    return sdo_abort::kNoObject;
  if (index == kConsumerHeartbeat && !options_.has_heartbeat_consumer) return sdo_abort::kNoObject;
  if (const auto a = lookup(index, sub, info); a != 0) return a;
  size = info.size;
  auto pdo_comm = [&](const PdoConfig& p) -> std::uint32_t {
    if (sub == 0) return 2;
    if (sub == 1) return p.cob_id | (p.enabled ? 0u : 0x80000000u);
    return p.transmission_type;
  };
  auto pdo_map = [&](const PdoConfig& p) -> std::uint32_t {
    if (sub == 0) return p.count;
    return p.entries[sub - 1u].mapping_value();
  };
  switch (index) {
    case kDeviceType:
      value = options_.device_type;
      break;
    case kErrorRegister:
      value = error_register_;
      break;
    case kIdentity: {
      const std::uint32_t identity[] = {4, options_.vendor_id, options_.product_code,
                                        options_.revision, options_.serial};
      value = identity[sub];
      break;
    }
    case kDeviceName:
    case kHardwareVersion:
    case kSoftwareVersion: {
      // Expedited access to a string: its first bytes (on_sdo serves the whole of it).
      const std::string_view text = string_object(index);
      value = 0;
      size = static_cast<std::uint8_t>(std::min<std::size_t>(4, text.size()));
      for (std::size_t k = 0; k < size; ++k)
        value |= static_cast<std::uint32_t>(static_cast<std::uint8_t>(text[k])) << (8 * k);
      break;
    }
    case kProducerHeartbeat:
      value = heartbeat_ms_;
      break;
    case kConsumerHeartbeat:
      value = sub == 0 ? 1 : consumer_;
      break;
    case kErrorCode:
      value = error_code_;
      break;
    case kControlword:
      value = controlword_;
      break;
    case kStatusword:
      value = statusword();
      break;
    case kModesOfOperation:
      value = static_cast<std::uint8_t>(mode_);
      break;
    case kModesOfOperationDisplay:
      value = static_cast<std::uint8_t>(mode_display_);
      break;
    case kPositionActual:
      value = static_cast<std::uint32_t>(position_);
      break;
    case kVelocityActual:
      value = static_cast<std::uint32_t>(velocity_);
      break;
    case kTargetPosition:
      value = static_cast<std::uint32_t>(target_);
      break;
    case kFollowingError:
      value = static_cast<std::uint32_t>(following_error_counts());
      break;
    case kInterpolationPeriod:
      value = sub == 0 ? 2u
                       : (sub == 1 ? interpolation_.value
                                   : static_cast<std::uint8_t>(interpolation_.index));
      break;
    case kRpdo1Communication:
      value = pdo_comm(mapping_.rpdo1);
      break;
    case kTpdo1Communication:
      value = pdo_comm(mapping_.tpdo1);
      break;
    case kTpdo2Communication:
      value = pdo_comm(mapping_.tpdo2);
      break;
    case kRpdo1Mapping:
      value = pdo_map(mapping_.rpdo1);
      break;
    case kTpdo1Mapping:
      value = pdo_map(mapping_.tpdo1);
      break;
    case kTpdo2Mapping:
      value = pdo_map(mapping_.tpdo2);
      break;
    default:
      return sdo_abort::kNoObject;
  }
  return 0;
}

std::uint32_t Cia402Drive::write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                        std::uint8_t size) noexcept {
  ObjectInfo info;
  if (index == kInterpolationPeriod && !options_.has_interpolation_period)
    return sdo_abort::kNoObject;
  if (index == kConsumerHeartbeat && !options_.has_heartbeat_consumer) return sdo_abort::kNoObject;
  if (const auto a = lookup(index, sub, info); a != 0) return a;
  if (!info.writable) return sdo_abort::kReadOnly;
  if (index == kConsumerHeartbeat) {
    if (size != 0 && size != 4) return sdo_abort::kLengthMismatch;
    consumer_ = value;
    consumer_armed_ = false;
    return 0;
  }
  if (size == 0) size = info.size;
  if (size > info.size) return sdo_abort::kLengthTooHigh;
  if (size < info.size) return sdo_abort::kLengthTooLow;
  if (is_pdo_object(index)) {
    switch (index) {
      case kRpdo1Communication:
        return write_pdo_object(mapping_.rpdo1, true, false, sub, value);
      case kRpdo1Mapping:
        return write_pdo_object(mapping_.rpdo1, true, true, sub, value);
      case kTpdo1Communication:
        return write_pdo_object(mapping_.tpdo1, false, false, sub, value);
      case kTpdo1Mapping:
        return write_pdo_object(mapping_.tpdo1, false, true, sub, value);
      case kTpdo2Communication:
        return write_pdo_object(mapping_.tpdo2, false, false, sub, value);
      case kTpdo2Mapping:
        return write_pdo_object(mapping_.tpdo2, false, true, sub, value);
      default:
        return sdo_abort::kNoObject;
    }
  }
  switch (index) {
    case kProducerHeartbeat:
      heartbeat_ms_ = static_cast<std::uint16_t>(value);
      next_heartbeat_ = now_ + std::chrono::milliseconds(heartbeat_ms_);
      return 0;
    case kControlword:
      apply_controlword(static_cast<std::uint16_t>(value));
      return 0;
    case kModesOfOperation: {
      const auto mode = static_cast<std::int8_t>(value);
      if (mode != kModeCyclicSynchronousPosition) return sdo_abort::kInvalidValue;
      mode_ = mode;
      if (options_.confirm_mode) mode_display_ = mode;
      return 0;
    }
    case kTargetPosition:
      target_ = static_cast<std::int32_t>(value);
      return 0;
    case kInterpolationPeriod:
      if (sub == 1) {
        if (value == 0) return sdo_abort::kValueTooLow;
        interpolation_.value = static_cast<std::uint8_t>(value);
      } else {
        const auto e = static_cast<std::int8_t>(value);
        if (e < -9) return sdo_abort::kValueTooLow;
        if (e > 0) return sdo_abort::kValueTooHigh;
        interpolation_.index = e;
      }
      return 0;
    default:
      return sdo_abort::kReadOnly;
  }
}

std::uint32_t Cia402Drive::write_pdo_object(PdoConfig& pdo, bool receive, bool mapping_object,
                                            std::uint8_t sub, std::uint32_t value) noexcept {
  if (!mapping_object) {
    if (sub == 1) {
      const bool valid = (value & 0x80000000u) == 0;
      if ((value & 0x20000000u) != 0) return sdo_abort::kInvalidValue;  // 29-bit not supported
      const std::uint32_t cob = value & kStandardIdMask;
      if (valid && cob == 0) return sdo_abort::kInvalidValue;
      // CiA 301: a valid COB-ID may not be changed to another valid one directly.
      if (valid && pdo.enabled && cob != pdo.cob_id) return sdo_abort::kInvalidValue;
      pdo.cob_id = cob;
      pdo.enabled = valid;
      return 0;
    }
    if (value == 0 || value > 240) return sdo_abort::kInvalidValue;  // only cyclic synchronous
    pdo.transmission_type = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (pdo.enabled) return sdo_abort::kDeviceState;  // mapping changes only while invalid
  if (sub == 0) {
    if (value > kMaxPdoEntries) return sdo_abort::kPdoLengthExceeded;
    unsigned bits = 0;
    for (std::size_t i = 0; i < value; ++i) {
      const PdoEntry& e = pdo.entries[i];
      if (mappable_size(e.index, e.subindex, receive) * 8u != e.bits || e.bits == 0 ||
          (e.index == kFollowingError && !options_.following_error_mappable)) {
        return sdo_abort::kCannotMap;
      }
      bits += e.bits;
    }
    if (bits > 64) return sdo_abort::kPdoLengthExceeded;
    pdo.count = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (pdo.count != 0) return sdo_abort::kDeviceState;  // write sub 0 = 0 first
  const PdoEntry e = PdoEntry::from_mapping_value(value);
  const std::uint8_t bytes = mappable_size(e.index, e.subindex, receive);
  if (bytes == 0 || bytes * 8u != e.bits) return sdo_abort::kCannotMap;
  if (e.index == kFollowingError && !options_.following_error_mappable) return sdo_abort::kCannotMap;
  pdo.entries[sub - 1u] = e;
  return 0;
}

}  // namespace autoshaper::can_io
