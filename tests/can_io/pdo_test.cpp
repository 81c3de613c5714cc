#include "autoshaper/can_io/pdo.hpp"

#include <gtest/gtest.h>

#include "autoshaper/can_io/cia402.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

CanFrame with_len(CanFrame f, std::uint8_t len) {
  f.len = len;
  return f;
}

TEST(PdoMapping, DefaultMatchesTheDesign) {
  const PdoMapping m = PdoMapping::default_for(5);
  EXPECT_EQ(m.rpdo1.cob_id, 0x205u);
  EXPECT_EQ(m.tpdo1.cob_id, 0x185u);
  EXPECT_EQ(m.tpdo2.cob_id, 0x285u);
  EXPECT_EQ(m.rpdo1.length_bytes(), 6);
  EXPECT_EQ(m.tpdo1.length_bytes(), 6);
  EXPECT_EQ(m.tpdo2.length_bytes(), 4);
  EXPECT_EQ(m.rpdo1.entries[0].mapping_value(), 0x60400010u);
  EXPECT_EQ(m.rpdo1.entries[1].mapping_value(), 0x607A0020u);
}

TEST(Rpdo1, RoundTripsLittleEndian) {
  const CanFrame f = encode_rpdo1(2, {0x000F, -123456});
  EXPECT_EQ(f.id, 0x202u);
  ASSERT_EQ(f.len, 6);
  EXPECT_EQ(f.data[0], 0x0F);
  EXPECT_EQ(f.data[1], 0x00);
  EXPECT_EQ(f.data[2], 0xC0);  // -123456 = 0xFFFE1DC0
  EXPECT_EQ(f.data[5], 0xFF);
  Rpdo1 out;
  ASSERT_TRUE(decode_rpdo1(f, 2, out));
  EXPECT_EQ(out.controlword, 0x000F);
  EXPECT_EQ(out.target_counts, -123456);
}

TEST(Tpdo1, RoundTrips) {
  Tpdo1 out;
  ASSERT_TRUE(decode_tpdo1(encode_tpdo1(3, {0x0237, 2147483647}), 3, out));
  EXPECT_EQ(out.statusword, 0x0237);
  EXPECT_EQ(out.position_counts, 2147483647);
}

TEST(Tpdo2, RoundTrips) {
  Tpdo2 out;
  ASSERT_TRUE(decode_tpdo2(encode_tpdo2(3, {-7}), 3, out));
  EXPECT_EQ(out.following_error_counts, -7);
}

TEST(Rpdo1, RejectsEveryWrongLength) {
  for (std::uint8_t len = 0; len <= 8; ++len) {
    if (len == 6) continue;
    Rpdo1 out;
    const DecodeStatus s = decode_rpdo1(with_len(encode_rpdo1(2, {}), len), 2, out);
    EXPECT_EQ(s.error, CanopenErrc::wrong_length);
    EXPECT_EQ(s.expected_min, 6);
  }
}

TEST(Tpdo1, RejectsEveryWrongLengthWithAMessage) {
  for (std::uint8_t len = 0; len <= 8; ++len) {
    if (len == 6) continue;
    Tpdo1 out;
    const DecodeStatus s = decode_tpdo1(with_len(encode_tpdo1(1, {}), len), 1, out);
    EXPECT_EQ(s.error, CanopenErrc::wrong_length);
    EXPECT_EQ(s.message(),
              "TPDO1 (COB-ID 0x181): payload of " + std::to_string(len) + " bytes, expected 6");
  }
}

TEST(Tpdo2, RejectsEveryWrongLength) {
  for (std::uint8_t len = 0; len <= 8; ++len) {
    if (len == 4) continue;
    Tpdo2 out;
    EXPECT_EQ(decode_tpdo2(with_len(encode_tpdo2(1, {}), len), 1, out).error,
              CanopenErrc::wrong_length);
  }
}

TEST(Tpdo1, RejectsAnotherNode) {
  Tpdo1 out;
  EXPECT_EQ(decode_tpdo1(encode_tpdo1(1, {}), 2, out).error, CanopenErrc::wrong_cob_id);
}

TEST(PdoConfig, PacksMixedSizes) {
  const PdoConfig c = make_pdo(0x3A0, {{0x6061, 0, 8}, {0x6041, 0, 16}, {0x606C, 0, 32}});
  EXPECT_EQ(c.length_bytes(), 7);
  const std::uint32_t in[3] = {0xF8, 0x1234, 0x80000001u};
  const CanFrame f = pack_pdo(c, in);
  EXPECT_EQ(f.len, 7);
  std::uint32_t out[3] = {};
  ASSERT_TRUE(unpack_pdo(c, f, out, "TPDO"));
  EXPECT_EQ(out[0], 0xF8u);
  EXPECT_EQ(out[1], 0x1234u);
  EXPECT_EQ(out[2], 0x80000001u);
  EXPECT_EQ(sign_extend(out[0], 8), -8);
}

TEST(PdoConfig, RejectsOddBitSizes) {
  std::string error;
  EXPECT_FALSE(make_pdo(0x181, {{0x6041, 0, 12}}).is_valid(&error));
  EXPECT_NE(error.find("12 bits"), std::string::npos) << error;
}

TEST(PdoConfig, RejectsMoreThan64Bits) {
  std::string error;
  EXPECT_FALSE(
      make_pdo(0x181, {{0x6064, 0, 32}, {0x60F4, 0, 32}, {0x6041, 0, 16}}).is_valid(&error));
  EXPECT_NE(error.find("64"), std::string::npos) << error;
}

TEST(PdoConfig, RejectsCobIdZero) {
  EXPECT_FALSE(make_pdo(0, {{0x6041, 0, 16}}).is_valid(nullptr));
}

TEST(PdoConfig, DefaultIsValid) {
  const PdoMapping m = PdoMapping::default_for(1);
  EXPECT_TRUE(m.rpdo1.is_valid(nullptr));
  EXPECT_TRUE(m.tpdo1.is_valid(nullptr));
  EXPECT_TRUE(m.tpdo2.is_valid(nullptr));
}

TEST(Statusword, DecodesEveryStateIgnoringOtherBits) {
  EXPECT_EQ(decode_statusword(0x0000), Cia402State::not_ready_to_switch_on);
  EXPECT_EQ(decode_statusword(0x0250), Cia402State::switch_on_disabled);
  EXPECT_EQ(decode_statusword(0x0231), Cia402State::ready_to_switch_on);
  EXPECT_EQ(decode_statusword(0x0233), Cia402State::switched_on);
  EXPECT_EQ(decode_statusword(0x1637), Cia402State::operation_enabled);
  EXPECT_EQ(decode_statusword(0x0217), Cia402State::quick_stop_active);
  EXPECT_EQ(decode_statusword(0x021F), Cia402State::fault_reaction_active);
  EXPECT_EQ(decode_statusword(0x0218), Cia402State::fault);
}

TEST(Statusword, PatternsDecodeToTheirState) {
  for (auto s :
       {Cia402State::not_ready_to_switch_on, Cia402State::switch_on_disabled,
        Cia402State::ready_to_switch_on, Cia402State::switched_on, Cia402State::operation_enabled,
        Cia402State::quick_stop_active, Cia402State::fault_reaction_active, Cia402State::fault}) {
    EXPECT_EQ(decode_statusword(statusword_pattern(s)), s) << to_string(s);
  }
}

TEST(Controlword, DecodesTheCommands) {
  EXPECT_EQ(decode_controlword(0x06), Cia402Command::shutdown);
  EXPECT_EQ(decode_controlword(0x07), Cia402Command::switch_on);
  EXPECT_EQ(decode_controlword(0x0F), Cia402Command::enable_operation);
  EXPECT_EQ(decode_controlword(0x02), Cia402Command::quick_stop);
  EXPECT_EQ(decode_controlword(0x0B), Cia402Command::quick_stop);
  EXPECT_EQ(decode_controlword(0x00), Cia402Command::disable_voltage);
  EXPECT_EQ(decode_controlword(0x0D), Cia402Command::disable_voltage);
}

TEST(InterpolationPeriod, RepresentsCommonPeriods) {
  InterpolationPeriod p;
  ASSERT_TRUE(to_interpolation_period(1ms, p));
  EXPECT_EQ(p.value, 1);
  EXPECT_EQ(p.index, -3);
  ASSERT_TRUE(to_interpolation_period(2500us, p));
  EXPECT_EQ(p.value, 25);
  EXPECT_EQ(p.index, -4);
  ASSERT_TRUE(to_interpolation_period(250us, p));
  EXPECT_EQ(p.value, 25);  // the largest unit: 25 x 10^-5 s
  EXPECT_EQ(p.index, -5);
  EXPECT_EQ(p.period(), 250us);
}

TEST(InterpolationPeriod, RejectsUnrepresentablePeriods) {
  InterpolationPeriod p;
  EXPECT_FALSE(to_interpolation_period(1234567ns, p));
  EXPECT_FALSE(to_interpolation_period(0ns, p));
  EXPECT_FALSE(to_interpolation_period(300s, p));
}

}  // namespace
}  // namespace autoshaper::can_io
