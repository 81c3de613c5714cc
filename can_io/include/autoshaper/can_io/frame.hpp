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
  friend bool operator==(const CanFrame& a, const CanFrame& b);
};

// A frame as it came off a channel.
struct ReceivedFrame {
  CanFrame frame;
  std::chrono::nanoseconds timestamp{0};  // receive time (CLOCK_REALTIME for SocketCAN)
  bool own = false;                       // this endpoint sent it (transmit confirmation)
};

}  // namespace autoshaper::can_io
