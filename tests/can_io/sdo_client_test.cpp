// The SDO client against the drive's SDO server, frames moved by hand.
#include "autoshaper/can_io/sdo_client.hpp"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "autoshaper/can_io/cia402_drive.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;
using std::chrono::nanoseconds;

class SdoClientTest : public ::testing::Test {
 protected:
  SdoClientTest() : drive({.node = 3, .initial_position_counts = -42}, follow_target_plant()) {
    drive.power_on(now, to_client);
    to_client.clear();
  }

  // Moves requests to the server and replies back, `drop_requests` requests lost first.
  void exchange() {
    for (const auto& f : to_server.frames()) {
      sent.push_back(f);
      if (drop_requests > 0) {
        --drop_requests;
        continue;
      }
      drive.on_frame(f, now, to_client);
    }
    to_server.clear();
    for (const auto& f : to_client.frames()) {
      CanFrame g = f;
      if (rewrite) rewrite(g);
      client.on_frame(g);
    }
    to_client.clear();
  }

  // Runs until the transfer finishes, advancing time in 10 ms steps.
  void finish() {
    exchange();
    for (int i = 0; i < 100 && client.busy(); ++i) {
      now += 10ms;
      client.poll(now, to_server);
      exchange();
    }
    client.poll(now, to_server);
    exchange();
  }

  nanoseconds now{5s};
  Cia402Drive drive;
  SdoClient client{3, {50ms, 2}};
  FrameOutbox to_server{16};
  FrameOutbox to_client{16};
  std::vector<CanFrame> sent;
  int drop_requests = 0;
  std::function<void(CanFrame&)> rewrite;
};

TEST_F(SdoClientTest, ReadsATwoByteObject) {
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().size, 2);
  EXPECT_EQ(client.result().value, drive.statusword());
}

TEST_F(SdoClientTest, ReadsAFourByteSignedObject) {
  ASSERT_TRUE(client.read(0x6064, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().size, 4);
  EXPECT_EQ(static_cast<std::int32_t>(client.result().value), -42);
}

TEST_F(SdoClientTest, ReadsAOneByteObject) {
  ASSERT_TRUE(client.read(0x60C2, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().size, 1);
  EXPECT_EQ(client.result().value, 2u);
}

TEST_F(SdoClientTest, WritesOneByte) {
  ASSERT_TRUE(client.write(0x6060, 0, 8, 1, now, to_server));
  finish();
  EXPECT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(drive.mode(), 8);
  EXPECT_EQ(drive.mode_display(), 8);
}

TEST_F(SdoClientTest, WritesTwoBytes) {
  ASSERT_TRUE(client.write(0x1017, 0, 250, 2, now, to_server));
  finish();
  EXPECT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(drive.heartbeat_ms(), 250);
}

TEST_F(SdoClientTest, WritesFourBytes) {
  ASSERT_TRUE(client.write(0x607A, 0, static_cast<std::uint32_t>(-1000), 4, now, to_server));
  finish();
  EXPECT_EQ(client.status(), SdoStatus::done);
  std::uint32_t v = 0;
  std::uint8_t size = 0;
  ASSERT_EQ(drive.read_object(0x607A, 0, v, size), 0u);
  EXPECT_EQ(static_cast<std::int32_t>(v), -1000);
}

TEST_F(SdoClientTest, ReportsANonexistentObjectWithItsMeaning) {
  ASSERT_TRUE(client.read(0x2000, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_abort));
  EXPECT_EQ(client.result().abort_code, sdo_abort::kNoObject);
  EXPECT_EQ(describe(client.result(), 3),
            "node 3: SDO read 0x2000:00 aborted by the server: 0x06020000 (object does not exist "
            "in the object dictionary)");
}

TEST_F(SdoClientTest, ReportsAWriteToAReadOnlyObject) {
  ASSERT_TRUE(client.write(0x6041, 0, 0, 2, now, to_server));
  finish();
  EXPECT_EQ(client.result().abort_code, sdo_abort::kReadOnly);
}

TEST_F(SdoClientTest, ReportsANonexistentSubindex) {
  ASSERT_TRUE(client.read(0x60C2, 3, now, to_server));
  finish();
  EXPECT_EQ(client.result().abort_code, sdo_abort::kNoSubindex);
}

TEST_F(SdoClientTest, ReportsAWriteOfTheWrongLength) {
  ASSERT_TRUE(client.write(0x6060, 0, 8, 2, now, to_server));
  finish();
  EXPECT_EQ(client.result().abort_code, sdo_abort::kLengthTooHigh);
  ASSERT_TRUE(client.write(0x607A, 0, 8, 2, now, to_server));
  finish();
  EXPECT_EQ(client.result().abort_code, sdo_abort::kLengthTooLow);
}

TEST_F(SdoClientTest, ReportsAnInvalidMode) {
  ASSERT_TRUE(client.write(0x6060, 0, 1, 1, now, to_server));
  finish();
  EXPECT_EQ(client.result().abort_code, sdo_abort::kInvalidValue);
}

TEST_F(SdoClientTest, RetriesAfterATimeout) {
  drop_requests = 1;
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().attempts, 2u);
}

TEST_F(SdoClientTest, FailsAfterTheLastRetryAndAbortsTheServer) {
  drop_requests = 100;
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_timeout));
  EXPECT_EQ(client.result().attempts, 3u);
  ASSERT_EQ(sent.size(), 4u);  // three requests and the abort
  EXPECT_EQ(sent.back().data[0], 0x80);
  EXPECT_EQ(get_le32(sent.back().data.data() + 4), sdo_abort::kTimeout);
  EXPECT_EQ(describe(client.result(), 3),
            "node 3: SDO read 0x6041:00 timed out: no reply after 3 attempt(s)");
}

// A request resent after a timeout, and the server answers both copies (the first was only
// slow): the second answer comes while the next transfer is pending. It is a late answer to
// the finished transfer, counted as stray; the new transfer goes on. Seen on a flooded vcan.
TEST_F(SdoClientTest, IgnoresALateAnswerToAResentRequestOfThePreviousTransfer) {
  ASSERT_TRUE(client.write(0x6060, 0, 8, 1, now, to_server));
  now += 60ms;
  client.poll(now, to_server);  // timeout: the request goes out again
  ASSERT_EQ(to_server.frames().size(), 2u);
  for (const auto& f : to_server.frames()) drive.on_frame(f, now, to_client);
  to_server.clear();
  ASSERT_EQ(to_client.frames().size(), 2u);  // the server answered both copies
  const CanFrame first = to_client.frames()[0], late = to_client.frames()[1];
  to_client.clear();
  client.on_frame(first);
  ASSERT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().attempts, 2u);

  ASSERT_TRUE(client.write(0x60C2, 1, 1, 1, now, to_server));
  EXPECT_TRUE(client.on_frame(late));
  EXPECT_EQ(client.status(), SdoStatus::pending) << describe(client.result(), 3);
  EXPECT_EQ(client.stray_replies(), 1u);
  // A second answer for 0x6060 was not owed (two requests, two answers): it fails the transfer.
  EXPECT_TRUE(client.on_frame(late));
  EXPECT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_wrong_object));
}

// Issue 12, as the master does it: between two transfers it acknowledges the result. The
// candump: `605#2B17100064000000` twice (resent after 50 ms), `585#6017100000000000` twice,
// the second one after `605#4061600000000000`. acknowledge() must not forget that a late
// answer is owed ("SDO read 0x6061:00 answered for another object 0x1017:00" before).
// The write of 0x1017 resent after 50 ms, both copies answered; the first answer taken and
// acknowledged as the master does. Returns the second, late answer.
CanFrame resend_answer_twice_and_acknowledge(SdoClient& client, Cia402Drive& drive,
                                             FrameOutbox& to_server, FrameOutbox& to_client,
                                             nanoseconds& now) {
  EXPECT_TRUE(client.write(0x1017, 0, 100, 2, now, to_server));
  now += 50ms;
  client.poll(now, to_server);
  EXPECT_EQ(to_server.frames().size(), 2u);
  EXPECT_EQ(to_server.frames()[0].data[0], 0x2B);
  EXPECT_EQ(to_server.frames()[1], to_server.frames()[0]);
  for (const auto& f : to_server.frames()) drive.on_frame(f, now, to_client);
  to_server.clear();
  EXPECT_EQ(to_client.frames().size(), 2u);
  const CanFrame first = to_client.frames()[0], late = to_client.frames()[1];
  EXPECT_EQ(first.id, 0x583u);
  EXPECT_EQ(first.data[0], 0x60);
  to_client.clear();
  client.on_frame(first);
  EXPECT_EQ(client.status(), SdoStatus::done);
  client.acknowledge();  // what Cia402Master::advance() does before its next step
  return late;
}

TEST_F(SdoClientTest, ALateAnswerAfterAcknowledgeIsStillRecognised) {
  const CanFrame late = resend_answer_twice_and_acknowledge(client, drive, to_server, to_client, now);

  ASSERT_TRUE(client.read(0x6061, 0, now, to_server));
  EXPECT_TRUE(client.on_frame(late));
  EXPECT_EQ(client.status(), SdoStatus::pending) << describe(client.result(), 3);
  EXPECT_EQ(client.stray_replies(), 1u);
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done) << describe(client.result(), 3);
  EXPECT_EQ(client.result().index, 0x6061);
}

// A late answer that comes while the client is idle uses up what was owed: one more answer
// of that object during the next transfer is the wrong object again.
TEST_F(SdoClientTest, ALateAnswerWhileIdleIsCountedOnce) {
  const CanFrame late = resend_answer_twice_and_acknowledge(client, drive, to_server, to_client, now);
  EXPECT_TRUE(client.on_frame(late));  // idle: stray
  ASSERT_TRUE(client.read(0x6061, 0, now, to_server));
  client.on_frame(late);
  EXPECT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_wrong_object));
}

TEST_F(SdoClientTest, TakesTheNewTransfersOwnAnswerAfterALateOne) {
  ASSERT_TRUE(client.write(0x6060, 0, 8, 1, now, to_server));
  now += 60ms;
  client.poll(now, to_server);
  for (const auto& f : to_server.frames()) drive.on_frame(f, now, to_client);
  to_server.clear();
  const CanFrame first = to_client.frames()[0], late = to_client.frames()[1];
  to_client.clear();
  client.on_frame(first);
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  client.on_frame(late);
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done) << describe(client.result(), 3);
  EXPECT_FALSE(client.result().write);
  EXPECT_EQ(client.result().index, 0x6041);
  EXPECT_EQ(client.stray_replies(), 1u);
}

// Without a resend there is no late answer to expect: a reply for the previous object while a
// new transfer is pending is still the wrong object.
TEST_F(SdoClientTest, AnAnswerForThePreviousObjectWithoutAResendIsTheWrongObject) {
  ASSERT_TRUE(client.write(0x6060, 0, 8, 1, now, to_server));
  for (const auto& f : to_server.frames()) drive.on_frame(f, now, to_client);
  to_server.clear();
  const CanFrame reply = to_client.frames()[0];
  to_client.clear();
  client.on_frame(reply);
  ASSERT_EQ(client.status(), SdoStatus::done);
  ASSERT_TRUE(client.write(0x60C2, 1, 1, 1, now, to_server));
  client.on_frame(reply);
  EXPECT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_wrong_object));
}

TEST_F(SdoClientTest, RejectsAReplyForAnotherObject) {
  rewrite = [](CanFrame& f) { f.data[3] = 1; };  // subindex 1 instead of 0
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::failed);
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_wrong_object));
  EXPECT_NE(describe(client.result(), 3).find("0x6041:01"), std::string::npos);
}

TEST_F(SdoClientTest, RejectsASegmentReply) {
  rewrite = [](CanFrame& f) { f.data[0] = 0x10; };  // upload segment with toggle bit
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_unexpected_reply));
}

TEST_F(SdoClientTest, RejectsAWriteReplyToARead) {
  rewrite = [](CanFrame& f) { f.data[0] = 0x60; };
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_unexpected_reply));
}

// A segmented upload longer than the client's buffer: refused at once, the server released.
TEST_F(SdoClientTest, RefusesASegmentedUploadLongerThanItsBufferAndReleasesTheServer) {
  rewrite = [](CanFrame& f) {
    f.data[0] = 0x41;
    put_le32(f.data.data() + 4, 1000);
  };
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_abort));
  EXPECT_EQ(client.result().abort_code, sdo_abort::kOutOfMemory);
  ASSERT_FALSE(sent.empty());
  EXPECT_EQ(sent.back().data[0], 0x80);
  EXPECT_EQ(get_le32(sent.back().data.data() + 4), sdo_abort::kOutOfMemory);
}

// Issue 12: names and versions of real drives are longer than 4 bytes.
TEST_F(SdoClientTest, ReadsTheDeviceNameBySegmentedUpload) {
  ASSERT_TRUE(client.read(0x1008, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done) << describe(client.result(), 3);
  EXPECT_TRUE(client.result().segmented);
  EXPECT_EQ(client.text(), "autoshaper virtual axis");
  EXPECT_EQ(describe(client.result(), 3), "node 3: SDO read 0x1008:00 = 23 bytes (segmented)");
  // 0x41 + 23 bytes in 4 segments (7, 7, 7, 2): the toggle alternates, the last has c = 1.
  std::vector<std::uint8_t> requests;
  for (const auto& f : sent) requests.push_back(f.data[0]);
  EXPECT_EQ(requests, (std::vector<std::uint8_t>{0x40, 0x60, 0x70, 0x60, 0x70}));
  ASSERT_TRUE(client.read(0x100A, 0, now, to_server));
  finish();
  EXPECT_EQ(client.text(), "autoshaper 0.1");
}

TEST_F(SdoClientTest, ReadsAnExpeditedValueAsBytesToo) {
  ASSERT_TRUE(client.read(0x1018, 0, now, to_server));
  finish();
  ASSERT_EQ(client.status(), SdoStatus::done);
  EXPECT_EQ(client.result().value, 4u);
  ASSERT_EQ(client.data().size(), 1u);
  EXPECT_FALSE(client.result().segmented);
}

TEST_F(SdoClientTest, AbortsASegmentedUploadWhoseToggleBitIsWrong) {
  ASSERT_TRUE(client.read(0x1008, 0, now, to_server));
  rewrite = [](CanFrame& f) {
    if ((f.data[0] >> 5) == 0) f.data[0] ^= 0x10;  // every upload segment's toggle flipped
  };
  finish();
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_unexpected_reply));
  EXPECT_EQ(sent.back().data[0], 0x80);
  EXPECT_EQ(get_le32(sent.back().data.data() + 4), sdo_abort::kToggleBit);
}

// The drive serves only expedited downloads: a small segmented download server (CiA 301
// 7.2.4.3.3) stands in for a drive that takes a string.
TEST(SdoClientSegmented, WritesMoreThanFourBytesBySegmentedDownload) {
  SdoClient client{7, {50ms, 2}};
  FrameOutbox to_server{16};
  std::vector<std::uint8_t> received, commands;
  std::uint32_t announced = 0;
  nanoseconds now{1s};
  const std::string text = "a longer string, 33 bytes in all!";
  ASSERT_TRUE(client.write_bytes(0x2001, 0,
                                 std::span(reinterpret_cast<const std::uint8_t*>(text.data()),
                                           text.size()),
                                 now, to_server));
  for (int i = 0; i < 50 && client.busy(); ++i) {
    for (const auto& f : to_server.frames()) {
      commands.push_back(f.data[0]);
      CanFrame r;
      r.id = 0x587;
      r.len = 8;
      r.data = {};
      if (f.data[0] == 0x21) {
        announced = get_le32(f.data.data() + 4);
        r.data = {0x60, f.data[1], f.data[2], f.data[3], 0, 0, 0, 0};
      } else {
        const std::size_t k = 7 - ((f.data[0] >> 1) & 7);
        received.insert(received.end(), f.data.begin() + 1, f.data.begin() + 1 + k);
        r.data[0] = static_cast<std::uint8_t>(0x20 | (f.data[0] & 0x10));
      }
      client.on_frame(r);
    }
    to_server.clear();
    now += 1ms;
    client.poll(now, to_server);
  }
  ASSERT_EQ(client.status(), SdoStatus::done) << describe(client.result(), 7);
  EXPECT_EQ(announced, text.size());
  EXPECT_EQ(std::string(received.begin(), received.end()), text);
  // Initiate, then 5 segments: toggles 0,1,0,1,0; the last (5 bytes: n = 2) has c = 1.
  EXPECT_EQ(commands, (std::vector<std::uint8_t>{0x21, 0x00, 0x10, 0x00, 0x10, 0x05}));
  EXPECT_EQ(describe(client.result(), 7),
            "node 7: SDO write 0x2001:00 (33 bytes, segmented) done");
}

TEST_F(SdoClientTest, SendsAnOwedAbortBeforeTheNextRequest) {
  rewrite = [](CanFrame& f) { f.data[3] = 1; };
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  exchange();  // wrong reply: an abort for 0x6041:00 is owed
  ASSERT_EQ(client.status(), SdoStatus::failed);
  rewrite = {};
  ASSERT_TRUE(client.read(0x6064, 0, now, to_server));
  ASSERT_EQ(to_server.size(), 2u);
  EXPECT_EQ(to_server.frames()[0].data[0], 0x80);
  EXPECT_EQ(get_le16(to_server.frames()[0].data.data() + 1), 0x6041);
  EXPECT_EQ(get_le16(to_server.frames()[1].data.data() + 1), 0x6064);
  finish();
  EXPECT_EQ(client.status(), SdoStatus::done);
}

TEST_F(SdoClientTest, RejectsAShortReply) {
  rewrite = [](CanFrame& f) { f.len = 5; };
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_EQ(client.result().error, std::error_code(CanopenErrc::sdo_unexpected_reply));
}

TEST_F(SdoClientTest, ReportsAToggleAbortByName) {
  rewrite = [](CanFrame& f) {
    f.data[0] = 0x80;
    put_le32(f.data.data() + 4, sdo_abort::kToggleBit);
  };
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  finish();
  EXPECT_NE(describe(client.result(), 3).find("toggle bit not alternated"), std::string::npos);
}

TEST_F(SdoClientTest, AllowsOneTransferAtATime) {
  ASSERT_TRUE(client.read(0x6041, 0, now, to_server));
  EXPECT_FALSE(client.read(0x6064, 0, now, to_server));
  EXPECT_FALSE(client.write(0x6060, 0, 8, 1, now, to_server));
  finish();
  EXPECT_EQ(client.result().index, 0x6041);
}

TEST_F(SdoClientTest, CountsStrayReplies) {
  client.on_frame(encode_sdo_download_reply(3, 0x6060, 0));
  EXPECT_EQ(client.stray_replies(), 1u);
  EXPECT_EQ(client.status(), SdoStatus::idle);
}

TEST_F(SdoClientTest, IgnoresOtherNodes) {
  EXPECT_FALSE(client.on_frame(encode_sdo_download_reply(4, 0x6060, 0)));
}

TEST(SdoServer, AbortsASegmentedDownload) {
  Cia402Drive drive({.node = 1}, follow_target_plant());
  FrameOutbox out(8);
  drive.power_on(0ns, out);
  out.clear();
  CanFrame f = encode_sdo_download_request(1, 0x6060, 0, 0, 4);
  f.data[0] = 0x21;  // initiate segmented download
  drive.on_frame(f, 0ns, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.frames()[0].data[0], 0x80);
  EXPECT_EQ(get_le32(out.frames()[0].data.data() + 4), sdo_abort::kInvalidCommand);
}

TEST(SdoServer, AcceptsAWriteWithoutSizeIndicated) {
  Cia402Drive drive({.node = 1}, follow_target_plant());
  FrameOutbox out(8);
  drive.power_on(0ns, out);
  out.clear();
  CanFrame f = encode_sdo_download_request(1, 0x1017, 0, 100, 4);
  f.data[0] = 0x22;
  drive.on_frame(f, 0ns, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out.frames()[0].data[0], 0x60);
  EXPECT_EQ(drive.heartbeat_ms(), 100);
}

}  // namespace
}  // namespace autoshaper::can_io
