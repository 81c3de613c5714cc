#include "autoshaper/can_io/in_process_bus.hpp"

#include <sys/eventfd.h>
#include <unistd.h>

#include <fmt/format.h>
#include <algorithm>
#include <cerrno>
#include <ctime>
#include <stdexcept>
#include <utility>

#include "autoshaper/can_io/errors.hpp"

namespace autoshaper::can_io {

std::chrono::nanoseconds SystemBusClock::now() const noexcept {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return std::chrono::seconds{ts.tv_sec} + std::chrono::nanoseconds{ts.tv_nsec};
}

// ---------------------------------------------------------------------------- options

namespace {
bool invalid(std::string* error, std::string message) {
  if (error != nullptr) *error = std::move(message);
  return false;
}
}  // namespace

bool FaultPlan::is_valid(std::string* error) const {
  for (const auto& [name, p] : {std::pair{"drop_probability", drop_probability},
                                std::pair{"duplicate_probability", duplicate_probability},
                                std::pair{"reorder_probability", reorder_probability}}) {
    if (!(p >= 0.0 && p <= 1.0)) {
      return invalid(error, fmt::format("fault plan: {} must be in [0, 1], got {}", name, p));
    }
  }
  if (delay.count() < 0) {
    return invalid(error,
                   fmt::format("fault plan: delay must not be negative, got {} ns", delay.count()));
  }
  if (jitter.count() < 0) {
    return invalid(
        error, fmt::format("fault plan: jitter must not be negative, got {} ns", jitter.count()));
  }
  return true;
}

bool EndpointOptions::is_valid(std::string* error) const {
  if (receive_capacity == 0)
    return invalid(error, "endpoint options: receive_capacity must be > 0");
  return true;
}

bool BusOptions::is_valid(std::string* error) const {
  if (in_flight_capacity == 0) return invalid(error, "bus options: in_flight_capacity must be > 0");
  return true;
}

namespace {
template <typename Options>
const Options& validated(const Options& options) {
  std::string error;
  if (!options.is_valid(&error)) throw std::invalid_argument(error);
  return options;
}
}  // namespace

// ---------------------------------------------------------------------------- endpoint

InProcessEndpoint::InProcessEndpoint(InProcessBus& bus, std::size_t index, std::string name,
                                     const EndpointOptions& options)
    : bus_(bus),
      index_(index),
      name_(std::move(name)),
      options_(validated(options)),
      queue_(options.receive_capacity) {
  if (options_.pollable) {
    event_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (event_fd_ < 0) {
      throw std::system_error(errno, std::system_category(),
                              "in-process CAN endpoint '" + name_ + "': eventfd");
    }
  }
}

InProcessEndpoint::~InProcessEndpoint() {
  if (event_fd_ >= 0) ::close(event_fd_);
}

bool InProcessEndpoint::enqueue(const ReceivedFrame& frame) noexcept {
  if (!queue_.push(frame)) {
    ++stats_.receive_dropped;
    return false;
  }
  if (event_fd_ >= 0) {
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(event_fd_, &one, sizeof one);
  }
  return true;
}

bool InProcessEndpoint::send(const CanFrame& frame, std::error_code& ec) noexcept {
  std::lock_guard lock(bus_.mutex_);
  return bus_.send_locked(*this, frame, ec);
}

bool InProcessEndpoint::receive(ReceivedFrame& out, std::error_code& ec) noexcept {
  ec.clear();
  std::lock_guard lock(bus_.mutex_);
  bus_.deliver_due_locked(bus_.clock_->now());
  if (queue_.empty()) return false;
  out = queue_.front();
  queue_.pop();
  ++stats_.frames_received;
  if (out.frame.error) ++stats_.error_frames;
  if (event_fd_ >= 0 && queue_.empty()) {
    std::uint64_t count = 0;
    [[maybe_unused]] const ssize_t n = ::read(event_fd_, &count, sizeof count);
  }
  return true;
}

void InProcessEndpoint::set_filters(std::span<const CanFilter> filters,
                                    std::error_code& ec) noexcept {
  ec.clear();
  std::lock_guard lock(bus_.mutex_);
  try {
    filters_.assign(filters.begin(), filters.end());
  } catch (const std::bad_alloc&) {
    ec = std::make_error_code(std::errc::not_enough_memory);
  }
}

ChannelStats InProcessEndpoint::stats() const noexcept {
  std::lock_guard lock(bus_.mutex_);
  return stats_;
}

std::size_t InProcessEndpoint::pending() const noexcept {
  std::lock_guard lock(bus_.mutex_);
  return queue_.size();
}

// ---------------------------------------------------------------------------- bus

InProcessBus::InProcessBus(BusOptions options)
    : clock_(options.clock ? std::move(options.clock) : std::make_shared<SystemBusClock>()),
      in_flight_capacity_(validated(options).in_flight_capacity),
      rng_state_(options.seed) {
  in_flight_.reserve(in_flight_capacity_);
}

InProcessBus::~InProcessBus() = default;

InProcessEndpoint& InProcessBus::add_endpoint(std::string name, const EndpointOptions& options) {
  std::lock_guard lock(mutex_);
  endpoints_.push_back(std::unique_ptr<InProcessEndpoint>(
      new InProcessEndpoint(*this, endpoints_.size(), std::move(name), options)));
  return *endpoints_.back();
}

void InProcessBus::set_faults(const FaultPlan& faults) {
  validated(faults);
  std::lock_guard lock(mutex_);
  for (auto& e : endpoints_) e->faults_ = faults;
}

void InProcessBus::set_faults(InProcessEndpoint& sender, const FaultPlan& faults) {
  validated(faults);
  std::lock_guard lock(mutex_);
  sender.faults_ = faults;
}

void InProcessBus::inject_error_frame(const CanFrame& error_frame) {
  std::lock_guard lock(mutex_);
  deliver_error_locked(error_frame, clock_->now());
}

void InProcessBus::inject_bus_off() {
  std::lock_guard lock(mutex_);
  state_ = BusState::bus_off;
  deliver_error_locked(make_error_frame(error_class::kBusOff), clock_->now());
}

void InProcessBus::restart() {
  std::lock_guard lock(mutex_);
  state_ = BusState::error_active;
  deliver_error_locked(make_error_frame(error_class::kRestarted), clock_->now());
}

BusState InProcessBus::state() const {
  std::lock_guard lock(mutex_);
  return state_;
}

void InProcessBus::deliver_due() {
  std::lock_guard lock(mutex_);
  deliver_due_locked(clock_->now());
}

void InProcessBus::release_held() {
  std::lock_guard lock(mutex_);
  const auto now = clock_->now();
  for (auto& e : endpoints_) {
    if (!e->has_held_) continue;
    e->has_held_ = false;
    transmit_locked(*e, e->held_, e->held_copies_, now);
  }
}

std::size_t InProcessBus::in_flight() const {
  std::lock_guard lock(mutex_);
  return in_flight_.size();
}

BusStats InProcessBus::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

double InProcessBus::uniform() noexcept {
  // splitmix64: small, fast and good enough for fault injection.
  std::uint64_t z = (rng_state_ += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}

namespace {
// Counts a "next N" fault down, or draws against its probability.
bool fault_fires(std::uint32_t& next, double probability, double draw) noexcept {
  if (next > 0) {
    --next;
    return true;
  }
  return probability > 0.0 && draw < probability;
}
}  // namespace

bool InProcessBus::send_locked(InProcessEndpoint& sender, const CanFrame& frame,
                               std::error_code& ec) noexcept {
  ec.clear();
  if (frame_problem(frame) != nullptr) {
    ec = make_error_code(CanErrc::invalid_frame);
    return false;
  }
  if (frame.fd && !sender.options_.fd_frames) {
    ec = make_error_code(CanErrc::fd_not_enabled);
    return false;
  }
  if (state_ == BusState::bus_off) {
    ec = make_error_code(CanErrc::bus_off);
    return false;
  }
  FaultPlan& f = sender.faults_;
  if (!filters_accept(std::span<const CanFilter>(&f.applies_to, 1), frame)) {
    // Not subject to the plan: straight onto the bus (any held frame stays held).
    ++sender.stats_.frames_sent;
    const auto now = clock_->now();
    deliver_due_locked(now);
    deliver_locked(frame, sender.index_, true, now);
    return true;
  }
  if (f.transmit_busy || f.transmit_busy_next > 0) {
    if (f.transmit_busy_next > 0) --f.transmit_busy_next;
    ++sender.stats_.transmit_busy;
    ec = std::make_error_code(std::errc::no_buffer_space);
    return false;
  }
  ++sender.stats_.frames_sent;
  const auto now = clock_->now();
  deliver_due_locked(now);

  // Only draw when a probability is set, so plans without them stay deterministic.
  auto draw = [&](double p) { return p > 0.0 ? uniform() : 1.0; };
  if (fault_fires(f.drop_next, f.drop_probability, draw(f.drop_probability))) {
    ++stats_.dropped_by_fault;
    return true;
  }
  std::size_t copies = 1;
  if (fault_fires(f.duplicate_next, f.duplicate_probability, draw(f.duplicate_probability))) {
    copies = 2;
    ++stats_.duplicated;
  }
  if (!sender.has_held_ &&
      fault_fires(f.reorder_next, f.reorder_probability, draw(f.reorder_probability))) {
    sender.has_held_ = true;
    sender.held_ = frame;
    sender.held_copies_ = copies;  // a duplicated frame held back still arrives twice
    ++stats_.reordered;
    return true;
  }
  transmit_locked(sender, frame, copies, now);
  if (sender.has_held_) {
    sender.has_held_ = false;
    transmit_locked(sender, sender.held_, sender.held_copies_, now);
  }
  return true;
}

void InProcessBus::transmit_locked(InProcessEndpoint& sender, const CanFrame& frame,
                                   std::size_t copies, std::chrono::nanoseconds now) noexcept {
  const FaultPlan& f = sender.faults_;
  for (std::size_t copy = 0; copy < copies; ++copy) {
    auto delay = f.delay;
    if (f.jitter.count() > 0) {
      delay += std::chrono::nanoseconds{
          static_cast<std::int64_t>(uniform() * static_cast<double>(f.jitter.count()))};
    }
    const bool echo = copy == 0;
    if (delay.count() <= 0) {
      deliver_locked(frame, sender.index_, echo, now);
      continue;
    }
    if (in_flight_.size() >= in_flight_capacity_) {
      ++stats_.in_flight_overflow;
      continue;
    }
    ++stats_.delayed;
    auto due = now + delay;
    if (f.keep_order) {
      due = std::max(due, sender.last_due_);
      sender.last_due_ = due;
    }
    in_flight_.push_back(InFlight{frame, due, sequence_++, sender.index_, echo});
    std::push_heap(in_flight_.begin(), in_flight_.end(), Later{});
  }
}

void InProcessBus::deliver_due_locked(std::chrono::nanoseconds now) noexcept {
  while (!in_flight_.empty() && in_flight_.front().due <= now) {
    std::pop_heap(in_flight_.begin(), in_flight_.end(), Later{});
    const InFlight item = in_flight_.back();
    in_flight_.pop_back();
    deliver_locked(item.frame, item.sender, item.echo, item.due);
  }
}

void InProcessBus::deliver_locked(const CanFrame& frame, std::size_t sender, bool echo,
                                  std::chrono::nanoseconds timestamp) noexcept {
  if (frame.error) {
    deliver_error_locked(frame, timestamp);
    return;
  }
  ++stats_.frames_on_bus;
  ReceivedFrame rx;
  rx.frame = frame;
  rx.timestamp = timestamp;
  for (auto& e : endpoints_) {
    const bool own = e->index_ == sender;
    if (own && (!echo || !e->options_.receive_own)) continue;
    if (frame.fd && !e->options_.fd_frames) continue;
    if (!filters_accept(e->filters_, frame, e->options_.join_filters)) continue;
    rx.own = own;
    e->enqueue(rx);
  }
}

void InProcessBus::deliver_error_locked(const CanFrame& frame,
                                        std::chrono::nanoseconds now) noexcept {
  ++stats_.error_frames;
  ReceivedFrame rx;
  rx.frame = frame;
  rx.frame.error = true;
  rx.timestamp = now;
  for (auto& e : endpoints_) {
    if ((e->options_.error_mask & frame.id & error_class::kAll) == 0) continue;
    e->enqueue(rx);
  }
}

}  // namespace autoshaper::can_io
