// Waits on several channels at once with epoll (SocketCAN channels, pollable in-process
// endpoints: anything whose native_handle() is a file descriptor). The table of channels is
// fixed at kMaxChannels; wait() allocates nothing.
#pragma once

#include <array>
#include <chrono>
#include <cstddef>
#include <span>
#include <system_error>

#include "autoshaper/can_io/channel.hpp"

namespace autoshaper::can_io {

class ChannelPoller {
 public:
  static constexpr std::size_t kMaxChannels = 64;

  // Throws std::system_error if epoll_create1 fails.
  ChannelPoller();
  ~ChannelPoller();
  ChannelPoller(const ChannelPoller&) = delete;
  ChannelPoller& operator=(const ChannelPoller&) = delete;

  // The channel must outlive its registration. Fails with std::errc::bad_file_descriptor if it
  // has no native handle, CanErrc::too_many_channels when the table is full.
  bool add(CanChannel& channel, std::error_code& ec) noexcept;
  void add(CanChannel& channel);
  bool remove(CanChannel& channel, std::error_code& ec) noexcept;
  void remove(CanChannel& channel);

  // Waits up to `timeout` (0: just look, negative: forever) for channels with frames pending
  // and stores them in `ready`. Returns how many; 0 on timeout or when a signal interrupted.
  std::size_t wait(std::span<CanChannel*> ready, std::chrono::milliseconds timeout,
                   std::error_code& ec) noexcept;
  std::size_t wait(std::span<CanChannel*> ready, std::chrono::milliseconds timeout);

  std::size_t size() const noexcept { return count_; }

 private:
  int epoll_fd_ = -1;
  std::array<CanChannel*, kMaxChannels> channels_{};
  std::size_t count_ = 0;
};

}  // namespace autoshaper::can_io
