// An in-process CAN bus: several endpoints that behave like SocketCAN raw sockets bound to one
// interface, with a clock you can drive and faults you can inject. It serves the unit tests and
// runs the virtual axis and the demo where there is no SocketCAN.
//
// Semantics (SocketCAN's, see Documentation/networking/can.rst):
//  - a frame one endpoint sends reaches every other endpoint whose filters pass it;
//  - the sender gets it back only with EndpointOptions::receive_own, flagged `own` (the
//    transmit confirmation: it arrives when the frame made it onto the bus);
//  - filters as can_filter (id & mask == frame id & mask, inverted, joined); error frames pass
//    by EndpointOptions::error_mask instead;
//  - an endpoint without fd_frames neither sends nor receives FD frames;
//  - the receive timestamp is the clock's time when the frame reached the bus (send time plus
//    any injected delay), not when receive() was called.
//
// Delayed frames are delivered lazily: by the first send(), receive() or deliver_due() on the
// bus at or after their time (with a ManualClock: advance, then receive). A pollable endpoint
// therefore wakes for a delayed frame only once something calls into the bus.
//
// Threads: every call takes one bus-wide mutex, so endpoints may be used from different
// threads (one thread per endpoint is the intended use; several threads on one endpoint work
// but see each other's frames in arbitrary order). send() and receive() allocate nothing: the
// receive queues and the in-flight store are preallocated and bounded; a full receive queue
// drops the frame and counts it in receive_dropped, as a full socket receive buffer does.
// add_endpoint() and set_filters() allocate (set-up time).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/detail/ring_buffer.hpp"

namespace autoshaper::can_io {

// The bus's time source. Timestamps are nanoseconds on the clock's own epoch.
class BusClock {
 public:
  virtual ~BusClock() = default;
  virtual std::chrono::nanoseconds now() const noexcept = 0;
};

// CLOCK_REALTIME, as SocketCAN's SO_TIMESTAMPNS.
class SystemBusClock final : public BusClock {
 public:
  std::chrono::nanoseconds now() const noexcept override;
};

// A clock that moves only when told: tests and faster-than-real-time simulation. Thread-safe.
class ManualClock final : public BusClock {
 public:
  explicit ManualClock(std::chrono::nanoseconds start = std::chrono::nanoseconds{0})
      : now_ns_(start.count()) {}
  std::chrono::nanoseconds now() const noexcept override {
    return std::chrono::nanoseconds{now_ns_.load(std::memory_order_acquire)};
  }
  void set(std::chrono::nanoseconds t) noexcept {
    now_ns_.store(t.count(), std::memory_order_release);
  }
  void advance(std::chrono::nanoseconds dt) noexcept {
    now_ns_.fetch_add(dt.count(), std::memory_order_acq_rel);
  }

 private:
  std::atomic<std::int64_t> now_ns_;
};

// Faults applied to the frames one endpoint sends. Counted faults ("next N") apply first and
// count down; probabilities use the bus's seeded generator, so a run is reproducible.
//
// `applies_to` narrows the plan to the frames it passes (SocketCAN filter rule, see
// CanFilter); the others go out as if there were no plan: no drop, duplicate, delay, reorder
// or busy, no count-down of the "next N" faults, no random draw, and they do not release a
// frame the reorder fault holds (that one goes after the sender's next frame the plan applies
// to). E.g. only node 3's TPDO1: exact_standard_id(0x183); everything but the lockstep markers
// 0x7F0/0x7F1: {standard_id_mask(0x7F0, 0x7FE) with invert = true}.
struct FaultPlan {
  CanFilter applies_to = kAcceptAll;
  double drop_probability = 0.0;         // the frame never reaches the bus (no receiver, no echo)
  std::uint32_t drop_next = 0;           // drop the next N frames
  double duplicate_probability = 0.0;    // receivers get the frame twice (the echo once)
  std::uint32_t duplicate_next = 0;      // duplicate the next N frames
  std::chrono::nanoseconds delay{0};     // added latency for every frame
  std::chrono::nanoseconds jitter{0};    // plus a uniform 0..jitter (frames may then overtake)
  // Delayed frames keep their order: one is never due before the sender's previous one, so a
  // late frame holds back those behind it and they arrive bunched (a CAN bus never reorders
  // one node's frames; a busy host or a batching adapter delivers them late and together).
  bool keep_order = false;
  double reorder_probability = 0.0;      // the frame is held and goes after the sender's next one
  std::uint32_t reorder_next = 0;        // hold back the next N frames (one at a time)
  bool transmit_busy = false;            // every send fails with no_buffer_space (full tx queue)
  std::uint32_t transmit_busy_next = 0;  // the next N sends fail with no_buffer_space

  // Probabilities in [0, 1], delay and jitter not negative. Says why not in *error.
  bool is_valid(std::string* error = nullptr) const;
};

struct EndpointOptions {
  std::size_t receive_capacity = 1024;  // frames; more pending are dropped and counted
  bool receive_own = false;             // CAN_RAW_RECV_OWN_MSGS
  bool fd_frames = true;                // CAN_RAW_FD_FRAMES
  bool join_filters = false;            // CAN_RAW_JOIN_FILTERS
  // Error classes delivered as error frames (CAN_RAW_ERR_FILTER). Unlike a raw socket's
  // default (none), in-process endpoints see every bus error unless told otherwise.
  std::uint32_t error_mask = error_class::kAll;
  // Give the endpoint an eventfd as native_handle(), readable while frames are pending, so it
  // can sit in a ChannelPoller. Costs a write(2) per delivered frame; off by default.
  bool pollable = false;

  bool is_valid(std::string* error = nullptr) const;  // receive_capacity > 0
};

struct BusOptions {
  std::shared_ptr<const BusClock> clock = nullptr;  // null: SystemBusClock
  std::size_t in_flight_capacity = 4096;  // delayed frames held at once; more are dropped
  std::uint64_t seed = 0x5eed;            // for the fault probabilities

  bool is_valid(std::string* error = nullptr) const;  // in_flight_capacity > 0
};

struct BusStats {
  std::uint64_t frames_on_bus = 0;  // frames that reached the bus (each duplicate counts)
  std::uint64_t dropped_by_fault = 0;
  std::uint64_t duplicated = 0;
  std::uint64_t delayed = 0;
  std::uint64_t reordered = 0;
  std::uint64_t in_flight_overflow = 0;  // delayed frames lost because the store was full
  std::uint64_t error_frames = 0;        // error frames put on the bus
};

class InProcessBus;

class InProcessEndpoint final : public CanChannel {
 public:
  ~InProcessEndpoint() override;
  InProcessEndpoint(const InProcessEndpoint&) = delete;
  InProcessEndpoint& operator=(const InProcessEndpoint&) = delete;

  std::string_view name() const override { return name_; }
  using CanChannel::receive;
  using CanChannel::send;
  using CanChannel::set_filters;
  // Fails with CanErrc::invalid_frame, fd_not_enabled, bus_off, or no_buffer_space (a
  // transmit_busy fault). Never allocates.
  bool send(const CanFrame& frame, std::error_code& ec) noexcept override;
  bool receive(ReceivedFrame& out, std::error_code& ec) noexcept override;
  void set_filters(std::span<const CanFilter> filters, std::error_code& ec) noexcept override;
  ChannelStats stats() const noexcept override;
  int native_handle() const noexcept override { return event_fd_; }

  // Frames waiting in this endpoint's receive queue.
  std::size_t pending() const noexcept;

 private:
  friend class InProcessBus;
  InProcessEndpoint(InProcessBus& bus, std::size_t index, std::string name,
                    const EndpointOptions& options);
  bool enqueue(const ReceivedFrame& frame) noexcept;  // bus lock held

  InProcessBus& bus_;
  std::size_t index_;
  std::string name_;
  EndpointOptions options_;
  std::vector<CanFilter> filters_{kAcceptAll};
  detail::RingBuffer<ReceivedFrame> queue_;
  ChannelStats stats_;
  FaultPlan faults_;
  bool has_held_ = false;  // a reorder fault holds one frame
  std::chrono::nanoseconds last_due_{0};  // keep_order: the latest frame due
  CanFrame held_;
  std::size_t held_copies_ = 1;  // 2 when the held frame was also duplicated
  int event_fd_ = -1;
};

class InProcessBus {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit InProcessBus(BusOptions options = {});
  ~InProcessBus();
  InProcessBus(const InProcessBus&) = delete;
  InProcessBus& operator=(const InProcessBus&) = delete;

  // The endpoint lives as long as the bus. Throws std::invalid_argument for invalid options,
  // std::system_error if a pollable endpoint's eventfd cannot be created.
  InProcessEndpoint& add_endpoint(std::string name, const EndpointOptions& options = {});

  // Faults for the frames every endpoint sends, or one endpoint sends. Throws
  // std::invalid_argument for an invalid plan.
  void set_faults(const FaultPlan& faults);
  void set_faults(InProcessEndpoint& sender, const FaultPlan& faults);
  void clear_faults() { set_faults(FaultPlan{}); }

  // Puts an error frame on the bus (to every endpoint whose error_mask takes its classes).
  void inject_error_frame(const CanFrame& error_frame);
  // The controller goes bus-off: a CAN_ERR_BUSOFF error frame to all, and sends fail with
  // CanErrc::bus_off until restart(), which sends CAN_ERR_RESTARTED (error active again).
  void inject_bus_off();
  void restart();
  BusState state() const;

  // Delivers the delayed frames whose time has come (send() and receive() also do this).
  void deliver_due();
  // Sends frames a reorder fault still holds (normally they go after the sender's next frame).
  void release_held();
  std::size_t in_flight() const;

  std::chrono::nanoseconds now() const noexcept { return clock_->now(); }
  BusStats stats() const;

 private:
  friend class InProcessEndpoint;
  struct InFlight {
    CanFrame frame;
    std::chrono::nanoseconds due{0};
    std::uint64_t sequence = 0;
    std::size_t sender = 0;
    bool echo = true;  // the sender's confirmation rides on this copy
  };
  struct Later {
    bool operator()(const InFlight& a, const InFlight& b) const noexcept {
      return a.due != b.due ? a.due > b.due : a.sequence > b.sequence;
    }
  };

  // All below run with mutex_ held.
  bool send_locked(InProcessEndpoint& sender, const CanFrame& frame, std::error_code& ec) noexcept;
  void transmit_locked(InProcessEndpoint& sender, const CanFrame& frame, std::size_t copies,
                       std::chrono::nanoseconds now) noexcept;
  void deliver_locked(const CanFrame& frame, std::size_t sender, bool echo,
                      std::chrono::nanoseconds timestamp) noexcept;
  void deliver_due_locked(std::chrono::nanoseconds now) noexcept;
  void deliver_error_locked(const CanFrame& frame, std::chrono::nanoseconds now) noexcept;
  double uniform() noexcept;  // [0, 1)

  static constexpr std::size_t kNoSender = static_cast<std::size_t>(-1);

  mutable std::mutex mutex_;
  std::shared_ptr<const BusClock> clock_;
  std::vector<std::unique_ptr<InProcessEndpoint>> endpoints_;
  std::vector<InFlight> in_flight_;  // a min-heap on (due, sequence), capacity fixed
  std::size_t in_flight_capacity_;
  std::uint64_t sequence_ = 0;
  std::uint64_t rng_state_;
  BusStats stats_;
  BusState state_ = BusState::error_active;
};

}  // namespace autoshaper::can_io
