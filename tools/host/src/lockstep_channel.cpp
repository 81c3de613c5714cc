#include "autoshaper/host/lockstep_channel.hpp"

#include <poll.h>

#include <algorithm>

namespace autoshaper::host {

LockstepChannel::LockstepChannel(can_io::CanChannel& inner, const can_io::BusClock& clock,
                                 std::uint32_t own_marker, std::uint32_t peer_marker,
                                 std::size_t capacity)
    : inner_(inner), clock_(clock), own_marker_(own_marker), peer_marker_(peer_marker), queue_(capacity) {}

bool LockstepChannel::receive(can_io::ReceivedFrame& out, std::error_code& ec) noexcept {
  ec.clear();
  if (queue_.empty()) return false;
  out = queue_.front();
  queue_.pop();
  return true;
}

bool LockstepChannel::send_marker(std::error_code& ec) noexcept {
  can_io::CanFrame f;
  f.id = own_marker_;
  f.len = 0;
  return inner_.send(f, ec);
}

void LockstepChannel::drain(std::error_code& ec) noexcept {
  can_io::ReceivedFrame rx;
  while (inner_.receive(rx, ec)) {
    if (rx.own) continue;
    if (!rx.frame.error && !rx.frame.extended &&
        (rx.frame.id == peer_marker_ || rx.frame.id == own_marker_))
      continue;
    rx.timestamp = clock_.now();
    if (!queue_.push(rx)) ++dropped_;
  }
}

bool LockstepChannel::wait_for_peer(std::chrono::milliseconds timeout, std::error_code& ec) noexcept {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  can_io::ReceivedFrame rx;
  for (;;) {
    while (inner_.receive(rx, ec)) {
      if (rx.own) continue;
      if (!rx.frame.error && !rx.frame.extended && rx.frame.id == peer_marker_) return true;
      if (!rx.frame.error && !rx.frame.extended && rx.frame.id == own_marker_) continue;
      rx.timestamp = clock_.now();
      if (!queue_.push(rx)) ++dropped_;
    }
    if (ec) return false;
    const auto left = deadline - std::chrono::steady_clock::now();
    if (left <= std::chrono::nanoseconds::zero()) return false;
    const int fd = inner_.native_handle();
    if (fd >= 0) {
      pollfd p{fd, POLLIN, 0};
      const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(left).count();
      ::poll(&p, 1, static_cast<int>(std::min<long long>(ms + 1, 100)));
    }
  }
}

}  // namespace autoshaper::host
