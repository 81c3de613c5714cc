// A CAN or CAN FD frame as a plain value, independent of SocketCAN's structs.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <span>

namespace autoshaper::can_io {

inline constexpr std::uint32_t kStandardIdMask = 0x7FF;
inline constexpr std::uint32_t kExtendedIdMask = 0x1FFFFFFF;
inline constexpr std::uint32_t kErrorFlag = 0x20000000;  // CAN_ERR_FLAG
inline constexpr std::uint32_t kExtendedFlag = 0x80000000;  // CAN_EFF_FLAG
inline constexpr std::uint32_t kRemoteFlag = 0x40000000;    // CAN_RTR_FLAG
inline constexpr std::uint32_t kErrorClassMask = 0x1FFFFFFF;  // CAN_ERR_MASK
inline constexpr std::size_t kClassicMaxLen = 8;
inline constexpr std::size_t kFdMaxLen = 64;

// CAN FD flags (linux/can.h CANFD_BRS, CANFD_ESI, CANFD_FDF).
inline constexpr std::uint8_t kFdBitRateSwitch = 0x01;
inline constexpr std::uint8_t kFdErrorStateIndicator = 0x02;

struct CanFrame {
  std::uint32_t id = 0;        // 11-bit or 29-bit identifier; for error frames the class bits
  bool extended = false;       // 29-bit identifier
  bool remote = false;         // remote transmission request (classic only)
  bool fd = false;             // CAN FD frame
  bool error = false;          // error frame (id holds CAN_ERR_* class bits, data the details)
  std::uint8_t fd_flags = 0;   // kFdBitRateSwitch | kFdErrorStateIndicator
  std::uint8_t len = 0;        // payload length: 0..8 classic (also the requested length of an
                               // RTR frame), 0..64 FD
  std::uint8_t raw_dlc = 0;    // classic frames with len 8 only: a DLC of 9..15 on the wire, or 0
  std::array<std::uint8_t, kFdMaxLen> data{};

  std::span<const std::uint8_t> payload() const { return {data.data(), len}; }

  // Equal when they are the same frame on the wire: identifier and kind, length, raw DLC,
  // the payload bytes [0, len) (bytes past len are ignored) and, for FD frames, the BRS and
  // ESI flags (other flag bits, such as CANFD_FDF kept from a log, are ignored).
  friend bool operator==(const CanFrame& a, const CanFrame& b);
};

// The identifier with SocketCAN's flag bits (CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_ERR_FLAG), as
// can_filter matches it.
std::uint32_t socketcan_id(const CanFrame& frame) noexcept;

// CAN FD lengths: 0..8, 12, 16, 20, 24, 32, 48, 64.
bool is_fd_length(std::size_t len) noexcept;
std::uint8_t fd_dlc_to_len(std::uint8_t dlc) noexcept;  // dlc & 0x0F -> 0..64
std::uint8_t fd_len_to_dlc(std::size_t len) noexcept;   // rounds up to the next valid length

// Why a frame cannot go on a bus (id too wide, payload too long, RTR with FD, ...), or nullptr
// when it is valid. The text is static; the call never allocates.
const char* frame_problem(const CanFrame& frame) noexcept;

// A frame as it came off a channel.
struct ReceivedFrame {
  CanFrame frame;
  std::chrono::nanoseconds timestamp{0};  // receive time (CLOCK_REALTIME for SocketCAN)
  bool own = false;                       // this endpoint sent it (transmit confirmation)
};

}  // namespace autoshaper::can_io
