#include "autoshaper/host/virtual_axis.hpp"

#include <utility>

namespace autoshaper::host {

VirtualAxis::VirtualAxis(VirtualAxisOptions options)
    : options_(std::move(options)),
      plant_(options_.plant),
      encoder_(options_.encoder),
      drifts_(options_.drifts, plant_),
      counter_(20, 0.5 / options_.encoder.counts_per_unit),
      drive_(drive_options(options_), [this](std::int32_t target) { return step(target); }) {}

can_io::Cia402DriveOptions VirtualAxis::drive_options(const VirtualAxisOptions& o) {
  can_io::Cia402DriveOptions d = o.drive;
  d.node = o.node;
  d.initial_position_counts = static_cast<std::int32_t>(o.plant.initial_position * o.encoder.counts_per_unit);
  return d;
}

std::int32_t VirtualAxis::step(std::int32_t target_counts) {
  last_setpoint_ = target_counts;
  ++plant_steps_;
  const double target = static_cast<double>(target_counts) / options_.encoder.counts_per_unit;
  counter_.update(target);
  if (!options_.drifts.empty() && drifts_.update(plant_, plant_.time_s(), counter_.moves()))
    truth_changed_ = true;
  return encoder_.counts(plant_.step(target));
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
    for (VirtualAxis* a : axes_) a->drive().on_frame(rx.frame, now, sink_);
    ++n;
  }
  for (VirtualAxis* a : axes_) a->drive().poll(now, sink_);
  return n;
}

}  // namespace autoshaper::host
