// autoshaper_cia402: CiA 402 drives in cyclic synchronous position mode (CSP) over SocketCAN,
// as a LinuxCNC 2.9 (uspace) realtime HAL driver, on can_io's Cia402Master.
//
//   loadrt autoshaper_cia402 can=can0 nodes=1,2,3 [period_ns=1000000] [heartbeat_ms=100]
//          [max_missing=10] [eds=/abs/drive.eds] [host_node=127 [host_heartbeat_ms=100]
//          [host_timeout_ms=300]]   (one line)
//   addf autoshaper_cia402.update servo-thread
//   net enable  motion.motion-enabled => autoshaper_cia402.enable   (or an amp-enable-out)
//   net x-cmd   joint.0.motor-pos-cmd => autoshaper_cia402.0.position-cmd
//   net x-fb    autoshaper_cia402.0.position-fb => joint.0.motor-pos-fb
//   net x-fault autoshaper_cia402.0.fault => joint.0.amp-fault-in
//
// Threads. The master is not thread-safe; at any time exactly one thread owns it, handed over
// through `owner` (release/acquire):
//  - the worker, a non-realtime thread started at load, owns it while the drives are not
//    running. On a rising edge of `enable` it brings every drive up (NMT reset, SDO
//    configuration and PDO mapping, NMT start, fault reset, 0x06 -> 0x07 -> 0x0F: the
//    master's bring_up), servicing the bus at its own pace, and hands the master to the cycle
//    once all are operation enabled. A failed bring-up sets the axis's fault and takes the
//    drives' power off again.
//  - the cycle (`autoshaper_cia402.update`, the servo thread) owns it while the drives run:
//    each call reads what arrived (TPDOs, heartbeats, EMCY), sets the targets, sends SYNC and
//    the RPDOs. It never allocates, locks, blocks or throws (the socket is non-blocking; the
//    master's cycle is noexcept and allocation-free). When `enable` falls it shuts the drives
//    down (0x07, 0x06; a stopped drive 0x02, 0x00) and hands the master back once all are off.
//  - at unload (rtapi_app_exit, after hal_exit removed the function and the worker stopped):
//    shut down what still runs, then NMT stop every node.
// A drive fault, a lost heartbeat, missing TPDOs or a channel error stop the axis (the
// master's monitoring) and latch `N.fault`; nothing re-enables by itself: only the next
// rising edge of `enable` starts a new bring-up (and clears the latched faults).
#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include <time.h>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/cia402_channel.hpp"
#include "autoshaper/can_io/cia402_master.hpp"
#include "autoshaper/can_io/eds.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"
// clang-format off
#include "rtapi.h"
#include "rtapi_app.h"
#include "hal.h"
// clang-format on

// ---- module parameters (rtapi_app sets them before rtapi_app_main) ----
static char* can = nullptr;
RTAPI_MP_STRING(can, "SocketCAN interface of the drives, e.g. can0 or vcan0")
static char* nodes = nullptr;
RTAPI_MP_STRING(nodes, "CANopen node ids of the drives, comma separated: joint N is the Nth")
static int period_ns = 1000000;
RTAPI_MP_INT(period_ns, "period of the thread autoshaper_cia402.update runs in (SYNC), ns")
static int heartbeat_ms = 100;
RTAPI_MP_INT(heartbeat_ms, "drives' heartbeat producer time (0x1017), ms; lost after 3 periods")
static int max_missing = 10;
RTAPI_MP_INT(max_missing, "consecutive cycles without a TPDO1 before the axis is stopped")
static int host_node = 0;
RTAPI_MP_INT(host_node, "node id of this host's own heartbeat, 1..127 (0: none); the drives watch it (0x1016)")
static int host_heartbeat_ms = 100;
RTAPI_MP_INT(host_heartbeat_ms, "period of the host's heartbeat, ms")
static int host_timeout_ms = 300;
RTAPI_MP_INT(host_timeout_ms, "the drives' consumer time for the host's heartbeat (0x1016:01), ms")
static char* eds = nullptr;
RTAPI_MP_STRING(eds, "EDS of the drives (all nodes): what it lacks is not configured")
MODULE_DESCRIPTION("CiA 402 CSP drives over SocketCAN (autoshaper)");

namespace {

namespace cio = autoshaper::can_io;
using std::chrono::nanoseconds;

constexpr const char* kName = "autoshaper_cia402";
constexpr int kMaxJoints = 16;  // EMCMOT_MAX_JOINTS
constexpr int kWorker = 0;      // Module::owner
constexpr int kCycle = 1;
constexpr std::size_t kEventRing = 64;  // events from the cycle to the worker (power of two)

nanoseconds clock_now(clockid_t clock) noexcept {
  timespec ts{};
  clock_gettime(clock, &ts);  // vDSO: no system call
  return nanoseconds(static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec);
}

// The master's clock: the one SocketCAN stamps received frames with (CLOCK_REALTIME), so that
// it can match each TPDO to the SYNC it answers (a monotonic `now` matched none: every
// position's SYNC time stayed 0).
nanoseconds bus_now() noexcept { return clock_now(CLOCK_REALTIME); }

struct JointPins {
  hal_float_t* position_cmd;        // in, machine units
  hal_float_t* position_fb;         // out, machine units (0x6064 / scale)
  hal_float_t* position_fb_time_s;  // out, CLOCK_MONOTONIC time (s) of the SYNC it answers
  hal_s32_t* position_fb_age;       // out, cycles from that SYNC to the next cycle; -1 unknown
  hal_float_t* following_error;     // out, machine units (0x60F4 / scale, where mapped)
  hal_float_t* scale;               // in, counts per machine unit
  hal_u32_t* statusword;            // out, 0x6041
  hal_s32_t* phase;                 // out, can_io::AxisPhase (diagnostics)
  hal_bit_t* enabled;               // out, operation enabled and following position-cmd
  hal_bit_t* fault;                 // out, latched until the next rising edge of enable
};

struct GlobalPins {
  hal_bit_t* enable;        // in: rising edge brings the drives up, low shuts them down
  hal_bit_t* ready;         // out: every drive operation enabled, the cycle drives them
  hal_bit_t* period_error;  // out: the thread's period is not period_ns: nothing is enabled
};

// What the owner of the master publishes for the other thread and the pins.
struct AxisShared {
  std::atomic<int32_t> position_counts{0};
  std::atomic<int64_t> position_time_ns{0};  // its SYNC's time, CLOCK_MONOTONIC
  std::atomic<uint32_t> statusword{0};
  std::atomic<int32_t> phase{0};
  std::atomic<bool> fault{false};
};

// Single producer (the cycle), single consumer (the worker); full: counted, dropped.
struct EventRing {
  std::array<cio::Cia402Event, kEventRing> slots{};
  std::atomic<std::size_t> head{0}, tail{0};
  std::atomic<uint64_t> dropped{0};
  void push(const cio::Cia402Event& e) noexcept {
    const std::size_t t = tail.load(std::memory_order_relaxed);
    if (t - head.load(std::memory_order_acquire) >= kEventRing) {
      dropped.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    slots[t % kEventRing] = e;
    tail.store(t + 1, std::memory_order_release);
  }
  bool pop(cio::Cia402Event& e) noexcept {
    const std::size_t h = head.load(std::memory_order_relaxed);
    if (h == tail.load(std::memory_order_acquire)) return false;
    e = slots[h % kEventRing];
    head.store(h + 1, std::memory_order_release);
    return true;
  }
};

struct Module {
  int comp_id = -1;
  int joint_count = 0;
  std::vector<uint8_t> node_ids;
  JointPins* pins = nullptr;
  GlobalPins* global = nullptr;
  cio::SocketCanChannel channel;
  std::unique_ptr<cio::Cia402Master> master;
  std::unique_ptr<cio::Cia402ChannelRunner> runner;
  std::unique_ptr<AxisShared[]> shared;
  EventRing events;
  std::atomic<int> owner{kWorker};
  std::atomic<bool> enable{false};        // the pin, as the cycle last read it
  std::atomic<uint32_t> enable_edges{0};  // rising edges of enable seen by the cycle
  std::atomic<bool> stop{false};          // the worker ends
  // Unload: set before hal_exit, which does not wait for a call of update in progress.
  std::atomic<bool> exiting{false};
  std::atomic<int> in_update{0};
  std::atomic<long> period_seen_ns{0};  // the first call's period, for the worker's message
  std::thread worker;
  // cycle-only state
  bool first_cycle = true;
  bool period_ok = true;
  // The cycle's: the times of the last SYNCs it sent, to tell how old each position is.
  std::array<int64_t, 64> sync_times_ns{};
  uint64_t syncs = 0;
  std::array<int32_t, kMaxJoints> fb_age{};
  bool last_enable = false;
  bool shutting_down = false;
  // CLOCK_REALTIME − CLOCK_MONOTONIC, taken once at load: position-fb-time-s of one sample
  // stays the same number from cycle to cycle (its repeats say "no new TPDO").
  int64_t realtime_minus_monotonic_ns = 0;
};

Module* g_module = nullptr;

// Saturates at the INTEGER32 range of 0x607A (a finite value: the caller checks).
int32_t to_counts(double units, double scale) noexcept {
  constexpr double lo = std::numeric_limits<int32_t>::min();
  constexpr double hi = std::numeric_limits<int32_t>::max();
  const double r = std::round(units * scale);
  if (r < lo) return std::numeric_limits<int32_t>::min();
  if (r > hi) return std::numeric_limits<int32_t>::max();
  return static_cast<int32_t>(r);
}

double per_count(double scale) noexcept { return scale != 0.0 ? 1.0 / scale : 0.0; }

void publish(Module& m) noexcept {
  for (int i = 0; i < m.joint_count; ++i) {
    const cio::Cia402AxisState& s = m.master->axis(static_cast<std::size_t>(i));
    AxisShared& a = m.shared[i];
    if (s.have_position) {
      a.position_counts.store(s.position_counts, std::memory_order_relaxed);
      a.position_time_ns.store(s.position_sample_time.count(), std::memory_order_relaxed);
    }
    a.statusword.store(s.statusword, std::memory_order_relaxed);
    a.phase.store(static_cast<int32_t>(s.phase), std::memory_order_relaxed);
  }
}

// ---- the cycle ----
void update_cycle(Module& m) noexcept;

void update(void* arg, long period) {
  Module& m = *static_cast<Module*>(arg);
  // seq_cst on both sides (Dekker): either the unload sees this call, or this call sees it.
  m.in_update.fetch_add(1);
  if (!m.exiting.load()) {
    if (m.first_cycle) {
      // SYNC goes out once per call and 0x60C2 says period_ns: they must agree (1 %).
      m.first_cycle = false;
      m.period_ok = std::abs(period - period_ns) <= period_ns / 100;
      m.period_seen_ns.store(period, std::memory_order_relaxed);
    }
    *m.global->period_error = !m.period_ok;
    update_cycle(m);
  }
  m.in_update.fetch_sub(1);
}

void update_cycle(Module& m) noexcept {
  // A wrong period never lets enable through: the drives are never brought up.
  const bool enable = *m.global->enable && m.period_ok;
  if (enable && !m.last_enable) {
    for (int i = 0; i < m.joint_count; ++i)
      m.shared[i].fault.store(false, std::memory_order_relaxed);
    m.enable_edges.fetch_add(1, std::memory_order_release);
  }
  m.last_enable = enable;
  m.enable.store(enable, std::memory_order_release);

  const bool own = m.owner.load(std::memory_order_acquire) == kCycle;
  if (own) {
    cio::Cia402Master& master = *m.master;
    const nanoseconds now = bus_now();
    if (!enable && !m.shutting_down) {
      for (int i = 0; i < m.joint_count; ++i) master.shut_down(static_cast<std::size_t>(i), now);
      m.shutting_down = true;
    }
    for (int i = 0; i < m.joint_count; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      const double scale = *m.pins[i].scale;
      const double counts = *m.pins[i].position_cmd * scale;
      // A command that is not a number, or a scale of 0, keeps the last target (the drive
      // holds its position) rather than sending it to 0 or INT32_MIN.
      if (master.axis(ui).enabled() && std::isfinite(counts) && scale != 0.0)
        master.set_target(ui, to_counts(*m.pins[i].position_cmd, *m.pins[i].scale));
    }
    m.runner->cycle(now);  // receive, then SYNC and the RPDOs
    m.sync_times_ns[m.syncs % m.sync_times_ns.size()] = now.count();
    ++m.syncs;
    // A position's SYNC was queued at the `now` of some earlier cycle: its age in cycles, as
    // a function that runs before this one in the next cycle sees it (usually 2: replies to
    // the previous SYNC, received in this cycle; more when a TPDO came late).
    for (int i = 0; i < m.joint_count; ++i) {
      const int64_t t = master.axis(static_cast<std::size_t>(i)).position_sample_time.count();
      m.fb_age[i] = -1;
      for (uint64_t back = 0; back < m.sync_times_ns.size() && back < m.syncs; ++back) {
        if (m.sync_times_ns[(m.syncs - 1 - back) % m.sync_times_ns.size()] == t) {
          m.fb_age[i] = static_cast<int32_t>(back + 1);
          break;
        }
      }
    }
    cio::Cia402Event e;
    while (master.pop_event(e)) m.events.push(e);
    for (int i = 0; i < m.joint_count; ++i) {
      const cio::Cia402AxisState& s = master.axis(static_cast<std::size_t>(i));
      // Stopped by the master's monitoring (fault, heartbeat, TPDOs, channel) while running.
      if (!m.shutting_down && !s.enabled())
        m.shared[i].fault.store(true, std::memory_order_relaxed);
      *m.pins[i].following_error =
          static_cast<double>(s.following_error_counts) * per_count(*m.pins[i].scale);
    }
    publish(m);
    if (m.shutting_down && master.all_off()) {
      m.shutting_down = false;
      m.owner.store(kWorker, std::memory_order_release);
    }
  }
  bool all = own && !m.shutting_down;
  for (int i = 0; i < m.joint_count; ++i) {
    JointPins& p = m.pins[i];
    const AxisShared& a = m.shared[i];
    const auto phase = static_cast<cio::AxisPhase>(a.phase.load(std::memory_order_relaxed));
    const bool enabled = own && !m.shutting_down && phase == cio::AxisPhase::enabled;
    all = all && enabled;
    *p.position_fb = static_cast<double>(a.position_counts.load(std::memory_order_relaxed)) *
                     per_count(*p.scale);
    *p.position_fb_age = own ? m.fb_age[i] : -1;
    // On the bus clock (CLOCK_REALTIME) in the master; the pin is CLOCK_MONOTONIC.
    const int64_t sampled_ns = a.position_time_ns.load(std::memory_order_relaxed);
    *p.position_fb_time_s =
        sampled_ns == 0 ? 0.0
                        : static_cast<double>(sampled_ns - m.realtime_minus_monotonic_ns) * 1e-9;
    *p.statusword = a.statusword.load(std::memory_order_relaxed);
    *p.phase = static_cast<int32_t>(phase);
    *p.enabled = enabled;
    *p.fault = a.fault.load(std::memory_order_relaxed);
  }
  *m.global->ready = all;
}

// ---- the worker (non-realtime) ----
void print_events(Module& m) {
  cio::Cia402Event e;
  while (m.events.pop(e))
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: %s\n", kName, cio::describe(e).c_str());
}

void drain_master_events(Module& m) {
  cio::Cia402Event e;
  while (m.master->pop_event(e))
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: %s\n", kName, m.master->explain(e).c_str());
}

// Brings every axis up; true when all are operation enabled. On failure (or enable dropped)
// the axes are disabled again before it returns.
bool bring_up(Module& m) {
  cio::Cia402Master& master = *m.master;
  const nanoseconds step = nanoseconds(std::max(period_ns / 4, 250000));
  master.bring_up_all(bus_now());
  rtapi_print_msg(RTAPI_MSG_INFO, "%s: bringing up %d drive(s) on %s\n", kName, m.joint_count, can);
  bool failed = false;
  while (!m.stop.load(std::memory_order_relaxed)) {
    const nanoseconds now = bus_now();
    m.runner->service(now);
    drain_master_events(m);
    publish(m);
    if (master.all_enabled()) {
      rtapi_print_msg(RTAPI_MSG_ERR, "%s: %d drive(s) operation enabled\n", kName, m.joint_count);
      return true;
    }
    for (int i = 0; i < m.joint_count; ++i) {
      const std::string why = master.bring_up_error(static_cast<std::size_t>(i));
      if (!why.empty()) {
        rtapi_print_msg(RTAPI_MSG_ERR, "%s: joint %d: %s\n", kName, i, why.c_str());
        m.shared[i].fault.store(true, std::memory_order_relaxed);
        failed = true;
      }
    }
    if (failed || !m.enable.load(std::memory_order_acquire)) break;
    std::this_thread::sleep_for(step);
  }
  // Not all enabled: power off what got that far, as the cycle's shutdown would.
  nanoseconds now = bus_now();
  for (int i = 0; i < m.joint_count; ++i) master.disable(static_cast<std::size_t>(i), now);
  const nanoseconds limit = now + std::chrono::seconds(5);
  while (!master.all_off() && now < limit) {
    m.runner->service(now);
    drain_master_events(m);
    std::this_thread::sleep_for(step);
    now = bus_now();
  }
  publish(m);
  return false;
}

void work_loop(Module& m) {
  uint32_t edges_seen = 0;
  bool period_reported = false;
  const nanoseconds idle = nanoseconds(std::max(period_ns, 1000000));
  while (!m.stop.load(std::memory_order_relaxed)) {
    print_events(m);
    const long seen = m.period_seen_ns.load(std::memory_order_relaxed);
    if (!period_reported && seen != 0 && std::abs(seen - period_ns) > period_ns / 100) {
      period_reported = true;
      rtapi_print_msg(RTAPI_MSG_ERR,
                      "%s: the thread's period is %ld ns, not period_ns=%d: the drives are not "
                      "enabled (load with period_ns=%ld)\n",
                      kName, seen, period_ns, seen);
    }
    if (m.owner.load(std::memory_order_acquire) == kWorker) {
      const uint32_t edges = m.enable_edges.load(std::memory_order_acquire);
      if (edges != edges_seen && m.enable.load(std::memory_order_acquire)) {
        edges_seen = edges;
        if (bring_up(m)) {
          m.owner.store(kCycle, std::memory_order_release);
          continue;
        }
      } else {
        edges_seen = edges;            // an edge whose enable is gone again: nothing to do
        m.runner->service(bus_now());  // heartbeats, EMCY of drives that are not running
        drain_master_events(m);
        publish(m);
      }
    }
    std::this_thread::sleep_for(idle);
  }
  print_events(m);
}

void work(Module& m) {
  try {
    work_loop(m);
  } catch (const std::exception& e) {
    // Only allocation can throw here. The cycle keeps the master if it has it (and shuts the
    // drives down when enable falls); a master the worker had stays with it until unload.
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: worker stopped: %s\n", kName, e.what());
  }
}

// ---- load and unload ----
bool parse_nodes(const char* text, std::vector<uint8_t>* out) {
  std::string s = text ? text : "";
  std::size_t pos = 0;
  while (pos <= s.size() && !s.empty()) {
    const std::size_t comma = std::min(s.find(',', pos), s.size());
    const std::string item = s.substr(pos, comma - pos);
    char* end = nullptr;
    errno = 0;
    const long v = std::strtol(item.c_str(), &end, 0);
    if (item.empty() || *end != '\0' || errno != 0 || v < 1 || v > 127) {
      rtapi_print_msg(RTAPI_MSG_ERR, "%s: nodes=%s: '%s' is not a node id 1..127\n", kName, text,
                      item.c_str());
      return false;
    }
    out->push_back(static_cast<uint8_t>(v));
    pos = comma + 1;
  }
  if (out->empty() || out->size() > static_cast<std::size_t>(kMaxJoints)) {
    rtapi_print_msg(RTAPI_MSG_ERR,
                    "%s: nodes= must list 1..%d node ids, comma separated (got %s)\n", kName,
                    kMaxJoints, text ? text : "nothing");
    return false;
  }
  return true;
}

int make_pins(Module& m) {
  const int id = m.comp_id;
  m.global = static_cast<GlobalPins*>(hal_malloc(sizeof(GlobalPins)));
  m.pins = static_cast<JointPins*>(
      hal_malloc(sizeof(JointPins) * static_cast<std::size_t>(m.joint_count)));
  if (!m.global || !m.pins) return -ENOMEM;
  int r = 0;
  r |= hal_pin_bit_newf(HAL_IN, &m.global->enable, id, "%s.enable", kName);
  r |= hal_pin_bit_newf(HAL_OUT, &m.global->ready, id, "%s.ready", kName);
  r |= hal_pin_bit_newf(HAL_OUT, &m.global->period_error, id, "%s.period-error", kName);
  if (r) return r;
  *m.global->enable = false;
  *m.global->ready = false;
  *m.global->period_error = false;
  for (int n = 0; n < m.joint_count; ++n) {
    JointPins& p = m.pins[n];
    r |= hal_pin_float_newf(HAL_IN, &p.position_cmd, id, "%s.%d.position-cmd", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.position_fb, id, "%s.%d.position-fb", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.position_fb_time_s, id, "%s.%d.position-fb-time-s", kName,
                            n);
    r |= hal_pin_s32_newf(HAL_OUT, &p.position_fb_age, id, "%s.%d.position-fb-age", kName, n);
    r |= hal_pin_float_newf(HAL_OUT, &p.following_error, id, "%s.%d.following-error", kName, n);
    r |= hal_pin_float_newf(HAL_IN, &p.scale, id, "%s.%d.scale", kName, n);
    r |= hal_pin_u32_newf(HAL_OUT, &p.statusword, id, "%s.%d.statusword", kName, n);
    r |= hal_pin_s32_newf(HAL_OUT, &p.phase, id, "%s.%d.phase", kName, n);
    r |= hal_pin_bit_newf(HAL_OUT, &p.enabled, id, "%s.%d.enabled", kName, n);
    r |= hal_pin_bit_newf(HAL_OUT, &p.fault, id, "%s.%d.fault", kName, n);
    if (r) return r;
    *p.scale = 1.0;
    *p.position_fb_time_s = 0.0;
    *p.position_fb_age = -1;
    *p.enabled = false;
    *p.fault = false;
  }
  return 0;
}

// The axes' configuration as the reference host makes it (tools/host host_cycle.cpp): the
// host's PDO layout written at bring-up; with an EDS, 0x60C2 and TPDO2 (0x60F4) only where
// it has them.
std::vector<cio::Cia402AxisConfig> axis_configs(const Module& m, const cio::EdsFile* e) {
  std::vector<cio::Cia402AxisConfig> axes;
  for (const uint8_t node : m.node_ids) {
    cio::Cia402AxisConfig c;
    c.node = node;
    c.heartbeat_producer_ms = static_cast<uint16_t>(heartbeat_ms);
    c.mapping = cio::PdoMapping::default_for(node);
    if (e) {
      c.interpolation_period = e->find(0x60C2, 1) != nullptr;
      const cio::EdsEntry* fe = e->find(0x60F4, 0);
      if (!fe || !fe->pdo_mappable) {
        c.mapping->tpdo2.enabled = false;
        c.mapping->tpdo2.count = 0;
      }
    }
    axes.push_back(c);
  }
  return axes;
}

int load(Module& m) {
  if (!can || !can[0]) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: can= (the SocketCAN interface, e.g. can0) is required\n",
                    kName);
    return -EINVAL;
  }
  if (!parse_nodes(nodes, &m.node_ids)) return -EINVAL;
  m.joint_count = static_cast<int>(m.node_ids.size());
  if (period_ns < 100000 || period_ns > 100000000) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: period_ns=%d out of range [100000, 1e8]\n", kName,
                    period_ns);
    return -EINVAL;
  }
  if (heartbeat_ms < 0 || heartbeat_ms > 10000 || max_missing < 0) {
    rtapi_print_msg(RTAPI_MSG_ERR,
                    "%s: heartbeat_ms=%d (0..10000) or max_missing=%d (>= 0) wrong\n", kName,
                    heartbeat_ms, max_missing);
    return -EINVAL;
  }
  std::optional<cio::EdsFile> eds_file;
  if (eds && eds[0]) eds_file = cio::load_eds(eds);  // EdsError names the file and line

  if (host_node < 0 || host_node > 127 || host_heartbeat_ms < 1 || host_heartbeat_ms > 65535 ||
      host_timeout_ms < 1 || host_timeout_ms > 65535) {
    rtapi_print_msg(RTAPI_MSG_ERR,
                    "%s: host_node=%d (0..127), host_heartbeat_ms=%d or host_timeout_ms=%d "
                    "(1..65535) wrong\n",
                    kName, host_node, host_heartbeat_ms, host_timeout_ms);
    return -EINVAL;
  }
  for (const uint8_t node : m.node_ids) {
    if (host_node != 0 && node == host_node) {
      rtapi_print_msg(RTAPI_MSG_ERR, "%s: host_node=%d is also a drive in nodes=%s\n", kName,
                      host_node, nodes);
      return -EINVAL;
    }
  }

  cio::Cia402MasterOptions o;
  o.cycle_period = nanoseconds(period_ns);
  o.max_missing_cycles = static_cast<unsigned>(max_missing);
  // The host's heartbeat goes out from the cycle (the master's poll): when rtapi_app dies or
  // the servo thread stops, the drives stop seeing it and react as their 0x6007 says.
  o.host_node_id = static_cast<uint8_t>(host_node);
  o.host_heartbeat_ms = static_cast<uint16_t>(host_heartbeat_ms);
  o.host_heartbeat_timeout_ms = static_cast<uint16_t>(host_timeout_ms);
  // Replies come in order; without an RT kernel the drives (and this thread) run late at
  // times, and a reply later than one period would be taken for the next SYNC's: a position
  // placed one cycle off. 50 ms (or 4 periods) before a SYNC counts as unanswered.
  o.max_reply_latency = std::max(4 * o.cycle_period, nanoseconds(50'000'000));
  std::string error;
  const auto axes = axis_configs(m, eds_file ? &*eds_file : nullptr);
  if (!cio::Cia402Master::validate(o, axes, &error)) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: %s\n", kName, error.c_str());
    return -EINVAL;
  }
  std::error_code ec;
  if (!m.channel.open(can, cio::SocketCanOptions{}, ec)) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: can=%s: cannot open the SocketCAN interface: %s\n", kName,
                    can, ec.message().c_str());
    return -ENODEV;
  }
  m.master = std::make_unique<cio::Cia402Master>(o, axes);
  m.runner = std::make_unique<cio::Cia402ChannelRunner>(*m.master, m.channel);
  m.shared = std::make_unique<AxisShared[]>(static_cast<std::size_t>(m.joint_count));
  if (const int r = make_pins(m); r != 0) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: cannot create the pins (%d)\n", kName, r);
    return r;
  }
  if (const int r = hal_export_funct("autoshaper_cia402.update", update, &m, 1, 0, m.comp_id);
      r != 0) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: cannot export autoshaper_cia402.update (%d)\n", kName, r);
    return r;
  }
  m.worker = std::thread(work, std::ref(m));
  rtapi_print_msg(RTAPI_MSG_INFO, "%s: %d drive(s) on %s, period %d ns\n", kName, m.joint_count,
                  can, period_ns);
  return 0;
}

void stop_worker(Module& m) {
  m.stop.store(true, std::memory_order_relaxed);
  if (m.worker.joinable()) m.worker.join();
}

// After hal_exit and the worker: the master is this thread's. Every axis still driven goes
// the orderly way to `off` (a stopped one the fault way), then NMT stop for every node.
void shut_down(Module& m) {
  if (!m.master) return;
  cio::Cia402Master& master = *m.master;
  const nanoseconds period(period_ns);
  nanoseconds now = bus_now();
  for (int i = 0; i < m.joint_count; ++i) master.shut_down(static_cast<std::size_t>(i), now);
  const nanoseconds limit = now + std::chrono::seconds(5);
  while (!master.all_off() && now < limit) {
    m.runner->cycle(now);
    std::this_thread::sleep_for(period);
    now = bus_now();
  }
  m.runner->cycle(now);  // the final controlword once more
  drain_master_events(m);
  for (const uint8_t node : m.node_ids) {
    std::error_code ec;
    m.channel.send(cio::encode_nmt({cio::NmtCommand::stop, node}), ec);
  }
  rtapi_print_msg(RTAPI_MSG_ERR, "%s: drives %s, NMT stop sent\n", kName,
                  master.all_off() ? "off" : "NOT confirmed off");
}

}  // namespace

extern "C" int rtapi_app_main(void) {
  auto m = std::make_unique<Module>();
  m->realtime_minus_monotonic_ns = bus_now().count() - clock_now(CLOCK_MONOTONIC).count();
  m->comp_id = hal_init(kName);
  if (m->comp_id < 0) return m->comp_id;
  int r = -EINVAL;
  try {
    r = load(*m);
  } catch (const std::exception& e) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: %s\n", kName, e.what());
    r = -EINVAL;
  }
  if (r != 0) {
    stop_worker(*m);
    hal_exit(m->comp_id);
    return r;
  }
  hal_ready(m->comp_id);
  g_module = m.release();
  return 0;
}

extern "C" void rtapi_app_exit(void) {
  if (!g_module) return;
  // The cycle first: no call of update runs or starts from here on (hal_exit alone does not
  // wait for one in progress); then hal_exit; then the worker ends: the master is ours.
  g_module->exiting.store(true);
  for (int k = 0; g_module->in_update.load() != 0 && k < 1000; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  hal_exit(g_module->comp_id);
  stop_worker(*g_module);
  try {
    shut_down(*g_module);
  } catch (const std::exception& e) {
    rtapi_print_msg(RTAPI_MSG_ERR, "%s: at unload: %s\n", kName, e.what());
  }
  delete g_module;
  g_module = nullptr;
}
