#include "autoshaper/can_io/bus_error.hpp"

#include <fmt/format.h>

namespace autoshaper::can_io {

const char* to_string(BusState state) noexcept {
  switch (state) {
    case BusState::error_active:
      return "error-active";
    case BusState::error_warning:
      return "error-warning";
    case BusState::error_passive:
      return "error-passive";
    case BusState::bus_off:
      return "bus-off";
  }
  return "unknown";
}

BusErrorEvent decode_error_frame(const CanFrame& frame) noexcept {
  BusErrorEvent e;
  if (!frame.error) return e;
  e.classes = frame.id & error_class::kAll;
  // Error frames always carry 8 bytes (CAN_ERR_DLC); bytes a short frame lacks read as 0.
  auto byte = [&](std::size_t i) -> std::uint8_t { return i < frame.len ? frame.data[i] : 0; };
  e.lost_arbitration_bit = byte(0);
  e.controller_flags = byte(1);
  e.protocol_type = byte(2);
  e.protocol_location = byte(3);
  e.transceiver = byte(4);
  if (e.has(error_class::kCounters)) {
    e.tx_error_count = byte(6);
    e.rx_error_count = byte(7);
  }
  // The most severe state named wins: bus-off, then passive, then warning; "restarted" and
  // "back to active" mean error active again.
  if (e.has(error_class::kBusOff)) {
    e.state = BusState::bus_off;
  } else if (e.has(error_class::kController) &&
             (e.controller_flags & (controller_flag::kRxPassive | controller_flag::kTxPassive))) {
    e.state = BusState::error_passive;
  } else if (e.has(error_class::kController) &&
             (e.controller_flags & (controller_flag::kRxWarning | controller_flag::kTxWarning))) {
    e.state = BusState::error_warning;
  } else if (e.has(error_class::kRestarted) ||
             (e.has(error_class::kController) && (e.controller_flags & controller_flag::kActive))) {
    e.state = BusState::error_active;
  }
  return e;
}

CanFrame make_error_frame(std::uint32_t classes, std::uint8_t controller_flags) noexcept {
  CanFrame f;
  f.error = true;
  f.id = classes & error_class::kAll;
  f.len = 8;  // CAN_ERR_DLC
  f.data[1] = controller_flags;
  return f;
}

std::string describe(const BusErrorEvent& event) {
  static constexpr const char* kClasses[] = {
      "tx-timeout",
      "lost-arbitration",
      "controller-problem",
      "protocol-violation",
      "transceiver-status",
      "no-acknowledgement-on-tx",
      "bus-off",
      "bus-error",
      "restarted-after-bus-off"};  // kCounters shows as error-counter-tx-rx below
  static constexpr const char* kController[] = {
      "rx-overflow",      "tx-overflow",      "rx-error-warning",    "tx-error-warning",
      "rx-error-passive", "tx-error-passive", "back-to-error-active"};
  std::string out;
  for (std::size_t i = 0; i < std::size(kClasses); ++i) {
    if (!(event.classes & (1u << i))) continue;
    if (!out.empty()) out += ',';
    out += kClasses[i];
    if ((1u << i) == error_class::kLostArbitration) {
      out += fmt::format("{{at bit {}}}", event.lost_arbitration_bit);
    } else if ((1u << i) == error_class::kController) {
      out += '{';
      bool first = true;
      for (std::size_t b = 0; b < std::size(kController); ++b) {
        if (!(event.controller_flags & (1u << b))) continue;
        if (!first) out += ',';
        out += kController[b];
        first = false;
      }
      out += '}';
    } else if ((1u << i) == error_class::kProtocol) {
      out += fmt::format("{{type 0x{:02X}, location 0x{:02X}}}", event.protocol_type,
                         event.protocol_location);
    }
  }
  if (event.tx_error_count || event.rx_error_count) {
    out += fmt::format("{}error-counter-tx-rx{{{}}}{{{}}}", out.empty() ? "" : ",",
                       event.tx_error_count.value_or(0), event.rx_error_count.value_or(0));
  }
  if (out.empty()) out = "no error";
  return out;
}

}  // namespace autoshaper::can_io
