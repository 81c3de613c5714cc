// CANopen (CiA 301) message codecs for the subset the project speaks: NMT, SYNC, EMCY,
// heartbeat / boot-up and expedited SDO. Encoders build a CanFrame; decoders validate the
// COB-ID and the length and return a DecodeStatus that names both when something is wrong.
// Nothing here allocates or throws except the describe/message functions.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "autoshaper/can_io/frame.hpp"

namespace autoshaper::can_io {

// ---------------------------------------------------------------------------------------------
// Errors

enum class CanopenErrc {
  wrong_length = 1,      // payload length does not fit the message
  wrong_cob_id,          // the frame is not the message the decoder was asked for
  unsupported_frame,     // extended, remote, FD or error frame where a CANopen message was due
  invalid_command,       // an NMT command, heartbeat state or SDO command byte that is not valid
  sdo_abort,             // the server (or client) aborted the transfer; see the abort code
  sdo_timeout,           // no reply within the timeout after all retries
  sdo_wrong_object,      // the reply names another index/subindex than the request
  sdo_unexpected_reply,  // a reply that does not belong to an expedited transfer (toggle...)
  sdo_not_expedited,     // (no longer produced: SdoClient follows segmented uploads)
  sdo_busy,              // a transfer to this node is already outstanding
  transmit_failed,       // the outbox or channel refused the frame
  bring_up_failed,       // a CiA 402 bring-up step did not complete
};

const std::error_category& canopen_category() noexcept;
std::error_code make_error_code(CanopenErrc e) noexcept;

}  // namespace autoshaper::can_io

template <>
struct std::is_error_code_enum<autoshaper::can_io::CanopenErrc> : std::true_type {};

namespace autoshaper::can_io {

// The outcome of a decode: success, or what was wrong with which frame. Cheap to copy; the
// message is only built when asked for (not on the real-time path).
struct DecodeStatus {
  CanopenErrc error{};       // value-initialised (0) means success
  std::uint32_t cob_id = 0;  // the frame's identifier
  std::uint8_t length = 0;   // the frame's payload length
  std::uint8_t expected_min = 0;
  std::uint8_t expected_max = 0;
  std::string_view what;  // the message being decoded, e.g. "TPDO1"

  bool ok() const { return error == CanopenErrc{}; }
  explicit operator bool() const { return ok(); }
  std::error_code error_code() const { return ok() ? std::error_code{} : make_error_code(error); }
  // "TPDO1 (COB-ID 0x181): payload of 5 bytes, expected 6" and similar.
  std::string message() const;
};

// ---------------------------------------------------------------------------------------------
// COB-IDs of the pre-defined connection set (node 1..127).

inline constexpr std::uint32_t kNmtCobId = 0x000;
inline constexpr std::uint32_t kSyncCobId = 0x080;
inline constexpr std::uint32_t kEmcyBase = 0x080;
inline constexpr std::uint32_t kTpdo1Base = 0x180;
inline constexpr std::uint32_t kRpdo1Base = 0x200;
inline constexpr std::uint32_t kTpdo2Base = 0x280;
inline constexpr std::uint32_t kRpdo2Base = 0x300;
inline constexpr std::uint32_t kSdoReplyBase = 0x580;
inline constexpr std::uint32_t kSdoRequestBase = 0x600;
inline constexpr std::uint32_t kHeartbeatBase = 0x700;

inline constexpr bool valid_node_id(std::uint8_t node) { return node >= 1 && node <= 127; }

// ---------------------------------------------------------------------------------------------
// Sinks: where sans-IO protocol objects put the frames they want sent.

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  // Returns false when the frame was not accepted (full); the caller counts it.
  virtual bool push(const CanFrame& frame) noexcept = 0;
};

// A fixed-capacity outbox: storage is allocated once at construction, push never allocates.
class FrameOutbox final : public FrameSink {
 public:
  explicit FrameOutbox(std::size_t capacity = 256);
  bool push(const CanFrame& frame) noexcept override;
  std::span<const CanFrame> frames() const { return {frames_.data(), frames_.size()}; }
  std::size_t size() const { return frames_.size(); }
  bool empty() const { return frames_.empty(); }
  std::size_t capacity() const { return capacity_; }
  std::uint64_t overflows() const { return overflows_; }
  void clear() noexcept { frames_.clear(); }

 private:
  std::size_t capacity_;
  std::vector<CanFrame> frames_;
  std::uint64_t overflows_ = 0;
};

// A standard (11-bit) data frame with the given payload (at most 8 bytes, asserted).
CanFrame make_canopen_frame(std::uint32_t cob_id, std::span<const std::uint8_t> payload) noexcept;

// Checks that a frame is a classic standard data frame; the CANopen decoders call it first.
DecodeStatus check_classic(const CanFrame& frame, std::string_view what) noexcept;

// ---------------------------------------------------------------------------------------------
// NMT

enum class NmtCommand : std::uint8_t {
  start = 0x01,
  stop = 0x02,
  enter_pre_operational = 0x80,
  reset_node = 0x81,
  reset_communication = 0x82,
};

struct NmtMessage {
  NmtCommand command = NmtCommand::start;
  std::uint8_t node = 0;  // 0 addresses all nodes
};

CanFrame encode_nmt(NmtMessage message) noexcept;
DecodeStatus decode_nmt(const CanFrame& frame, NmtMessage& out) noexcept;
std::string_view to_string(NmtCommand command) noexcept;

// The NMT state a node reports in its heartbeat.
enum class NmtState : std::uint8_t {
  boot_up = 0x00,
  stopped = 0x04,
  operational = 0x05,
  pre_operational = 0x7F,
};
std::string_view to_string(NmtState state) noexcept;

// ---------------------------------------------------------------------------------------------
// SYNC: empty, or a 1-byte counter (1..overflow value, CiA 301 0x1019).

struct SyncMessage {
  bool has_counter = false;
  std::uint8_t counter = 0;
};

CanFrame encode_sync(SyncMessage message, std::uint32_t cob_id = kSyncCobId) noexcept;
DecodeStatus decode_sync(const CanFrame& frame, SyncMessage& out,
                         std::uint32_t cob_id = kSyncCobId) noexcept;

// ---------------------------------------------------------------------------------------------
// EMCY: error code, error register (0x1001), 5 manufacturer-specific bytes.

struct EmcyMessage {
  std::uint8_t node = 0;
  std::uint16_t error_code = 0;  // 0x0000: error reset / no error
  std::uint8_t error_register = 0;
  std::array<std::uint8_t, 5> vendor{};
};

CanFrame encode_emcy(const EmcyMessage& message) noexcept;
// Accepts COB-IDs 0x081..0x0FF; the node comes from the COB-ID.
DecodeStatus decode_emcy(const CanFrame& frame, EmcyMessage& out) noexcept;
// A short name of the error code's class (CiA 301 table 21 / CiA 402), e.g. "current".
std::string_view emcy_class_name(std::uint16_t error_code) noexcept;

// ---------------------------------------------------------------------------------------------
// Heartbeat / boot-up (0x700 + node, one byte).

struct HeartbeatMessage {
  std::uint8_t node = 0;
  NmtState state = NmtState::boot_up;
};

CanFrame encode_heartbeat(HeartbeatMessage message) noexcept;
DecodeStatus decode_heartbeat(const CanFrame& frame, HeartbeatMessage& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Expedited SDO

// Common abort codes (CiA 301 table 22).
namespace sdo_abort {
inline constexpr std::uint32_t kToggleBit = 0x05030000;
inline constexpr std::uint32_t kTimeout = 0x05040000;
inline constexpr std::uint32_t kInvalidCommand = 0x05040001;
inline constexpr std::uint32_t kOutOfMemory = 0x05040005;
inline constexpr std::uint32_t kUnsupportedAccess = 0x06010000;
inline constexpr std::uint32_t kWriteOnly = 0x06010001;
inline constexpr std::uint32_t kReadOnly = 0x06010002;
inline constexpr std::uint32_t kNoObject = 0x06020000;
inline constexpr std::uint32_t kCannotMap = 0x06040041;
inline constexpr std::uint32_t kPdoLengthExceeded = 0x06040042;
inline constexpr std::uint32_t kIncompatible = 0x06040043;
inline constexpr std::uint32_t kHardware = 0x06060000;
inline constexpr std::uint32_t kLengthMismatch = 0x06070010;
inline constexpr std::uint32_t kLengthTooHigh = 0x06070012;
inline constexpr std::uint32_t kLengthTooLow = 0x06070013;
inline constexpr std::uint32_t kNoSubindex = 0x06090011;
inline constexpr std::uint32_t kInvalidValue = 0x06090030;
inline constexpr std::uint32_t kValueTooHigh = 0x06090031;
inline constexpr std::uint32_t kValueTooLow = 0x06090032;
inline constexpr std::uint32_t kGeneral = 0x08000000;
inline constexpr std::uint32_t kCannotStore = 0x08000020;
inline constexpr std::uint32_t kDeviceState = 0x08000022;
}  // namespace sdo_abort

// The meaning of an abort code ("object does not exist in the object dictionary"), or
// "unknown abort code".
std::string_view sdo_abort_name(std::uint32_t code) noexcept;

enum class SdoKind : std::uint8_t {
  upload_request,    // read request, client -> server (0x40)
  upload_reply,      // expedited read reply, server -> client (0x43/0x47/0x4B/0x4F, or 0x42)
  download_request,  // expedited write, client -> server (0x23/0x27/0x2B/0x2F, or 0x22)
  download_reply,    // write confirmation, server -> client (0x60)
  abort,             // either direction (0x80)
  upload_segmented,  // server starts a segmented upload (0x40/0x41; SdoClient follows it)
  segment,           // a segment request or reply (toggle protocol; index, subindex and
                     // value then hold the raw bytes 1..7)
  other,             // block transfer and other command specifiers
};

struct SdoMessage {
  SdoKind kind = SdoKind::upload_request;
  std::uint8_t command = 0;  // the raw command byte as received
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint8_t size = 0;    // data bytes 1..4 for expedited transfers, 0 if not indicated
  std::uint32_t value = 0;  // data, little-endian; the abort code for aborts
};

// Builders for the messages of an expedited transfer. `size` is 1..4 (asserted).
CanFrame encode_sdo_upload_request(std::uint8_t node, std::uint16_t index,
                                   std::uint8_t sub) noexcept;
CanFrame encode_sdo_upload_reply(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                                 std::uint32_t value, std::uint8_t size) noexcept;
CanFrame encode_sdo_download_request(std::uint8_t node, std::uint16_t index, std::uint8_t sub,
                                     std::uint32_t value, std::uint8_t size) noexcept;
CanFrame encode_sdo_download_reply(std::uint8_t node, std::uint16_t index,
                                   std::uint8_t sub) noexcept;
// `to_server`: a client's abort goes on 0x600+n, a server's on 0x580+n.
CanFrame encode_sdo_abort(std::uint8_t node, bool to_server, std::uint16_t index, std::uint8_t sub,
                          std::uint32_t code) noexcept;

// Decodes an SDO frame; `to_server` says whether it is a request (0x600+n) or a reply
// (0x580+n). The COB-ID must match `node`. SDO frames are always 8 bytes.
DecodeStatus decode_sdo(const CanFrame& frame, std::uint8_t node, bool to_server,
                        SdoMessage& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Little-endian helpers

inline void put_le16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_le32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
inline std::uint16_t get_le16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
inline std::uint32_t get_le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

}  // namespace autoshaper::can_io
