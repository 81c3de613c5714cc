// Error codes of the CAN transports that have no errno equivalent. Transports report OS
// failures as std::system_category codes (std::errc compares equal to them) and these as the
// "can_io" category.
#pragma once

#include <system_error>

namespace autoshaper::can_io {

enum class CanErrc {
  invalid_frame = 1,        // the frame cannot exist on a bus (see frame_problem())
  fd_not_enabled,           // an FD frame on a channel opened without FD frames
  fd_not_supported,         // an FD frame on an interface whose MTU is classic CAN only
  bus_off,                  // the controller is bus-off; nothing is sent until it restarts
  interface_name_too_long,  // longer than IFNAMSIZ - 1 characters
  truncated_frame,          // the kernel returned a read of neither CAN_MTU nor CANFD_MTU
  not_open,                 // the channel is closed
  too_many_channels,        // the poller's fixed table is full
  unknown_channel,          // the poller does not hold that channel
};

const std::error_category& can_category() noexcept;
std::error_code make_error_code(CanErrc e) noexcept;

// True for the "busy, try again next cycle" answers of a send: ENOBUFS and EAGAIN.
bool is_busy(const std::error_code& ec) noexcept;

}  // namespace autoshaper::can_io

template <>
struct std::is_error_code_enum<autoshaper::can_io::CanErrc> : std::true_type {};
