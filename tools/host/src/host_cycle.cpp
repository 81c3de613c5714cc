#include "autoshaper/host/host_cycle.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

namespace autoshaper::host {
namespace {

std::vector<can_io::Cia402AxisConfig> master_axes(const HostConfig& c) {
  std::vector<can_io::Cia402AxisConfig> axes;
  for (const HostAxis& a : c.axes) {
    can_io::Cia402AxisConfig ac;
    ac.node = a.node_id;
    ac.heartbeat_producer_ms = c.heartbeat_ms;
    ac.sdo = a.sdo;
    ac.timeouts = a.timeouts;
    // Written by SDO in pre-operational, after NMT reset communication (which restores the
    // drive's own defaults, e.g. the CiA 402 TPDO1 = statusword alone), before NMT start.
    ac.mapping = a.pdo.value_or(can_io::PdoMapping::default_for(a.node_id));
    ac.vendor_id = a.vendor_id;
    ac.product_code = a.product_code;
    if (a.eds) {
      ac.interpolation_period = a.eds->find(0x60C2, 1) != nullptr;
      // The default TPDO2 carries only the following error: off where the EDS cannot map it
      // (an explicit one was checked against the EDS when the configuration was read).
      if (ac.mapping->tpdo2 == can_io::PdoMapping::default_for(a.node_id).tpdo2) {
        const can_io::EdsEntry* fe = a.eds->find(0x60F4, 0);
        if (!fe || !fe->pdo_mappable) {
          ac.mapping->tpdo2.enabled = false;
          ac.mapping->tpdo2.count = 0;
        }
      }
    }
    axes.push_back(ac);
  }
  return axes;
}

can_io::Cia402MasterOptions master_options(const HostConfig& c) {
  can_io::Cia402MasterOptions o;
  o.cycle_period = std::chrono::nanoseconds(static_cast<std::int64_t>(std::llround(c.cycle_period_s * 1e9)));
  o.max_missing_cycles = c.max_missing_cycles;
  o.sample_offset = std::chrono::nanoseconds(std::llround(c.sample_offset_s * 1e9));
  o.max_reply_latency = std::chrono::nanoseconds(std::llround(c.max_reply_latency_s * 1e9));
  o.position_queue_capacity = AUTOSHAPER_MAX_MEASUREMENTS_PER_CYCLE;
  o.host_node_id = c.host_node_id;
  o.host_heartbeat_ms = c.host_heartbeat_ms;
  o.host_heartbeat_timeout_ms = c.host_heartbeat_timeout_ms;
  return o;
}

can_io::Cia402Master make_master(const HostConfig& c) {
  try {
    return can_io::Cia402Master(master_options(c), master_axes(c));
  } catch (const std::invalid_argument& e) {
    throw HostError(fmt::format("config: the CiA 402 master refuses it: {}", e.what()));
  }
}

std::int32_t to_counts(double v) noexcept {
  constexpr double lo = std::numeric_limits<std::int32_t>::min();
  constexpr double hi = std::numeric_limits<std::int32_t>::max();
  const double r = std::round(v);
  if (!(r >= lo)) return std::numeric_limits<std::int32_t>::min();
  if (r > hi) return std::numeric_limits<std::int32_t>::max();
  return static_cast<std::int32_t>(r);
}

}  // namespace

HostCycle::HostCycle(const HostConfig& config, can_io::CanChannel& channel, PluginInstance* plugin)
    : config_(config),
      master_(make_master(config)),
      runner_(master_, channel),
      plugin_(plugin),
      data_(config.axes.size()),
      tpdo_seen_(config.axes.size(), 0),
      hold_counts_(config.axes.size(), 0.0),
      started_(config.axes.size(), false),
      unwrapped_counts_(config.axes.size(), 0),
      last_raw_counts_(config.axes.size(), 0),
      have_raw_(config.axes.size(), false),
      suspended_(config.axes.size(), false),
      settling_(config.axes.size(), false),
      settled_cycles_(config.axes.size(), 0),
      pending_(config.axes.size()),
      several_measurements_(plugin && plugin->takes_several_measurements()),
      program_axis_(config.axes.size(), -1) {
  if (plugin_ && plugin_->axis_count() != config_.axes.size())
    throw HostError(fmt::format("the plugin has {} axes, the configuration {}", plugin_->axis_count(),
                                config_.axes.size()));
}

void HostCycle::start_program(const MoveProgram& program) {
  std::vector<double> starts;
  std::fill(program_axis_.begin(), program_axis_.end(), -1);
  for (std::size_t p = 0; p < program.axes.size(); ++p) {
    const int i = master_.find_axis(program.axes[p].node_id);
    if (i < 0)
      throw HostError(fmt::format("program: axes[{}].node_id: node {} is not in the configuration", p,
                                  program.axes[p].node_id));
    const auto ui = static_cast<std::size_t>(i);
    program_axis_[ui] = static_cast<int>(p);
    const can_io::Cia402AxisState& s = master_.axis(ui);
    const double from = started_[ui]      ? data_[ui].target_counts
                        : s.have_position ? static_cast<double>(s.target_counts)
                                          : static_cast<double>(s.position_counts);
    starts.push_back(from / config_.axes[ui].counts_per_unit);
  }
  auto player = std::make_unique<ProgramPlayer>(program, starts);
  // Profiles never overshoot their end points: checking the ends checks every set-point.
  constexpr double lo = std::numeric_limits<std::int32_t>::min();
  constexpr double hi = std::numeric_limits<std::int32_t>::max();
  for (std::size_t p = 0; p < program.axes.size(); ++p) {
    const auto ui = static_cast<std::size_t>(master_.find_axis(program.axes[p].node_id));
    const double cpu = config_.axes[ui].counts_per_unit;
    const auto& moves = player->moves(p);
    for (std::size_t k = 0; k < moves.size(); ++k) {
      for (const double end : {moves[k].profile.start(), moves[k].profile.end()}) {
        const double counts = std::round(end * cpu);
        if (counts >= lo && counts <= hi) continue;
        throw HostError(fmt::format(
            "program: axes[{}] (node {}) move {}: position {} is {} counts at {} counts per "
            "unit, outside the drive's INTEGER32 position range [{}, {}] (0x607A)",
            p, program.axes[p].node_id, moves[k].number, end, counts, cpu, lo, hi));
      }
    }
  }
  std::fill(suspended_.begin(), suspended_.end(), false);
  player_ = std::move(player);
  program_cycles_ = 0;
}

double HostCycle::program_time_s() const noexcept {
  return static_cast<double>(program_cycles_) * config_.cycle_period_s;
}

bool HostCycle::program_finished() const noexcept { return player_ && player_->finished(program_time_s()); }

void HostCycle::cycle(std::chrono::nanoseconds now) noexcept {
  runner_.receive(now);
  if (player_) ++program_cycles_;
  const double t = program_time_s();
  for (std::size_t i = 0; i < data_.size(); ++i) {
    AxisCycleData& d = data_[i];
    const can_io::Cia402AxisState& s = master_.axis(i);
    tpdo_seen_[i] = s.tpdo1_received;
    // Modular difference: correct as long as the axis moves less than 2^31 counts between
    // two TPDOs.
    auto unwrap = [&](std::int32_t raw) noexcept {
      if (have_raw_[i]) {
        const auto delta = static_cast<std::int32_t>(static_cast<std::uint32_t>(raw) -
                                                     static_cast<std::uint32_t>(last_raw_counts_[i]));
        unwrapped_counts_[i] += delta;
      } else {
        unwrapped_counts_[i] = raw;
        have_raw_[i] = true;
      }
      last_raw_counts_[i] = raw;
      return static_cast<double>(unwrapped_counts_[i]);
    };
    // Every position that arrived, oldest first, stamped with its SYNC's time (not the
    // TPDO's receive time: DESIGN.md, "Time of a sample").
    MeasurementQueue& q = pending_[i];
    std::uint32_t fresh_count = 0;
    can_io::PositionSample ps;
    while (master_.pop_position(i, ps)) {
      autoshaper_measurement m{};
      m.position = unwrap(ps.position_counts);
      m.timestamp_ns = ps.sample_time.count();
      m.flags = AUTOSHAPER_MEASUREMENT_FRESH;
      ++fresh_count;
      if (q.count == q.items.size()) {  // an old plugin fell behind by a full queue
        q.head = (q.head + 1) % q.items.size();
        --q.count;
        ++d.measurements_dropped;
      }
      q.items[(q.head + q.count) % q.items.size()] = m;
      ++q.count;
    }
    if (s.have_position && !have_raw_[i]) unwrap(s.position_counts);
    const bool fresh = fresh_count > 0;
    const double measured = static_cast<double>(unwrapped_counts_[i]);
    if (!s.enabled()) {
      q.head = q.count = 0;  // nothing to shape: the plugin sees none of it
      // Not (or no longer) enabled: the master holds its target (what a quick-stopped drive
      // holds; the actual position after a fault or a new bring-up).
      hold_counts_[i] = s.target_counts;
      if (started_[i]) {
        if (player_ && program_axis_[i] >= 0 && !player_->finished(t)) suspended_[i] = true;
        settling_[i] = plugin_ != nullptr;
        settled_cycles_[i] = 0;
      }
      started_[i] = false;
      continue;
    }
    double target = hold_counts_[i];
    d.move = 0;
    if (player_ && program_axis_[i] >= 0 && !suspended_[i]) {
      const auto p = static_cast<std::size_t>(program_axis_[i]);
      target = player_->target(p, t) * config_.axes[i].counts_per_unit;
      const PlannedMove* m = player_->current(p);
      d.move = m ? m->number : 0;
    }
    double shaped = target;
    d.measurements_this_cycle = fresh_count;
    d.measurements += fresh_count;
    d.max_measurements_per_cycle = std::max<std::uint64_t>(d.max_measurements_per_cycle, fresh_count);
    if (plugin_) {
      const auto axis = static_cast<std::uint32_t>(i);
      if (several_measurements_) {
        // ABI 1.1: all of them at once (the queue is contiguous after a rotation to 0).
        std::array<autoshaper_measurement, kMeasurementCapacity> batch;
        for (std::size_t k = 0; k < q.count; ++k) batch[k] = q.items[(q.head + k) % q.items.size()];
        const auto n = static_cast<std::uint32_t>(q.count);
        q.head = q.count = 0;
        d.plugin_result = plugin_->process_measurements(axis, now.count(), target, batch.data(), n, &shaped);
      } else {
        // ABI 1.0: one a cycle, oldest first, each with its own time; none is lost while the
        // replies average one per cycle. Without a new one, the last, not fresh.
        autoshaper_measurement m{};
        m.position = measured;
        m.timestamp_ns = s.position_sample_time.count();
        if (q.count > 0) {
          m = q.items[q.head];
          q.head = (q.head + 1) % q.items.size();
          --q.count;
        }
        d.measurements_queued_max = std::max<std::uint64_t>(d.measurements_queued_max, q.count);
        d.plugin_result = plugin_->process(axis, now.count(), target, s.have_position ? &m : nullptr, &shaped);
      }
      if (d.plugin_result != AUTOSHAPER_OK || !std::isfinite(shaped)) {
        ++d.plugin_errors;
        shaped = started_[i] ? d.shaped_counts : target;
      }
      if (settling_[i]) {
        // Two cycles in a row on the hold target: the history is at rest there (see header).
        settled_cycles_[i] = std::abs(shaped - target) <= 1e-6 * std::max(1.0, std::abs(target))
                                 ? settled_cycles_[i] + 1
                                 : 0;
        if (settled_cycles_[i] >= 2) settling_[i] = false;
        shaped = target;
      }
    }
    if (!plugin_) q.head = q.count = 0;
    if (started_[i]) {
      d.max_target_step_counts = std::max(d.max_target_step_counts, std::abs(target - d.target_counts));
      d.max_shaped_step_counts = std::max(d.max_shaped_step_counts, std::abs(shaped - d.shaped_counts));
    }
    started_[i] = true;
    ++d.cycles;
    d.target_counts = target;
    d.shaped_counts = shaped;
    d.measured_counts = measured;
    d.measurement_fresh = fresh;
    d.sent_counts = to_counts(shaped);
    master_.set_target(i, d.sent_counts);
  }
  runner_.cycle(now);
}

void HostCycle::quick_stop_all() noexcept {
  for (std::size_t i = 0; i < data_.size(); ++i) master_.quick_stop(i);
}

}  // namespace autoshaper::host
