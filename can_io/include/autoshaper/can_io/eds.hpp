// EDS and DCF files (CiA 306): a drive's object dictionary as its vendor describes it. The
// parser reads the INI form: [DeviceInfo] (vendor, product, ...), the object lists
// ([MandatoryObjects], [OptionalObjects], [ManufacturerObjects]), one section per object
// ([1018]) and per sub-index ([1018sub2]) with ParameterName, ObjectType, DataType,
// AccessType, DefaultValue, PDOMapping; and a DCF's ParameterValue. Bad input throws
// EdsError naming the file, the line and the field.
//
//   const EdsFile eds = load_eds("drive.eds");
//   if (const EdsEntry* e = eds.find(0x60F4, 0); e && e->pdo_mappable) { ... }
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace autoshaper::can_io {

class EdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class EdsAccess : std::uint8_t { ro, wo, rw, rwr, rww, constant };

// CiA 301 data types the parser knows by size (others: size 0).
inline constexpr std::uint16_t kEdsBoolean = 0x0001, kEdsInteger8 = 0x0002,
                               kEdsInteger16 = 0x0003, kEdsInteger32 = 0x0004,
                               kEdsUnsigned8 = 0x0005, kEdsUnsigned16 = 0x0006,
                               kEdsUnsigned32 = 0x0007, kEdsVisibleString = 0x0009,
                               kEdsDomain = 0x000F;

struct EdsEntry {
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::string name;
  std::uint16_t data_type = 0;
  EdsAccess access = EdsAccess::ro;
  bool pdo_mappable = false;
  std::string default_value;                   // as written, e.g. "$NODEID+0x180"
  std::optional<std::string> parameter_value;  // DCF
  int line = 0;                                // of its section header

  bool readable() const { return access != EdsAccess::wo; }
  bool writable() const {
    return access == EdsAccess::wo || access == EdsAccess::rw || access == EdsAccess::rwr ||
           access == EdsAccess::rww;
  }
  // Bytes of the data type (0: a string, a domain or a type the parser does not size).
  unsigned size_bytes() const;
  // DCF value if any, else the default, with $NODEID resolved; empty when there is none or it
  // is not a number.
  std::optional<std::uint32_t> value(std::uint8_t node) const;
};

struct EdsObject {
  std::uint16_t index = 0;
  std::string name;
  std::uint8_t object_type = 7;  // 7 VAR, 8 ARRAY, 9 RECORD
  std::map<std::uint8_t, EdsEntry> entries;  // VAR: sub-index 0 only
  int line = 0;
};

struct EdsDeviceInfo {
  std::string vendor_name, product_name;
  std::optional<std::uint32_t> vendor_number, product_number, revision_number;
};

struct EdsFile {
  std::string name;  // the file, for messages
  EdsDeviceInfo device;
  std::map<std::uint16_t, EdsObject> objects;
  bool dcf = false;  // had [DeviceComissioning] or any ParameterValue

  const EdsObject* find(std::uint16_t index) const;
  const EdsEntry* find(std::uint16_t index, std::uint8_t subindex) const;
};

// `name` is what messages call the text ("drive.eds").
EdsFile parse_eds(std::string_view text, const std::string& name);
EdsFile load_eds(const std::string& path);

}  // namespace autoshaper::can_io
