#include "autoshaper/can_io/canopen.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>

namespace autoshaper::can_io {

namespace {

class CanopenCategory final : public std::error_category {
 public:
  const char* name() const noexcept override { return "canopen"; }
  std::string message(int ev) const override {
    switch (static_cast<CanopenErrc>(ev)) {
      case CanopenErrc::wrong_length:
        return "payload length does not fit the message";
      case CanopenErrc::wrong_cob_id:
        return "unexpected COB-ID for this message";
      case CanopenErrc::unsupported_frame:
        return "not a classic standard data frame";
      case CanopenErrc::invalid_command:
        return "invalid command or state byte";
      case CanopenErrc::sdo_abort:
        return "SDO transfer aborted";
      case CanopenErrc::sdo_timeout:
        return "SDO transfer timed out";
      case CanopenErrc::sdo_wrong_object:
        return "SDO reply for another index/subindex";
      case CanopenErrc::sdo_unexpected_reply:
        return "unexpected SDO reply";
      case CanopenErrc::sdo_not_expedited:
        return "SDO server answered with a segmented transfer";
      case CanopenErrc::sdo_busy:
        return "an SDO transfer to this node is already outstanding";
      case CanopenErrc::transmit_failed:
        return "frame could not be queued for transmission";
      case CanopenErrc::bring_up_failed:
        return "CiA 402 bring-up failed";
    }
    return "unknown canopen error";
  }
};

}  // namespace

const std::error_category& canopen_category() noexcept {
  static const CanopenCategory category;
  return category;
}

std::error_code make_error_code(CanopenErrc e) noexcept {
  return {static_cast<int>(e), canopen_category()};
}

std::string DecodeStatus::message() const {
  if (ok()) return fmt::format("{} (COB-ID 0x{:03X}): ok", what, cob_id);
  switch (error) {
    case CanopenErrc::wrong_length:
      if (expected_min == expected_max) {
        return fmt::format("{} (COB-ID 0x{:03X}): payload of {} bytes, expected {}", what, cob_id,
                           length, expected_min);
      }
      return fmt::format("{} (COB-ID 0x{:03X}): payload of {} bytes, expected {} to {}", what,
                         cob_id, length, expected_min, expected_max);
    default:
      return fmt::format("{} (COB-ID 0x{:03X}, {} bytes): {}", what, cob_id, length,
                         make_error_code(error).message());
  }
}

FrameOutbox::FrameOutbox(std::size_t capacity) : capacity_(capacity) { frames_.reserve(capacity); }

bool FrameOutbox::push(const CanFrame& frame) noexcept {
  if (frames_.size() >= capacity_) {
    ++overflows_;
    return false;
  }
  frames_.push_back(frame);  // within the reserved capacity: no allocation
  return true;
}

CanFrame make_canopen_frame(std::uint32_t cob_id, std::span<const std::uint8_t> payload) noexcept {
  assert(cob_id <= kStandardIdMask);
  assert(payload.size() <= kClassicMaxLen);
  CanFrame f;
  f.id = cob_id;
  f.len = static_cast<std::uint8_t>(payload.size());
  std::copy(payload.begin(), payload.end(), f.data.begin());
  return f;
}

namespace {

DecodeStatus status(CanopenErrc e, const CanFrame& f, std::string_view what, std::uint8_t min = 0,
                    std::uint8_t max = 0) {
  DecodeStatus s;
  s.error = e;
  s.cob_id = f.id;
  s.length = f.len;
  s.expected_min = min;
  s.expected_max = max;
  s.what = what;
  return s;
}

DecodeStatus ok_status(const CanFrame& f, std::string_view what) {
  return status(CanopenErrc{}, f, what);
}

DecodeStatus check_length(const CanFrame& f, std::string_view what, std::uint8_t min,
                          std::uint8_t max) {
  if (f.len < min || f.len > max) return status(CanopenErrc::wrong_length, f, what, min, max);
  return ok_status(f, what);
}

}  // namespace

DecodeStatus check_classic(const CanFrame& frame, std::string_view what) noexcept {
  if (frame.extended || frame.remote || frame.fd || frame.error || frame.id > kStandardIdMask ||
      frame.len > kClassicMaxLen) {
    return status(CanopenErrc::unsupported_frame, frame, what);
  }
  return ok_status(frame, what);
}

// ---- NMT ----

CanFrame encode_nmt(NmtMessage m) noexcept {
  const std::uint8_t p[2] = {static_cast<std::uint8_t>(m.command), m.node};
  return make_canopen_frame(kNmtCobId, p);
}

DecodeStatus decode_nmt(const CanFrame& f, NmtMessage& out) noexcept {
  constexpr std::string_view what = "NMT";
  if (auto s = check_classic(f, what); !s) return s;
  if (f.id != kNmtCobId) return status(CanopenErrc::wrong_cob_id, f, what);
  if (auto s = check_length(f, what, 2, 2); !s) return s;
  switch (f.data[0]) {
    case 0x01:
    case 0x02:
    case 0x80:
    case 0x81:
    case 0x82:
      break;
    default:
      return status(CanopenErrc::invalid_command, f, what);
  }
  if (f.data[1] > 127) return status(CanopenErrc::invalid_command, f, what);
  out.command = static_cast<NmtCommand>(f.data[0]);
  out.node = f.data[1];
  return ok_status(f, what);
}

std::string_view to_string(NmtCommand c) noexcept {
  switch (c) {
    case NmtCommand::start:
      return "start";
    case NmtCommand::stop:
      return "stop";
    case NmtCommand::enter_pre_operational:
      return "enter pre-operational";
    case NmtCommand::reset_node:
      return "reset node";
    case NmtCommand::reset_communication:
      return "reset communication";
  }
  return "unknown NMT command";
}

std::string_view to_string(NmtState s) noexcept {
  switch (s) {
    case NmtState::boot_up:
      return "boot-up";
    case NmtState::stopped:
      return "stopped";
    case NmtState::operational:
      return "operational";
    case NmtState::pre_operational:
      return "pre-operational";
  }
  return "unknown NMT state";
}

// ---- SYNC ----

CanFrame encode_sync(SyncMessage m, std::uint32_t cob_id) noexcept {
  CanFrame f = make_canopen_frame(cob_id, {});
  if (m.has_counter) {
    f.len = 1;
    f.data[0] = m.counter;
  }
  return f;
}

DecodeStatus decode_sync(const CanFrame& f, SyncMessage& out, std::uint32_t cob_id) noexcept {
  constexpr std::string_view what = "SYNC";
  if (auto s = check_classic(f, what); !s) return s;
  if (f.id != cob_id) return status(CanopenErrc::wrong_cob_id, f, what);
  if (auto s = check_length(f, what, 0, 1); !s) return s;
  out.has_counter = f.len == 1;
  out.counter = out.has_counter ? f.data[0] : 0;
  return ok_status(f, what);
}

// ---- EMCY ----

CanFrame encode_emcy(const EmcyMessage& m) noexcept {
  assert(valid_node_id(m.node));
  std::uint8_t p[8] = {};
  put_le16(p, m.error_code);
  p[2] = m.error_register;
  std::copy(m.vendor.begin(), m.vendor.end(), p + 3);
  return make_canopen_frame(kEmcyBase + m.node, p);
}

DecodeStatus decode_emcy(const CanFrame& f, EmcyMessage& out) noexcept {
  constexpr std::string_view what = "EMCY";
  if (auto s = check_classic(f, what); !s) return s;
  if (f.id <= kEmcyBase || f.id > kEmcyBase + 127)
    return status(CanopenErrc::wrong_cob_id, f, what);
  if (auto s = check_length(f, what, 8, 8); !s) return s;
  out.node = static_cast<std::uint8_t>(f.id - kEmcyBase);
  out.error_code = get_le16(f.data.data());
  out.error_register = f.data[2];
  std::copy(f.data.begin() + 3, f.data.begin() + 8, out.vendor.begin());
  return ok_status(f, what);
}

std::string_view emcy_class_name(std::uint16_t code) noexcept {
  if (code == 0x0000) return "error reset or no error";
  // 0xFFxx: device specific (CiA 301 table 21); the 0xF class below is the rest of 0xFxxx.
  if ((code & 0xFF00) == 0xFF00) return "device specific";
  switch (code >> 12) {
    case 0x1:
      return "generic error";
    case 0x2:
      return "current";
    case 0x3:
      return "voltage";
    case 0x4:
      return "temperature";
    case 0x5:
      return "device hardware";
    case 0x6:
      return "device software";
    case 0x7:
      return "additional modules";
    case 0x8:
      if ((code & 0xFF00) == 0x8100) return "communication";
      if ((code & 0xFF00) == 0x8200) return "protocol error";
      if ((code & 0xFFF0) == 0x8610) return "following error";
      return "monitoring";
    case 0x9:
      return "external error";
    case 0xF:
      return "additional functions";
    default:
      return "unknown error class";
  }
}

// ---- heartbeat ----

CanFrame encode_heartbeat(HeartbeatMessage m) noexcept {
  assert(valid_node_id(m.node));
  const std::uint8_t p[1] = {static_cast<std::uint8_t>(m.state)};
  return make_canopen_frame(kHeartbeatBase + m.node, p);
}

DecodeStatus decode_heartbeat(const CanFrame& f, HeartbeatMessage& out) noexcept {
  constexpr std::string_view what = "heartbeat";
  if (auto s = check_classic(f, what); !s) return s;
  if (f.id <= kHeartbeatBase || f.id > kHeartbeatBase + 127) {
    return status(CanopenErrc::wrong_cob_id, f, what);
  }
  if (auto s = check_length(f, what, 1, 1); !s) return s;
  // Bit 7 is the toggle bit of node guarding; heartbeats send it as 0.
  switch (f.data[0] & 0x7F) {
    case 0x00:
    case 0x04:
    case 0x05:
    case 0x7F:
      break;
    default:
      return status(CanopenErrc::invalid_command, f, what);
  }
  out.node = static_cast<std::uint8_t>(f.id - kHeartbeatBase);
  out.state = static_cast<NmtState>(f.data[0] & 0x7F);
  return ok_status(f, what);
}

// ---- SDO ----

std::string_view sdo_abort_name(std::uint32_t code) noexcept {
  switch (code) {
    case 0x05030000:
      return "toggle bit not alternated";
    case 0x05040000:
      return "SDO protocol timed out";
    case 0x05040001:
      return "client/server command specifier not valid or unknown";
    case 0x05040002:
      return "invalid block size";
    case 0x05040003:
      return "invalid sequence number";
    case 0x05040004:
      return "CRC error";
    case 0x05040005:
      return "out of memory";
    case 0x06010000:
      return "unsupported access to an object";
    case 0x06010001:
      return "attempt to read a write-only object";
    case 0x06010002:
      return "attempt to write a read-only object";
    case 0x06020000:
      return "object does not exist in the object dictionary";
    case 0x06040041:
      return "object cannot be mapped to the PDO";
    case 0x06040042:
      return "number and length of mapped objects would exceed the PDO length";
    case 0x06040043:
      return "general parameter incompatibility";
    case 0x06040047:
      return "general internal incompatibility in the device";
    case 0x06060000:
      return "access failed due to a hardware error";
    case 0x06070010:
      return "data type does not match, length of service parameter does not match";
    case 0x06070012:
      return "data type does not match, length of service parameter too high";
    case 0x06070013:
      return "data type does not match, length of service parameter too low";
    case 0x06090011:
      return "subindex does not exist";
    case 0x06090030:
      return "invalid value for parameter";
    case 0x06090031:
      return "value of parameter written too high";
    case 0x06090032:
      return "value of parameter written too low";
    case 0x06090036:
      return "maximum value is less than minimum value";
    case 0x060A0023:
      return "resource not available: SDO connection";
    case 0x08000000:
      return "general error";
    case 0x08000020:
      return "data cannot be transferred or stored to the application";
    case 0x08000021:
      return "data cannot be transferred or stored because of local control";
    case 0x08000022:
      return "data cannot be transferred or stored because of the present device state";
    case 0x08000023:
      return "object dictionary not present or dynamic generation failed";
    case 0x08000024:
      return "no data available";
    default:
      return "unknown abort code";
  }
}

namespace {

CanFrame sdo_frame(std::uint32_t cob_id, std::uint8_t command, std::uint16_t index,
                   std::uint8_t sub, std::uint32_t value) {
  std::uint8_t p[8] = {};
  p[0] = command;
  put_le16(p + 1, index);
  p[3] = sub;
  put_le32(p + 4, value);
  return make_canopen_frame(cob_id, p);
}

std::uint32_t masked(std::uint32_t value, std::uint8_t size) {
  return size >= 4 ? value : value & ((1u << (8 * size)) - 1u);
}

}  // namespace

CanFrame encode_sdo_upload_request(std::uint8_t node, std::uint16_t index,
                                   std::uint8_t sub) noexcept {
  assert(valid_node_id(node));
  return sdo_frame(kSdoRequestBase + node, 0x40, index, sub, 0);
}

CanFrame encode_sdo_upload_reply(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                                 std::uint32_t value, std::uint8_t size) noexcept {
  assert(valid_node_id(node) && size >= 1 && size <= 4);
  const auto cmd = static_cast<std::uint8_t>(0x43 | ((4 - size) << 2));
  return sdo_frame(kSdoReplyBase + node, cmd, index, sub, masked(value, size));
}

CanFrame encode_sdo_download_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                                     std::uint32_t value, std::uint8_t size) noexcept {
  assert(valid_node_id(node) && size >= 1 && size <= 4);
  const auto cmd = static_cast<std::uint8_t>(0x23 | ((4 - size) << 2));
  return sdo_frame(kSdoRequestBase + node, cmd, index, sub, masked(value, size));
}

CanFrame encode_sdo_download_reply(std::uint8_t node, std::uint16_t index,
                                   std::uint8_t sub) noexcept {
  assert(valid_node_id(node));
  return sdo_frame(kSdoReplyBase + node, 0x60, index, sub, 0);
}

CanFrame encode_sdo_abort(std::uint8_t node, bool to_server, std::uint16_t index, std::uint8_t sub,
                          std::uint32_t code) noexcept {
  assert(valid_node_id(node));
  return sdo_frame((to_server ? kSdoRequestBase : kSdoReplyBase) + node, 0x80, index, sub, code);
}

DecodeStatus decode_sdo(const CanFrame& f, std::uint8_t node, bool to_server,
                        SdoMessage& out) noexcept {
  const std::string_view what = to_server ? "SDO request" : "SDO reply";
  if (auto s = check_classic(f, what); !s) return s;
  if (f.id != (to_server ? kSdoRequestBase : kSdoReplyBase) + node) {
    return status(CanopenErrc::wrong_cob_id, f, what);
  }
  if (auto s = check_length(f, what, 8, 8); !s) return s;
  const std::uint8_t cmd = f.data[0];
  out.command = cmd;
  out.index = get_le16(f.data.data() + 1);
  out.subindex = f.data[3];
  out.value = get_le32(f.data.data() + 4);
  out.size = 0;
  const bool expedited = (cmd & 0x02) != 0;
  const bool size_indicated = (cmd & 0x01) != 0;
  const auto n = static_cast<std::uint8_t>((cmd >> 2) & 0x03);
  const unsigned ccs = cmd >> 5;
  if (cmd == 0x80) {
    out.kind = SdoKind::abort;
    return ok_status(f, what);
  }
  if (to_server) {
    switch (ccs) {
      case 1:  // initiate download
        if (!expedited) {
          out.kind = SdoKind::other;  // segmented download: not supported
          return ok_status(f, what);
        }
        out.kind = SdoKind::download_request;
        out.size = size_indicated ? static_cast<std::uint8_t>(4 - n) : 0;
        // Bytes past the indicated size are undefined on the wire: not part of the value.
        if (out.size != 0) out.value = masked(out.value, out.size);
        return ok_status(f, what);
      case 2:  // initiate upload
        out.kind = SdoKind::upload_request;
        return ok_status(f, what);
      case 0:
      case 3:
        out.kind = SdoKind::segment;
        return ok_status(f, what);
      default:
        out.kind = SdoKind::other;
        return ok_status(f, what);
    }
  }
  switch (ccs) {
    case 2:  // initiate upload response
      if (!expedited) {
        out.kind = SdoKind::upload_segmented;
        return ok_status(f, what);
      }
      out.kind = SdoKind::upload_reply;
      out.size = size_indicated ? static_cast<std::uint8_t>(4 - n) : 0;
      if (out.size != 0) out.value = masked(out.value, out.size);
      return ok_status(f, what);
    case 3:  // initiate download response
      out.kind = SdoKind::download_reply;
      return ok_status(f, what);
    case 0:
    case 1:
      out.kind = SdoKind::segment;
      return ok_status(f, what);
    default:
      out.kind = SdoKind::other;
      return ok_status(f, what);
  }
}

}  // namespace autoshaper::can_io
