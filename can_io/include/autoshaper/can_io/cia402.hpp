// CiA 402 drive profile facts shared by the master and the drive side: object indices,
// controlword commands, the power state machine's states and their statusword patterns.
#pragma once

#include <chrono>
#include <cstdint>
#include <string_view>

namespace autoshaper::can_io {

namespace cia402 {
inline constexpr std::uint16_t kDeviceType = 0x1000;
inline constexpr std::uint16_t kErrorRegister = 0x1001;
inline constexpr std::uint16_t kDeviceName = 0x1008;       // VISIBLE_STRING, constant
inline constexpr std::uint16_t kHardwareVersion = 0x1009;  // VISIBLE_STRING, constant
inline constexpr std::uint16_t kSoftwareVersion = 0x100A;  // VISIBLE_STRING, constant
inline constexpr std::uint16_t kIdentity = 0x1018;  // vendor, product, revision, serial (u32)
inline constexpr std::uint16_t kConsumerHeartbeat = 0x1016;  // sub 1: node << 16 | ms
inline constexpr std::uint16_t kProducerHeartbeat = 0x1017;
inline constexpr std::uint16_t kRpdo1Communication = 0x1400;
inline constexpr std::uint16_t kRpdo1Mapping = 0x1600;
inline constexpr std::uint16_t kTpdo1Communication = 0x1800;
inline constexpr std::uint16_t kTpdo2Communication = 0x1801;
inline constexpr std::uint16_t kTpdo1Mapping = 0x1A00;
inline constexpr std::uint16_t kTpdo2Mapping = 0x1A01;
inline constexpr std::uint16_t kErrorCode = 0x603F;
inline constexpr std::uint16_t kControlword = 0x6040;
inline constexpr std::uint16_t kStatusword = 0x6041;
inline constexpr std::uint16_t kModesOfOperation = 0x6060;
inline constexpr std::uint16_t kModesOfOperationDisplay = 0x6061;
inline constexpr std::uint16_t kPositionActual = 0x6064;
inline constexpr std::uint16_t kVelocityActual = 0x606C;
inline constexpr std::uint16_t kTargetPosition = 0x607A;
inline constexpr std::uint16_t kInterpolationPeriod = 0x60C2;
inline constexpr std::uint16_t kFollowingError = 0x60F4;

inline constexpr std::int8_t kModeCyclicSynchronousPosition = 8;

// Controlword commands (bit 7 is fault reset, acted on at its rising edge).
inline constexpr std::uint16_t kCwDisableVoltage = 0x0000;
inline constexpr std::uint16_t kCwQuickStop = 0x0002;
inline constexpr std::uint16_t kCwShutdown = 0x0006;
inline constexpr std::uint16_t kCwSwitchOn = 0x0007;
inline constexpr std::uint16_t kCwEnableOperation = 0x000F;
inline constexpr std::uint16_t kCwFaultReset = 0x0080;
inline constexpr std::uint16_t kCwHalt = 0x0100;  // bit 8: halt (stop on the profile's halt option)

// Statusword bits beyond the state pattern.
inline constexpr std::uint16_t kSwFault = 0x0008;
inline constexpr std::uint16_t kSwVoltageEnabled = 0x0010;
inline constexpr std::uint16_t kSwWarning = 0x0080;
inline constexpr std::uint16_t kSwRemote = 0x0200;
inline constexpr std::uint16_t kSwTargetReached = 0x0400;
inline constexpr std::uint16_t kSwFollowingCommand = 0x1000;  // CSP: drive follows the target
inline constexpr std::uint16_t kSwFollowingError = 0x2000;
}  // namespace cia402

enum class Cia402State : std::uint8_t {
  not_ready_to_switch_on,
  switch_on_disabled,
  ready_to_switch_on,
  switched_on,
  operation_enabled,
  quick_stop_active,
  fault_reaction_active,
  fault,
  unknown,  // a statusword that matches no state
};

// The state a statusword shows (masks 0x4F and 0x6F, CiA 402 table 30).
Cia402State decode_statusword(std::uint16_t statusword) noexcept;
// The state's bit pattern (bits 0-3, 5, 6), without the extra bits.
std::uint16_t statusword_pattern(Cia402State state) noexcept;
std::string_view to_string(Cia402State state) noexcept;

// The controlword commands a drive distinguishes (CiA 402 table 28), bit 7 aside.
enum class Cia402Command : std::uint8_t {
  disable_voltage,
  quick_stop,
  shutdown,
  switch_on,
  enable_operation,
};
Cia402Command decode_controlword(std::uint16_t controlword) noexcept;

// The interpolation period 0x60C2 as value (sub 1, u8) times 10^index (sub 2, i8) seconds.
struct InterpolationPeriod {
  std::uint8_t value = 1;
  std::int8_t index = -3;
  // 0 for an index outside -9..0 (below a nanosecond, or 10 s units and more).
  std::chrono::nanoseconds period() const noexcept;
};
// Exact representation of `period` with index in -9..0 and the largest unit; false if there
// is none (not a whole number of ns, or more than 255 units of any power of ten).
bool to_interpolation_period(std::chrono::nanoseconds period, InterpolationPeriod& out) noexcept;

}  // namespace autoshaper::can_io
