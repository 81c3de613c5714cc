// libFuzzer target: every CANopen codec of can_io (canopen.hpp, pdo.hpp, frame.hpp) on frames
// of any identifier, kind, length and DLC (classic, FD, remote, error, lengths past 8 and 64).
// Invariants beyond "no crash":
//  - a decoder that accepts a frame saw a classic data frame of the right COB-ID and length,
//    and the decoded value re-encodes to the same frame (where the codec has an encoder);
//  - a refusal names the frame (COB-ID, length) and, for a wrong length, the expected range;
//  - encode -> decode gives back the values for any fuzzer-chosen message;
//  - a PDO mapping that is_valid() packs and unpacks without loss;
//  - sign_extend and the FD length tables agree with their definitions.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "autoshaper/can_io/canopen.hpp"
#include "autoshaper/can_io/frame.hpp"
#include "autoshaper/can_io/pdo.hpp"
#include "fuzz_input.hpp"

using namespace autoshaper::can_io;
using autoshaper::fuzz::FuzzInput;

namespace {

constexpr std::array<std::uint32_t, 9> kBases = {kNmtCobId,       kSyncCobId,    kTpdo1Base,
                                                 kRpdo1Base,      kTpdo2Base,    kRpdo2Base,
                                                 kSdoReplyBase,   kSdoRequestBase, kHeartbeatBase};

// A frame of any kind; lengths are mostly plausible, sometimes anything up to 255.
CanFrame make_frame(FuzzInput& in) {
  CanFrame f;
  const std::uint8_t flags = in.u8();
  f.extended = (flags & 0x01) != 0;
  f.remote = (flags & 0x02) != 0;
  f.fd = (flags & 0x04) != 0;
  f.error = (flags & 0x08) != 0;
  f.fd_flags = static_cast<std::uint8_t>((flags >> 4) & 0x03);
  const std::uint8_t sel = in.u8();
  if (sel < 0xC0) {
    f.id = kBases[sel % kBases.size()] + (in.u8() & 0x7Fu);
  } else {
    f.id = in.u32();  // any identifier, also wider than 29 bits
  }
  const std::uint8_t len = in.u8();
  if ((len & 0x80) != 0) {
    f.len = in.u8();  // any length, past 8 and 64 too
  } else {
    f.len = static_cast<std::uint8_t>(f.fd ? len % 65 : len % 9);
  }
  if ((flags & 0x40) != 0) f.raw_dlc = in.u8() & 0x0F;
  const std::size_t n = f.len > 8 ? std::min<std::size_t>(f.len, kFdMaxLen) : 8;
  in.bytes(f.data.data(), n);
  return f;
}

bool is_classic_data(const CanFrame& f) {
  return !f.extended && !f.remote && !f.fd && !f.error && f.id <= kStandardIdMask &&
         f.len <= kClassicMaxLen;
}

// The frame as an encoder would build it: encoders never set a raw DLC of 9..15.
CanFrame canonical(CanFrame f) {
  f.raw_dlc = 0;
  return f;
}

void check_status(const DecodeStatus& s, const CanFrame& f) {
  FUZZ_CHECK(s.cob_id == f.id);
  FUZZ_CHECK(s.length == f.len);
  FUZZ_CHECK(!s.what.empty());
  const std::string message = s.message();
  FUZZ_CHECK(message.find("COB-ID") != std::string::npos);
  if (s.ok()) {
    FUZZ_CHECK(is_classic_data(f));  // nothing else is a CANopen message
    FUZZ_CHECK(!s.error_code());
    return;
  }
  FUZZ_CHECK(static_cast<bool>(s.error_code()));
  FUZZ_CHECK(!s.error_code().message().empty());
  if (s.error == CanopenErrc::wrong_length) {
    FUZZ_CHECK(s.expected_min <= s.expected_max);
    FUZZ_CHECK(f.len < s.expected_min || f.len > s.expected_max);
  }
}

std::uint32_t low_bytes(std::uint32_t v, unsigned bytes) {
  return bytes >= 4 ? v : v & ((1u << (8 * bytes)) - 1u);
}

void fuzz_nmt_sync_emcy_heartbeat(const CanFrame& f, FuzzInput& in) {
  NmtMessage nmt;
  DecodeStatus s = decode_nmt(f, nmt);
  check_status(s, f);
  if (s) {
    FUZZ_CHECK(f.id == kNmtCobId && f.len == 2);
    FUZZ_CHECK(encode_nmt(nmt) == canonical(f));
    FUZZ_CHECK(!to_string(nmt.command).empty());
  }

  const std::uint32_t sync_id = 1 + in.u16() % kStandardIdMask;
  for (std::uint32_t id : {kSyncCobId, sync_id}) {
    SyncMessage sync;
    s = decode_sync(f, sync, id);
    check_status(s, f);
    if (s) {
      FUZZ_CHECK(f.id == id && f.len <= 1);
      FUZZ_CHECK(encode_sync(sync, id) == canonical(f));
    }
  }

  EmcyMessage emcy;
  s = decode_emcy(f, emcy);
  check_status(s, f);
  if (s) {
    FUZZ_CHECK(valid_node_id(emcy.node) && f.len == 8);
    FUZZ_CHECK(encode_emcy(emcy) == canonical(f));
  }
  const std::uint16_t code = in.u16();
  FUZZ_CHECK(!emcy_class_name(code).empty());
  // CiA 301 table 21: 0xFFxx is the device-specific class.
  if ((code & 0xFF00) == 0xFF00) FUZZ_CHECK(emcy_class_name(code) == "device specific");

  HeartbeatMessage hb;
  s = decode_heartbeat(f, hb);
  check_status(s, f);
  if (s) {
    FUZZ_CHECK(valid_node_id(hb.node) && f.len == 1);
    FUZZ_CHECK(to_string(hb.state) != "unknown NMT state");
    CanFrame untoggled = canonical(f);
    untoggled.data[0] &= 0x7F;  // node guarding's toggle bit: heartbeats send it as 0
    FUZZ_CHECK(encode_heartbeat(hb) == untoggled);
  }
}

bool same_sdo(const SdoMessage& a, const SdoMessage& b) {
  return a.kind == b.kind && a.index == b.index && a.subindex == b.subindex && a.size == b.size &&
         a.value == b.value;
}

void fuzz_sdo_frame(const CanFrame& f, std::uint8_t node) {
  for (bool to_server : {true, false}) {
    SdoMessage m;
    const DecodeStatus s = decode_sdo(f, node, to_server, m);
    check_status(s, f);
    if (!s) continue;
    FUZZ_CHECK(f.len == 8);
    FUZZ_CHECK(f.id == (to_server ? kSdoRequestBase : kSdoReplyBase) + node);
    FUZZ_CHECK(m.command == f.data[0]);
    FUZZ_CHECK(m.size <= 4);
    // A value with an indicated size carries only that many bytes (the rest is undefined on
    // the wire, CiA 301 7.2.4.3.3).
    if (m.size > 0) FUZZ_CHECK(m.value == low_bytes(m.value, m.size));
    if (!valid_node_id(node)) continue;  // the encoders take node ids 1..127 only
    SdoMessage again;
    switch (m.kind) {
      case SdoKind::abort:
        FUZZ_CHECK(m.command == 0x80);
        FUZZ_CHECK(encode_sdo_abort(node, to_server, m.index, m.subindex, m.value) ==
                   canonical(f));
        break;
      case SdoKind::upload_reply:
        FUZZ_CHECK(!to_server);
        if (m.size == 0) break;
        FUZZ_CHECK(decode_sdo(encode_sdo_upload_reply(node, m.index, m.subindex, m.value, m.size),
                              node, false, again));
        FUZZ_CHECK(same_sdo(again, m));
        break;
      case SdoKind::download_request:
        FUZZ_CHECK(to_server);
        if (m.size == 0) break;
        FUZZ_CHECK(decode_sdo(
            encode_sdo_download_request(node, m.index, m.subindex, m.value, m.size), node, true,
            again));
        FUZZ_CHECK(same_sdo(again, m));
        break;
      case SdoKind::upload_request:
        FUZZ_CHECK(to_server);
        FUZZ_CHECK(decode_sdo(encode_sdo_upload_request(node, m.index, m.subindex), node, true,
                              again));
        FUZZ_CHECK(again.kind == m.kind && again.index == m.index && again.subindex == m.subindex);
        break;
      case SdoKind::download_reply:
        FUZZ_CHECK(!to_server);
        FUZZ_CHECK(decode_sdo(encode_sdo_download_reply(node, m.index, m.subindex), node, false,
                              again));
        FUZZ_CHECK(again.kind == m.kind && again.index == m.index && again.subindex == m.subindex);
        break;
      default:
        break;
    }
  }
}

// encode -> decode for fuzzer-chosen messages.
void fuzz_sdo_round_trip(FuzzInput& in) {
  const auto node = static_cast<std::uint8_t>(1 + in.u8() % 127);
  const std::uint16_t index = in.u16();
  const std::uint8_t sub = in.u8();
  const std::uint32_t value = in.u32();
  const auto size = static_cast<std::uint8_t>(1 + in.u8() % 4);
  SdoMessage m;
  FUZZ_CHECK(decode_sdo(encode_sdo_upload_request(node, index, sub), node, true, m));
  FUZZ_CHECK(m.kind == SdoKind::upload_request && m.index == index && m.subindex == sub);
  FUZZ_CHECK(decode_sdo(encode_sdo_upload_reply(node, index, sub, value, size), node, false, m));
  FUZZ_CHECK(m.kind == SdoKind::upload_reply && m.index == index && m.subindex == sub &&
             m.size == size && m.value == low_bytes(value, size));
  FUZZ_CHECK(
      decode_sdo(encode_sdo_download_request(node, index, sub, value, size), node, true, m));
  FUZZ_CHECK(m.kind == SdoKind::download_request && m.index == index && m.subindex == sub &&
             m.size == size && m.value == low_bytes(value, size));
  FUZZ_CHECK(decode_sdo(encode_sdo_download_reply(node, index, sub), node, false, m));
  FUZZ_CHECK(m.kind == SdoKind::download_reply && m.index == index && m.subindex == sub);
  for (bool to_server : {true, false}) {
    FUZZ_CHECK(decode_sdo(encode_sdo_abort(node, to_server, index, sub, value), node, to_server, m));
    FUZZ_CHECK(m.kind == SdoKind::abort && m.value == value && m.index == index);
    FUZZ_CHECK(!sdo_abort_name(value).empty());
  }
}

PdoConfig make_pdo_config(FuzzInput& in) {
  PdoConfig c;
  c.cob_id = in.flag() ? in.u32() : in.u16() & 0x7FFu;
  c.count = static_cast<std::uint8_t>(in.u8() % (kMaxPdoEntries + 2));  // 9: too many
  c.transmission_type = in.flag() ? in.u8() : 1;
  for (auto& e : c.entries) {
    e.index = in.u16();
    e.subindex = in.u8();
    const std::uint8_t b = in.u8();
    constexpr std::uint8_t kBits[3] = {8, 16, 32};
    e.bits = (b & 0x80) != 0 ? in.u8() : kBits[b % 3];
  }
  return c;
}

void fuzz_pdo(const CanFrame& f, FuzzInput& in) {
  const PdoConfig config = make_pdo_config(in);
  std::string error;
  if (!config.is_valid(&error)) {
    FUZZ_CHECK(!error.empty());
  } else {
    std::uint32_t values[kMaxPdoEntries] = {};
    const DecodeStatus s = unpack_pdo(config, f, values, "PDO");
    check_status(s, f);
    if (s) {
      FUZZ_CHECK(f.id == config.cob_id && f.len == config.length_bytes());
      FUZZ_CHECK(pack_pdo(config, std::span<const std::uint32_t>(values, config.count)) ==
                 canonical(f));
    } else if (is_classic_data(f) && f.id == config.cob_id) {
      FUZZ_CHECK(s.error == CanopenErrc::wrong_length);
      FUZZ_CHECK(f.len != config.length_bytes());
    }
    // pack -> unpack keeps every value's low bits.
    std::uint32_t chosen[kMaxPdoEntries] = {};
    for (std::size_t i = 0; i < config.count; ++i) chosen[i] = in.u32();
    const CanFrame packed = pack_pdo(config, std::span<const std::uint32_t>(chosen, config.count));
    FUZZ_CHECK(packed.len == config.length_bytes() && frame_problem(packed) == nullptr);
    std::uint32_t back[kMaxPdoEntries] = {};
    FUZZ_CHECK(unpack_pdo(config, packed, back, "PDO"));
    for (std::size_t i = 0; i < config.count; ++i) {
      FUZZ_CHECK(back[i] == low_bytes(chosen[i], config.entries[i].bits / 8u));
    }
  }

  // The default mapping's codecs, on the node the frame's COB-ID names.
  const auto node = static_cast<std::uint8_t>(f.id & 0x7F);
  Rpdo1 r1;
  DecodeStatus s = decode_rpdo1(f, node, r1);
  check_status(s, f);
  if (s) FUZZ_CHECK(encode_rpdo1(node, r1) == canonical(f));
  Tpdo1 t1;
  s = decode_tpdo1(f, node, t1);
  check_status(s, f);
  if (s) FUZZ_CHECK(encode_tpdo1(node, t1) == canonical(f));
  Tpdo2 t2;
  s = decode_tpdo2(f, node, t2);
  check_status(s, f);
  if (s) FUZZ_CHECK(encode_tpdo2(node, t2) == canonical(f));
}

void fuzz_helpers(const CanFrame& f, FuzzInput& in) {
  const std::uint32_t raw = in.u32();
  for (std::uint8_t bits : {std::uint8_t{8}, std::uint8_t{16}, std::uint8_t{32}}) {
    const std::int64_t mask = bits == 32 ? 0xFFFFFFFFll : (1ll << bits) - 1;
    const std::int64_t sign = 1ll << (bits - 1);
    const std::int64_t expected = ((static_cast<std::int64_t>(raw) & mask) ^ sign) - sign;
    FUZZ_CHECK(sign_extend(raw, bits) == expected);
  }
  const auto dlc = static_cast<std::uint8_t>(in.u8() & 0x0F);
  FUZZ_CHECK(fd_len_to_dlc(fd_dlc_to_len(dlc)) == dlc);
  const std::size_t len = in.u8() % (kFdMaxLen + 1);
  const std::uint8_t padded = fd_dlc_to_len(fd_len_to_dlc(len));
  FUZZ_CHECK(padded >= len && is_fd_length(padded));
  FUZZ_CHECK(is_fd_length(len) == (padded == len));
  // frame_problem accepts only what fits on a bus.
  if (frame_problem(f) == nullptr) {
    FUZZ_CHECK(f.len <= (f.fd ? kFdMaxLen : kClassicMaxLen));
    FUZZ_CHECK(f.id <= (f.extended ? kExtendedIdMask : kStandardIdMask) || f.error);
  }
  const CanFrame copy = f;
  FUZZ_CHECK(copy == f);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  for (int record = 0; record < 64 && !in.empty(); ++record) {
    const CanFrame f = make_frame(in);
    fuzz_nmt_sync_emcy_heartbeat(f, in);
    fuzz_sdo_frame(f, static_cast<std::uint8_t>(f.id & 0x7F));
    fuzz_sdo_frame(f, in.u8());
    fuzz_sdo_round_trip(in);
    fuzz_pdo(f, in);
    fuzz_helpers(f, in);
  }
  return 0;
}
