#include "autoshaper/can_io/channel_poller.hpp"

#include <sys/epoll.h>
#include <unistd.h>

#include <cerrno>

#include "autoshaper/can_io/errors.hpp"

namespace autoshaper::can_io {

ChannelPoller::ChannelPoller() : epoll_fd_(epoll_create1(EPOLL_CLOEXEC)) {
  if (epoll_fd_ < 0) throw std::system_error(errno, std::system_category(), "epoll_create1");
}

ChannelPoller::~ChannelPoller() { ::close(epoll_fd_); }

bool ChannelPoller::add(CanChannel& channel, std::error_code& ec) noexcept {
  ec.clear();
  const int fd = channel.native_handle();
  if (fd < 0) {
    ec = std::make_error_code(std::errc::bad_file_descriptor);
    return false;
  }
  std::size_t slot = kMaxChannels;
  for (std::size_t i = 0; i < kMaxChannels; ++i) {
    if (channels_[i] == &channel) {
      ec = std::make_error_code(std::errc::file_exists);
      return false;
    }
    if (channels_[i] == nullptr && slot == kMaxChannels) slot = i;
  }
  if (slot == kMaxChannels) {
    ec = make_error_code(CanErrc::too_many_channels);
    return false;
  }
  epoll_event ev{};
  ev.events = EPOLLIN;
  ev.data.u64 = slot;
  if (epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, fd, &ev) != 0) {
    ec = std::error_code(errno, std::system_category());
    return false;
  }
  channels_[slot] = &channel;
  ++count_;
  return true;
}

void ChannelPoller::add(CanChannel& channel) {
  std::error_code ec;
  if (!add(channel, ec)) {
    throw std::system_error(ec, "cannot poll channel '" + std::string(channel.name()) + "'");
  }
}

bool ChannelPoller::remove(CanChannel& channel, std::error_code& ec) noexcept {
  ec.clear();
  for (std::size_t i = 0; i < kMaxChannels; ++i) {
    if (channels_[i] != &channel) continue;
    epoll_event ev{};
    if (epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, channel.native_handle(), &ev) != 0) {
      ec = std::error_code(errno, std::system_category());
    }
    channels_[i] = nullptr;
    --count_;
    return !ec;
  }
  ec = make_error_code(CanErrc::unknown_channel);
  return false;
}

void ChannelPoller::remove(CanChannel& channel) {
  std::error_code ec;
  if (!remove(channel, ec)) {
    throw std::system_error(ec,
                            "cannot stop polling channel '" + std::string(channel.name()) + "'");
  }
}

std::size_t ChannelPoller::wait(std::span<CanChannel*> ready, std::chrono::milliseconds timeout,
                                std::error_code& ec) noexcept {
  ec.clear();
  std::array<epoll_event, kMaxChannels> events{};
  const int max_events = static_cast<int>(std::min(ready.size(), kMaxChannels));
  if (max_events == 0) return 0;
  const int timeout_ms =
      timeout.count() < 0 ? -1 : static_cast<int>(std::min<long long>(timeout.count(), 1 << 30));
  const int n = epoll_wait(epoll_fd_, events.data(), max_events, timeout_ms);
  if (n < 0) {
    if (errno != EINTR) ec = std::error_code(errno, std::system_category());
    return 0;
  }
  std::size_t count = 0;
  for (int i = 0; i < n; ++i) {
    const auto slot = static_cast<std::size_t>(events[static_cast<std::size_t>(i)].data.u64);
    if (slot < kMaxChannels && channels_[slot] != nullptr) ready[count++] = channels_[slot];
  }
  return count;
}

std::size_t ChannelPoller::wait(std::span<CanChannel*> ready, std::chrono::milliseconds timeout) {
  std::error_code ec;
  const std::size_t n = wait(ready, timeout, ec);
  if (ec) throw std::system_error(ec, "epoll_wait on CAN channels");
  return n;
}

}  // namespace autoshaper::can_io
