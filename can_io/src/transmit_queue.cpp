#include "autoshaper/can_io/transmit_queue.hpp"

#include <algorithm>

#include "autoshaper/can_io/errors.hpp"

namespace autoshaper::can_io {
namespace {
// Errors that will not go away by trying the same frame again.
bool refused_for_good(const std::error_code& ec) noexcept {
  return ec == CanErrc::invalid_frame || ec == CanErrc::fd_not_enabled ||
         ec == CanErrc::fd_not_supported || ec == std::errc::invalid_argument ||
         ec == std::errc::message_size;
}
}  // namespace

TransmitQueue::TransmitQueue(std::size_t capacity, OverflowPolicy policy)
    : queue_(std::max<std::size_t>(capacity, 1)), policy_(policy) {}

bool TransmitQueue::push(const CanFrame& frame) noexcept {
  if (queue_.full()) {
    ++stats_.overflow;
    if (policy_ == OverflowPolicy::reject_newest) return false;
    queue_.pop();
  }
  queue_.push(frame);
  ++stats_.queued;
  return true;
}

std::size_t TransmitQueue::flush(CanChannel& channel, std::error_code& ec) noexcept {
  ec.clear();
  std::size_t sent = 0;
  std::error_code send_ec;
  while (!queue_.empty()) {
    if (channel.send(queue_.front(), send_ec)) {
      queue_.pop();
      ++sent;
      ++stats_.sent;
      continue;
    }
    if (is_busy(send_ec)) {
      ++stats_.busy;
      break;
    }
    ec = send_ec;
    if (refused_for_good(send_ec)) {
      queue_.pop();
      ++stats_.rejected;
      continue;
    }
    break;
  }
  return sent;
}

bool TransmitQueue::send(CanChannel& channel, const CanFrame& frame, std::error_code& ec) noexcept {
  const bool accepted = push(frame);
  flush(channel, ec);
  return accepted;
}

}  // namespace autoshaper::can_io
