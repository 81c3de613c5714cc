#include "autoshaper/can_io/errors.hpp"

#include <string>

namespace autoshaper::can_io {
namespace {

class CanCategory final : public std::error_category {
 public:
  const char* name() const noexcept override { return "can_io"; }
  std::string message(int value) const override {
    switch (static_cast<CanErrc>(value)) {
      case CanErrc::invalid_frame:
        return "invalid CAN frame";
      case CanErrc::fd_not_enabled:
        return "CAN FD frame on a channel opened without CAN FD frames";
      case CanErrc::fd_not_supported:
        return "CAN FD frame on an interface that supports classic CAN only (MTU 16)";
      case CanErrc::bus_off:
        return "CAN controller is bus-off";
      case CanErrc::interface_name_too_long:
        return "CAN interface name longer than 15 characters";
      case CanErrc::truncated_frame:
        return "CAN read returned a truncated frame";
      case CanErrc::not_open:
        return "CAN channel is not open";
      case CanErrc::too_many_channels:
        return "too many channels for the poller";
      case CanErrc::unknown_channel:
        return "channel is not registered with the poller";
    }
    return "unknown can_io error " + std::to_string(value);
  }
};

}  // namespace

const std::error_category& can_category() noexcept {
  static const CanCategory category;
  return category;
}

std::error_code make_error_code(CanErrc e) noexcept {
  return {static_cast<int>(e), can_category()};
}

bool is_busy(const std::error_code& ec) noexcept {
  return ec == std::errc::no_buffer_space || ec == std::errc::operation_would_block ||
         ec == std::errc::resource_unavailable_try_again;
}

}  // namespace autoshaper::can_io
