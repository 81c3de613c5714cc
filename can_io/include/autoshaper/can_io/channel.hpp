// The channel interface every CAN transport implements: SocketCAN raw sockets and the
// in-process bus. Every call is non-blocking and has two forms: one that reports through an
// std::error_code& and never throws (for the cycle), and one that throws std::system_error.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <system_error>

#include "autoshaper/can_io/frame.hpp"

namespace autoshaper::can_io {

// Passes a frame when (frame id & mask) == (id & mask), as SocketCAN's can_filter; `invert`
// passes the others (CAN_INV_FILTER). The id and mask carry the extended/RTR flag bits as
// SocketCAN does (see filter helpers in the implementation).
struct CanFilter {
  std::uint32_t id = 0;
  std::uint32_t mask = 0;
  bool invert = false;
};

// Exactly one standard (11-bit) data frame id: mask CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_SFF_MASK.
CanFilter exact_standard_id(std::uint32_t id) noexcept;
// Exactly one extended (29-bit) data frame id.
CanFilter exact_extended_id(std::uint32_t id) noexcept;
// Standard data frames whose id matches `id` on the bits of `mask` (e.g. 0x180, 0x780 for all
// TPDO1s).
CanFilter standard_id_mask(std::uint32_t id, std::uint32_t mask) noexcept;
// Everything (the SocketCAN default after bind).
inline constexpr CanFilter kAcceptAll{0, 0, false};

// SocketCAN's rule for one filter, applied to socketcan_id(frame).
bool filter_matches(const CanFilter& filter, std::uint32_t socketcan_id) noexcept;
// A data/remote frame passes when any filter matches (all of them with join, as
// CAN_RAW_JOIN_FILTERS); an empty list passes nothing. Error frames are not subject to filters.
bool filters_accept(std::span<const CanFilter> filters, const CanFrame& frame,
                    bool join = false) noexcept;

struct ChannelStats {
  std::uint64_t frames_received = 0;
  std::uint64_t frames_sent = 0;
  std::uint64_t transmit_busy = 0;      // sends refused because the transmit queue was full
  std::uint64_t receive_dropped = 0;    // frames the transport dropped before we read them
  std::uint64_t error_frames = 0;
};

class CanChannel {
 public:
  virtual ~CanChannel() = default;

  virtual std::string_view name() const = 0;

  // Queues one frame for transmission. Returns false and sets ec when it was not accepted;
  // a full transmit queue is std::errc::no_buffer_space or operation_would_block ("busy":
  // try again next cycle).
  virtual bool send(const CanFrame& frame, std::error_code& ec) noexcept = 0;
  void send(const CanFrame& frame);

  // Takes one received frame if there is one. Returns false with ec clear when nothing is
  // pending, false with ec set on an error.
  virtual bool receive(ReceivedFrame& out, std::error_code& ec) noexcept = 0;
  bool receive(ReceivedFrame& out);

  // Replaces the receive filters; an empty list receives nothing.
  virtual void set_filters(std::span<const CanFilter> filters, std::error_code& ec) noexcept = 0;
  void set_filters(std::span<const CanFilter> filters);

  virtual ChannelStats stats() const noexcept = 0;

  // A file descriptor that becomes readable when frames are pending (for epoll), or -1.
  virtual int native_handle() const noexcept { return -1; }
};

}  // namespace autoshaper::can_io
