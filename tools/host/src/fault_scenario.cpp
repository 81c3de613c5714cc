#include "autoshaper/host/fault_scenario.hpp"

#include <malloc.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <ostream>
#include <random>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/config.hpp"
#include "autoshaper/host/lockstep_channel.hpp"
#include "autoshaper/shaping/shaper.hpp"
#include "scenario_config.hpp"
#include "status_json.hpp"

namespace autoshaper::host {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using std::chrono::nanoseconds;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double seconds(nanoseconds t) { return static_cast<double>(t.count()) * 1e-9; }

void validate(const FaultScenarioOptions& o) {
  auto bad = [](const std::string& m) { throw shaping::InvalidArgument("fault scenario: " + m); };
  if (o.axes.empty()) bad("at least one axis is needed");
  if (!(o.duration_s > 0.0)) bad(fmt::format("duration_s must be > 0, got {}", o.duration_s));
  if (!(o.cycle_period_s > 0.0)) bad("cycle_period_s must be > 0");
  if (!(o.distance > 0.0)) bad("distance must be > 0");
  if (!(o.recover_delay_s > 0.0)) bad("recover_delay_s must be > 0");
  if (o.payload_change_move > 0 && o.payload_axis >= o.axes.size())
    bad(fmt::format("payload axis {} does not exist", o.payload_axis + 1));
  if (o.plugin_path.empty()) bad("no plugin path");
  if (o.max_records == 0) bad("max_records must be > 0");
}

std::size_t heap_in_use() {
  const struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
}

using detail::number_or;

}  // namespace

can_io::CanFilter not_lockstep_markers() noexcept {
  can_io::CanFilter f = can_io::standard_id_mask(kLockstepMarkerHost, 0x7FE);
  f.invert = true;
  return f;
}

std::uint64_t FaultScenarioResult::master_count(can_io::Cia402EventKind kind) const {
  const auto it = master_event_counts.find(kind);
  return it == master_event_counts.end() ? 0 : it->second;
}

std::uint64_t FaultScenarioResult::plugin_count(const std::string& event) const {
  const auto it = plugin_event_counts.find(event);
  return it == plugin_event_counts.end() ? 0 : it->second;
}

struct FaultScenario::Impl {
  struct AxisTrack {
    can_io::AxisPhase phase = can_io::AxisPhase::idle;
    bool was_enabled = false;
    std::uint64_t prev_cycles = 0;
    bool drive_was_enabled = true;
    double prev_target = 0.0;
    std::int32_t prev_sent = 0;
    std::int32_t prev_setpoint = 0;
    std::uint64_t prev_plant_steps = 0;
    bool have_setpoint = false;
    bool stopped_once = false;
    int resume_cycles = 0;  // plant steps left in the resume window
    nanoseconds stop_time{0};
    nanoseconds last_attempt{0};
    // Worker bookkeeping: program moves this axis completed undisturbed.
    int completed_moves = 0;
    int counted_move = 0;     // move number (this program) last counted as completed
    int waited_move = -1;     // move number (this program) last waited for before the next
    int waited_end = -1;      // move number (this program) last waited for at its end
    bool disturbed = false;   // stopped since its current move started
    int last_move = 0;
    // Latest tracked estimate from the plugin's identification events.
    double estimate_hz = kNaN, estimate_std_hz = 0.0;
  };

  FaultScenarioOptions o;
  nanoseconds period{0};
  HostConfig host_config;
  double drift_margin = 0.05;
  std::unique_ptr<PluginLibrary> library;
  std::unique_ptr<PluginInstance> plugin;
  std::shared_ptr<can_io::ManualClock> clock = std::make_shared<can_io::ManualClock>();
  std::unique_ptr<can_io::InProcessBus> bus;
  can_io::InProcessEndpoint* host_ep = nullptr;
  can_io::InProcessEndpoint* drive_ep = nullptr;
  std::unique_ptr<LockstepChannel> host_channel, drive_channel;
  std::vector<std::unique_ptr<VirtualAxis>> axes;
  std::unique_ptr<VirtualAxisRunner> drives;
  std::unique_ptr<HostCycle> host;
  std::vector<AxisTrack> track;
  FaultScenarioResult result;
  std::size_t event_lines = 0;
  nanoseconds scenario_start{0};
  int generation = 0;  // programs started
  bool payload_done = false;

  void add_phase(double t, int axis, can_io::AxisPhase p) {
    if (result.phases.size() < o.max_records) result.phases.push_back({t, axis, p});
  }

  MoveProgram make_program(double remaining_s) const {
    MoveProgram program;
    program.start_delay_s = 0.5;
    const double move_s = o.distance / o.limits.velocity + o.limits.velocity / o.limits.acceleration;
    const int moves = static_cast<int>(std::ceil(remaining_s / (move_s + o.dwell_s))) + 1;
    for (std::size_t i = 0; i < o.axes.size(); ++i) {
      AxisProgram ap;
      ap.node_id = o.axes[i].node;
      const double at = generation == 0 ? 0.0
                                        : static_cast<double>(host->master().axis(i).target_counts) /
                                              o.counts_per_unit;
      bool out = at < o.distance / 2;
      for (int k = 0; k < moves; ++k, out = !out)
        ap.moves.push_back(ProgramMove{out ? o.distance : 0.0, o.profile, o.limits, o.dwell_s});
      program.axes.push_back(ap);
    }
    return program;
  }

  void take_plugin_events(double t) {
    const std::string text = plugin->take_events();
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      if (event_lines < o.max_records) {
        result.plugin_events += line;
        result.plugin_events += '\n';
        ++event_lines;
      }
      const json j = json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.contains("event") || !j["event"].is_string()) {
        ++result.plugin_event_counts["unparsable"];
        continue;
      }
      const std::string ev = j["event"].get<std::string>();
      ++result.plugin_event_counts[ev];
      if (ev == "move" && !j.value("analysed", true)) ++result.plugin_event_counts["move_not_analysed"];
      const int axis = j.contains("axis") && j["axis"].is_number_integer() ? j["axis"].get<int>() : -1;
      if (axis < 0 || static_cast<std::size_t>(axis) >= track.size()) continue;
      AxisTrack& tr = track[static_cast<std::size_t>(axis)];
      if (ev == "identification" && j.value("confident", false) && j.contains("tracked") &&
          j["tracked"].is_array()) {
        const detail::DominantMode d = detail::dominant_mode(j["tracked"]);
        if (d.found) {
          tr.estimate_hz = d.frequency_hz;
          tr.estimate_std_hz = d.frequency_std_hz;
        }
      }
      if (ev == "publish" || ev == "rollback") {
        SwapRecord s;
        s.time_s = t;
        s.axis = axis;
        s.rollback = ev == "rollback";
        s.shaper_id = static_cast<std::uint32_t>(number_or(j, ev == "publish" ? "shaper_id" : "to_shaper_id", 0));
        s.shaper = j.contains("shaper") && j["shaper"].is_string() ? j["shaper"].get<std::string>() : "";
        s.estimate_hz = tr.estimate_hz;
        s.estimate_std_hz = tr.estimate_std_hz;
        double nearest = kNaN;
        for (const auto& m : axes[static_cast<std::size_t>(axis)]->plant().truth())
          if (std::isnan(nearest) || std::abs(m.frequency_hz - s.estimate_hz) < std::abs(nearest - s.estimate_hz))
            nearest = m.frequency_hz;
        s.true_hz = nearest;
        s.allowed_error_hz = 3.0 * s.estimate_std_hz + drift_margin * s.estimate_hz;
        s.covered = std::isfinite(s.estimate_hz) && std::abs(s.estimate_hz - s.true_hz) <= s.allowed_error_hz;
        if (!s.rollback && !s.covered) ++result.publishes_uncovered;
        if (result.swaps.size() < o.max_records) result.swaps.push_back(s);
      }
    }
  }

  void pop_master_events() {
    can_io::Cia402Event e;
    auto& m = host->master();
    while (m.pop_event(e)) {
      ++result.master_event_counts[e.kind];
      if (e.stopped)
        for (std::size_t i = 0; i < result.axes.size(); ++i)
          if (e.axis < 0 || static_cast<std::size_t>(e.axis) == i) ++result.axes[i].stopping_events;
      if (result.master_events.size() < o.max_records)
        result.master_events.push_back(
            {seconds(e.time - scenario_start), e.kind, e.axis, e.stopped, m.explain(e)});
    }
  }

  // Waits (wall time, bounded) until the worker has seen `expected` moves end and judged
  // `judged_at_least` of them. A move's window closes when the next move starts (or after
  // identification.window_s), so before a move starts the previous one may still be open.
  void wait_for_worker(std::size_t i, int expected, int judged_at_least) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.worker_wait_s);
    for (;;) {
      const json st = json::parse(plugin->status_json(), nullptr, false);
      if (st.is_discarded() || !st.contains("axes") || st["axes"].size() <= i) return;
      const json& a = st["axes"][i];
      if (!a.contains("identified_moves")) return;
      const double judged = number_or(a, "identified_moves", 0) + number_or(a, "unidentified_moves", 0);
      const double moves = number_or(a, "moves", 0);
      if (judged >= judged_at_least && moves >= expected) return;
      if (std::chrono::steady_clock::now() > deadline) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
};

FaultScenario::FaultScenario(FaultScenarioOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.o = std::move(options);
  validate(m.o);
  const FaultScenarioOptions& o = m.o;
  m.period = nanoseconds(static_cast<std::int64_t>(std::llround(o.cycle_period_s * 1e9)));

  const json overrides = detail::axis_overrides(o.plugin_axis_overrides, "fault scenario");
  m.drift_margin = number_or(overrides, "drift_margin", m.drift_margin);
  m.host_config = detail::scenario_config({{"cycle_period_s", o.cycle_period_s},
                                           {"heartbeat_ms", o.heartbeat_ms},
                                           {"max_missing_cycles", o.max_missing_cycles}},
                                          o.axes, o.counts_per_unit, o.shaper_duration_max_s, overrides);
  m.library = std::make_unique<PluginLibrary>(o.plugin_path);
  m.plugin = std::make_unique<PluginInstance>(*m.library, m.host_config.plugin_config_json);
  m.plugin->activate(o.cycle_period_s);

  can_io::BusOptions bo;
  bo.clock = m.clock;
  bo.seed = o.seed;
  m.bus = std::make_unique<can_io::InProcessBus>(bo);
  can_io::EndpointOptions eo;
  eo.receive_capacity = 8192;
  m.host_ep = &m.bus->add_endpoint("host", eo);
  m.drive_ep = &m.bus->add_endpoint("drives", eo);
  m.host_channel = std::make_unique<LockstepChannel>(*m.host_ep, *m.clock, kLockstepMarkerHost, kLockstepMarkerDrives);
  m.drive_channel =
      std::make_unique<LockstepChannel>(*m.drive_ep, *m.clock, kLockstepMarkerDrives, kLockstepMarkerHost);

  std::vector<VirtualAxis*> raw;
  for (std::size_t i = 0; i < o.axes.size(); ++i) {
    sim::PlantOptions po;
    po.modes = o.axes[i].modes;
    po.cycle_period_s = o.cycle_period_s;
    VirtualAxisOptions vo;
    vo.node = o.axes[i].node;
    vo.plant = po;
    vo.encoder = sim::EncoderOptions{o.counts_per_unit, o.noise_counts, o.seed + i};
    m.axes.push_back(std::make_unique<VirtualAxis>(vo));
    raw.push_back(m.axes.back().get());
  }
  m.drives = std::make_unique<VirtualAxisRunner>(*m.drive_channel, raw);
  m.host = std::make_unique<HostCycle>(m.host_config, *m.host_channel, m.plugin.get());
  m.track.resize(o.axes.size());
  m.result.axes.resize(o.axes.size());
}

FaultScenario::~FaultScenario() {
  if (impl_ && impl_->plugin) impl_->plugin->deactivate();
}

can_io::InProcessBus& FaultScenario::bus() { return *impl_->bus; }
can_io::InProcessEndpoint& FaultScenario::host_endpoint() { return *impl_->host_ep; }
can_io::InProcessEndpoint& FaultScenario::drive_endpoint() { return *impl_->drive_ep; }
std::size_t FaultScenario::axis_count() const { return impl_->axes.size(); }
VirtualAxis& FaultScenario::axis(std::size_t i) { return *impl_->axes.at(i); }
HostCycle& FaultScenario::host() { return *impl_->host; }
can_io::Cia402Master& FaultScenario::master() { return impl_->host->master(); }
PluginInstance& FaultScenario::plugin() { return *impl_->plugin; }
double FaultScenario::program_time_s() const { return seconds(now_ - impl_->scenario_start); }

namespace {
can_io::FaultPlan exempt_markers(can_io::FaultPlan plan) {
  const can_io::CanFilter all = can_io::kAcceptAll;
  if (plan.applies_to.id == all.id && plan.applies_to.mask == all.mask && plan.applies_to.invert == all.invert)
    plan.applies_to = not_lockstep_markers();
  return plan;
}
}  // namespace

void FaultScenario::set_drive_faults(can_io::FaultPlan plan) { impl_->bus->set_faults(*impl_->drive_ep, exempt_markers(plan)); }
void FaultScenario::set_host_faults(can_io::FaultPlan plan) { impl_->bus->set_faults(*impl_->host_ep, exempt_markers(plan)); }
void FaultScenario::clear_faults() {
  impl_->bus->clear_faults();
  impl_->bus->release_held();
}

void FaultScenario::stop_heartbeat(std::size_t i) {
  can_io::FaultPlan p;
  p.applies_to = can_io::exact_standard_id(0x700u + impl_->o.axes.at(i).node);
  p.drop_probability = 1.0;
  impl_->bus->set_faults(*impl_->drive_ep, p);
}

void FaultScenario::resume_heartbeat() { impl_->bus->set_faults(*impl_->drive_ep, can_io::FaultPlan{}); }

void FaultScenario::raise_drive_fault(std::size_t i, std::uint16_t code, bool persistent) {
  impl_->axes.at(i)->drive().raise_fault(code, now_, impl_->drives->sink(), persistent);
}

void FaultScenario::clear_drive_fault(std::size_t i) { impl_->axes.at(i)->drive().clear_fault_condition(); }

FaultScenarioResult FaultScenario::run(std::ostream* progress) {
  Impl& m = *impl_;
  const FaultScenarioOptions& o = m.o;
  const auto wall_start = std::chrono::steady_clock::now();
  std::vector<ScheduledAction> schedule = o.schedule;
  std::stable_sort(schedule.begin(), schedule.end(),
                   [](const ScheduledAction& a, const ScheduledAction& b) { return a.at_s < b.at_s; });
  std::size_t next_action = 0;

  auto turn = [&] {
    m.clock->set(now_);
    m.host->cycle(now_);
    std::error_code ec;
    if (m.host_channel->send_marker(ec)) {
      if (!m.drive_channel->wait_for_peer(std::chrono::milliseconds(2000), ec))
        throw HostError(fmt::format("fault scenario: the drives did not get the host's marker at {:.3f} s ({})",
                                    seconds(now_), ec ? ec.message() : "timeout"));
    } else {
      m.drive_channel->drain(ec);  // bus-off: no marker can go
    }
    m.drives->poll(now_);
    if (m.drive_channel->send_marker(ec)) {
      if (!m.host_channel->wait_for_peer(std::chrono::milliseconds(2000), ec))
        throw HostError(fmt::format("fault scenario: the host did not get the drives' marker at {:.3f} s ({})",
                                    seconds(now_), ec ? ec.message() : "timeout"));
    } else {
      m.host_channel->drain(ec);
    }
    now_ += m.period;
  };

  // Bring-up.
  m.drives->power_on(now_);
  m.host->bring_up(now_);
  const nanoseconds deadline = now_ + std::chrono::seconds(10);
  while (!m.host->master().all_enabled()) {
    for (std::size_t i = 0; i < m.host->axis_count(); ++i) {
      const std::string why = m.host->master().bring_up_error(i);
      if (!why.empty()) throw HostError("fault scenario: bring-up failed: " + why);
    }
    if (now_ > deadline) throw HostError("fault scenario: bring-up did not finish within 10 s (simulated)");
    turn();
  }
  m.pop_master_events();
  m.scenario_start = now_;
  m.host->start_program(m.make_program(o.duration_s));
  m.generation = 1;
  for (std::size_t i = 0; i < m.track.size(); ++i) {
    m.track[i].phase = can_io::AxisPhase::enabled;
    m.track[i].was_enabled = true;
    m.track[i].prev_cycles = m.host->axis(i).cycles;
    m.track[i].prev_target = m.host->axis(i).target_counts;
    m.track[i].prev_sent = m.host->axis(i).sent_counts;
  }
  nanoseconds next_memory = m.scenario_start + std::chrono::duration_cast<nanoseconds>(
                                                   std::chrono::duration<double>(o.memory_warmup_s));
  const nanoseconds memory_period =
      std::chrono::duration_cast<nanoseconds>(std::chrono::duration<double>(o.memory_sample_period_s));
  nanoseconds next_events = now_;
  const nanoseconds end = m.scenario_start + std::chrono::duration_cast<nanoseconds>(
                                                 std::chrono::duration<double>(o.duration_s));
  auto& master = m.host->master();

  while (now_ < end) {
    const double ts = seconds(now_ - m.scenario_start);
    while (next_action < schedule.size() && schedule[next_action].at_s <= ts) {
      const ScheduledAction& a = schedule[next_action++];
      if (m.result.actions.size() < o.max_records) m.result.actions.push_back(fmt::format("{:.3f} s: {}", ts, a.what));
      if (progress) *progress << fmt::format("{:9.3f} s: {}\n", ts, a.what);
      if (a.act) a.act(*this);
    }

    // The worker: let it judge the finished moves before the next one starts.
    const ProgramPlayer* player = m.host->player();
    const double tp = m.host->program_time_s();
    for (std::size_t i = 0; i < m.track.size(); ++i) {
      Impl::AxisTrack& tr = m.track[i];
      const int p = m.host->program_axis(i);
      if (!player || p < 0 || m.host->suspended(i)) continue;
      const auto& moves = player->moves(static_cast<std::size_t>(p));
      const int current = m.host->axis(i).move;
      if (current != tr.last_move) {
        tr.last_move = current;
        tr.disturbed = false;
        if (current > 0) ++m.result.program_moves;
        // Payload change at this program move (first program only).
        if (!m.payload_done && o.payload_change_move > 0 && m.generation == 1 && i == o.payload_axis &&
            current == o.payload_change_move) {
          auto& plant = m.axes[i]->plant();
          plant.set_frequency_hz(0, plant.truth(0).frequency_hz * (1.0 + o.payload_change));
          m.payload_done = true;
        }
      }
      if (current > 0 && current != tr.counted_move && !tr.disturbed &&
          tp >= moves[static_cast<std::size_t>(current - 1)].end_s + o.shaper_duration_max_s + 0.1) {
        tr.counted_move = current;
        ++tr.completed_moves;
      }
      // At the rest after a move: the previous move's window (closed when this one started)
      // judged, so that a shaper from it is there to be swapped in at rest, as in real time.
      if (current > 0 && tr.waited_end != current &&
          tp >= moves[static_cast<std::size_t>(current - 1)].end_s + 0.05) {
        tr.waited_end = current;
        m.wait_for_worker(i, tr.completed_moves, tr.completed_moves);
      }
      const auto next = static_cast<std::size_t>(current);
      if (next < moves.size() && tr.waited_move != current && tp >= moves[next].start_s - 0.1) {
        tr.waited_move = current;
        m.wait_for_worker(i, tr.completed_moves, tr.completed_moves - 1);
      }
    }

    const std::uint64_t syncs_before = m.axes[0]->drive().stats().syncs;
    turn();
    m.result.max_syncs_per_turn =
        std::max(m.result.max_syncs_per_turn, m.axes[0]->drive().stats().syncs - syncs_before);
    m.pop_master_events();

    // Per-cycle record.
    for (std::size_t i = 0; i < m.track.size(); ++i) {
      Impl::AxisTrack& tr = m.track[i];
      AxisFaultSummary& sum = m.result.axes[i];
      const can_io::Cia402AxisState& s = master.axis(i);
      const AxisCycleData& d = m.host->axis(i);
      if (s.phase != tr.phase) {
        m.add_phase(ts, static_cast<int>(i), s.phase);
        tr.phase = s.phase;
      }
      // Enabled for the record: the host cycle shaped and sent this axis in this cycle.
      const bool enabled = d.cycles != tr.prev_cycles;
      tr.prev_cycles = d.cycles;
      if (enabled) {
        ++sum.cycles;
        if (!std::isfinite(d.shaped_counts) || !std::isfinite(d.target_counts)) ++sum.nonfinite_shaped;
        if (tr.was_enabled) {
          sum.max_target_step_counts = std::max(sum.max_target_step_counts, std::abs(d.target_counts - tr.prev_target));
          sum.max_shaped_step_counts =
              std::max(sum.max_shaped_step_counts,
                       std::abs(static_cast<double>(d.sent_counts) - static_cast<double>(tr.prev_sent)));
        } else if (tr.stopped_once) {
          ++sum.recoveries;
          sum.last_enable_s = ts;
        }
        tr.prev_target = d.target_counts;
        tr.prev_sent = d.sent_counts;
        sum.plugin_errors = d.plugin_errors;
      } else {
        ++sum.cycles_not_enabled;
        sum.stopped_s += o.cycle_period_s;
        if (tr.was_enabled) {
          ++sum.stops;
          tr.stopped_once = true;
          tr.disturbed = true;
          tr.stop_time = now_;
          tr.last_attempt = now_;
          if (sum.first_stop_s < 0) sum.first_stop_s = ts;
        }
        // Recovery, as an operator's logic would do it: once the bus is back.
        const bool recoverable = s.phase == can_io::AxisPhase::stopped || s.phase == can_io::AxisPhase::failed;
        if (o.auto_recover && !hold_recovery_ && recoverable &&
            m.bus->state() == can_io::BusState::error_active &&
            now_ - tr.last_attempt >= std::chrono::duration<double>(o.recover_delay_s)) {
          tr.last_attempt = now_;
          if (!master.recover(i, now_)) master.bring_up(i, now_);
        }
      }
      tr.was_enabled = enabled;
      // The machine's set-point; the resume window opens when the drive is enabled again.
      VirtualAxis& va = *m.axes[i];
      const bool drive_enabled = va.drive().state() == can_io::Cia402State::operation_enabled;
      if (drive_enabled && !tr.drive_was_enabled && tr.stopped_once) tr.resume_cycles = 20;
      tr.drive_was_enabled = drive_enabled;
      const std::uint64_t steps = va.plant_steps();
      if (steps > tr.prev_plant_steps) {
        if (tr.have_setpoint) {
          const double step = std::abs(static_cast<double>(va.last_setpoint_counts()) - tr.prev_setpoint) /
                              static_cast<double>(steps - tr.prev_plant_steps);
          if (tr.resume_cycles == 0) sum.max_setpoint_step_counts = std::max(sum.max_setpoint_step_counts, step);
          if (tr.resume_cycles > 0) {
            sum.max_resume_step_counts = std::max(sum.max_resume_step_counts, step);
            if (tr.resume_cycles == 20)
              sum.max_resume_offset_counts =
                  std::max(sum.max_resume_offset_counts,
                           std::abs(static_cast<double>(va.last_setpoint_counts()) - s.position_counts));
            --tr.resume_cycles;
          }
        }
        tr.have_setpoint = true;
        tr.prev_setpoint = va.last_setpoint_counts();
        tr.prev_plant_steps = steps;
      }
    }

    // A new program once every axis runs again and the ones on the program are at rest.
    bool any_suspended = false, ready = master.all_enabled();
    for (std::size_t i = 0; i < m.track.size(); ++i) {
      any_suspended |= m.host->suspended(i);
      if (m.host->settling(i)) ready = false;
    }
    if (any_suspended && ready) {
      const ProgramPlayer* pl = m.host->player();
      const double tq = m.host->program_time_s();
      for (std::size_t i = 0; i < m.track.size() && ready; ++i) {
        const int p = m.host->program_axis(i);
        if (!pl || p < 0 || m.host->suspended(i)) continue;
        const int current = m.host->axis(i).move;
        if (current == 0) continue;
        const auto& mv = pl->moves(static_cast<std::size_t>(p))[static_cast<std::size_t>(current - 1)];
        if (tq < mv.end_s + 0.05) ready = false;
      }
      if (ready) {
        const double remaining = o.duration_s - seconds(now_ - m.scenario_start);
        m.host->start_program(m.make_program(std::max(remaining, 0.0)));
        ++m.generation;
        ++m.result.program_restarts;
        for (auto& tr : m.track) {
          tr.last_move = 0;
          tr.counted_move = 0;
          tr.waited_move = -1;
          tr.waited_end = -1;
          tr.disturbed = false;
        }
        if (progress) *progress << fmt::format("{:9.3f} s: program restarted\n", seconds(now_ - m.scenario_start));
      }
    }

    if (now_ >= next_events) {
      m.take_plugin_events(seconds(now_ - m.scenario_start));
      next_events = now_ + std::chrono::seconds(1);
    }
    if (o.memory_sample_period_s > 0.0 && now_ >= next_memory) {
      m.result.memory.push_back({seconds(now_ - m.scenario_start), heap_in_use()});
      next_memory += memory_period;
    }
  }

  // Let the worker finish, then collect.
  for (std::size_t i = 0; i < m.track.size(); ++i) {
    const int done = m.track[i].completed_moves;
    m.wait_for_worker(i, done, done - 1);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  m.take_plugin_events(seconds(now_ - m.scenario_start));
  m.result.final_status = m.plugin->status_json();
  m.pop_master_events();
  m.result.bus = m.bus->stats();
  m.result.master = master.stats();
  m.result.host_channel = m.host_ep->stats();
  m.result.drive_channel = m.drive_ep->stats();
  m.result.drive_syncs = m.axes[0]->drive().stats().syncs;
  m.result.lockstep_dropped = m.host_channel->dropped() + m.drive_channel->dropped();
  m.result.simulated_s = seconds(now_ - m.scenario_start);
  m.result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return std::move(m.result);
}

namespace {
std::string fmt_drop(double p) {
  return "drop " + std::to_string(static_cast<int>(p * 100 + 0.5)) + " % of TPDO1";
}

}  // namespace

std::vector<ScheduledAction> random_bus_faults(double duration_s, std::uint64_t seed) {
  using namespace std::chrono_literals;
  using can_io::FaultPlan;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> gap(40.0, 100.0), unit(0.0, 1.0);
  std::vector<ScheduledAction> out;
  auto add = [&](double t, std::string what, std::function<void(FaultScenario&)> f) {
    out.push_back(ScheduledAction{t, std::move(what), std::move(f)});
  };
  for (double t = 20.0 + gap(rng) / 4; t < duration_s - 30.0; t += gap(rng)) {
    const int kind = static_cast<int>(unit(rng) * 10.0);
    const double len = 5.0 + unit(rng) * 15.0;  // for the lasting faults
    FaultPlan tpdo1;
    tpdo1.applies_to = can_io::standard_id_mask(0x180, 0x780);
    switch (kind) {
      case 0:
      case 1: {
        FaultPlan p = tpdo1;
        p.drop_probability = kind == 0 ? 0.01 : 0.10;
        add(t, fmt_drop(p.drop_probability), [p](FaultScenario& s) { s.set_drive_faults(p); });
        add(t + len, "clear faults", [](FaultScenario& s) { s.clear_faults(); });
        break;
      }
      case 2: {
        FaultPlan p = tpdo1;
        p.drop_next = 200;
        add(t, "drop every TPDO1 for 100 ms", [p](FaultScenario& s) { s.set_drive_faults(p); });
        add(t + 1.0, "clear faults", [](FaultScenario& s) { s.clear_faults(); });
        break;
      }
      case 3: {
        FaultPlan p = tpdo1;
        p.delay = 2ms;
        p.jitter = 1ms;
        add(t, "delay TPDO1 2 ms + 1 ms jitter", [p](FaultScenario& s) { s.set_drive_faults(p); });
        add(t + len, "clear faults", [](FaultScenario& s) { s.clear_faults(); });
        break;
      }
      case 4:
      case 5: {
        FaultPlan p;
        p.duplicate_probability = 0.05;
        p.reorder_probability = 0.05;
        const bool host_side = kind == 5;
        add(t, host_side ? "duplicate/reorder host frames" : "duplicate/reorder drive frames",
            [p, host_side](FaultScenario& s) { host_side ? s.set_host_faults(p) : s.set_drive_faults(p); });
        add(t + len, "clear faults", [](FaultScenario& s) { s.clear_faults(); });
        break;
      }
      case 6: {
        const std::size_t axis = unit(rng) < 0.5 ? 0 : 1;
        add(t, "heartbeat of drive " + std::to_string(axis + 1) + " stops", [axis](FaultScenario& s) {
          s.hold_recovery(true);
          s.stop_heartbeat(axis);
        });
        add(t + 1.0 + unit(rng) * 2.0, "heartbeat back", [](FaultScenario& s) {
          s.resume_heartbeat();
          s.hold_recovery(false);
        });
        break;
      }
      case 7: {
        const std::size_t axis = unit(rng) < 0.5 ? 0 : 1;
        add(t, "EMCY 0x2310 on drive " + std::to_string(axis + 1),
            [axis](FaultScenario& s) { s.raise_drive_fault(axis, 0x2310); });
        break;
      }
      case 8:
        add(t, "bus-off", [](FaultScenario& s) { s.bus().inject_bus_off(); });
        add(t + 0.1, "restart", [](FaultScenario& s) { s.bus().restart(); });
        break;
      default: {
        FaultPlan p;
        p.transmit_busy = true;
        add(t, "host transmit queue full", [p](FaultScenario& s) { s.set_host_faults(p); });
        add(t + 0.05, "queue clears", [](FaultScenario& s) { s.clear_faults(); });
        break;
      }
    }
  }
  add(duration_s - 10.0, "clear faults (end)", [](FaultScenario& s) { s.clear_faults(); });
  return out;
}

}  // namespace autoshaper::host
