// A bounded transmit queue on top of any CanChannel, for the cycle: when the channel is busy
// (ENOBUFS / EAGAIN) frames wait here and go out, in order, at the next flush. It never
// blocks, sleeps, throws or allocates after construction; when it is full it counts the
// overflow and applies its policy.
#pragma once

#include <cstddef>
#include <cstdint>
#include <system_error>

#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/detail/ring_buffer.hpp"

namespace autoshaper::can_io {

enum class OverflowPolicy {
  reject_newest,  // a frame pushed onto a full queue is refused (keeps order, e.g. SDO)
  drop_oldest,    // the oldest waiting frame makes room (fresh set-points matter more)
};

struct TransmitQueueStats {
  std::uint64_t queued = 0;    // frames accepted into the queue
  std::uint64_t sent = 0;      // frames the channel accepted
  std::uint64_t busy = 0;      // flushes that stopped because the channel was busy
  std::uint64_t overflow = 0;  // frames lost because the queue was full
  std::uint64_t rejected = 0;  // frames the channel refused for good (invalid, FD not possible)
};

class TransmitQueue {
 public:
  explicit TransmitQueue(std::size_t capacity,
                         OverflowPolicy policy = OverflowPolicy::reject_newest);

  // Queues a frame behind those waiting. False when it was refused (full, reject_newest);
  // with drop_oldest it always succeeds and a full queue loses its oldest frame.
  bool push(const CanFrame& frame) noexcept;

  // Sends waiting frames in order until the queue is empty or the channel is busy. Returns
  // the number sent. ec is set to the last hard error: a frame the channel refuses for good
  // (invalid frame, FD not enabled or not supported, message too long) is dropped and counted
  // in `rejected`, and flushing goes on; any other error (e.g. network down) stops the flush
  // and keeps the frame for the next one. Busy is not an error: ec stays clear.
  std::size_t flush(CanChannel& channel, std::error_code& ec) noexcept;

  // push() then flush(): the usual call once per cycle per frame. True when the frame was sent
  // or queued.
  bool send(CanChannel& channel, const CanFrame& frame, std::error_code& ec) noexcept;

  std::size_t size() const noexcept { return queue_.size(); }
  std::size_t capacity() const noexcept { return queue_.capacity(); }
  bool empty() const noexcept { return queue_.empty(); }
  void clear() noexcept { queue_.clear(); }
  const TransmitQueueStats& stats() const noexcept { return stats_; }

 private:
  detail::RingBuffer<CanFrame> queue_;
  OverflowPolicy policy_;
  TransmitQueueStats stats_;
};

}  // namespace autoshaper::can_io
