// CAN error frames (SocketCAN's CAN_ERR_* encoding, linux/can/error.h) decoded into events.
// Both transports deliver error frames in this encoding, so one decoder serves both.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "autoshaper/can_io/frame.hpp"

namespace autoshaper::can_io {

// Error classes: the bits of an error frame's id.
namespace error_class {
inline constexpr std::uint32_t kTxTimeout = 0x001;
inline constexpr std::uint32_t kLostArbitration = 0x002;  // data[0]: bit position
inline constexpr std::uint32_t kController = 0x004;       // data[1]: controller_flags
inline constexpr std::uint32_t kProtocol = 0x008;         // data[2]: type, data[3]: location
inline constexpr std::uint32_t kTransceiver = 0x010;      // data[4]
inline constexpr std::uint32_t kNoAck = 0x020;
inline constexpr std::uint32_t kBusOff = 0x040;
inline constexpr std::uint32_t kBusError = 0x080;
inline constexpr std::uint32_t kRestarted = 0x100;
inline constexpr std::uint32_t kCounters = 0x200;  // data[6]: tx, data[7]: rx errors
inline constexpr std::uint32_t kAll = 0x1FFFFFFF;  // CAN_ERR_MASK
}  // namespace error_class

// Controller problems (data[1] with error_class::kController).
namespace controller_flag {
inline constexpr std::uint8_t kRxOverflow = 0x01;
inline constexpr std::uint8_t kTxOverflow = 0x02;
inline constexpr std::uint8_t kRxWarning = 0x04;
inline constexpr std::uint8_t kTxWarning = 0x08;
inline constexpr std::uint8_t kRxPassive = 0x10;
inline constexpr std::uint8_t kTxPassive = 0x20;
inline constexpr std::uint8_t kActive = 0x40;  // back to error active
}  // namespace controller_flag

// The fault confinement state of a CAN controller.
enum class BusState { error_active, error_warning, error_passive, bus_off };

const char* to_string(BusState state) noexcept;

struct BusErrorEvent {
  std::uint32_t classes = 0;              // error_class bits
  std::optional<BusState> state;          // the state the controller reports it entered, if any
  std::uint8_t lost_arbitration_bit = 0;  // data[0]
  std::uint8_t controller_flags = 0;      // data[1], controller_flag bits
  std::uint8_t protocol_type = 0;         // data[2], CAN_ERR_PROT_* bits
  std::uint8_t protocol_location = 0;     // data[3], CAN_ERR_PROT_LOC_*
  std::uint8_t transceiver = 0;           // data[4], CAN_ERR_TRX_*
  std::optional<std::uint8_t> tx_error_count;  // data[6] when the counters are valid
  std::optional<std::uint8_t> rx_error_count;  // data[7]

  bool has(std::uint32_t error_class_bits) const noexcept {
    return (classes & error_class_bits) != 0;
  }
  bool bus_off() const noexcept { return has(error_class::kBusOff); }
  bool restarted() const noexcept { return has(error_class::kRestarted); }
  // Frames were lost in the controller (rx or tx overflow).
  bool overflow() const noexcept {
    return has(error_class::kController) &&
           (controller_flags & (controller_flag::kRxOverflow | controller_flag::kTxOverflow));
  }
};

// Decodes an error frame (frame.error set, id holding the class bits). A frame that is not an
// error frame decodes to an event with no classes.
BusErrorEvent decode_error_frame(const CanFrame& frame) noexcept;

// The error frame a controller would send for an event (the inverse of decode_error_frame,
// for tests and the in-process bus).
CanFrame make_error_frame(std::uint32_t classes, std::uint8_t controller_flags = 0) noexcept;

// Human-readable, like can-utils' "bus-off,controller-problem{rx-error-passive}".
std::string describe(const BusErrorEvent& event);

}  // namespace autoshaper::can_io
