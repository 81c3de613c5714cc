// Runs a Cia402Master (or any sans-IO protocol object) over a CanChannel: the SocketCAN
// channel or the in-process bus. Uses only the channel's non-throwing calls, so it is fit for
// the cycle: a full transmit queue ("busy") parks frames in a bounded backlog that goes out
// first on the next call; other send or receive errors (ENETDOWN...) go to the master as
// channel errors, which stop the axes and queue an event. Nothing allocates after
// construction.
#pragma once

#include <chrono>
#include <cstdint>
#include <system_error>
#include <vector>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/can_io/cia402_master.hpp"

namespace autoshaper::can_io {

// A FrameSink that sends on a channel, with a bounded backlog for a busy transmit queue.
class ChannelSink final : public FrameSink {
 public:
  explicit ChannelSink(CanChannel& channel, std::size_t backlog_capacity = 64);

  // Sends (after the backlog), or parks the frame when the channel is busy. False when the
  // backlog is full or the channel failed (see last_error()).
  bool push(const CanFrame& frame) noexcept override;
  // Sends what the backlog holds, oldest first, until the channel is busy again.
  void flush() noexcept;

  // Removes the parked frames `stale(frame)` says are out of date (keeping the others in
  // order) and counts them in discarded(). Allocation-free.
  template <typename Stale>
  std::size_t discard_if(Stale&& stale) noexcept {
    std::size_t kept = 0;
    for (std::size_t k = 0; k < count_; ++k) {
      const CanFrame& f = ring_[(head_ + k) % ring_.size()];
      if (stale(f)) continue;
      ring_[(head_ + kept) % ring_.size()] = f;
      ++kept;
    }
    const std::size_t removed = count_ - kept;
    count_ = kept;
    discarded_ += removed;
    return removed;
  }

  std::size_t backlog() const { return count_; }
  std::uint64_t discarded() const { return discarded_; }
  std::uint64_t busy_count() const { return busy_; }
  std::uint64_t dropped() const { return dropped_; }
  // The latest error that was not "busy"; take_error() clears it.
  std::error_code last_error() const { return error_; }
  std::error_code take_error() noexcept;

  // ENOBUFS / EAGAIN / EWOULDBLOCK: the transmit queue is full, try again next cycle.
  static bool is_busy(std::error_code ec) noexcept;

 private:
  bool send_now(const CanFrame& frame) noexcept;  // false: busy or failed

  CanChannel& channel_;
  std::vector<CanFrame> ring_;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
  std::uint64_t busy_ = 0;
  std::uint64_t dropped_ = 0;
  std::uint64_t discarded_ = 0;
  std::error_code error_;
};

class Cia402ChannelRunner {
 public:
  Cia402ChannelRunner(Cia402Master& master, CanChannel& channel, std::size_t backlog_capacity = 64,
                      std::size_t max_frames_per_receive = 4096);

  // Hands every pending received frame (up to the limit) to the master.
  void receive(std::chrono::nanoseconds now) noexcept;
  // receive(), backlog, then the master's cycle (SYNC + RPDOs) onto the channel. SYNCs and
  // RPDOs still parked from earlier cycles (the transmit queue was full) are dropped first:
  // sent late in a burst they would replay an old stretch of the trajectory at bus speed.
  // The new cycle's SYNC and RPDOs carry what is current.
  CycleStatus cycle(std::chrono::nanoseconds now) noexcept;
  // receive(), then the master's poll (bring-up steps, SDO) onto the channel.
  void poll(std::chrono::nanoseconds now) noexcept;
  // The host loop's call, as often as it likes: cycle() when the SYNC is due, else poll().
  // Returns true when it ran a cycle.
  bool service(std::chrono::nanoseconds now) noexcept;

  Cia402Master& master() { return master_; }
  ChannelSink& sink() { return sink_; }

 private:
  void report_send_error(std::chrono::nanoseconds now) noexcept;

  Cia402Master& master_;
  CanChannel& channel_;
  ChannelSink sink_;
  std::size_t max_frames_per_receive_;
};

// The drive side over a channel, for the virtual axis on vcan or the in-process bus: received
// frames go to the drive (with `now` as their time), its replies, TPDOs and heartbeats go out.
class Cia402DriveRunner {
 public:
  Cia402DriveRunner(Cia402Drive& drive, CanChannel& channel, std::size_t backlog_capacity = 64,
                    std::size_t max_frames_per_receive = 4096);

  // Power on (boot-up message) onto the channel.
  void power_on(std::chrono::nanoseconds now) noexcept;
  // Handles pending frames, then the heartbeat producer. Returns the latest channel error that
  // was not "busy" (clear if none): the drive has nobody to report it to.
  std::error_code service(std::chrono::nanoseconds now) noexcept;

  Cia402Drive& drive() { return drive_; }
  ChannelSink& sink() { return sink_; }

 private:
  Cia402Drive& drive_;
  CanChannel& channel_;
  ChannelSink sink_;
  std::size_t max_frames_per_receive_;
};

}  // namespace autoshaper::can_io
