// The drive side of the protocol, for the virtual axis and for tests: a CANopen node with its
// NMT state machine, boot-up and heartbeat producer (0x1017), an expedited SDO server for the
// objects a CSP axis uses, the CiA 402 power state machine driven by the controlword, and
// cyclic synchronous position: on each SYNC the target received since the previous SYNC
// becomes the set-point, the plant turns it into an actual position, and TPDO1/TPDO2 go out.
//
// Sans-IO like the master: frames in through on_frame, out through a FrameSink, time passed
// in. Nothing allocates after construction; the plant is called once per SYNC while the
// drive is operation enabled (or quick-stopping).
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/cia402.hpp"
#include "autoshaper/can_io/pdo.hpp"

namespace autoshaper::can_io {

// target position (counts) -> actual position (counts), called once per SYNC. A physical model
// advances its state by one interpolation period per call.
using Cia402Plant = std::function<std::int32_t(std::int32_t target_counts)>;

// The trivial plant: the actual position is the target.
Cia402Plant follow_target_plant();

struct Cia402DriveOptions {
  std::uint8_t node = 1;
  std::int32_t initial_position_counts = 0;
  // 0x1017 after power-on and reset communication (0: no heartbeat until configured).
  std::uint16_t default_heartbeat_ms = 0;
  // 0x1000: profile 402, servo drive.
  std::uint32_t device_type = 0x00020192;
  // 0x1018 (mandatory in CiA 301): vendor-ID, product code, revision, serial number.
  std::uint32_t vendor_id = 0;
  std::uint32_t product_code = 0;
  std::uint32_t revision = 0;
  std::uint32_t serial = 0;
  // 0x1008, 0x1009, 0x100A (read by segmented upload when longer than 4 bytes; at most
  // kSdoMaxBytes of the client, 256).
  std::string device_name = "autoshaper virtual axis";
  std::string hardware_version = "simulated";
  std::string software_version = "autoshaper 0.1";
  // false: 0x6061 does not follow 0x6060, as a drive that refuses the mode (for tests).
  bool confirm_mode = true;
  // Variants of real drives (issue 12):
  // The CiA 402 default mapping after reset communication (RPDO1 = controlword, TPDO1 =
  // statusword alone) instead of the host's layout (PdoMapping::default_for).
  bool cia402_default_mapping = false;
  // Every SDO reply goes out this long after the request (released by poll()).
  std::chrono::nanoseconds sdo_latency{0};
  // Switched on -> operation enabled takes this long (brake release, commutation).
  std::chrono::nanoseconds enable_delay{0};
  // false: 0x60C2 does not exist (abort 0x06020000).
  bool has_interpolation_period = true;
  // false: 0x60F4 cannot be mapped into a PDO (abort 0x06040041).
  bool following_error_mappable = true;
  // false: no 0x1016 (a drive that cannot watch the host's heartbeat).
  bool has_heartbeat_consumer = true;
  // Following error window (0x6065): |set-point - actual| above it while enabled faults the
  // drive with EMCY 0x8611 (0: no monitoring).
  std::uint32_t following_error_window_counts = 0;
};

struct Cia402DriveStats {
  std::uint64_t syncs = 0;
  std::uint64_t rpdos = 0;
  std::uint64_t rpdo_length_errors = 0;  // answered with EMCY 0x8210
  std::uint64_t sdo_requests = 0;
  std::uint64_t sdo_aborts_sent = 0;
  std::uint64_t heartbeats_sent = 0;
};

class Cia402Drive {
 public:
  Cia402Drive(Cia402DriveOptions options, Cia402Plant plant);

  std::uint8_t node() const { return options_.node; }

  // Power on: sends the boot-up message and enters pre-operational.
  void power_on(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  // Handles NMT, SYNC, RPDOs and SDO requests addressed to this node; ignores the rest.
  void on_frame(const CanFrame& frame, std::chrono::nanoseconds now, FrameSink& out) noexcept;
  // The heartbeat producer.
  void poll(std::chrono::nanoseconds now, FrameSink& out) noexcept;

  // Simulation: a fault with this EMCY error code (e.g. 0x2310 overcurrent). `persistent`
  // faults survive a fault reset until clear_fault_condition().
  void raise_fault(std::uint16_t error_code, std::chrono::nanoseconds now, FrameSink& out,
                   bool persistent = false) noexcept;
  void clear_fault_condition() noexcept { fault_persistent_ = false; }

  NmtState nmt_state() const { return nmt_; }
  bool powered() const { return powered_; }
  Cia402State state() const { return state_; }
  std::uint16_t statusword() const;
  std::uint16_t controlword() const { return controlword_; }
  std::int8_t mode() const { return mode_; }
  std::int8_t mode_display() const { return mode_display_; }
  std::int32_t position_counts() const { return position_; }
  std::int32_t setpoint_counts() const { return setpoint_; }
  // 0x60F4: set-point minus position on the modular INTEGER32 counter (a position that wrapped
  // from INT32_MAX to INT32_MIN is 1 count past it, not 2^32 behind).
  std::int32_t following_error_counts() const {
    return static_cast<std::int32_t>(static_cast<std::uint32_t>(setpoint_) -
                                     static_cast<std::uint32_t>(position_));
  }
  std::uint16_t heartbeat_ms() const { return heartbeat_ms_; }
  // 0x1016:01: the node watched (0: none) and its timeout.
  std::uint32_t heartbeat_consumer() const { return consumer_; }
  InterpolationPeriod interpolation_period() const { return interpolation_; }
  const PdoMapping& mapping() const { return mapping_; }
  std::uint16_t error_code() const { return error_code_; }
  const Cia402DriveStats& stats() const { return stats_; }

  // Object dictionary access as the SDO server does it. Return 0 or an SDO abort code.
  std::uint32_t read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                            std::uint8_t& size) const noexcept;
  // 0x1008 / 0x1009 / 0x100A, empty for other indices.
  std::string_view string_object(std::uint16_t index) const noexcept;
  // `size` 0: not indicated (the object's size is taken).
  std::uint32_t write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                             std::uint8_t size) noexcept;

 private:
  void reset_communication() noexcept;
  void reset_application() noexcept;
  void boot(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void on_nmt(const CanFrame& f, std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void on_sdo(const CanFrame& f, FrameSink& out) noexcept;
  // A segmented upload in progress (one at a time, CiA 301 7.2.4.3.3).
  void on_upload_segment(const SdoMessage& m, FrameSink& out) noexcept;
  struct Upload {
    bool active = false;
    std::uint16_t index = 0;
    std::string_view bytes;
    std::size_t sent = 0;
    bool toggle = false;
  };
  Upload upload_{};
  void on_sync(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void on_rpdo(const CanFrame& f, FrameSink& out) noexcept;
  void apply_controlword(std::uint16_t cw) noexcept;
  void send_tpdo(const PdoConfig& pdo, std::uint32_t& counter, FrameSink& out) noexcept;
  std::uint32_t object_raw(std::uint16_t index) const noexcept;
  std::uint32_t write_pdo_object(PdoConfig& pdo, bool receive, bool mapping_object,
                                 std::uint8_t sub, std::uint32_t value) noexcept;
  void send_emcy(std::uint16_t code, std::uint8_t reg, FrameSink& out) noexcept;
  void send_sdo(const CanFrame& f, FrameSink& out) noexcept;
  void finish_enable() noexcept;
  // Delayed SDO replies (sdo_latency): a small fixed queue, oldest first.
  struct DelayedSdo {
    std::chrono::nanoseconds due{0};
    CanFrame frame{};
  };
  std::array<DelayedSdo, 8> sdo_delayed_{};
  std::size_t sdo_delayed_count_ = 0;
  // Heartbeat consumer (0x1016:01): armed by the first heartbeat of the watched node; a
  // timeout is a fault (EMCY 0x8130), as CiA 301 / 402 have it.
  std::uint32_t consumer_ = 0;
  bool consumer_armed_ = false;
  std::chrono::nanoseconds consumer_seen_{0};
  bool enable_pending_ = false;  // enable operation asked for, enable_delay not over yet
  std::chrono::nanoseconds enable_asked_{0};

  Cia402DriveOptions options_;
  Cia402Plant plant_;
  bool powered_ = false;
  NmtState nmt_ = NmtState::boot_up;
  std::chrono::nanoseconds next_heartbeat_{0};
  std::chrono::nanoseconds now_{0};

  // Communication parameters
  std::uint16_t heartbeat_ms_ = 0;
  PdoMapping mapping_;
  std::uint32_t tpdo1_sync_count_ = 0;
  std::uint32_t tpdo2_sync_count_ = 0;

  // Application
  Cia402State state_ = Cia402State::switch_on_disabled;
  std::uint16_t controlword_ = 0;
  std::int8_t mode_ = 0;
  std::int8_t mode_display_ = 0;
  InterpolationPeriod interpolation_{1, -3};
  std::int32_t position_ = 0;
  std::int32_t previous_position_ = 0;
  std::int32_t setpoint_ = 0;
  std::int32_t target_ = 0;    // 0x607A as last written
  std::int32_t velocity_ = 0;  // counts/s
  bool rpdo_pending_ = false;  // an RPDO arrived since the last SYNC
  std::uint16_t pending_controlword_ = 0;
  std::uint16_t error_code_ = 0;     // 0x603F
  std::uint8_t error_register_ = 0;  // 0x1001
  bool fault_persistent_ = false;
  bool fault_reset_emcy_ = false;  // send EMCY 0x0000 after a fault reset
  Cia402DriveStats stats_;
};

}  // namespace autoshaper::can_io
