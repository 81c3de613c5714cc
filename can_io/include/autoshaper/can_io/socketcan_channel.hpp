// A CanChannel on a Linux SocketCAN raw socket (CAN_RAW), non-blocking.
//
//  - classic and FD frames: CAN_RAW_FD_FRAMES is requested when `fd_frames` is set; a kernel
//    that answers ENOPROTOOPT leaves the channel classic-only (fd_enabled() false). FD sends
//    also need the interface MTU to be CANFD_MTU (read with SIOCGIFMTU when opening).
//  - error frames (CAN_RAW_ERR_FILTER) arrive as frames with `error` set; decode them with
//    decode_error_frame().
//  - with `receive_own`, frames this socket sent come back flagged `own` (MSG_CONFIRM): the
//    transmit confirmation.
//  - receive timestamps come from SO_TIMESTAMPNS (CLOCK_REALTIME, nanoseconds); the kernel's
//    drop counter (SO_RXQ_OVFL) is read from every message into stats().receive_dropped.
//  - a full transmit queue (ENOBUFS, EAGAIN) is "busy": send() returns false with that code
//    and never waits. ENETDOWN (interface down) comes back as std::errc::network_down.
// One thread per channel; send and receive allocate nothing.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/channel.hpp"

namespace autoshaper::can_io {

struct SocketCanOptions {
  bool fd_frames = true;      // request CAN_RAW_FD_FRAMES (tolerates ENOPROTOOPT)
  bool receive_own = false;   // CAN_RAW_RECV_OWN_MSGS: own frames back, flagged `own`
  bool loopback = true;       // CAN_RAW_LOOPBACK: other local sockets see our frames
  bool join_filters = false;  // CAN_RAW_JOIN_FILTERS (kernel >= 4.1)
  // Error classes to receive as error frames (CAN_RAW_ERR_FILTER); 0 receives none. The
  // default takes the ones a CANopen host acts on.
  std::uint32_t error_mask = error_class::kBusOff | error_class::kRestarted |
                             error_class::kController | error_class::kTxTimeout |
                             error_class::kNoAck | error_class::kTransceiver;
  std::vector<CanFilter> filters{kAcceptAll};  // empty: a send-only socket
  int receive_buffer_bytes = 0;                // SO_RCVBUF; 0 keeps the kernel default

  // At most 512 filters (CAN_RAW_FILTER_MAX), receive_buffer_bytes not negative.
  bool is_valid(std::string* error = nullptr) const;
};

class SocketCanChannel final : public CanChannel {
 public:
  SocketCanChannel() = default;
  // Opens at once; throws std::system_error naming the interface on failure.
  explicit SocketCanChannel(std::string_view interface, const SocketCanOptions& options = {});
  ~SocketCanChannel() override;
  SocketCanChannel(SocketCanChannel&& other) noexcept;
  SocketCanChannel& operator=(SocketCanChannel&& other) noexcept;
  SocketCanChannel(const SocketCanChannel&) = delete;
  SocketCanChannel& operator=(const SocketCanChannel&) = delete;

  // Opens (or reopens) the channel. Fails with std::errc::no_such_device for a missing
  // interface, CanErrc::interface_name_too_long, address_family_not_supported when the kernel
  // has no CAN, invalid_argument for invalid options, or the failing call's errno. The throwing
  // form names the interface and, for the first two, says what to check.
  bool open(std::string_view interface, const SocketCanOptions& options, std::error_code& ec);
  void open(std::string_view interface, const SocketCanOptions& options = {});
  void close() noexcept;
  bool is_open() const noexcept { return fd_ >= 0; }

  std::string_view name() const override { return interface_; }
  using CanChannel::receive;
  using CanChannel::send;
  using CanChannel::set_filters;
  bool send(const CanFrame& frame, std::error_code& ec) noexcept override;
  bool receive(ReceivedFrame& out, std::error_code& ec) noexcept override;
  void set_filters(std::span<const CanFilter> filters, std::error_code& ec) noexcept override;
  ChannelStats stats() const noexcept override { return stats_; }
  int native_handle() const noexcept override { return fd_; }

  // CAN_RAW_FD_FRAMES is on (the kernel supports it and it was asked for).
  bool fd_enabled() const noexcept { return fd_enabled_; }
  // The interface MTU read when opening: 16 (classic) or 72 (FD).
  int interface_mtu() const noexcept { return mtu_; }
  unsigned interface_index() const noexcept { return ifindex_; }

 private:
  int fd_ = -1;
  std::string interface_;
  unsigned ifindex_ = 0;
  int mtu_ = 0;
  bool fd_enabled_ = false;
  std::uint32_t last_drop_count_ = 0;
  ChannelStats stats_;
};

}  // namespace autoshaper::can_io
