// The host side of a CiA 402 bus: one Cia402Master per bus, several drives (axes) on it.
// Sans-IO: received frames go in through on_frame(), frames to send come out into a
// FrameSink, and time is passed in, so that tests connect a master to drives directly with
// full control of time. Cia402ChannelRunner (cia402_channel.hpp) runs it over a CanChannel.
//
// Bring-up of each axis (bring_up()): NMT reset communication and wait for the boot-up; in
// pre-operational SDO reads 0x1000 (profile 402) and, where configured, 0x1018 (vendor,
// product), writes 0x6060 = 8 (CSP), 0x60C2 (interpolation period = cycle period; skipped with
// a warning event where the drive lacks it), 0x1017 (heartbeat) and, where configured, the
// PDO mapping (TPDO2 left off with a warning where 0x60F4 cannot be mapped); NMT start; SDO read 0x6061 must
// be 8; wait for TPDO1 and set the target to the actual position; fault reset if the drive
// shows a fault (bit 7 low first, then the rising edge); controlword 0x06 -> 0x07 -> 0x0F,
// checking the statusword after each step. Each step has a timeout; a failure names the node
// and the step (bring_up_error()).
//
// Each cycle (cycle(now)): SYNC, then RPDO1 (controlword, target) for every axis past NMT
// start. TPDO1/TPDO2 arriving in between update the axis state with their receive timestamps.
// Monitoring: heartbeat consumer, EMCY, bus-off, the statusword's fault bit, missing TPDOs:
// each quick-stops the affected axes (controlword 0x02, target held) and is queued as an
// event. cycle(), poll() and on_frame() never allocate, block or throw.
//
//   Cia402Master master(options, {{.node = 1}, {.node = 2}});   // throws on a bad config
//   Cia402ChannelRunner runner(master, channel);                // cia402_channel.hpp
//   master.bring_up_all(now());
//   for (;;) {                                                  // the host's RT loop
//     if (runner.service(now())) {                              // SYNC + RPDOs when due
//       for (std::size_t i = 0; i < master.axis_count(); ++i)
//         if (master.axis(i).enabled()) master.set_target(i, next_target(i));
//     }
//     Cia402Event e;
//     while (master.pop_event(e)) hand_to_non_rt_thread(e);   // never dropped silently
//   }
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/cia402.hpp"
#include "autoshaper/can_io/pdo.hpp"
#include "autoshaper/can_io/sdo_client.hpp"

namespace autoshaper::can_io {

// Time allowed for each step of an axis's state machine. Real drives take hundreds of ms to
// enable (brake release, commutation); the defaults leave room for that.
struct Cia402Timeouts {
  std::chrono::nanoseconds boot = std::chrono::seconds(2);        // boot-up after NMT reset
  std::chrono::nanoseconds first_tpdo = std::chrono::seconds(1);  // first TPDO1 after NMT start
  std::chrono::nanoseconds fault_reset = std::chrono::seconds(1);  // fault cleared after 0x80
  // 0x06 -> ready to switch on; also 0x00 -> switch on disabled (recovery, end of a run).
  std::chrono::nanoseconds shutdown = std::chrono::seconds(1);
  std::chrono::nanoseconds switch_on = std::chrono::seconds(1);  // 0x07 -> switched on
  std::chrono::nanoseconds enable_operation = std::chrono::seconds(2);  // 0x0F -> enabled
  // End of a run: the target held with the halt bit (0x010F) before disable operation.
  std::chrono::nanoseconds halt = std::chrono::milliseconds(200);
  // 0x07 from operation enabled -> switched on (disable operation).
  std::chrono::nanoseconds disable_operation = std::chrono::seconds(1);
  // 0x02 -> quick stop active (or switch on disabled, for quick stop option codes 0..4).
  std::chrono::nanoseconds quick_stop = std::chrono::seconds(2);

  // All positive; `error` names the field.
  bool is_valid(std::string* error) const;
};

struct Cia402AxisConfig {
  std::uint8_t node = 0;  // 1..127
  // A mapping written to the drive during bring-up; without one the drive's default mapping
  // (PdoMapping::default_for(node)) is assumed and not written.
  std::optional<PdoMapping> mapping;
  // Written to 0x1017; the master expects heartbeats at this period (0: not monitored).
  std::uint16_t heartbeat_producer_ms = 100;
  // Heartbeat consumer timeout; 0: 3 x heartbeat_producer_ms.
  std::chrono::nanoseconds heartbeat_timeout{0};
  // Write 0x60C2 (false: the drive's EDS says it has none; true: written, and skipped with a
  // warning when the drive answers 0x06020000).
  bool interpolation_period = true;
  // Read 0x1000 during configuration and require profile 402 in its low 16 bits.
  bool check_device_type = true;
  // Read 0x1018:01 / :02 during configuration and require these values when given.
  std::optional<std::uint32_t> vendor_id;
  std::optional<std::uint32_t> product_code;
  // This axis's SDO timeout and resends; empty: Cia402MasterOptions::sdo.
  std::optional<SdoClientOptions> sdo;
  // This axis's state machine timeouts; empty: Cia402MasterOptions::timeouts.
  std::optional<Cia402Timeouts> timeouts;
};

struct Cia402MasterOptions {
  // SYNC period; also written to 0x60C2 (must be representable: n x 10^e s, n <= 255).
  std::chrono::nanoseconds cycle_period = std::chrono::milliseconds(1);
  std::uint32_t sync_cob_id = kSyncCobId;
  // 0: SYNC without counter; 2..240: SYNC carries a counter 1..overflow (CiA 301 0x1019).
  std::uint8_t sync_counter_overflow = 0;
  // Default SDO timeout and resends of every axis (Cia402AxisConfig::sdo overrides).
  SdoClientOptions sdo{};
  // Bring-up starts with NMT reset communication and waits for the boot-up message; false:
  // NMT enter pre-operational and go on at once.
  bool reset_communication = true;
  // The host's own heartbeat producer: COB-ID 0x700 + host_node_id every host_heartbeat_ms,
  // state operational; each drive's consumer (0x1016:01) is set to watch it with
  // host_heartbeat_timeout_ms (skipped, with a warning, where the drive has no 0x1016).
  // host_node_id 0: no heartbeat, 0x1016 not written.
  std::uint8_t host_node_id = 0;
  std::uint16_t host_heartbeat_ms = 100;
  std::uint16_t host_heartbeat_timeout_ms = 300;
  // Default time allowed for each step (Cia402AxisConfig::timeouts overrides).
  Cia402Timeouts timeouts{};
  // Consecutive cycles without TPDO1 before an enabled axis is stopped (0: never).
  unsigned max_missing_cycles = 3;
  // Capacity of the event queue; further events are counted as dropped.
  std::size_t event_capacity = 256;
  // Wrong-length PDOs and unknown COB-IDs are counted always, reported at most this often.
  std::chrono::nanoseconds report_interval = std::chrono::seconds(1);
  // Time of a sample (see PositionSample): the values of a synchronous TPDO were latched at
  // the SYNC that triggered it; their time is that SYNC's time plus this constant offset (the
  // drive's latch delay).
  std::chrono::nanoseconds sample_offset{0};
  // A TPDO carrying the position answers the oldest SYNC it has not answered yet, unless that
  // SYNC is this long or longer before the frame's receive time: then its reply counts as lost
  // and the next SYNC is tried. 0: one cycle period (a drive that answers within the cycle).
  // Set it above the bus's worst reply latency (e.g. 20 ms for replies 5-13 ms late); the
  // last kSyncHistory (256) SYNCs are remembered, so at most 256 cycles.
  std::chrono::nanoseconds max_reply_latency{0};
  // Positions kept per axis until the host takes them (pop_position); when full the oldest
  // is dropped and counted (positions_dropped).
  std::size_t position_queue_capacity = 64;
};

// One measured position with the time it was sampled at: the SYNC it answers (its transmit
// timestamp when the channel confirms own frames, else the time cycle() queued it) plus
// Cia402MasterOptions::sample_offset. Replies to two SYNCs that arrive in one cycle are two
// samples with two SYNC times.
struct PositionSample {
  std::int32_t position_counts = 0;
  std::chrono::nanoseconds sample_time{0};
  std::chrono::nanoseconds receive_time{0};
  std::uint64_t sync_index = 0;  // 0-based count of the SYNCs this master sent
};

// What an axis is doing.
enum class AxisPhase : std::uint8_t {
  idle,              // not brought up
  resetting,         // NMT reset communication sent, waiting for the boot-up
  configuring,       // SDO writes in pre-operational
  checking_mode,     // NMT start sent, reading 0x6061
  waiting_position,  // waiting for the first TPDO1
  fault_reset_low,   // controlword without bit 7 before the rising edge
  fault_reset_high,  // controlword 0x80, waiting for the fault to clear
  disabling,         // from quick stop active: disable voltage (0x00) -> switch on disabled
  shutting_down,     // 0x06 -> ready to switch on
  switching_on,      // 0x07 -> switched on
  enabling,          // 0x0F -> operation enabled
  enabled,           // operation enabled: the host's target goes out every cycle
  stopped,           // quick-stopped after an event; recover() or bring_up() to resume
  failed,            // bring-up failed; bring_up_error() says where
  // End of a run (shut_down): target held with halt, 0x07, 0x06.
  halting,              // 0x010F, the target held, for Cia402Timeouts::halt
  disabling_operation,  // 0x07 -> switched on
  switching_off,        // 0x06 -> ready to switch on
  // After a fault (disable): 0x02, then 0x00.
  quick_stopping,     // 0x02 -> quick stop active (or switch on disabled)
  disabling_voltage,  // 0x00 -> switch on disabled
  off,                // the power stage is off (or the drive is in fault): nothing more to do
};
std::string_view to_string(AxisPhase phase) noexcept;

struct Cia402AxisState {
  std::uint8_t node = 0;
  AxisPhase phase = AxisPhase::idle;
  // From TPDO1 / TPDO2 (whichever maps the object), with the frames' receive timestamps as
  // the channel gives them (SocketCAN: CLOCK_REALTIME); when a frame has none (0), the time
  // of the latest poll()/cycle(). position_age() is only meaningful when the host's `now` is
  // on the same clock; missing_cycles does not depend on clocks.
  std::uint16_t statusword = 0;
  Cia402State drive_state = Cia402State::unknown;
  bool have_position = false;
  std::int32_t position_counts = 0;
  std::chrono::nanoseconds position_time{0};  // receive time
  // The newest position's sampling time (its SYNC's, see PositionSample); 0 before any.
  std::chrono::nanoseconds position_sample_time{0};
  std::uint64_t positions_dropped = 0;  // queue full: the host did not take them in time
  std::uint64_t unmatched_positions = 0;  // no SYNC left to answer (a duplicate): not queued
  std::int32_t following_error_counts = 0;
  std::chrono::nanoseconds following_error_time{0};
  std::int32_t velocity_counts_s = 0;
  // Sent in RPDO1.
  std::uint16_t controlword = 0;
  std::int32_t target_counts = 0;
  // TPDO bookkeeping.
  std::uint64_t tpdo1_received = 0;
  std::uint64_t tpdo2_received = 0;
  std::uint32_t missing_cycles = 0;  // consecutive cycles without TPDO1
  std::uint64_t missing_total = 0;
  std::uint64_t wrong_length_pdos = 0;
  // Heartbeat consumer.
  bool heartbeat_seen = false;
  NmtState nmt_state = NmtState::boot_up;
  std::chrono::nanoseconds last_heartbeat{0};
  bool heartbeat_lost = false;
  // Last EMCY.
  std::uint16_t last_emcy_code = 0;
  std::uint64_t emcy_count = 0;

  bool enabled() const { return phase == AxisPhase::enabled; }
  std::chrono::nanoseconds position_age(std::chrono::nanoseconds now) const {
    return now - position_time;
  }
};

enum class Cia402EventKind : std::uint8_t {
  axis_enabled,         // bring-up or recovery reached operation enabled
  bring_up_failed,      // bring_up_error(axis) has the message
  heartbeat_lost,       // no heartbeat within the consumer timeout
  nmt_state_changed,    // the heartbeat shows another state than operational (or a boot-up)
  emcy,                 // an EMCY with an error code
  emcy_reset,           // an EMCY with code 0x0000: the drive's error was reset
  drive_fault,          // the statusword of an enabled axis shows a fault
  drive_state_changed,  // the drive left operation enabled by itself
  tpdo_missing,         // max_missing_cycles cycles without TPDO1
  wrong_length_pdo,     // a TPDO with a payload that does not fit its mapping
  unknown_cob_id,       // frames nobody on this master expects
  bus_off,              // the channel reported bus-off
  channel_error,        // the channel failed to send or receive (interface down...)
  malformed_frame,      // an EMCY or heartbeat that does not decode (a malformed EMCY stops)
  // An optional configuration step the drive refused (code: index, length: subindex, count:
  // abort code): 0x60C2 missing, or TPDO2 with 0x60F4 not mappable (then TPDO2 stays off).
  configuration_skipped,
};
std::string_view to_string(Cia402EventKind kind) noexcept;

struct Cia402Event {
  Cia402EventKind kind = Cia402EventKind::axis_enabled;
  std::chrono::nanoseconds time{0};
  int axis = -1;  // -1: the whole bus
  std::uint8_t node = 0;
  bool stopped = false;             // the event quick-stopped the axis (or all axes)
  std::uint16_t code = 0;           // EMCY error code, or the statusword
  std::uint8_t error_register = 0;  // EMCY
  std::array<std::uint8_t, 5> vendor{};
  std::uint32_t cob_id = 0;  // wrong length / unknown COB-ID
  std::uint8_t length = 0;
  std::uint8_t expected_length = 0;
  std::uint64_t count = 0;  // running count for counted conditions
  NmtState nmt_state = NmtState::boot_up;
  std::error_code error;  // channel_error, bring_up_failed
};

// One line a person can read: "node 3 (axis 2): EMCY 0x2310 (current), register 0x03, vendor
// 00 00 00 00 00; axis quick-stopped".
std::string describe(const Cia402Event& event);

struct Cia402MasterStats {
  std::uint64_t cycles = 0;
  std::uint64_t cycle_overruns = 0;  // cycle() called more than a period late
  std::uint64_t frames_received = 0;
  std::uint64_t unknown_cob_ids = 0;
  std::uint64_t wrong_length_pdos = 0;
  std::uint64_t malformed_frames = 0;  // EMCY / heartbeat / SDO that do not decode
  std::uint64_t error_frames = 0;
  std::uint64_t transmit_refused = 0;  // frames the sink did not accept
  std::uint64_t events_dropped = 0;    // event queue full
};

enum class CycleStatus : std::uint8_t {
  ok,
  transmit_refused,  // the sink refused at least one frame (counted in stats)
};

class Cia402Master {
 public:
  // Throws std::invalid_argument with a message naming the field when the configuration is
  // not valid (see validate()).
  Cia402Master(Cia402MasterOptions options, std::vector<Cia402AxisConfig> axes);

  // Checks options and axes: node ids 1..127 and distinct, a representable cycle period,
  // mappings that carry controlword + target (RPDO1) and statusword + position (TPDO1), no
  // COB-ID used twice.
  static bool validate(const Cia402MasterOptions& options,
                       const std::vector<Cia402AxisConfig>& axes, std::string* error);

  const Cia402MasterOptions& options() const { return options_; }
  std::size_t axis_count() const { return axes_.size(); }
  const Cia402AxisConfig& axis_config(std::size_t axis) const;
  const Cia402AxisState& axis(std::size_t axis) const;
  // The axis with this node id, or -1.
  int find_axis(std::uint8_t node) const;

  // Starts (or restarts) the full bring-up of one axis or of all axes.
  void bring_up(std::size_t axis, std::chrono::nanoseconds now);
  void bring_up_all(std::chrono::nanoseconds now);
  // A stopped or failed axis past NMT start: fault reset if needed, then 0x06 -> 0x07 -> 0x0F
  // with the target the drive holds (a quick-stopped drive: the last target sent) or else the
  // actual position (after a fault); if its heartbeat was lost or shows another
  // NMT state than operational, the full bring-up instead. False if the axis is not stopped
  // or failed, or never got past NMT start (use bring_up()).
  bool recover(std::size_t axis, std::chrono::nanoseconds now);
  // Quick stop on the host's request (no event is queued).
  void quick_stop(std::size_t axis) noexcept;
  // The orderly end of a run for an enabled axis: the target held with the halt bit, disable
  // operation (0x07), shutdown (0x06): the axis ends `off` in ready to switch on. Any other
  // axis that the master drives (RPDO1 going out) takes the fault path (disable()); one that
  // never got that far is `off` at once. A step that times out falls back to disable
  // voltage (0x00). Nothing is queued; off() tells when it is over.
  void shut_down(std::size_t axis, std::chrono::nanoseconds now) noexcept;
  // After a fault or an error: quick stop (0x02), then disable voltage (0x00): the axis ends
  // `off` in switch on disabled (or the drive's fault state, which has the power off too).
  void disable(std::size_t axis, std::chrono::nanoseconds now) noexcept;
  // True when every axis is `off`, idle, or failed without RPDO1 going out: nothing left
  // that a drive could be enabled by.
  bool all_off() const;
  // A shutdown step that did not reach its state in time (the axis went on to disable
  // voltage, or ended `off` without confirmation).
  bool shutdown_incomplete(std::size_t axis) const;
  // The timeouts in force for this axis.
  const Cia402Timeouts& timeouts(std::size_t axis) const;
  bool bringing_up(std::size_t axis) const;
  bool all_enabled() const;
  bool any_bringing_up() const;
  // Why bring-up failed: "node 3: bring-up step 'SDO write 0x6060:00 (modes of operation =
  // CSP)' failed: ...". Empty if it did not fail.
  std::string bring_up_error(std::size_t axis) const;

  // The target for the next RPDO1 of an enabled axis. False (ignored) when not enabled: a
  // stopped axis holds its target.
  bool set_target(std::size_t axis, std::int32_t target_counts) noexcept;

  // A received frame. Own frames (transmit confirmations) are ignored.
  void on_frame(const ReceivedFrame& frame) noexcept;
  // Events from the channel layer.
  void on_bus_off(std::chrono::nanoseconds now) noexcept;
  void on_channel_error(std::error_code error, std::chrono::nanoseconds now) noexcept;

  // Bring-up steps, SDO timeouts, monitoring. Safe to call any time (e.g. between cycles).
  void poll(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  // One cycle: poll(), then SYNC, then RPDO1 for each axis past NMT start. The host calls it
  // once per cycle period (or through cycle_due()).
  CycleStatus cycle(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  // True when the next SYNC is due: one cycle_period after the previous cycle's slot.
  bool cycle_due(std::chrono::nanoseconds now) const noexcept;
  std::chrono::nanoseconds next_cycle_time() const { return next_cycle_; }

  // True for the COB-IDs cycle() sends every cycle: SYNC and the axes' RPDO1 (standard ids).
  bool is_cyclic_output(std::uint32_t cob_id) const noexcept;

  // [cycle] The oldest position (with its SYNC time) the host has not taken yet; false when
  // none. Every TPDO that carries the position and answers a SYNC is queued here.
  bool pop_position(std::size_t axis, PositionSample& out) noexcept;
  // Time of the SYNC with this index (see PositionSample), if still remembered.
  std::optional<std::chrono::nanoseconds> sync_time(std::uint64_t index) const noexcept;
  std::uint64_t syncs_sent() const noexcept { return syncs_sent_; }

  // The SDO client of an axis, for the host's own transfers while the axis is not bringing up
  // (poll() drives its timeouts).
  SdoClient& sdo(std::size_t axis);

  // Events in the order they happened. The master is not thread-safe: call everything from
  // the cycle's thread and hand events to other threads through the host's own queue.
  bool pop_event(Cia402Event& out) noexcept;
  // describe(event), plus bring_up_error() for bring_up_failed (allocates: not for the cycle).
  std::string explain(const Cia402Event& event) const;
  std::size_t pending_events() const { return event_count_; }
  const Cia402MasterStats& stats() const { return stats_; }

 private:
  enum class Route : std::uint8_t { none, tpdo1, tpdo2, emcy, heartbeat, sdo };
  struct SdoStep {
    bool write = true;
    std::uint16_t index = 0;
    std::uint8_t subindex = 0;
    std::uint32_t value = 0;  // written, or expected (reads: value & mask == expected)
    std::uint8_t size = 0;
    const char* what = "";
    bool optional = false;     // the object may be missing: skip on 0x06020000 / 0x06090011
    std::uint8_t pdo = 0;      // mapping steps: 1 RPDO1, 2 TPDO1, 3 TPDO2 (0: none)
    std::uint32_t mask = 0;    // reads: the bits checked
  };
  struct Failure {
    AxisPhase phase = AxisPhase::idle;
    std::size_t sdo_step = 0;
    SdoResult sdo{};
    bool sdo_failed = false;
    std::uint16_t statusword = 0;
    bool have_statusword = false;
    std::int8_t mode_read = 0;
    bool mode_mismatch = false;
    bool check_mismatch = false;  // a configuration read did not show the expected value
    Cia402EventKind interrupted_by{};
    bool interrupted = false;
  };
  struct Axis {
    Axis(const Cia402AxisConfig& c, const PdoMapping& m, const SdoClientOptions& o,
         const Cia402Timeouts& t)
        : config(c), mapping(m), sdo(c.node, c.sdo.value_or(o)), timeouts(c.timeouts.value_or(t)) {}
    Cia402AxisConfig config;
    PdoMapping mapping;
    std::vector<SdoStep> steps;
    SdoClient sdo;
    Cia402Timeouts timeouts;
    Cia402AxisState state;
    std::uint16_t off_controlword = 0;  // what an `off` axis keeps sending
    bool shutdown_incomplete = false;
    std::size_t step = 0;
    std::chrono::nanoseconds deadline{0};
    std::chrono::nanoseconds heartbeat_timeout{0};
    unsigned phase_cycles = 0;
    bool boot_seen = false;
    bool tpdo1_this_cycle = false;
    bool rpdo_active = false;  // RPDO1 goes out every cycle
    bool host_target_set = false;
    bool keep_target = false;  // recovery resumes from the held target (start_enable_sequence)
    bool nmt_sent = false;     // the phase's NMT command went out
    bool nmt_started = false;  // NMT start was sent: heartbeat and PDOs are monitored
    bool sdo_started = false;  // the SDO client's transfer is a bring-up step
    std::chrono::nanoseconds last_length_report{-1};
    Failure failure;
    std::uint64_t reply_sync = 0;  // the SYNC the next position reply answers (at the earliest)
    std::vector<PositionSample> positions;  // ring, capacity fixed at construction
    std::size_t positions_head = 0;
    std::size_t positions_count = 0;
  };
  static constexpr std::size_t kSyncHistory = 256;  // SYNC times remembered (power of two)
  struct SyncRecord {
    std::chrono::nanoseconds queued{0};  // when cycle() sent it
    std::chrono::nanoseconds time{0};    // its transmit timestamp (echo), else `queued`
  };
  // The SYNC the position of a TPDO received at `received` answers (lost replies skipped),
  // or false when there is none (a duplicate).
  bool match_sync(Axis& a, std::chrono::nanoseconds received, std::uint64_t& index) noexcept;
  void on_sync_echo(std::chrono::nanoseconds timestamp) noexcept;

  void enter(Axis& a, AxisPhase phase, std::chrono::nanoseconds now) noexcept;
  void advance_shutdown(Axis& a, std::chrono::nanoseconds now) noexcept;
  bool skip_optional_step(std::size_t i, const SdoResult& r, std::chrono::nanoseconds now) noexcept;
  void end_off(Axis& a, std::uint16_t controlword) noexcept;
  void start_enable_sequence(Axis& a, std::chrono::nanoseconds now) noexcept;
  void advance(std::size_t i, std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void fail(std::size_t i, std::chrono::nanoseconds now) noexcept;
  void stop_axis(std::size_t i, Cia402EventKind reason, std::chrono::nanoseconds now) noexcept;
  void stop_all(Cia402EventKind reason, std::chrono::nanoseconds now) noexcept;
  void monitor(std::size_t i, std::chrono::nanoseconds now) noexcept;
  void on_tpdo(std::size_t i, Route route, const ReceivedFrame& rx) noexcept;
  void on_emcy(std::size_t i, const CanFrame& f) noexcept;
  void report_malformed(std::size_t i, const CanFrame& f, const DecodeStatus& s) noexcept;
  void on_heartbeat(std::size_t i, const CanFrame& f) noexcept;
  void push_event(const Cia402Event& e) noexcept;
  Cia402Event axis_event(Cia402EventKind kind, std::size_t i) const noexcept;
  bool push(FrameSink& out, const CanFrame& f) noexcept;

  Cia402MasterOptions options_;
  InterpolationPeriod interpolation_{};
  std::vector<Axis> axes_;
  std::array<std::uint16_t, 2048> routes_{};  // COB-ID -> Route << 8 | axis
  std::vector<Cia402Event> events_;           // ring buffer, capacity fixed at construction
  std::size_t event_head_ = 0;
  std::size_t event_count_ = 0;
  std::chrono::nanoseconds now_{0};  // the latest time given to poll()/cycle()
  std::chrono::nanoseconds next_host_heartbeat_{0};
  std::chrono::nanoseconds next_cycle_{0};
  std::uint8_t sync_counter_ = 0;
  std::array<SyncRecord, kSyncHistory> syncs_{};
  std::uint64_t syncs_sent_ = 0;
  std::uint64_t sync_echoes_ = 0;  // SYNCs whose echo came back (or was given up)
  EmcyMessage last_emcy_{};  // for the event stop_axis() queues
  std::chrono::nanoseconds last_unknown_report_{-1};
  std::error_code last_channel_error_;
  std::chrono::nanoseconds last_channel_error_time_{-1};
  Cia402MasterStats stats_;
};

}  // namespace autoshaper::can_io
