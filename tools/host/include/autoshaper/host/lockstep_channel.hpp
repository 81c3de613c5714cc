// Simulated time over any CanChannel, the in-process bus or a real (v)CAN interface: two
// sides (host, drives) take turns; after its turn a side sends a marker frame, and the other
// side takes frames until it sees the marker, so that it has everything the first side sent
// (a raw socket delivers one sender's frames in order). Receive timestamps are replaced by
// the simulated clock's time. The markers (COB-IDs 0x7F0 and 0x7F1, outside CiA 301's
// predefined set) appear in a candump of the bus but never reach the master or the drives.
#pragma once

#include <chrono>
#include <memory>
#include <cstdint>
#include <system_error>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/detail/ring_buffer.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"

namespace autoshaper::host {

inline constexpr std::uint32_t kLockstepMarkerHost = 0x7F0;
inline constexpr std::uint32_t kLockstepMarkerDrives = 0x7F1;

class LockstepChannel final : public can_io::CanChannel {
 public:
  // own_marker: what this side sends after its turn; peer_marker: what it waits for.
  LockstepChannel(can_io::CanChannel& inner, const can_io::BusClock& clock, std::uint32_t own_marker,
                  std::uint32_t peer_marker, std::size_t capacity = 8192);

  std::string_view name() const override { return inner_.name(); }
  bool send(const can_io::CanFrame& frame, std::error_code& ec) noexcept override {
    return inner_.send(frame, ec);
  }
  // Frames taken by wait_for_peer(), oldest first.
  bool receive(can_io::ReceivedFrame& out, std::error_code& ec) noexcept override;
  void set_filters(std::span<const can_io::CanFilter> filters, std::error_code& ec) noexcept override {
    inner_.set_filters(filters, ec);
  }
  can_io::ChannelStats stats() const noexcept override { return inner_.stats(); }

  // Ends this side's turn.
  bool send_marker(std::error_code& ec) noexcept;
  // Takes frames until the peer's marker (blocking in poll(2) on a real socket, at most
  // `timeout` of wall time). False on timeout or a receive error.
  bool wait_for_peer(std::chrono::milliseconds timeout, std::error_code& ec) noexcept;
  // When the peer could not send its marker (the bus is off): takes what is pending without
  // waiting for one. Only for a transport that delivers at once (the in-process bus).
  void drain(std::error_code& ec) noexcept;
  std::uint64_t dropped() const noexcept { return dropped_; }

 private:
  can_io::CanChannel& inner_;
  const can_io::BusClock& clock_;
  std::uint32_t own_marker_, peer_marker_;
  can_io::detail::RingBuffer<can_io::ReceivedFrame> queue_;
  std::uint64_t dropped_ = 0;
};

// Both sides of a lockstep bus in one process, on simulated time: what tests and in-process
// runs set up (the host takes host_ch, the drives drive_ch).
struct InProcessLockstep {
  std::shared_ptr<can_io::ManualClock> clock = std::make_shared<can_io::ManualClock>();
  can_io::InProcessBus bus{can_io::BusOptions{clock, 4096, 1}};
  can_io::InProcessEndpoint& host_end = bus.add_endpoint("host");
  can_io::InProcessEndpoint& drive_end = bus.add_endpoint("drives");
  LockstepChannel host_ch{host_end, *clock, kLockstepMarkerHost, kLockstepMarkerDrives};
  LockstepChannel drive_ch{drive_end, *clock, kLockstepMarkerDrives, kLockstepMarkerHost};
};

}  // namespace autoshaper::host
