// libFuzzer target: a Cia402Master with one to three Cia402Drive peers on a simulated bus,
// driven by a fuzzer-chosen program: cycle() and poll() at chosen times, arbitrary frames
// injected into the master and into the drives, frames lost on the way, bring-up, recovery,
// quick stop, host targets, host SDO transfers, bus-off, channel errors, drive faults. Then a
// lone SdoClient against arbitrary replies. Invariants beyond "no crash, no UB":
//  - the event queue never holds more than its capacity, and every event describes itself;
//  - the counters are consistent: frames_received counts every frame given, the classified
//    bad frames never exceed it, and malformed_frames grows for an EMCY/heartbeat/SDO frame
//    of the wrong length;
//  - every RPDO1 carries a controlword of the CiA 402 command set and a target that is either
//    a target the host set or a position a drive reported (never invented); a stopped axis
//    sends quick stop with its target held;
//  - the SDO client's result is consistent with its status, and an abort it owes names the
//    transfer it belongs to.
#include <algorithm>
#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <set>
#include <vector>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/cia402.hpp"
#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/can_io/cia402_master.hpp"
#include "autoshaper/can_io/pdo.hpp"
#include "autoshaper/can_io/sdo_client.hpp"
#include "fuzz_input.hpp"

using namespace autoshaper::can_io;
using autoshaper::fuzz::FuzzInput;
using std::chrono::microseconds;
using std::chrono::nanoseconds;

namespace {

constexpr std::array<std::uint32_t, 9> kBases = {kNmtCobId,       kSyncCobId,      kTpdo1Base,
                                                 kRpdo1Base,      kTpdo2Base,      kRpdo2Base,
                                                 kSdoReplyBase,   kSdoRequestBase, kHeartbeatBase};

CanFrame make_frame(FuzzInput& in, std::uint8_t node_hint) {
  CanFrame f;
  const std::uint8_t flags = in.u8();
  // Mostly classic data frames, sometimes anything.
  if ((flags & 0x80) != 0) {
    f.extended = (flags & 0x01) != 0;
    f.remote = (flags & 0x02) != 0;
    f.fd = (flags & 0x04) != 0;
    f.error = (flags & 0x08) != 0;
  }
  const std::uint8_t sel = in.u8();
  if (sel < 0xE0) {
    const std::uint8_t n = (sel & 0x10) != 0 ? in.u8() & 0x7F : node_hint;
    f.id = kBases[sel % kBases.size()] + n;
  } else {
    f.id = in.u32();
  }
  const std::uint8_t len = in.u8();
  f.len = static_cast<std::uint8_t>((len & 0x80) != 0 ? len & 0x7F : (f.fd ? len % 65 : len % 9));
  in.bytes(f.data.data(), std::min<std::size_t>(std::max<std::size_t>(f.len, 8), kFdMaxLen));
  return f;
}

bool valid_controlword(std::uint16_t cw) {
  using namespace cia402;
  return cw == kCwDisableVoltage || cw == kCwQuickStop || cw == kCwShutdown ||
         cw == kCwSwitchOn || cw == kCwEnableOperation || cw == kCwFaultReset;
}

struct AxisTrack {
  std::set<std::int32_t> allowed{0};  // targets the master may send: set by the host or reported
  bool have_last = false;
  AxisPhase last_phase = AxisPhase::idle;
  std::int32_t last_target = 0;
};

class Harness {
 public:
  Harness(FuzzInput& in, Cia402MasterOptions options, std::vector<Cia402AxisConfig> axes)
      : in_(in), master_(options, axes), capacity_(options.event_capacity) {
    for (const auto& a : axes) {
      Cia402DriveOptions d;
      d.node = a.node;
      d.default_heartbeat_ms = in.flag() ? 100 : 0;
      d.confirm_mode = (in.u8() & 0x0F) != 0;
      d.following_error_window_counts = in.flag() ? 1000 : 0;
      d.initial_position_counts = static_cast<std::int32_t>(in.u32());
      drives_.emplace_back(d, follow_target_plant());
      track_.emplace_back();
      track_.back().allowed.insert(d.initial_position_counts);
    }
  }

  void run() {
    for (auto& d : drives_) d.power_on(now_, to_master_);
    deliver();
    master_.bring_up_all(now_);
    for (int op = 0; op < 4000 && !in_.empty(); ++op) {
      step(in_.u8());
      check();
    }
    check_events_accounted();
  }

 private:
  std::size_t pick_axis() { return in_.u8() % master_.axis_count(); }

  void step(std::uint8_t op) {
    switch (op % 16) {
      case 0:
      case 1:
      case 2:
      case 3: {  // a cycle at about the period, sometimes late or early
        const std::uint8_t b = in_.u8();
        nanoseconds dt = master_.options().cycle_period;
        if (b >= 0xF0) dt = microseconds(in_.u16()) * 100;  // up to 6.5 s: timeouts
        else if (b >= 0xC0) dt = microseconds(in_.u16());
        advance(dt);
        to_drives_.clear();
        master_.cycle(now_, to_drives_);
        check_rpdos();
        deliver();
        break;
      }
      case 4:
        advance(microseconds(in_.u16()));
        to_drives_.clear();
        master_.poll(now_, to_drives_);
        deliver();
        break;
      case 5: {  // an arbitrary frame to the master
        const std::size_t i = pick_axis();
        ReceivedFrame rx;
        rx.frame = make_frame(in_, master_.axis_config(i).node);
        rx.own = (in_.u8() & 0x0F) == 0;
        rx.timestamp = in_.flag() ? now_ : nanoseconds{0};
        give_master(rx);
        break;
      }
      case 6: {  // an arbitrary frame to a drive
        const std::size_t i = pick_axis();
        const CanFrame f = make_frame(in_, drives_[i].node());
        to_master_.clear();
        drives_[i].on_frame(f, now_, to_master_);
        deliver_to_master();
        break;
      }
      case 7: {  // the host's target
        const std::size_t i = pick_axis();
        const auto target = static_cast<std::int32_t>(in_.u32());
        if (master_.set_target(i, target)) track_[i].allowed.insert(target);
        break;
      }
      case 8: {
        const std::size_t i = pick_axis();
        for (auto& t : track_) t.have_last = false;  // a restart may move the held target
        switch (in_.u8() % 4) {
          case 0:
            master_.bring_up(i, now_);
            break;
          case 1:
            master_.bring_up_all(now_);
            break;
          case 2:
            master_.recover(i, now_);
            break;
          default:
            master_.quick_stop(i);
            break;
        }
        break;
      }
      case 9:
        if (in_.flag()) {
          master_.on_bus_off(now_);
        } else {
          master_.on_channel_error(std::error_code(in_.u8(), std::generic_category()), now_);
        }
        break;
      case 10: {
        Cia402Event e;
        for (unsigned k = in_.u8() % 8; k > 0 && master_.pop_event(e); --k) {
          ++popped_;
          FUZZ_CHECK(!describe(e).empty());
          FUZZ_CHECK(!master_.explain(e).empty());
        }
        break;
      }
      case 11: {  // a drive fault
        const std::size_t i = pick_axis();
        to_master_.clear();
        drives_[i].raise_fault(in_.u16(), now_, to_master_, in_.flag());
        if (in_.flag()) drives_[i].clear_fault_condition();
        deliver_to_master();
        break;
      }
      case 12: {  // the host's own SDO transfer, while the axis is not bringing up
        const std::size_t i = pick_axis();
        if (master_.bringing_up(i)) break;
        SdoClient& sdo = master_.sdo(i);
        to_drives_.clear();
        if (in_.flag()) {
          sdo.read(in_.u16(), in_.u8(), now_, to_drives_);
        } else {
          sdo.write(in_.u16(), in_.u8(), in_.u32(), static_cast<std::uint8_t>(1 + in_.u8() % 4),
                    now_, to_drives_);
        }
        deliver();
        if (sdo.status() == SdoStatus::done || sdo.status() == SdoStatus::failed) sdo.acknowledge();
        break;
      }
      case 13:  // the next frames are lost
        drop_ = in_.u8() % 8;
        break;
      case 14: {  // drive heartbeats
        advance(microseconds(in_.u16()));
        to_master_.clear();
        for (auto& d : drives_) d.poll(now_, to_master_);
        deliver_to_master();
        break;
      }
      default: {  // a drive powers off (silent) or on again
        const std::size_t i = pick_axis();
        if (in_.flag()) {
          to_master_.clear();
          drives_[i].power_on(now_, to_master_);
          deliver_to_master();
        } else {
          silent_[i % silent_.size()] = !silent_[i % silent_.size()];
        }
        break;
      }
    }
  }

  void advance(nanoseconds dt) { now_ += dt; }

  bool lose() {
    if (drop_ == 0) return false;
    --drop_;
    return true;
  }

  // Master -> drives; the drives' answers -> master, until the bus is quiet.
  void deliver() {
    for (int round = 0; round < 8 && !to_drives_.empty(); ++round) {
      to_master_.clear();
      for (const CanFrame& f : to_drives_.frames()) {
        if (lose()) continue;
        for (std::size_t i = 0; i < drives_.size(); ++i) {
          if (!silent_[i % silent_.size()]) drives_[i].on_frame(f, now_, to_master_);
        }
      }
      to_drives_.clear();
      deliver_to_master();
      // The master answers frames only from poll()/cycle(): SDO steps go on in the next poll.
      master_.poll(now_, to_drives_);
    }
  }

  void deliver_to_master() {
    for (const CanFrame& f : to_master_.frames()) {
      if (lose()) continue;
      give_master(ReceivedFrame{f, now_, false});
    }
    to_master_.clear();
  }

  void give_master(const ReceivedFrame& rx) {
    const Cia402MasterStats before = master_.stats();
    master_.on_frame(rx);
    ++given_;
    const Cia402MasterStats& after = master_.stats();
    FUZZ_CHECK(after.frames_received == before.frames_received + 1);
    // An EMCY, heartbeat or SDO reply of an axis with a wrong length counts as malformed.
    const CanFrame& f = rx.frame;
    if (!rx.own && !f.error && !f.extended && !f.fd && !f.remote && f.id <= kStandardIdMask) {
      const int axis = route_axis(f.id);
      if (axis >= 0) {
        const std::uint8_t n = master_.axis_config(static_cast<std::size_t>(axis)).node;
        const bool emcy_or_hb = f.id == kEmcyBase + n || f.id == kHeartbeatBase + n;
        const bool wrong = (f.id == kEmcyBase + n && f.len != 8) ||
                           (f.id == kHeartbeatBase + n && f.len != 1) ||
                           (f.id == kSdoReplyBase + n && f.len != 8);
        if (wrong || (emcy_or_hb && f.len > 8)) {
          FUZZ_CHECK(after.malformed_frames == before.malformed_frames + 1);
        }
      }
    }
    for (std::size_t i = 0; i < master_.axis_count(); ++i) {
      if (master_.axis(i).have_position) track_[i].allowed.insert(master_.axis(i).position_counts);
    }
  }

  int route_axis(std::uint32_t id) const {
    for (std::size_t i = 0; i < master_.axis_count(); ++i) {
      const std::uint8_t n = master_.axis_config(i).node;
      if (id == kEmcyBase + n || id == kHeartbeatBase + n || id == kSdoReplyBase + n) {
        return static_cast<int>(i);
      }
    }
    return -1;
  }

  void check_rpdos() {
    for (std::size_t i = 0; i < master_.axis_count(); ++i) {
      const std::uint8_t n = master_.axis_config(i).node;
      const PdoConfig rpdo = PdoMapping::default_for(n).rpdo1;
      AxisTrack& t = track_[i];
      bool sent = false;
      for (const CanFrame& f : to_drives_.frames()) {
        if (f.id != rpdo.cob_id) continue;
        FUZZ_CHECK(!sent);  // one RPDO1 per axis and cycle
        sent = true;
        Rpdo1 r;
        FUZZ_CHECK(decode_rpdo1(f, n, r));
        FUZZ_CHECK(valid_controlword(r.controlword));
        FUZZ_CHECK(t.allowed.count(r.target_counts) == 1);  // never an invented target
        const AxisPhase phase = master_.axis(i).phase;
        if (phase == AxisPhase::stopped || phase == AxisPhase::failed) {
          FUZZ_CHECK(r.controlword == cia402::kCwQuickStop);
          if (t.have_last && t.last_phase == phase) FUZZ_CHECK(r.target_counts == t.last_target);
        }
        if (phase == AxisPhase::enabled) FUZZ_CHECK(r.controlword == cia402::kCwEnableOperation);
        t.have_last = true;
        t.last_phase = phase;
        t.last_target = r.target_counts;
      }
      if (!sent) t.have_last = false;
    }
    // SYNC goes out every cycle, first.
    FUZZ_CHECK(!to_drives_.empty() || to_drives_.overflows() > 0);
  }

  void check() {
    FUZZ_CHECK(master_.pending_events() <= capacity_);
    const Cia402MasterStats& s = master_.stats();
    FUZZ_CHECK(s.frames_received == given_);
    FUZZ_CHECK(s.unknown_cob_ids + s.wrong_length_pdos + s.malformed_frames + s.error_frames <=
               s.frames_received);
    for (std::size_t i = 0; i < master_.axis_count(); ++i) {
      const Cia402AxisState& a = master_.axis(i);
      FUZZ_CHECK(a.node == master_.axis_config(i).node);
      FUZZ_CHECK(to_string(a.phase) != "unknown phase");
      if (a.phase != AxisPhase::failed) FUZZ_CHECK(master_.bring_up_error(i).empty());
      else FUZZ_CHECK(!master_.bring_up_error(i).empty());
      const SdoClient& sdo = master_.sdo(i);
      FUZZ_CHECK((sdo.status() == SdoStatus::failed) == static_cast<bool>(sdo.result().error) ||
                 sdo.status() == SdoStatus::idle);
      FUZZ_CHECK(sdo.result().attempts <= sdo.options().retries + 1);
    }
    for (const auto& d : drives_) {
      FUZZ_CHECK(d.state() != Cia402State::unknown);
      FUZZ_CHECK(d.stats().rpdo_length_errors <= d.stats().rpdos + d.stats().rpdo_length_errors);
    }
  }

  void check_events_accounted() {
    Cia402Event e;
    // AUTOSHAPER_FUZZ_VERBOSE=1: what the run did, for writing seeds (make_seeds.py).
    const bool verbose = std::getenv("AUTOSHAPER_FUZZ_VERBOSE") != nullptr;
    while (master_.pop_event(e)) {
      ++popped_;
      if (verbose) std::fprintf(stderr, "event: %s\n", master_.explain(e).c_str());
    }
    if (verbose) {
      for (std::size_t i = 0; i < master_.axis_count(); ++i) {
        std::fprintf(stderr, "axis %zu: %s, %llu TPDO1, %llu cycles, %llu dropped events\n", i,
                     std::string(to_string(master_.axis(i).phase)).c_str(),
                     static_cast<unsigned long long>(master_.axis(i).tpdo1_received),
                     static_cast<unsigned long long>(master_.stats().cycles),
                     static_cast<unsigned long long>(master_.stats().events_dropped));
      }
    }
    FUZZ_CHECK(master_.pending_events() == 0);
  }

  FuzzInput& in_;
  Cia402Master master_;
  std::size_t capacity_;
  std::vector<Cia402Drive> drives_;
  std::vector<AxisTrack> track_;
  std::array<bool, 3> silent_{};
  FrameOutbox to_drives_{64};
  FrameOutbox to_master_{64};
  nanoseconds now_{std::chrono::seconds(1)};
  std::uint64_t given_ = 0;
  std::uint64_t popped_ = 0;
  unsigned drop_ = 0;
};

void fuzz_master(FuzzInput& in) {
  Cia402MasterOptions o;
  const std::uint8_t flags = in.u8();
  o.reset_communication = (flags & 0x01) != 0;
  o.sync_counter_overflow = static_cast<std::uint8_t>((flags & 0x02) != 0 ? 2 + in.u8() % 239 : 0);
  o.max_missing_cycles = in.u8() % 6;
  o.event_capacity = 1 + in.u8() % 16;
  o.sdo.retries = in.u8() % 3;
  o.sdo.timeout = std::chrono::milliseconds(1 + in.u8() % 50);
  const std::size_t count = 1 + in.u8() % 3;
  std::vector<Cia402AxisConfig> axes;
  for (std::size_t i = 0; i < count; ++i) {
    Cia402AxisConfig a;
    a.node = static_cast<std::uint8_t>(1 + in.u8() % 127);
    a.heartbeat_producer_ms = in.flag() ? static_cast<std::uint16_t>(in.u8()) : 100;
    axes.push_back(a);
  }
  if (!Cia402Master::validate(o, axes, nullptr)) return;  // e.g. the same node twice
  Harness h(in, o, axes);
  h.run();
}

// A lone SDO client against arbitrary replies.
void fuzz_sdo_client(FuzzInput& in) {
  const auto node = static_cast<std::uint8_t>(1 + in.u8() % 127);
  SdoClient client(node, {std::chrono::milliseconds(1 + in.u8() % 20), in.u8() % 4u});
  FrameOutbox out(16);
  nanoseconds now{0};
  for (int op = 0; op < 512 && !in.empty(); ++op) {
    out.clear();
    const SdoResult before = client.result();
    switch (in.u8() % 5) {
      case 0:
        client.read(in.u16(), in.u8(), now, out);
        break;
      case 1:
        client.write(in.u16(), in.u8(), in.u32(), static_cast<std::uint8_t>(1 + in.u8() % 4), now,
                     out);
        break;
      case 2: {
        const CanFrame f = make_frame(in, node);
        const bool was_pending = client.busy();
        const std::uint64_t strays = client.stray_replies();
        const bool mine = f.id == kSdoReplyBase + node && !f.extended && !f.remote && !f.error;
        FUZZ_CHECK(client.on_frame(f) == mine);
        if (mine && !was_pending) FUZZ_CHECK(client.stray_replies() == strays + 1);
        // Any reply ends the transfer, except a late answer to a resent request of the previous
        // transfer, which is counted as stray, and a reply that opens or continues a segmented
        // transfer (the server chose segments: the client asks for the next one).
        if (mine && was_pending)
          FUZZ_CHECK(!client.busy() || client.stray_replies() == strays + 1 ||
                     client.result().segmented);
        break;
      }
      case 3:
        now += microseconds(in.u16()) * 10;
        client.poll(now, out);
        break;
      default:
        client.acknowledge();
        break;
    }
    const SdoResult& r = client.result();
    switch (client.status()) {
      case SdoStatus::done:
        FUZZ_CHECK(!r.error);
        if (!r.write && r.size > 0 && r.size < 4) FUZZ_CHECK(r.value < (1u << (8 * r.size)));
        break;
      case SdoStatus::failed:
        FUZZ_CHECK(static_cast<bool>(r.error));
        FUZZ_CHECK(!describe(r, node).empty());
        break;
      default:
        break;
    }
    FUZZ_CHECK(r.attempts <= client.options().retries + 1);
    for (const CanFrame& f : out.frames()) {
      SdoMessage m;
      FUZZ_CHECK(decode_sdo(f, node, true, m));  // every frame it sends is a valid request
      // An owed abort goes out before a new request: it names the old transfer.
      if (m.kind == SdoKind::abort) {
        FUZZ_CHECK((m.index == r.index && m.subindex == r.subindex) ||
                   (m.index == before.index && m.subindex == before.subindex));
      }
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  if (in.flag()) {
    fuzz_master(in);
  } else {
    fuzz_sdo_client(in);
  }
  return 0;
}
