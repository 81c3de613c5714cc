#include "autoshaper/can_io/pdo.hpp"

#include <fmt/format.h>

#include <cassert>

#include "autoshaper/can_io/cia402.hpp"

namespace autoshaper::can_io {

std::uint8_t PdoConfig::length_bytes() const {
  unsigned bits = 0;
  for (const auto& e : mapped()) bits += e.bits;
  return static_cast<std::uint8_t>(bits / 8);
}

int PdoConfig::find(std::uint16_t index) const {
  for (std::size_t i = 0; i < count; ++i) {
    if (entries[i].index == index) return static_cast<int>(i);
  }
  return -1;
}

bool PdoConfig::is_valid(std::string* error) const {
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (cob_id == 0 || cob_id > kStandardIdMask) {
    return fail(fmt::format("PDO COB-ID 0x{:X} is not an 11-bit identifier 0x001..0x7FF", cob_id));
  }
  if (count > kMaxPdoEntries) {
    return fail(fmt::format("PDO 0x{:03X}: {} entries, at most {}", cob_id, count, kMaxPdoEntries));
  }
  unsigned bits = 0;
  for (const auto& e : mapped()) {
    if (e.bits != 8 && e.bits != 16 && e.bits != 32) {
      return fail(
          fmt::format("PDO 0x{:03X}: object 0x{:04X}:{:02X} mapped with {} bits, expected "
                      "8, 16 or 32",
                      cob_id, e.index, e.subindex, e.bits));
    }
    bits += e.bits;
  }
  if (bits > 64) {
    return fail(
        fmt::format("PDO 0x{:03X}: {} mapped bits exceed the 64 of a CAN frame", cob_id, bits));
  }
  if (transmission_type == 0 || transmission_type > 240) {
    return fail(fmt::format("PDO 0x{:03X}: transmission type {} is not synchronous 1..240", cob_id,
                            transmission_type));
  }
  return true;
}

PdoConfig make_pdo(std::uint32_t cob_id, std::initializer_list<PdoEntry> entries) {
  assert(entries.size() <= kMaxPdoEntries);
  PdoConfig c;
  c.cob_id = cob_id;
  for (const auto& e : entries) c.entries[c.count++] = e;
  return c;
}

PdoMapping PdoMapping::default_for(std::uint8_t node) {
  using namespace cia402;
  PdoMapping m;
  m.rpdo1 = make_pdo(kRpdo1Base + node, {{kControlword, 0, 16}, {kTargetPosition, 0, 32}});
  m.tpdo1 = make_pdo(kTpdo1Base + node, {{kStatusword, 0, 16}, {kPositionActual, 0, 32}});
  m.tpdo2 = make_pdo(kTpdo2Base + node, {{kFollowingError, 0, 32}});
  return m;
}

CanFrame pack_pdo(const PdoConfig& config, std::span<const std::uint32_t> values) noexcept {
  assert(values.size() == config.count);
  CanFrame f;
  f.id = config.cob_id;
  std::size_t pos = 0;
  for (std::size_t i = 0; i < config.count; ++i) {
    const std::size_t bytes = config.entries[i].bits / 8u;
    assert(pos + bytes <= kClassicMaxLen);
    for (std::size_t b = 0; b < bytes; ++b) {
      f.data[pos + b] = static_cast<std::uint8_t>(values[i] >> (8 * b));
    }
    pos += bytes;
  }
  f.len = static_cast<std::uint8_t>(pos);
  return f;
}

DecodeStatus unpack_pdo(const PdoConfig& config, const CanFrame& frame,
                        std::span<std::uint32_t> values, std::string_view what) noexcept {
  assert(values.size() >= config.count);
  DecodeStatus s = check_classic(frame, what);
  if (!s) return s;
  if (frame.id != config.cob_id) {
    s.error = CanopenErrc::wrong_cob_id;
    return s;
  }
  const std::uint8_t expected = config.length_bytes();
  if (frame.len != expected) {
    s.error = CanopenErrc::wrong_length;
    s.expected_min = s.expected_max = expected;
    return s;
  }
  std::size_t pos = 0;
  for (std::size_t i = 0; i < config.count; ++i) {
    const std::size_t bytes = config.entries[i].bits / 8u;
    std::uint32_t v = 0;
    for (std::size_t b = 0; b < bytes; ++b) {
      v |= static_cast<std::uint32_t>(frame.data[pos + b]) << (8 * b);
    }
    values[i] = v;
    pos += bytes;
  }
  return s;
}

std::int32_t sign_extend(std::uint32_t raw, std::uint8_t bits) noexcept {
  if (bits >= 32) return static_cast<std::int32_t>(raw);
  const std::uint32_t sign = 1u << (bits - 1);
  const std::uint32_t value = raw & ((1u << bits) - 1u);
  return static_cast<std::int32_t>(value ^ sign) - static_cast<std::int32_t>(sign);
}

namespace {
const PdoMapping& default_shape() {
  static const PdoMapping m = PdoMapping::default_for(0);
  return m;
}
PdoConfig on_node(PdoConfig c, std::uint32_t base, std::uint8_t node) {
  c.cob_id = base + node;
  return c;
}
}  // namespace

CanFrame encode_rpdo1(std::uint8_t node, const Rpdo1& pdo) noexcept {
  const std::uint32_t v[2] = {pdo.controlword, static_cast<std::uint32_t>(pdo.target_counts)};
  return pack_pdo(on_node(default_shape().rpdo1, kRpdo1Base, node), v);
}

CanFrame encode_tpdo1(std::uint8_t node, const Tpdo1& pdo) noexcept {
  const std::uint32_t v[2] = {pdo.statusword, static_cast<std::uint32_t>(pdo.position_counts)};
  return pack_pdo(on_node(default_shape().tpdo1, kTpdo1Base, node), v);
}

CanFrame encode_tpdo2(std::uint8_t node, const Tpdo2& pdo) noexcept {
  const std::uint32_t v[1] = {static_cast<std::uint32_t>(pdo.following_error_counts)};
  return pack_pdo(on_node(default_shape().tpdo2, kTpdo2Base, node), v);
}

DecodeStatus decode_rpdo1(const CanFrame& frame, std::uint8_t node, Rpdo1& out) noexcept {
  std::uint32_t v[2] = {};
  auto s = unpack_pdo(on_node(default_shape().rpdo1, kRpdo1Base, node), frame, v, "RPDO1");
  if (s) out = {static_cast<std::uint16_t>(v[0]), static_cast<std::int32_t>(v[1])};
  return s;
}

DecodeStatus decode_tpdo1(const CanFrame& frame, std::uint8_t node, Tpdo1& out) noexcept {
  std::uint32_t v[2] = {};
  auto s = unpack_pdo(on_node(default_shape().tpdo1, kTpdo1Base, node), frame, v, "TPDO1");
  if (s) out = {static_cast<std::uint16_t>(v[0]), static_cast<std::int32_t>(v[1])};
  return s;
}

DecodeStatus decode_tpdo2(const CanFrame& frame, std::uint8_t node, Tpdo2& out) noexcept {
  std::uint32_t v[1] = {};
  auto s = unpack_pdo(on_node(default_shape().tpdo2, kTpdo2Base, node), frame, v, "TPDO2");
  if (s) out = {static_cast<std::int32_t>(v[0])};
  return s;
}

}  // namespace autoshaper::can_io
