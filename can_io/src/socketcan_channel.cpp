#include "autoshaper/can_io/socketcan_channel.hpp"

#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <utility>

#include "autoshaper/can_io/errors.hpp"

namespace autoshaper::can_io {
namespace {

std::error_code errno_code(int e) noexcept { return {e, std::system_category()}; }

template <typename T>
bool set_option(int fd, int level, int option, const T& value, std::error_code& ec) noexcept {
  if (setsockopt(fd, level, option, &value, sizeof value) == 0) return true;
  ec = errno_code(errno);
  return false;
}

// Converts and installs filters; the buffer lives on the stack (no allocation).
bool install_filters(int fd, std::span<const CanFilter> filters, std::error_code& ec) noexcept {
  if (filters.size() > CAN_RAW_FILTER_MAX) {
    ec = std::make_error_code(std::errc::invalid_argument);
    return false;
  }
  std::array<can_filter, CAN_RAW_FILTER_MAX> raw{};
  for (std::size_t i = 0; i < filters.size(); ++i) {
    raw[i].can_id = filters[i].id | (filters[i].invert ? CAN_INV_FILTER : 0u);
    raw[i].can_mask = filters[i].mask;
  }
  const auto bytes = static_cast<socklen_t>(filters.size() * sizeof(can_filter));
  if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filters.empty() ? nullptr : raw.data(), bytes) !=
      0) {
    ec = errno_code(errno);
    return false;
  }
  return true;
}

}  // namespace

bool SocketCanOptions::is_valid(std::string* error) const {
  if (filters.size() > CAN_RAW_FILTER_MAX) {
    if (error != nullptr) {
      *error = fmt::format("SocketCAN options: {} filters, at most {} (CAN_RAW_FILTER_MAX)",
                           filters.size(), CAN_RAW_FILTER_MAX);
    }
    return false;
  }
  if (receive_buffer_bytes < 0) {
    if (error != nullptr) {
      *error = fmt::format("SocketCAN options: receive_buffer_bytes must not be negative, got {}",
                           receive_buffer_bytes);
    }
    return false;
  }
  return true;
}

SocketCanChannel::SocketCanChannel(std::string_view interface, const SocketCanOptions& options) {
  open(interface, options);
}

SocketCanChannel::~SocketCanChannel() { close(); }

SocketCanChannel::SocketCanChannel(SocketCanChannel&& other) noexcept { *this = std::move(other); }

SocketCanChannel& SocketCanChannel::operator=(SocketCanChannel&& other) noexcept {
  if (this == &other) return *this;
  close();
  fd_ = std::exchange(other.fd_, -1);
  interface_ = std::move(other.interface_);
  ifindex_ = other.ifindex_;
  mtu_ = other.mtu_;
  fd_enabled_ = other.fd_enabled_;
  last_drop_count_ = other.last_drop_count_;
  stats_ = other.stats_;
  return *this;
}

void SocketCanChannel::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool SocketCanChannel::open(std::string_view interface, const SocketCanOptions& options,
                            std::error_code& ec) {
  ec.clear();
  close();
  interface_.assign(interface);
  stats_ = {};
  last_drop_count_ = 0;
  fd_enabled_ = false;
  ifindex_ = 0;
  mtu_ = 0;
  if (!options.is_valid()) {
    ec = std::make_error_code(std::errc::invalid_argument);
    return false;
  }
  if (interface.empty() || interface.size() >= IFNAMSIZ) {
    ec = interface.empty() ? errno_code(ENODEV) : make_error_code(CanErrc::interface_name_too_long);
    return false;
  }
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) {
    ec = errno_code(errno);  // EAFNOSUPPORT: this kernel has no CAN
    return false;
  }
  auto fail = [&](std::error_code e) {
    ::close(fd);
    ec = e;
    return false;
  };

  ifreq ifr{};
  std::memcpy(ifr.ifr_name, interface.data(), interface.size());
  if (ioctl(fd, SIOCGIFINDEX, &ifr) != 0) return fail(errno_code(errno));
  ifindex_ = static_cast<unsigned>(ifr.ifr_ifindex);
  if (ioctl(fd, SIOCGIFMTU, &ifr) != 0) return fail(errno_code(errno));
  mtu_ = ifr.ifr_mtu;

  std::error_code e;
  if (!install_filters(fd, options.filters, e)) return fail(e);
  const can_err_mask_t err_mask = options.error_mask & CAN_ERR_MASK;
  if (!set_option(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, err_mask, e)) return fail(e);
  const int loopback = options.loopback ? 1 : 0;
  if (!set_option(fd, SOL_CAN_RAW, CAN_RAW_LOOPBACK, loopback, e)) return fail(e);
  const int own = options.receive_own ? 1 : 0;
  if (!set_option(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, own, e)) return fail(e);
  if (options.fd_frames) {
    const int on = 1;
    if (set_option(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, on, e)) {
      fd_enabled_ = true;
    } else if (e != std::errc::no_protocol_option) {  // old kernels: classic only
      return fail(e);
    }
  }
  if (options.join_filters) {
    const int on = 1;
    if (!set_option(fd, SOL_CAN_RAW, CAN_RAW_JOIN_FILTERS, on, e)) return fail(e);
  }
  const int on = 1;
  if (!set_option(fd, SOL_SOCKET, SO_TIMESTAMPNS, on, e)) return fail(e);
  if (!set_option(fd, SOL_SOCKET, SO_RXQ_OVFL, on, e)) return fail(e);
  if (options.receive_buffer_bytes > 0 &&
      !set_option(fd, SOL_SOCKET, SO_RCVBUF, options.receive_buffer_bytes, e)) {
    return fail(e);
  }

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(ifindex_);
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    return fail(errno_code(errno));
  }
  fd_ = fd;
  return true;
}

void SocketCanChannel::open(std::string_view interface, const SocketCanOptions& options) {
  std::string problem;
  if (!options.is_valid(&problem)) {
    throw std::invalid_argument(fmt::format("CAN interface '{}': {}", interface, problem));
  }
  std::error_code ec;
  if (!open(interface, options, ec)) {
    std::string hint;
    if (ec == std::errc::address_family_not_supported) {
      hint = " (this kernel has no SocketCAN: load can and can-raw, or use the in-process bus)";
    } else if (ec == std::errc::no_such_device) {
      hint =
          " (no such interface; `ip link show` lists them, `ip link add dev vcan0 type vcan` "
          "makes a virtual one)";
    }
    throw std::system_error(ec, fmt::format("cannot open CAN interface '{}'{}", interface, hint));
  }
}

bool SocketCanChannel::send(const CanFrame& frame, std::error_code& ec) noexcept {
  ec.clear();
  if (fd_ < 0) {
    ec = make_error_code(CanErrc::not_open);
    return false;
  }
  if (frame_problem(frame) != nullptr) {
    ec = make_error_code(CanErrc::invalid_frame);
    return false;
  }
  canfd_frame buf{};
  std::size_t size = CAN_MTU;
  buf.can_id = socketcan_id(frame);
  buf.len = frame.len;
  if (frame.fd) {
    if (!fd_enabled_) {
      ec = make_error_code(CanErrc::fd_not_enabled);
      return false;
    }
    if (mtu_ != static_cast<int>(CANFD_MTU)) {
      ec = make_error_code(CanErrc::fd_not_supported);
      return false;
    }
    size = CANFD_MTU;
    buf.flags = frame.fd_flags & (CANFD_BRS | CANFD_ESI);
    std::memcpy(buf.data, frame.data.data(), frame.len);
  } else {
    auto* classic = reinterpret_cast<can_frame*>(&buf);
    if (frame.raw_dlc != 0) classic->len8_dlc = frame.raw_dlc;
    if (!frame.remote) std::memcpy(classic->data, frame.data.data(), frame.len);
  }
  const ssize_t n = ::send(fd_, &buf, size, MSG_DONTWAIT);
  if (n < 0) {
    const int e = errno;
    if (e == ENOBUFS || e == EAGAIN) ++stats_.transmit_busy;
    ec = errno_code(e);  // ENOBUFS / EAGAIN: busy; ENETDOWN: interface down
    return false;
  }
  if (static_cast<std::size_t>(n) != size) {
    ec = std::make_error_code(std::errc::io_error);
    return false;
  }
  ++stats_.frames_sent;
  return true;
}

bool SocketCanChannel::receive(ReceivedFrame& out, std::error_code& ec) noexcept {
  ec.clear();
  if (fd_ < 0) {
    ec = make_error_code(CanErrc::not_open);
    return false;
  }
  canfd_frame buf{};
  iovec iov{&buf, sizeof buf};
  alignas(cmsghdr)
      std::array<char, CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t))>
          control{};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control.data();
  msg.msg_controllen = control.size();
  const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
  if (n < 0) {
    const int e = errno;
    if (e == EAGAIN || e == EWOULDBLOCK || e == EINTR) return false;
    ec = errno_code(e);  // ENETDOWN when the interface went down
    return false;
  }
  const auto size = static_cast<std::size_t>(n);
  if ((size != CAN_MTU && size != CANFD_MTU) || (msg.msg_flags & MSG_TRUNC)) {
    ec = make_error_code(CanErrc::truncated_frame);
    return false;
  }

  bool have_time = false;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SCM_TIMESTAMPNS) {
      timespec ts{};
      std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
      out.timestamp = std::chrono::seconds{ts.tv_sec} + std::chrono::nanoseconds{ts.tv_nsec};
      have_time = true;
    } else if (c->cmsg_type == SO_RXQ_OVFL) {
      std::uint32_t drops = 0;
      std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
      stats_.receive_dropped += static_cast<std::uint32_t>(drops - last_drop_count_);
      last_drop_count_ = drops;
    }
  }
  if (!have_time) {
    timespec ts{};
    clock_gettime(CLOCK_REALTIME, &ts);
    out.timestamp = std::chrono::seconds{ts.tv_sec} + std::chrono::nanoseconds{ts.tv_nsec};
  }

  CanFrame& f = out.frame;
  f = CanFrame{};
  const canid_t id = buf.can_id;
  f.fd = size == CANFD_MTU;
  if (id & CAN_ERR_FLAG) {
    f.error = true;
    f.id = id & CAN_ERR_MASK;
  } else {
    f.extended = (id & CAN_EFF_FLAG) != 0;
    f.remote = (id & CAN_RTR_FLAG) != 0;
    f.id = id & (f.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  }
  if (f.fd) {
    f.len = std::min<std::uint8_t>(buf.len, CANFD_MAX_DLEN);
    f.fd_flags = buf.flags & (CANFD_BRS | CANFD_ESI);
  } else {
    const auto* classic = reinterpret_cast<const can_frame*>(&buf);
    f.len = std::min<std::uint8_t>(classic->len, CAN_MAX_DLEN);
    if (f.len == CAN_MAX_DLEN && classic->len8_dlc > CAN_MAX_DLEN &&
        classic->len8_dlc <= CAN_MAX_RAW_DLC) {
      f.raw_dlc = classic->len8_dlc;
    }
  }
  if (!f.remote) std::memcpy(f.data.data(), buf.data, f.len);
  out.own = (msg.msg_flags & MSG_CONFIRM) != 0;
  ++stats_.frames_received;
  if (f.error) ++stats_.error_frames;
  return true;
}

void SocketCanChannel::set_filters(std::span<const CanFilter> filters,
                                   std::error_code& ec) noexcept {
  ec.clear();
  if (fd_ < 0) {
    ec = make_error_code(CanErrc::not_open);
    return;
  }
  install_filters(fd_, filters, ec);
}

}  // namespace autoshaper::can_io
