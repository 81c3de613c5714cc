#include "autoshaper/can_io/canopen.hpp"

#include <gtest/gtest.h>

#include <string>

namespace autoshaper::can_io {
namespace {

CanFrame frame_of(std::uint32_t id, std::initializer_list<std::uint8_t> bytes) {
  CanFrame f;
  f.id = id;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::size_t i = 0;
  for (auto b : bytes) f.data[i++] = b;
  return f;
}

CanFrame with_len(CanFrame f, std::uint8_t len) {
  f.len = len;
  return f;
}

TEST(CanopenErrors, CategoryHasANameAndMessages) {
  const std::error_code ec = CanopenErrc::sdo_timeout;
  EXPECT_STREQ(ec.category().name(), "canopen");
  EXPECT_EQ(ec.message(), "SDO transfer timed out");
}

TEST(CanopenErrors, WrongLengthMessageNamesCobIdAndLengths) {
  CanFrame f = frame_of(0x181, {1, 2, 3, 4, 5});
  DecodeStatus s;
  s.error = CanopenErrc::wrong_length;
  s.cob_id = f.id;
  s.length = f.len;
  s.expected_min = s.expected_max = 6;
  s.what = "TPDO1";
  EXPECT_EQ(s.message(), "TPDO1 (COB-ID 0x181): payload of 5 bytes, expected 6");
  EXPECT_EQ(s.error_code(), std::error_code(CanopenErrc::wrong_length));
}

TEST(Nmt, RoundTrips) {
  for (auto c : {NmtCommand::start, NmtCommand::stop, NmtCommand::enter_pre_operational,
                 NmtCommand::reset_node, NmtCommand::reset_communication}) {
    const CanFrame f = encode_nmt({c, 5});
    EXPECT_EQ(f.id, 0x000u);
    ASSERT_EQ(f.len, 2);
    NmtMessage m;
    ASSERT_TRUE(decode_nmt(f, m));
    EXPECT_EQ(m.command, c);
    EXPECT_EQ(m.node, 5);
  }
}

TEST(Nmt, CommandBytesAreTheStandardOnes) {
  EXPECT_EQ(encode_nmt({NmtCommand::reset_communication, 0}).data[0], 0x82);
  EXPECT_EQ(encode_nmt({NmtCommand::enter_pre_operational, 0}).data[0], 0x80);
}

TEST(Nmt, RejectsEveryWrongLength) {
  const CanFrame good = encode_nmt({NmtCommand::start, 1});
  for (std::uint8_t len = 0; len <= 8; ++len) {
    if (len == 2) continue;
    NmtMessage m;
    const DecodeStatus s = decode_nmt(with_len(good, len), m);
    EXPECT_EQ(s.error, CanopenErrc::wrong_length) << int(len);
  }
}

TEST(Nmt, RejectsAnUnknownCommand) {
  NmtMessage m;
  EXPECT_EQ(decode_nmt(frame_of(0x000, {0x03, 1}), m).error, CanopenErrc::invalid_command);
}

TEST(Nmt, RejectsAnotherCobId) {
  NmtMessage m;
  EXPECT_EQ(decode_nmt(frame_of(0x001, {0x01, 1}), m).error, CanopenErrc::wrong_cob_id);
}

TEST(Sync, RoundTripsWithoutCounter) {
  const CanFrame f = encode_sync({});
  EXPECT_EQ(f.id, 0x080u);
  EXPECT_EQ(f.len, 0);
  SyncMessage m;
  ASSERT_TRUE(decode_sync(f, m));
  EXPECT_FALSE(m.has_counter);
}

TEST(Sync, RoundTripsWithCounter) {
  const CanFrame f = encode_sync({true, 17});
  EXPECT_EQ(f.len, 1);
  SyncMessage m;
  ASSERT_TRUE(decode_sync(f, m));
  EXPECT_TRUE(m.has_counter);
  EXPECT_EQ(m.counter, 17);
}

TEST(Sync, RejectsEveryWrongLength) {
  for (std::uint8_t len = 2; len <= 8; ++len) {
    SyncMessage m;
    EXPECT_EQ(decode_sync(with_len(encode_sync({}), len), m).error, CanopenErrc::wrong_length);
  }
}

TEST(Emcy, RoundTrips) {
  EmcyMessage in;
  in.node = 3;
  in.error_code = 0x2310;
  in.error_register = 0x03;
  in.vendor = {1, 2, 3, 4, 5};
  const CanFrame f = encode_emcy(in);
  EXPECT_EQ(f.id, 0x083u);
  EXPECT_EQ(f.len, 8);
  EmcyMessage out;
  ASSERT_TRUE(decode_emcy(f, out));
  EXPECT_EQ(out.node, 3);
  EXPECT_EQ(out.error_code, 0x2310);
  EXPECT_EQ(out.error_register, 0x03);
  EXPECT_EQ(out.vendor, in.vendor);
}

TEST(Emcy, RejectsEveryWrongLengthNamingTheCobId) {
  EmcyMessage in;
  in.node = 3;
  for (std::uint8_t len = 0; len < 8; ++len) {
    EmcyMessage out;
    const DecodeStatus s = decode_emcy(with_len(encode_emcy(in), len), out);
    EXPECT_EQ(s.error, CanopenErrc::wrong_length);
    EXPECT_NE(s.message().find("0x083"), std::string::npos) << s.message();
  }
}

TEST(Emcy, RejectsTheSyncCobId) {
  EmcyMessage out;
  EXPECT_EQ(decode_emcy(frame_of(0x080, {0, 0, 0, 0, 0, 0, 0, 0}), out).error,
            CanopenErrc::wrong_cob_id);
}

TEST(Emcy, NamesErrorClasses) {
  EXPECT_EQ(emcy_class_name(0x2310), "current");
  EXPECT_EQ(emcy_class_name(0x0000), "error reset or no error");
  EXPECT_EQ(emcy_class_name(0x8611), "following error");
  // Found by fuzz_canopen: 0xFFxx fell into the 0xFxxx class.
  EXPECT_EQ(emcy_class_name(0xFF00), "device specific");
  EXPECT_EQ(emcy_class_name(0xFF42), "device specific");
  EXPECT_EQ(emcy_class_name(0xF001), "additional functions");
}

TEST(Heartbeat, RoundTripsEveryState) {
  for (auto s :
       {NmtState::boot_up, NmtState::stopped, NmtState::operational, NmtState::pre_operational}) {
    const CanFrame f = encode_heartbeat({9, s});
    EXPECT_EQ(f.id, 0x709u);
    HeartbeatMessage m;
    ASSERT_TRUE(decode_heartbeat(f, m));
    EXPECT_EQ(m.node, 9);
    EXPECT_EQ(m.state, s);
  }
}

TEST(Heartbeat, RejectsEveryWrongLength) {
  for (std::uint8_t len = 0; len <= 8; ++len) {
    if (len == 1) continue;
    HeartbeatMessage m;
    EXPECT_EQ(
        decode_heartbeat(with_len(encode_heartbeat({1, NmtState::operational}), len), m).error,
        CanopenErrc::wrong_length);
  }
}

TEST(Heartbeat, RejectsAnUnknownState) {
  HeartbeatMessage m;
  EXPECT_EQ(decode_heartbeat(frame_of(0x701, {0x06}), m).error, CanopenErrc::invalid_command);
}

TEST(Decoders, RejectExtendedRemoteAndFdFrames) {
  CanFrame f = encode_heartbeat({1, NmtState::operational});
  HeartbeatMessage m;
  CanFrame ext = f;
  ext.extended = true;
  EXPECT_EQ(decode_heartbeat(ext, m).error, CanopenErrc::unsupported_frame);
  CanFrame rtr = f;
  rtr.remote = true;
  EXPECT_EQ(decode_heartbeat(rtr, m).error, CanopenErrc::unsupported_frame);
  CanFrame fd = f;
  fd.fd = true;
  EXPECT_EQ(decode_heartbeat(fd, m).error, CanopenErrc::unsupported_frame);
}

TEST(Sdo, UploadRequestRoundTrips) {
  const CanFrame f = encode_sdo_upload_request(4, 0x6064, 0);
  EXPECT_EQ(f.id, 0x604u);
  EXPECT_EQ(f.data[0], 0x40);
  SdoMessage m;
  ASSERT_TRUE(decode_sdo(f, 4, true, m));
  EXPECT_EQ(m.kind, SdoKind::upload_request);
  EXPECT_EQ(m.index, 0x6064);
  EXPECT_EQ(m.subindex, 0);
}

TEST(Sdo, UploadReplyRoundTripsEverySize) {
  const std::uint8_t commands[] = {0, 0x4F, 0x4B, 0x47, 0x43};
  for (std::uint8_t size = 1; size <= 4; ++size) {
    const CanFrame f = encode_sdo_upload_reply(4, 0x60C2, 2, 0xA1B2C3D4u, size);
    EXPECT_EQ(f.id, 0x584u);
    EXPECT_EQ(f.data[0], commands[size]);
    SdoMessage m;
    ASSERT_TRUE(decode_sdo(f, 4, false, m));
    EXPECT_EQ(m.kind, SdoKind::upload_reply);
    EXPECT_EQ(m.size, size);
    const std::uint32_t mask = size == 4 ? 0xFFFFFFFFu : (1u << (8 * size)) - 1;
    EXPECT_EQ(m.value, 0xA1B2C3D4u & mask);
  }
}

TEST(Sdo, DownloadRequestRoundTripsEverySize) {
  const std::uint8_t commands[] = {0, 0x2F, 0x2B, 0x27, 0x23};
  for (std::uint8_t size = 1; size <= 4; ++size) {
    const CanFrame f = encode_sdo_download_request(2, 0x1017, 0, 0x12345678u, size);
    EXPECT_EQ(f.id, 0x602u);
    EXPECT_EQ(f.data[0], commands[size]);
    SdoMessage m;
    ASSERT_TRUE(decode_sdo(f, 2, true, m));
    EXPECT_EQ(m.kind, SdoKind::download_request);
    EXPECT_EQ(m.size, size);
    EXPECT_EQ(m.index, 0x1017);
  }
}

// Found by fuzz_canopen: the bytes past the indicated size were taken into the value.
TEST(Sdo, DownloadRequestIgnoresBytesPastTheIndicatedSize) {
  CanFrame f = encode_sdo_download_request(2, 0x6060, 0, 0x08, 1);
  f.data[5] = 0x5A;  // undefined bytes a client left in the frame
  f.data[7] = 0xFF;
  SdoMessage m;
  ASSERT_TRUE(decode_sdo(f, 2, true, m));
  EXPECT_EQ(m.size, 1);
  EXPECT_EQ(m.value, 0x08u);
}

TEST(Sdo, DownloadReplyRoundTrips) {
  const CanFrame f = encode_sdo_download_reply(2, 0x6060, 0);
  EXPECT_EQ(f.data[0], 0x60);
  SdoMessage m;
  ASSERT_TRUE(decode_sdo(f, 2, false, m));
  EXPECT_EQ(m.kind, SdoKind::download_reply);
  EXPECT_EQ(m.index, 0x6060);
}

TEST(Sdo, AbortRoundTripsInBothDirections) {
  for (bool to_server : {true, false}) {
    const CanFrame f = encode_sdo_abort(7, to_server, 0x6041, 0, sdo_abort::kReadOnly);
    EXPECT_EQ(f.id, to_server ? 0x607u : 0x587u);
    SdoMessage m;
    ASSERT_TRUE(decode_sdo(f, 7, to_server, m));
    EXPECT_EQ(m.kind, SdoKind::abort);
    EXPECT_EQ(m.value, 0x06010002u);
  }
}

TEST(Sdo, RejectsEveryLengthButEight) {
  const CanFrame good = encode_sdo_upload_request(1, 0x6041, 0);
  for (std::uint8_t len = 0; len < 8; ++len) {
    SdoMessage m;
    const DecodeStatus s = decode_sdo(with_len(good, len), 1, true, m);
    EXPECT_EQ(s.error, CanopenErrc::wrong_length);
  }
}

TEST(Sdo, RejectsAReplyOnTheRequestCobId) {
  SdoMessage m;
  EXPECT_EQ(decode_sdo(encode_sdo_upload_request(1, 0x6041, 0), 1, false, m).error,
            CanopenErrc::wrong_cob_id);
}

TEST(Sdo, ClassifiesSegmentedAndSegmentReplies) {
  SdoMessage m;
  ASSERT_TRUE(decode_sdo(frame_of(0x581, {0x41, 0x08, 0x10, 0, 20, 0, 0, 0}), 1, false, m));
  EXPECT_EQ(m.kind, SdoKind::upload_segmented);
  ASSERT_TRUE(decode_sdo(frame_of(0x581, {0x10, 1, 2, 3, 4, 5, 6, 7}), 1, false, m));
  EXPECT_EQ(m.kind, SdoKind::segment);
}

TEST(Sdo, NamesCommonAbortCodes) {
  EXPECT_EQ(sdo_abort_name(0x06020000), "object does not exist in the object dictionary");
  EXPECT_EQ(sdo_abort_name(0x06010002), "attempt to write a read-only object");
  EXPECT_EQ(sdo_abort_name(0x05040000), "SDO protocol timed out");
  EXPECT_EQ(sdo_abort_name(0x12345678), "unknown abort code");
}

TEST(FrameOutbox, RefusesAndCountsBeyondCapacity) {
  FrameOutbox box(2);
  EXPECT_TRUE(box.push(encode_sync({})));
  EXPECT_TRUE(box.push(encode_sync({})));
  EXPECT_FALSE(box.push(encode_sync({})));
  EXPECT_EQ(box.size(), 2u);
  EXPECT_EQ(box.overflows(), 1u);
}

}  // namespace
}  // namespace autoshaper::can_io
