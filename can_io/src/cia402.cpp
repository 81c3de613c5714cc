#include "autoshaper/can_io/cia402.hpp"

namespace autoshaper::can_io {

Cia402State decode_statusword(std::uint16_t sw) noexcept {
  switch (sw & 0x4F) {
    case 0x00:
      return Cia402State::not_ready_to_switch_on;
    case 0x40:
      return Cia402State::switch_on_disabled;
    case 0x0F:
      return Cia402State::fault_reaction_active;
    case 0x08:
      return Cia402State::fault;
    default:
      break;
  }
  switch (sw & 0x6F) {
    case 0x21:
      return Cia402State::ready_to_switch_on;
    case 0x23:
      return Cia402State::switched_on;
    case 0x27:
      return Cia402State::operation_enabled;
    case 0x07:
      return Cia402State::quick_stop_active;
    default:
      return Cia402State::unknown;
  }
}

std::uint16_t statusword_pattern(Cia402State s) noexcept {
  switch (s) {
    case Cia402State::not_ready_to_switch_on:
      return 0x0000;
    case Cia402State::switch_on_disabled:
      return 0x0040;
    case Cia402State::ready_to_switch_on:
      return 0x0021;
    case Cia402State::switched_on:
      return 0x0023;
    case Cia402State::operation_enabled:
      return 0x0027;
    case Cia402State::quick_stop_active:
      return 0x0007;
    case Cia402State::fault_reaction_active:
      return 0x000F;
    case Cia402State::fault:
      return 0x0008;
    case Cia402State::unknown:
      break;
  }
  return 0x0000;
}

std::string_view to_string(Cia402State s) noexcept {
  switch (s) {
    case Cia402State::not_ready_to_switch_on:
      return "not ready to switch on";
    case Cia402State::switch_on_disabled:
      return "switch on disabled";
    case Cia402State::ready_to_switch_on:
      return "ready to switch on";
    case Cia402State::switched_on:
      return "switched on";
    case Cia402State::operation_enabled:
      return "operation enabled";
    case Cia402State::quick_stop_active:
      return "quick stop active";
    case Cia402State::fault_reaction_active:
      return "fault reaction active";
    case Cia402State::fault:
      return "fault";
    case Cia402State::unknown:
      return "unknown state";
  }
  return "unknown state";
}

Cia402Command decode_controlword(std::uint16_t cw) noexcept {
  if ((cw & 0x02) == 0) return Cia402Command::disable_voltage;  // xxxx xx0x
  if ((cw & 0x06) == 0x02) return Cia402Command::quick_stop;    // xxxx x01x
  if ((cw & 0x07) == 0x06) return Cia402Command::shutdown;      // xxxx x110
  if ((cw & 0x0F) == 0x07) return Cia402Command::switch_on;     // xxxx 0111 (disable operation)
  if ((cw & 0x0F) == 0x0F) return Cia402Command::enable_operation;
  return Cia402Command::shutdown;  // unreachable: bits 1, 2 set and bit 0 decided above
}

std::chrono::nanoseconds InterpolationPeriod::period() const noexcept {
  if (index < -9 || index > 0) return std::chrono::nanoseconds{0};  // not served here
  std::int64_t unit_ns = 1;
  for (int e = -9; e < index; ++e) unit_ns *= 10;
  return std::chrono::nanoseconds{unit_ns * value};
}

bool to_interpolation_period(std::chrono::nanoseconds period, InterpolationPeriod& out) noexcept {
  const std::int64_t ns = period.count();
  if (ns <= 0) return false;
  std::int64_t unit_ns = 1000000000;  // 10^0 s
  for (int e = 0; e >= -9; --e, unit_ns /= 10) {
    if (ns % unit_ns == 0 && ns / unit_ns <= 255) {
      out.value = static_cast<std::uint8_t>(ns / unit_ns);
      out.index = static_cast<std::int8_t>(e);
      return true;
    }
  }
  return false;
}

}  // namespace autoshaper::can_io
