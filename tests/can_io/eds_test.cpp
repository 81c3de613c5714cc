// The EDS/DCF parser (CiA 306), and virtual-axis's shipped EDS checked against the objects
// Cia402Drive really serves.
#include "autoshaper/can_io/eds.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "autoshaper/can_io/cia402.hpp"
#include "autoshaper/can_io/cia402_drive.hpp"

namespace autoshaper::can_io {
namespace {

std::string fmt_hex(std::uint16_t index, std::uint8_t sub) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%04X:%02X", index, sub);
  return b;
}

std::string error_of(const std::string& text) {
  try {
    parse_eds(text, "x.eds");
  } catch (const EdsError& e) {
    return e.what();
  }
  return "";
}

TEST(Eds, ParsesObjectsSubIndicesTypesAccessMappingAndDefaults) {
  const EdsFile f = parse_eds(R"(
[DeviceInfo]
VendorName=ACME
VendorNumber=0x0000ABCD
ProductNumber=17
[OptionalObjects]
SupportedObjects=2
1=0x1800
2=0x60F4
[1800]
ParameterName=TPDO1 communication parameter
ObjectType=0x9
SubNumber=2
[1800sub0]
ParameterName=Highest sub-index
DataType=0x0005
AccessType=ro
DefaultValue=2
[1800sub1]
ParameterName=COB-ID
DataType=0x0007
AccessType=rw
DefaultValue=$NODEID+0x180
[60F4]
ParameterName=Following error actual value
ObjectType=0x7
DataType=0x0004
AccessType=ro
PDOMapping=1
)",
                              "acme.eds");
  EXPECT_EQ(f.device.vendor_name, "ACME");
  EXPECT_EQ(f.device.vendor_number, 0xABCDu);
  EXPECT_EQ(f.device.product_number, 17u);
  ASSERT_NE(f.find(0x1800, 1), nullptr);
  EXPECT_EQ(f.find(0x1800, 1)->value(5), 0x185u);
  EXPECT_TRUE(f.find(0x1800, 1)->writable());
  EXPECT_EQ(f.find(0x1800)->object_type, 9);
  const EdsEntry* fe = f.find(0x60F4, 0);
  ASSERT_NE(fe, nullptr);
  EXPECT_TRUE(fe->pdo_mappable);
  EXPECT_EQ(fe->size_bytes(), 4u);
  EXPECT_FALSE(fe->writable());
  EXPECT_EQ(f.find(0x60C2), nullptr);
  EXPECT_FALSE(f.dcf);
}

TEST(Eds, ReadsADcfsParameterValues) {
  const EdsFile f = parse_eds(
      "[DeviceComissioning]\nNodeID=3\n[1017]\nParameterName=Heartbeat\nObjectType=0x7\n"
      "DataType=0x0006\nAccessType=rw\nDefaultValue=0\nParameterValue=100\n",
      "drive.dcf");
  EXPECT_TRUE(f.dcf);
  EXPECT_EQ(f.find(0x1017, 0)->value(3), 100u);
}

TEST(Eds, BadFilesAreRefusedNamingTheLineAndTheField) {
  EXPECT_EQ(error_of("[1000]\nParameterName=Device type\nDataType=0x0007\nAccessType=rx\n"),
            "x.eds:4: [1000] AccessType: 'rx' is not ro, wo, rw, rwr, rww or const");
  EXPECT_EQ(error_of("[OptionalObjects]\nSupportedObjects=1\n1=0x60C2\n"),
            "x.eds:3: [OptionalObjects] 1=0x60C2: no section [60C2] describes it");
  EXPECT_EQ(error_of("[1000]\nParameterName=Device type\nAccessType=ro\n"),
            "x.eds:1: [1000]: datatype is missing");
  EXPECT_EQ(error_of("[1000\n"), "x.eds:1: section header '[1000' lacks ']'");
  EXPECT_EQ(error_of("[1018]\nObjectType=0x9\nSubNumber=2\n[1018sub0]\nDataType=5\nAccessType=ro\n"),
            "x.eds:3: [1018] SubNumber: 2 sub-indices announced, 1 described");
  EXPECT_EQ(error_of("junk\n"), "x.eds:1: 'junk' is neither a [section] nor key=value");
}

// Issue 12 item 1: the EDS virtual-axis ships describes exactly what the drive serves; and so
// does the vendor-like EDS of the variant drive that the VM test brings up from it
// (tests/vcan/host-faults/vendor-eds: CiA 402 default mapping, no 0x60C2, 0x60F4 unmappable).
struct EdsOfDrive {
  const char* name;
  const char* path;
  Cia402DriveOptions drive;
};

class ShippedEds : public ::testing::TestWithParam<EdsOfDrive> {
 protected:
  ShippedEds() : drive(options(), follow_target_plant()) {
    FrameOutbox out{16};
    drive.power_on(std::chrono::seconds(1), out);
  }
  static Cia402DriveOptions options() {
    Cia402DriveOptions d = GetParam().drive;
    d.node = 4;
    return d;
  }
  EdsFile eds = load_eds(GetParam().path);
  Cia402Drive drive;
};

INSTANTIATE_TEST_SUITE_P(
    Drives, ShippedEds,
    ::testing::Values(EdsOfDrive{"VirtualAxis", AUTOSHAPER_VIRTUAL_AXIS_EDS, {}},
                      EdsOfDrive{"Cia402DefaultDrive", AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS,
                                 {.vendor_id = 0x4D2,
                                  .product_code = 0x11,
                                  .cia402_default_mapping = true,
                                  .has_interpolation_period = false,
                                  .following_error_mappable = false}}),
    [](const ::testing::TestParamInfo<EdsOfDrive>& p) { return std::string(p.param.name); });

TEST(Eds, TheCia402DefaultDrivesEdsLacks60C2AndMapsNo60F4) {
  const EdsFile eds = load_eds(AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS);
  EXPECT_EQ(eds.find(0x60C2), nullptr);
  ASSERT_NE(eds.find(0x60F4, 0), nullptr);
  EXPECT_FALSE(eds.find(0x60F4, 0)->pdo_mappable);
  EXPECT_EQ(eds.device.vendor_number, 0x4D2u);
  EXPECT_EQ(eds.find(0x1A00, 0)->value(4), 1u);
  EXPECT_EQ(eds.find(0x1A00, 1)->value(4), 0x60410010u);
}

TEST_P(ShippedEds, EveryObjectTheDriveServesIsDescribed) {
  int served = 0;
  for (unsigned index = 0x1000; index < 0x7000; ++index) {
    for (unsigned sub = 0; sub <= 8; ++sub) {
      std::uint32_t value = 0;
      std::uint8_t size = 0;
      const auto i = static_cast<std::uint16_t>(index);
      const auto s = static_cast<std::uint8_t>(sub);
      if (drive.read_object(i, s, value, size) != 0) continue;
      ++served;
      EXPECT_NE(eds.find(i, s), nullptr) << fmt_hex(i, s) << " is served but not in the EDS";
    }
  }
  EXPECT_GT(served, 50);
}

TEST_P(ShippedEds, EveryDescribedEntryIsServedWithItsSizeAccessAndDefault) {
  for (const auto& [index, object] : eds.objects) {
    for (const auto& [sub, e] : object.entries) {
      std::uint32_t value = 0;
      std::uint8_t size = 0;
      ASSERT_EQ(drive.read_object(index, sub, value, size), 0u) << fmt_hex(index, sub);
      if (e.data_type == kEdsVisibleString) {
        EXPECT_EQ(drive.string_object(index), e.default_value) << fmt_hex(index, sub);
        continue;
      }
      EXPECT_EQ(size, e.size_bytes()) << fmt_hex(index, sub);
      if (!e.writable()) {
        EXPECT_EQ(drive.write_object(index, sub, value, size), sdo_abort::kReadOnly)
            << fmt_hex(index, sub);
      }
      // Communication objects: the defaults after power-on are the EDS's.
      if (index < 0x2000) {
        ASSERT_TRUE(e.value(4).has_value()) << fmt_hex(index, sub);
        EXPECT_EQ(value, *e.value(4)) << fmt_hex(index, sub);
      }
    }
  }
}

TEST_P(ShippedEds, PdoMappableFlagsMatchWhatTheDriveMaps) {
  // PDOs may be remapped only while invalid (COB-ID bit 31).
  ASSERT_EQ(drive.write_object(cia402::kRpdo1Communication, 1, 0x80000204u, 4), 0u);
  ASSERT_EQ(drive.write_object(cia402::kTpdo2Communication, 1, 0x80000284u, 4), 0u);
  ASSERT_EQ(drive.write_object(cia402::kRpdo1Mapping, 0, 0, 1), 0u);
  ASSERT_EQ(drive.write_object(cia402::kTpdo2Mapping, 0, 0, 1), 0u);
  for (const auto& [index, object] : eds.objects) {
    for (const auto& [sub, e] : object.entries) {
      if (e.size_bytes() == 0) continue;
      const PdoEntry entry{index, sub, static_cast<std::uint8_t>(e.size_bytes() * 8)};
      const bool rx = drive.write_object(cia402::kRpdo1Mapping, 1, entry.mapping_value(), 4) == 0;
      const bool tx = drive.write_object(cia402::kTpdo2Mapping, 1, entry.mapping_value(), 4) == 0;
      EXPECT_EQ(rx || tx, e.pdo_mappable) << fmt_hex(index, sub);
    }
  }
}

}  // namespace
}  // namespace autoshaper::can_io
