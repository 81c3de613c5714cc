#include <gtest/gtest.h>

#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/channel.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/frame.hpp"

namespace autoshaper::can_io {
namespace {

CanFrame standard(std::uint32_t id, std::initializer_list<std::uint8_t> bytes) {
  CanFrame f;
  f.id = id;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::copy(bytes.begin(), bytes.end(), f.data.begin());
  return f;
}

TEST(CanFrame, EqualityIgnoresBytesPastTheLength) {
  CanFrame a = standard(0x181, {1, 2});
  CanFrame b = a;
  b.data[5] = 0xEE;
  EXPECT_EQ(a, b);
  b.data[1] = 3;
  EXPECT_NE(a, b);
}

TEST(CanFrame, EqualityComparesKindAndFdFlagsButNotTheFdfBit) {
  CanFrame a = standard(0x123, {1});
  CanFrame b = a;
  b.extended = true;
  EXPECT_NE(a, b);
  a.fd = b.fd = true;
  b.extended = false;
  a.fd_flags = kFdBitRateSwitch;
  b.fd_flags = kFdBitRateSwitch | 0x04;  // CANFD_FDF as newer candump writes it
  EXPECT_EQ(a, b);
  b.fd_flags = 0;
  EXPECT_NE(a, b);
}

TEST(CanFrame, SocketcanIdCarriesTheFlagBits) {
  CanFrame f = standard(0x7FF, {});
  EXPECT_EQ(socketcan_id(f), 0x7FFu);
  f.remote = true;
  EXPECT_EQ(socketcan_id(f), 0x7FFu | kRemoteFlag);
  f.remote = false;
  f.extended = true;
  f.id = 0x1ABCDEF0;
  EXPECT_EQ(socketcan_id(f), 0x1ABCDEF0u | kExtendedFlag);
  CanFrame e = make_error_frame(error_class::kBusOff);
  EXPECT_EQ(socketcan_id(e), kErrorFlag | 0x40u);
}

TEST(CanFrame, FdLengthTable) {
  EXPECT_TRUE(is_fd_length(12));
  EXPECT_FALSE(is_fd_length(13));
  EXPECT_EQ(fd_dlc_to_len(9), 12);
  EXPECT_EQ(fd_dlc_to_len(15), 64);
  EXPECT_EQ(fd_len_to_dlc(13), 10);  // rounds up to 16
  EXPECT_EQ(fd_len_to_dlc(64), 15);
  for (std::uint8_t dlc = 0; dlc < 16; ++dlc) EXPECT_EQ(fd_len_to_dlc(fd_dlc_to_len(dlc)), dlc);
}

TEST(CanFrame, FrameProblemNamesWhatIsWrong) {
  EXPECT_EQ(frame_problem(standard(0x7FF, {1, 2, 3})), nullptr);
  EXPECT_STREQ(frame_problem(standard(0x800, {})), "standard identifier exceeds 11 bits");
  CanFrame f = standard(0x100, {});
  f.len = 9;
  EXPECT_STREQ(frame_problem(f), "classic CAN payload exceeds 8 bytes");
  f.fd = true;
  EXPECT_EQ(frame_problem(f), nullptr);  // 9 bytes: the kernel takes it, a controller pads it
  f.len = 65;
  EXPECT_STREQ(frame_problem(f), "CAN FD payload exceeds 64 bytes");
  f.len = 12;
  EXPECT_EQ(frame_problem(f), nullptr);
  f.remote = true;
  EXPECT_STREQ(frame_problem(f), "CAN FD has no remote frames");
  CanFrame r = standard(0x100, {1, 2, 3, 4, 5, 6, 7, 8});
  r.raw_dlc = 12;
  EXPECT_EQ(frame_problem(r), nullptr);
  r.len = 7;
  EXPECT_NE(frame_problem(r), nullptr);
  CanFrame x = standard(0x1FFFFFFF, {});
  x.extended = true;
  EXPECT_EQ(frame_problem(x), nullptr);
  x.id = 0x20000000;
  EXPECT_STREQ(frame_problem(x), "extended identifier exceeds 29 bits");
}

TEST(CanFilter, ExactStandardIdPassesOnlyThatDataFrame) {
  const CanFilter filters[] = {exact_standard_id(0x181)};
  EXPECT_TRUE(filters_accept(filters, standard(0x181, {1})));
  EXPECT_FALSE(filters_accept(filters, standard(0x182, {1})));
  CanFrame rtr = standard(0x181, {});
  rtr.remote = true;
  EXPECT_FALSE(filters_accept(filters, rtr));
  CanFrame ext = standard(0x181, {});
  ext.extended = true;
  EXPECT_FALSE(filters_accept(filters, ext));
}

TEST(CanFilter, MaskInvertAndJoinFollowSocketCan) {
  // All TPDO1s (0x181..0x1FF) by mask.
  const CanFilter tpdo1[] = {standard_id_mask(0x180, 0x780)};
  EXPECT_TRUE(filters_accept(tpdo1, standard(0x185, {})));
  EXPECT_FALSE(filters_accept(tpdo1, standard(0x285, {})));

  CanFilter not_sync = exact_standard_id(0x080);
  not_sync.invert = true;
  const CanFilter inv[] = {not_sync};
  EXPECT_FALSE(filters_accept(inv, standard(0x080, {})));
  EXPECT_TRUE(filters_accept(inv, standard(0x081, {})));

  // OR of two filters, or AND when joined.
  const CanFilter two[] = {standard_id_mask(0x180, 0x780), not_sync};
  EXPECT_TRUE(filters_accept(two, standard(0x700, {})));
  EXPECT_FALSE(filters_accept(two, standard(0x700, {}), /*join=*/true));
  EXPECT_TRUE(filters_accept(two, standard(0x181, {}), /*join=*/true));

  EXPECT_FALSE(filters_accept({}, standard(0x181, {})));
  const CanFilter all[] = {kAcceptAll};
  EXPECT_TRUE(filters_accept(all, standard(0x000, {})));
}

TEST(BusError, DecodesBusOffPassiveActiveAndRestarted) {
  EXPECT_EQ(decode_error_frame(make_error_frame(error_class::kBusOff)).state, BusState::bus_off);
  const auto passive =
      decode_error_frame(make_error_frame(error_class::kController, controller_flag::kTxPassive));
  EXPECT_EQ(passive.state, BusState::error_passive);
  EXPECT_TRUE(passive.has(error_class::kController));
  const auto warning =
      decode_error_frame(make_error_frame(error_class::kController, controller_flag::kRxWarning));
  EXPECT_EQ(warning.state, BusState::error_warning);
  const auto active =
      decode_error_frame(make_error_frame(error_class::kController, controller_flag::kActive));
  EXPECT_EQ(active.state, BusState::error_active);
  const auto restarted = decode_error_frame(make_error_frame(error_class::kRestarted));
  EXPECT_TRUE(restarted.restarted());
  EXPECT_EQ(restarted.state, BusState::error_active);
  const auto overflow =
      decode_error_frame(make_error_frame(error_class::kController, controller_flag::kRxOverflow));
  EXPECT_TRUE(overflow.overflow());
  EXPECT_FALSE(overflow.state.has_value());
}

TEST(BusError, DecodesDetailBytesAndCounters) {
  CanFrame f = make_error_frame(error_class::kProtocol | error_class::kCounters |
                                error_class::kLostArbitration);
  f.data[0] = 5;
  f.data[2] = 0x04;
  f.data[3] = 0x0A;
  f.data[6] = 130;
  f.data[7] = 7;
  const auto e = decode_error_frame(f);
  EXPECT_EQ(e.lost_arbitration_bit, 5);
  EXPECT_EQ(e.protocol_type, 0x04);
  EXPECT_EQ(e.protocol_location, 0x0A);
  EXPECT_EQ(e.tx_error_count, 130);
  EXPECT_EQ(e.rx_error_count, 7);
  EXPECT_EQ(describe(e),
            "lost-arbitration{at bit 5},protocol-violation{type 0x04, location 0x0A},"
            "error-counter-tx-rx{130}{7}");
}

TEST(BusError, DescribesLikeCanUtils) {
  const auto e = decode_error_frame(
      make_error_frame(error_class::kBusOff | error_class::kController,
                       controller_flag::kRxPassive | controller_flag::kTxPassive));
  EXPECT_EQ(describe(e), "controller-problem{rx-error-passive,tx-error-passive},bus-off");
  EXPECT_EQ(e.state, BusState::bus_off);
  EXPECT_STREQ(to_string(BusState::error_passive), "error-passive");
  EXPECT_EQ(describe(decode_error_frame(standard(0x100, {}))), "no error");
}

TEST(CanErrors, CategoryAndBusyClassification) {
  const std::error_code ec = CanErrc::fd_not_supported;
  EXPECT_STREQ(ec.category().name(), "can_io");
  EXPECT_NE(ec.message().find("MTU 16"), std::string::npos);
  EXPECT_TRUE(is_busy(std::make_error_code(std::errc::no_buffer_space)));
  EXPECT_TRUE(is_busy(std::make_error_code(std::errc::operation_would_block)));
  EXPECT_FALSE(is_busy(std::make_error_code(std::errc::network_down)));
  EXPECT_FALSE(is_busy(ec));
}

}  // namespace
}  // namespace autoshaper::can_io
