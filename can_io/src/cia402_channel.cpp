#include "autoshaper/can_io/cia402_channel.hpp"

#include <cassert>

namespace autoshaper::can_io {

bool ChannelSink::is_busy(std::error_code ec) noexcept {
  return ec == std::errc::no_buffer_space || ec == std::errc::operation_would_block ||
         ec == std::errc::resource_unavailable_try_again;
}

ChannelSink::ChannelSink(CanChannel& channel, std::size_t backlog_capacity)
    : channel_(channel), ring_(backlog_capacity) {
  assert(backlog_capacity > 0);
}

bool ChannelSink::send_now(const CanFrame& frame) noexcept {
  std::error_code ec;
  if (channel_.send(frame, ec)) return true;
  if (is_busy(ec)) {
    ++busy_;
  } else {
    error_ = ec ? ec : std::make_error_code(std::errc::io_error);
  }
  return false;
}

void ChannelSink::flush() noexcept {
  while (count_ > 0) {
    std::error_code ec;
    if (!channel_.send(ring_[head_], ec)) {
      if (is_busy(ec)) {
        ++busy_;
        return;
      }
      // A hard error: the frame is lost with the link.
      error_ = ec ? ec : std::make_error_code(std::errc::io_error);
      ++dropped_;
    }
    head_ = (head_ + 1) % ring_.size();
    --count_;
  }
}

bool ChannelSink::push(const CanFrame& frame) noexcept {
  flush();
  if (count_ == 0) {
    std::error_code ec;
    if (channel_.send(frame, ec)) return true;
    if (!is_busy(ec)) {
      error_ = ec ? ec : std::make_error_code(std::errc::io_error);
      ++dropped_;
      return false;
    }
    ++busy_;
  }
  if (count_ == ring_.size()) {
    ++dropped_;
    return false;
  }
  ring_[(head_ + count_) % ring_.size()] = frame;
  ++count_;
  return true;
}

std::error_code ChannelSink::take_error() noexcept {
  const std::error_code e = error_;
  error_.clear();
  return e;
}

Cia402ChannelRunner::Cia402ChannelRunner(Cia402Master& master, CanChannel& channel,
                                         std::size_t backlog_capacity,
                                         std::size_t max_frames_per_receive)
    : master_(master),
      channel_(channel),
      sink_(channel, backlog_capacity),
      max_frames_per_receive_(max_frames_per_receive) {}

void Cia402ChannelRunner::receive(std::chrono::nanoseconds now) noexcept {
  ReceivedFrame rx;
  for (std::size_t n = 0; n < max_frames_per_receive_; ++n) {
    std::error_code ec;
    if (channel_.receive(rx, ec)) {
      master_.on_frame(rx);
      continue;
    }
    if (ec) master_.on_channel_error(ec, now);
    return;
  }
}

void Cia402ChannelRunner::report_send_error(std::chrono::nanoseconds now) noexcept {
  if (const std::error_code ec = sink_.take_error()) master_.on_channel_error(ec, now);
}

CycleStatus Cia402ChannelRunner::cycle(std::chrono::nanoseconds now) noexcept {
  receive(now);
  if (sink_.backlog() > 0) {
    sink_.discard_if([this](const CanFrame& f) {
      return !f.extended && !f.error && master_.is_cyclic_output(f.id);
    });
  }
  sink_.flush();
  const CycleStatus s = master_.cycle(now, sink_);
  report_send_error(now);
  return s;
}

void Cia402ChannelRunner::poll(std::chrono::nanoseconds now) noexcept {
  receive(now);
  sink_.flush();
  master_.poll(now, sink_);
  report_send_error(now);
}

bool Cia402ChannelRunner::service(std::chrono::nanoseconds now) noexcept {
  if (master_.cycle_due(now)) {
    cycle(now);
    return true;
  }
  poll(now);
  return false;
}

Cia402DriveRunner::Cia402DriveRunner(Cia402Drive& drive, CanChannel& channel,
                                     std::size_t backlog_capacity,
                                     std::size_t max_frames_per_receive)
    : drive_(drive),
      channel_(channel),
      sink_(channel, backlog_capacity),
      max_frames_per_receive_(max_frames_per_receive) {}

void Cia402DriveRunner::power_on(std::chrono::nanoseconds now) noexcept {
  drive_.power_on(now, sink_);
}

std::error_code Cia402DriveRunner::service(std::chrono::nanoseconds now) noexcept {
  std::error_code receive_error;
  ReceivedFrame rx;
  sink_.flush();
  for (std::size_t n = 0; n < max_frames_per_receive_; ++n) {
    std::error_code ec;
    if (!channel_.receive(rx, ec)) {
      receive_error = ec;
      break;
    }
    if (!rx.own) drive_.on_frame(rx.frame, now, sink_);
  }
  drive_.poll(now, sink_);
  const std::error_code send_error = sink_.take_error();
  return send_error ? send_error : receive_error;
}

}  // namespace autoshaper::can_io
