// Process data objects: a mapping (which objects, in which order, on which COB-ID) and the
// packing of mapped values into a payload. The default mapping of DESIGN.md is
// PdoMapping::default_for(node); other mappings come from configuration and are written to
// the drive during bring-up.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "autoshaper/can_io/canopen.hpp"

namespace autoshaper::can_io {

inline constexpr std::size_t kMaxPdoEntries = 8;

// One mapped object: the CiA 301 mapping value is index << 16 | subindex << 8 | bits.
struct PdoEntry {
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint8_t bits = 0;  // 8, 16 or 32

  std::uint32_t mapping_value() const {
    return static_cast<std::uint32_t>(index) << 16 | static_cast<std::uint32_t>(subindex) << 8 |
           bits;
  }
  static PdoEntry from_mapping_value(std::uint32_t v) {
    return {static_cast<std::uint16_t>(v >> 16), static_cast<std::uint8_t>(v >> 8),
            static_cast<std::uint8_t>(v)};
  }
  friend bool operator==(const PdoEntry&, const PdoEntry&) = default;
};

struct PdoConfig {
  bool enabled = true;
  std::uint32_t cob_id = 0;            // 11-bit COB-ID
  std::uint8_t transmission_type = 1;  // 1: synchronous, every SYNC
  std::array<PdoEntry, kMaxPdoEntries> entries{};
  std::uint8_t count = 0;  // number of valid entries

  std::span<const PdoEntry> mapped() const { return {entries.data(), count}; }
  std::uint8_t length_bytes() const;
  // Position of the entry mapping `index`, or -1.
  int find(std::uint16_t index) const;
  // Valid: COB-ID in 0x001..0x7FF, entries of 8/16/32 bits, total at most 64 bits.
  bool is_valid(std::string* error) const;
  friend bool operator==(const PdoConfig&, const PdoConfig&) = default;
};

PdoConfig make_pdo(std::uint32_t cob_id, std::initializer_list<PdoEntry> entries);

// The three PDOs a CSP axis uses.
struct PdoMapping {
  PdoConfig rpdo1;  // host -> drive
  PdoConfig tpdo1;  // drive -> host
  PdoConfig tpdo2;  // drive -> host

  // DESIGN.md: RPDO1 0x200+n = 0x6040 u16, 0x607A i32; TPDO1 0x180+n = 0x6041 u16, 0x6064 i32;
  // TPDO2 0x280+n = 0x60F4 i32.
  static PdoMapping default_for(std::uint8_t node);
  friend bool operator==(const PdoMapping&, const PdoMapping&) = default;
};

// Packs values[i] (the raw value of entries[i], low bits used) into a frame on the PDO's
// COB-ID. values.size() must equal config.count (asserted).
CanFrame pack_pdo(const PdoConfig& config, std::span<const std::uint32_t> values) noexcept;
// Unpacks a frame into values[i] (zero-extended raw values). The payload length must equal
// the mapping's length exactly; `what` names the PDO in the error ("TPDO1").
DecodeStatus unpack_pdo(const PdoConfig& config, const CanFrame& frame,
                        std::span<std::uint32_t> values, std::string_view what) noexcept;

// Sign-extends a raw value of `bits` bits.
std::int32_t sign_extend(std::uint32_t raw, std::uint8_t bits) noexcept;

// ---------------------------------------------------------------------------------------------
// Payloads of the default mapping

struct Rpdo1 {
  std::uint16_t controlword = 0;
  std::int32_t target_counts = 0;
};
struct Tpdo1 {
  std::uint16_t statusword = 0;
  std::int32_t position_counts = 0;
};
struct Tpdo2 {
  std::int32_t following_error_counts = 0;
};

CanFrame encode_rpdo1(std::uint8_t node, const Rpdo1& pdo) noexcept;
CanFrame encode_tpdo1(std::uint8_t node, const Tpdo1& pdo) noexcept;
CanFrame encode_tpdo2(std::uint8_t node, const Tpdo2& pdo) noexcept;
DecodeStatus decode_rpdo1(const CanFrame& frame, std::uint8_t node, Rpdo1& out) noexcept;
DecodeStatus decode_tpdo1(const CanFrame& frame, std::uint8_t node, Tpdo1& out) noexcept;
DecodeStatus decode_tpdo2(const CanFrame& frame, std::uint8_t node, Tpdo2& out) noexcept;

}  // namespace autoshaper::can_io
