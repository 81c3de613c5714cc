#include "autoshaper/host/virtual_axis.hpp"

#include "autoshaper/can_io/canopen.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::host {

VirtualAxis::VirtualAxis(VirtualAxisOptions options)
    : options_(std::move(options)),
      machine_(make_machine(options_)),
      encoder_(options_.encoder),
      drifts_(machine_.flexible() ? sim::DriftSchedule(options_.drifts, *machine_.flexible())
                                  : sim::DriftSchedule()),
      counter_(20, 0.5 / options_.encoder.counts_per_unit),
      drive_(drive_options(options_), [this](std::int32_t target) { return step(target); }) {}

Machine VirtualAxis::make_machine(const VirtualAxisOptions& o) {
  if (!o.servo) return Machine(sim::FlexiblePlant(o.plant));
  if (!o.drifts.empty()) throw shaping::InvalidArgument("virtual axis: drifts need a FlexiblePlant, not a servo axis");
  scenarios::ServoPlantOptions so = *o.servo;
  so.cycle_period_s = o.plant.cycle_period_s;
  so.initial_position = o.plant.initial_position;
  try {
    return Machine(scenarios::ServoPlant(so));
  } catch (const std::invalid_argument& e) {
    throw shaping::InvalidArgument(std::string("virtual axis: ") + e.what());
  }
}

sim::FlexiblePlant& VirtualAxis::plant() {
  if (!machine_.flexible()) throw std::logic_error("VirtualAxis::plant(): a servo axis has no FlexiblePlant");
  return *machine_.flexible();
}

const sim::FlexiblePlant& VirtualAxis::plant() const {
  if (!machine_.flexible()) throw std::logic_error("VirtualAxis::plant(): a servo axis has no FlexiblePlant");
  return *machine_.flexible();
}

can_io::Cia402DriveOptions VirtualAxis::drive_options(const VirtualAxisOptions& o) {
  can_io::Cia402DriveOptions d = o.drive;
  d.node = o.node;
  d.initial_position_counts = static_cast<std::int32_t>(o.plant.initial_position * o.encoder.counts_per_unit);
  return d;
}

std::int32_t VirtualAxis::step(std::int32_t target_counts) {
  last_setpoint_ = target_counts;
  const double target = static_cast<double>(target_counts) / options_.encoder.counts_per_unit;
  // The time since the previous SYNC, by bus time (one period when the times say nothing).
  std::chrono::nanoseconds since = period();
  if (stepped_ && sync_time_ > last_sync_time_ && !options_.sync_steps_one_cycle)
    since = std::min<std::chrono::nanoseconds>(sync_time_ - last_sync_time_, std::chrono::seconds(10));
  if (!stepped_ || sync_time_ > last_sync_time_) last_sync_time_ = sync_time_;
  stepped_ = true;
  return encoder_.counts(advance(target, since));
}

double VirtualAxis::advance(double target, std::chrono::nanoseconds since) {
  ++plant_steps_;
  const bool starts = counter_.update(target);
  if (!options_.drifts.empty() && drifts_.update(plant(), machine_.time_s(), counter_.moves()))
    truth_changed_ = true;
  if (starts) {  // after the drift, so that the copy rings at the move's own frequency
    ringing_ = std::make_unique<Machine>(machine_);
    held_target_ = previous_target_;
    time_in_move_ = std::chrono::nanoseconds::zero();
  }
  // The drive interpolates to each set-point over one period from its SYNC (and holds it when
  // the next SYNC is late); the position it reports belongs to the end of that ramp. SYNCs one
  // period apart (to 1 µs) take the plant's fixed step.
  const std::chrono::nanoseconds period = this->period();
  const bool regular = std::chrono::abs(since - period) < std::chrono::microseconds(1);
  const double hold_s = std::chrono::duration<double>(std::max(since - period, std::chrono::nanoseconds::zero())).count();
  const double ramp_s = std::chrono::duration<double>(std::min(since, period)).count();
  auto move = [&](Machine& p, double to) {
    if (regular) return p.step(to);
    if (hold_s > 0.0) p.step_for(p.target(), hold_s);
    return p.step_for(to, ramp_s);
  };
  const double position = move(machine_, target);
  if (ringing_) {
    // The copy keeps the target of before the move: how it rings is what the move inherited.
    const double inherited = move(*ringing_, held_target_) - held_target_;
    time_in_move_ += regular ? period : since;
    measure(target, position - inherited);
  }
  previous_target_ = target;
  return position;
}

std::chrono::nanoseconds VirtualAxis::period() const {
  return std::chrono::nanoseconds(std::llround(options_.plant.cycle_period_s * 1e9));
}

void VirtualAxis::measure(double target, double response) {
  const sim::ResidualWindow& w = options_.residual_window;
  const double t = std::chrono::duration<double>(time_in_move_).count();
  if (t <= w.delay_s + 1e-9) return;
  if (t <= w.delay_s + w.length_s + 1e-9) {
    if (!window_open_) {
      meter_.begin(target);
      window_target_ = target;
      window_open_ = true;
    } else if (target != window_target_) {
      ringing_.reset();  // the command still moved inside the window: no measure of this move
      window_open_ = false;
      return;
    }
    meter_.add(response);
    return;
  }
  if (window_open_) residual_ = MoveResidual{counter_.moves(), meter_.result()};
  ringing_.reset();
  window_open_ = false;
}

VirtualAxisRunner::VirtualAxisRunner(can_io::CanChannel& channel, std::vector<VirtualAxis*> axes)
    : channel_(channel), axes_(std::move(axes)), sink_(channel, 256) {}

void VirtualAxisRunner::power_on(std::chrono::nanoseconds now) noexcept {
  for (VirtualAxis* a : axes_) a->drive().power_on(now, sink_);
}

std::size_t VirtualAxisRunner::poll(std::chrono::nanoseconds now) noexcept {
  sink_.flush();
  std::size_t n = 0;
  can_io::ReceivedFrame rx;
  std::error_code ec;
  while (channel_.receive(rx, ec)) {
    if (rx.own) continue;
    if (!rx.frame.error && !rx.frame.extended && rx.frame.id == can_io::kSyncCobId)
      for (VirtualAxis* a : axes_) a->on_sync_time(rx.timestamp.count() != 0 ? rx.timestamp : now);
    for (VirtualAxis* a : axes_) a->drive().on_frame(rx.frame, now, sink_);
    ++n;
  }
  for (VirtualAxis* a : axes_) a->drive().poll(now, sink_);
  return n;
}

}  // namespace autoshaper::host
