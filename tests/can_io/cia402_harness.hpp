// A test bus: one Cia402Master and several Cia402Drives connected by moving frames between
// their outboxes, with time fully controlled (one step = one cycle period).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <set>
#include <utility>
#include <vector>

#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/can_io/cia402_master.hpp"

namespace autoshaper::can_io::testing {

using namespace std::chrono_literals;

inline std::vector<Cia402AxisConfig> axes_for(std::initializer_list<std::uint8_t> nodes) {
  std::vector<Cia402AxisConfig> v;
  for (auto n : nodes) {
    Cia402AxisConfig c;
    c.node = n;
    c.heartbeat_producer_ms = 10;
    v.push_back(c);
  }
  return v;
}

class Harness {
 public:
  Harness(Cia402MasterOptions options, std::vector<Cia402AxisConfig> axes,
          std::function<void(Cia402DriveOptions&)> tweak = {})
      : master(options, axes), period(options.cycle_period) {
    for (const auto& a : axes) {
      Cia402DriveOptions d;
      d.node = a.node;
      if (tweak) tweak(d);
      drives.push_back(std::make_unique<Cia402Drive>(d, follow_target_plant()));
    }
  }
  explicit Harness(std::initializer_list<std::uint8_t> nodes,
                   std::function<void(Cia402DriveOptions&)> tweak = {})
      : Harness(Cia402MasterOptions{}, axes_for(nodes), std::move(tweak)) {}

  Cia402Drive& drive(std::size_t i) { return *drives[i]; }

  void power_on() {
    for (auto& d : drives) d->power_on(now, drive_out);
    deliver();
  }

  // Moves frames until both outboxes are empty.
  void deliver() {
    for (int round = 0; round < 100 && (!master_out.empty() || !drive_out.empty()); ++round) {
      to_drives.assign(master_out.frames().begin(), master_out.frames().end());
      master_out.clear();
      for (auto& f : to_drives) {
        if (record) bus_log.push_back(f);
        if (to_drive_filter && !to_drive_filter(f)) continue;
        for (auto& d : drives) {
          if (dead.count(d->node())) continue;
          d->on_frame(f, now, drive_out);
        }
      }
      to_master.assign(drive_out.frames().begin(), drive_out.frames().end());
      drive_out.clear();
      for (auto& f : to_master) {
        if (record) bus_log.push_back(f);
        if (to_master_filter && !to_master_filter(f)) continue;
        if (sdo_reply_delay.count() > 0 && f.id > 0x580 && f.id < 0x600) {
          delayed.push_back({now + sdo_reply_delay, f});
          continue;
        }
        ReceivedFrame rx;
        rx.frame = f;
        rx.timestamp = now + 100us;
        master.on_frame(rx);
      }
    }
  }

  // One cycle: master cycle, frames delivered, drives' heartbeat producers.
  void step() {
    now += period;
    release_delayed();
    master.cycle(now, master_out);
    deliver();
    for (auto& d : drives) {
      if (!dead.count(d->node())) d->poll(now, drive_out);
    }
    deliver();
  }

  // Steps until pred() or max_steps; returns pred().
  bool run_until(const std::function<bool()>& pred, int max_steps = 5000) {
    for (int i = 0; i < max_steps && !pred(); ++i) step();
    return pred();
  }

  void run(int steps) {
    for (int i = 0; i < steps; ++i) step();
  }

  bool bring_up() {
    power_on();
    master.bring_up_all(now);
    return run_until([&] { return !master.any_bringing_up(); }) && master.all_enabled();
  }

  std::vector<Cia402Event> events() {
    std::vector<Cia402Event> v;
    Cia402Event e;
    while (master.pop_event(e)) v.push_back(e);
    return v;
  }

  static bool has(const std::vector<Cia402Event>& v, Cia402EventKind k) {
    for (const auto& e : v) {
      if (e.kind == k) return true;
    }
    return false;
  }

  // SDO replies due by now reach the master (in the order the drives sent them).
  void release_delayed() {
    while (!delayed.empty() && delayed.front().first <= now) {
      ReceivedFrame rx;
      rx.frame = delayed.front().second;
      rx.timestamp = now;
      delayed.erase(delayed.begin());
      master.on_frame(rx);
    }
  }

  Cia402Master master;
  std::chrono::nanoseconds period;
  // A slow SDO server: every SDO reply reaches the master this much later.
  std::chrono::nanoseconds sdo_reply_delay{0};
  std::vector<std::pair<std::chrono::nanoseconds, CanFrame>> delayed;
  std::vector<std::unique_ptr<Cia402Drive>> drives;
  std::chrono::nanoseconds now{1s};
  FrameOutbox master_out{1024};
  FrameOutbox drive_out{1024};
  std::set<std::uint8_t> dead;                      // drives that hear and say nothing
  std::function<bool(CanFrame&)> to_master_filter;  // false drops; may modify
  std::function<bool(CanFrame&)> to_drive_filter;
  bool record = false;
  std::vector<CanFrame> bus_log;

 private:
  std::vector<CanFrame> to_drives;
  std::vector<CanFrame> to_master;
};

}  // namespace autoshaper::can_io::testing
