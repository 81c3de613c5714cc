#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <sstream>
#include <streambuf>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/candump.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

CandumpRecord parse_line(const std::string& line) {
  CandumpRecord r;
  std::string error;
  EXPECT_TRUE(parse_candump_line(line, r, &error)) << line << ": " << error;
  return r;
}

std::string parse_error(const std::string& line) {
  CandumpRecord r;
  std::string error;
  EXPECT_FALSE(parse_candump_line(line, r, &error)) << "accepted: " << line;
  return error;
}

std::string fmt_nibble_text(int nibble) {
  return std::string("123##") + "0123456789ABCDEF"[nibble] + "112233445566778899AABBCC";
}

std::vector<std::uint8_t> bytes(const CanFrame& f) {
  return {f.data.begin(), f.data.begin() + f.len};
}

TEST(FrameText, StandardExtendedAndEmpty) {
  CanFrame f = parse_frame_text("123#11223344");
  EXPECT_EQ(f.id, 0x123u);
  EXPECT_FALSE(f.extended);
  EXPECT_EQ(bytes(f), (std::vector<std::uint8_t>{0x11, 0x22, 0x33, 0x44}));
  f = parse_frame_text("1F334455#aabb");  // lower case as cansend takes it
  EXPECT_TRUE(f.extended);
  EXPECT_EQ(f.id, 0x1F334455u);
  EXPECT_EQ(bytes(f), (std::vector<std::uint8_t>{0xAA, 0xBB}));
  f = parse_frame_text("080#");
  EXPECT_EQ(f.id, 0x080u);
  EXPECT_EQ(f.len, 0);
  f = parse_frame_text("00000080#");  // 8 digits is extended even when the value is small
  EXPECT_TRUE(f.extended);
}

TEST(FrameText, RemoteFramesWithAndWithoutLength) {
  CanFrame f = parse_frame_text("123#R");
  EXPECT_TRUE(f.remote);
  EXPECT_EQ(f.len, 0);
  f = parse_frame_text("123#r7");
  EXPECT_TRUE(f.remote);
  EXPECT_EQ(f.len, 7);
  f = parse_frame_text("1F334455#R8_E");
  EXPECT_TRUE(f.remote && f.extended);
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.raw_dlc, 14);
}

TEST(FrameText, FdFramesTakeAnyFlagsNibble) {
  for (int nibble = 0; nibble < 16; ++nibble) {
    const std::string text = fmt_nibble_text(nibble);
    CanFrame f = parse_frame_text(text);
    EXPECT_TRUE(f.fd) << text;
    EXPECT_EQ(f.fd_flags, nibble) << text;
    EXPECT_EQ(f.len, 12) << text;
    EXPECT_EQ(format_frame_text(f), text);  // the nibble survives a round trip
  }
  CanFrame f = parse_frame_text("123##5");
  EXPECT_TRUE(f.fd);
  EXPECT_EQ(f.fd_flags & kFdBitRateSwitch, kFdBitRateSwitch);
  EXPECT_EQ(f.len, 0);
  std::string big = "1F334455##1";
  for (int i = 0; i < 64; ++i) big += "A5";
  f = parse_frame_text(big);
  EXPECT_EQ(f.len, 64);
  EXPECT_TRUE(f.extended);
}

TEST(FrameText, ErrorFramesCarryTheClassBits) {
  CanFrame f = parse_frame_text("20000044#0010000000000000");
  EXPECT_TRUE(f.error);
  EXPECT_FALSE(f.extended);
  EXPECT_EQ(f.id, 0x44u);
  const auto e = decode_error_frame(f);
  EXPECT_TRUE(e.bus_off());
  EXPECT_EQ(e.controller_flags, 0x10);
  EXPECT_EQ(format_frame_text(f), "20000044#0010000000000000");
}

TEST(FrameText, DotsBetweenBytesAndRawDlc) {
  CanFrame f = parse_frame_text("5AA#11.2233.44");
  EXPECT_EQ(bytes(f), (std::vector<std::uint8_t>{0x11, 0x22, 0x33, 0x44}));
  f = parse_frame_text("123##1.11.22");  // candump -l -S style
  EXPECT_EQ(bytes(f), (std::vector<std::uint8_t>{0x11, 0x22}));
  f = parse_frame_text("123#1122334455667788_9");
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.raw_dlc, 9);
  EXPECT_EQ(format_frame_text(f), "123#1122334455667788_9");
  f = parse_frame_text("123#11.22.33.44.55.66.77.88_f");
  EXPECT_EQ(f.raw_dlc, 15);
}

TEST(FrameText, MalformedTextSaysWhatIsWrong) {
  const std::pair<const char*, const char*> cases[] = {
      {"", "empty frame text"},
      {"12311", "missing '#'"},
      {"12#11", "identifier '12' has 2 hex digits"},
      {"1234#11", "identifier '1234' has 4 hex digits"},
      {"12G#11", "invalid hex digit 'G' in identifier '12G'"},
      {"800#11", "standard identifier 0x800 exceeds 0x7FF"},
      {"40000000#", "extended identifier 0x40000000 exceeds 29 bits"},
      {"60000040#", "error frame identifier 0x60000040 has bits 30-31 set"},
      {"123#112", "odd number of hex digits in data"},
      {"123#1.22", "odd number of hex digits in data"},
      {"123#11..22", "two '.' in a row"},
      {"123#11x2", "invalid character 'x' in data"},
      {"123#112233445566778899", "more than 8 data bytes in a classic frame"},
      {"123#R9", "remote frame length '9' must be one digit 0..8"},
      {"123#R7_9", "raw DLC '_9' needs remote length 8"},
      {"123#R8x", "unexpected 'x' after remote frame length"},
      {"123##", "missing FD flags nibble"},
      {"123##G11", "invalid FD flags nibble 'G'"},
      {"123#11223344_9", "raw DLC '_9' needs exactly 8 data bytes, found 4"},
      {"123#1122334455667788_8", "must be a single hex digit 9..F"},
      {"123#1122334455667788_99", "must be a single hex digit 9..F"},
      {"123##11122334455667788_9", "only allowed on classic data frames"},
      {"20000040#R", "an error frame cannot be a remote request"},
      {"20000040##1", "an error frame cannot be a CAN FD frame"},
  };
  for (const auto& [text, expected] : cases) {
    CanFrame f;
    std::string error;
    EXPECT_FALSE(parse_frame_text(text, f, &error)) << "accepted '" << text << "'";
    EXPECT_NE(error.find(expected), std::string::npos)
        << "'" << text << "' gave \"" << error << "\", expected \"" << expected << "\"";
  }
  std::string too_long = "123##1";
  for (int i = 0; i < 65; ++i) too_long += "00";
  EXPECT_NE(parse_error("(1.000000) can0 " + too_long).find("more than 64 data bytes"),
            std::string::npos);
  EXPECT_THROW(parse_frame_text("123#1"), std::invalid_argument);
}

// Random text from the characters frames are made of: never crashes, and whatever parses
// formats back to text that parses to the same frame.
TEST(FrameText, RandomTextParsesConsistentlyOrFailsWithAMessage) {
  std::mt19937 rng(11);
  constexpr std::string_view kAlphabet = "0123456789ABCDEFabcdef#R._ x2";
  int accepted = 0;
  for (int i = 0; i < 200000; ++i) {
    std::string text;
    const std::size_t len = rng() % 24;
    for (std::size_t k = 0; k < len; ++k) text += kAlphabet[rng() % kAlphabet.size()];
    if (i % 3 == 0) text.insert(0, (i % 2) ? "123#" : "1F334455#");
    CanFrame f;
    std::string error;
    if (!parse_frame_text(text, f, &error)) {
      ASSERT_FALSE(error.empty()) << text;
      continue;
    }
    ++accepted;
    ASSERT_EQ(frame_problem(f), nullptr) << text;
    const std::string canonical = format_frame_text(f);
    CanFrame again;
    ASSERT_TRUE(parse_frame_text(canonical, again, &error)) << text << " -> " << canonical;
    ASSERT_EQ(again, f) << text << " -> " << canonical;
    ASSERT_EQ(again.fd_flags, f.fd_flags);
    ASSERT_EQ(format_frame_text(again), canonical);
  }
  EXPECT_GT(accepted, 1000);
}

TEST(CandumpLine, TimestampInterfaceFrameAndDirection) {
  CandumpRecord r = parse_line("(1436509052.249713) vcan0 044#2A366C2BBA");
  EXPECT_TRUE(r.has_timestamp);
  EXPECT_EQ(r.timestamp, 1436509052s + 249713us);
  EXPECT_EQ(r.precision, TimestampPrecision::microseconds);
  EXPECT_EQ(r.interface, "vcan0");
  EXPECT_EQ(r.frame.id, 0x044u);
  EXPECT_EQ(r.direction, Direction::unspecified);

  r = parse_line("(1436509052.249713123) can1 123#11 T");
  EXPECT_EQ(r.timestamp, 1436509052s + 249713123ns);
  EXPECT_EQ(r.precision, TimestampPrecision::nanoseconds);
  EXPECT_EQ(r.direction, Direction::transmitted);
  EXPECT_TRUE(r.to_received().own);
  r = parse_line("(0000000001.000000) can1 123#11 R");
  EXPECT_EQ(r.direction, Direction::received);
  EXPECT_FALSE(r.to_received().own);

  // candump pads interface names to the longest one it listens on.
  r = parse_line("(1436509052.249713)  vcan0 123#");
  EXPECT_EQ(r.interface, "vcan0");

  r = parse_line("vcan0 123#1122");  // written without timestamps
  EXPECT_FALSE(r.has_timestamp);
  EXPECT_EQ(r.interface, "vcan0");
}

TEST(CandumpLine, MalformedLinesSayWhatIsWrong) {
  const std::pair<const char*, const char*> cases[] = {
      {"(1436509052249713) vcan0 123#", "expected '.' after the seconds, found ')'"},
      {"(.249713) vcan0 123#", "expected the seconds"},
      {"(1436509052.2497) vcan0 123#", "timestamp has 4 fraction digits"},
      {"(1436509052.2497131) vcan0 123#", "timestamp has 7 fraction digits"},
      {"(1436509052.249713 vcan0 123#", "expected ')' after the fraction, found ' '"},
      {"(1436509052.249713)vcan0 123#", "expected a space after the timestamp, found 'v'"},
      {"(1436509052.249713) ", "missing interface name"},
      {"(1436509052.249713) vcan0", "missing frame after interface 'vcan0'"},
      {"(1436509052.249713) averyveryverylongname 123#", "longer than 15 characters"},
      {"(1436509052.249713) vcan0 123#11 X", "unexpected 'X' after the frame"},
      {"(1436509052.249713) vcan0 123#11 T junk", "unexpected 'junk' after the direction T"},
      {"(99999999999999999999.000000) vcan0 123#", "out of range"},
      {"(1436509052.249713) vcan0 123#112", "odd number of hex digits in data"},
  };
  for (const auto& [line, expected] : cases) {
    const std::string error = parse_error(line);
    EXPECT_NE(error.find(expected), std::string::npos)
        << "'" << line << "' gave \"" << error << "\", expected \"" << expected << "\"";
  }
}

TEST(CandumpReader, StrictModeReportsTheLineNumber) {
  std::istringstream in(
      "(1.000000) can0 123#11\n"
      "\n"
      "(2.000000) can0 123#11\n"
      "(3.000000) can0 123#112\n"
      "(4.000000) can0 123#11\n");
  CandumpReader reader(in);
  CandumpRecord r;
  EXPECT_TRUE(reader.next(r));
  EXPECT_EQ(r.line, 1u);
  EXPECT_TRUE(reader.next(r));
  EXPECT_EQ(r.line, 3u);
  try {
    reader.next(r);
    FAIL() << "no error for line 4";
  } catch (const CandumpError& e) {
    EXPECT_EQ(e.line(), 4u);
    EXPECT_EQ(std::string(e.what()).rfind("line 4: odd number of hex digits in data", 0), 0u)
        << e.what();
  }
  // The reader can go on after an error.
  EXPECT_TRUE(reader.next(r));
  EXPECT_EQ(r.line, 5u);
  EXPECT_FALSE(reader.next(r));
}

TEST(CandumpReader, ReadReturnsTheErrorWithoutThrowing) {
  std::istringstream in("(1.000000) can0 123#1G\n");
  CandumpReader reader(in);
  CandumpRecord r;
  CandumpParseError error;
  EXPECT_EQ(reader.read(r, &error), ReadStatus::malformed);
  EXPECT_EQ(error.line, 1u);
  EXPECT_EQ(error.to_string(), "line 1: invalid character 'G' in data (frame '123#1G')");
  EXPECT_EQ(reader.read(r, &error), ReadStatus::end_of_input);
}

TEST(CandumpReader, LenientModeSkipsCountsAndKeepsTheFirstMessages) {
  std::ostringstream log;
  for (int i = 1; i <= 20; ++i) {
    if (i % 2 == 0) {
      log << "(" << i << ".000000) can0 12#11\n";  // bad id
    } else {
      log << "(" << i << ".000000) can0 123#11\n";
    }
  }
  std::istringstream in(log.str());
  CandumpReaderOptions options;
  options.strict = false;
  options.kept_errors = 3;
  CandumpReader reader(in, options);
  CandumpRecord r;
  int good = 0;
  while (reader.next(r)) ++good;
  EXPECT_EQ(good, 10);
  EXPECT_EQ(reader.stats().malformed_lines, 10u);
  EXPECT_EQ(reader.stats().records, 10u);
  EXPECT_EQ(reader.stats().lines, 20u);
  ASSERT_EQ(reader.skipped().size(), 3u);
  EXPECT_EQ(reader.skipped()[0].line, 2u);
  EXPECT_EQ(reader.skipped()[2].line, 6u);
  EXPECT_NE(reader.skipped()[0].message.find("identifier '12' has 2 hex digits"),
            std::string::npos);
}

TEST(CandumpReader, DropcountNotesBlankLinesCrlfAndNoFinalNewline) {
  std::istringstream in(
      "(1.000000) can0 123#11\r\n"
      "DROPCOUNT: dropped 3 CAN frames on 'can0' socket (total drops 3)\n"
      "   \n"
      "DROPCOUNT: dropped 1 CAN frame on 'can0' socket (total drops 4)\n"
      "(2.000000) can0 124#22");
  CandumpReader reader(in);
  CandumpRecord r;
  ASSERT_TRUE(reader.next(r));
  EXPECT_EQ(r.frame.id, 0x123u);
  ASSERT_TRUE(reader.next(r));
  EXPECT_EQ(r.frame.id, 0x124u);
  EXPECT_EQ(r.line, 5u);
  EXPECT_FALSE(reader.next(r));
  EXPECT_EQ(reader.stats().dropcount_lines, 2u);
  EXPECT_EQ(reader.stats().dropped_frames, 4u);
  EXPECT_EQ(reader.stats().blank_lines, 1u);
}

TEST(CandumpReader, OverlongLineIsMalformedAndSkippedWhole) {
  CandumpReaderOptions options;
  options.max_line_length = 100;
  std::string log = "(1.000000) can0 123#11\n(2.000000) can0 123#" + std::string(300, '1') +
                    "\n(3.000000) can0 125#33\n";
  std::istringstream in(log);
  CandumpReader reader(in, options);
  CandumpRecord r;
  CandumpParseError error;
  EXPECT_EQ(reader.read(r, &error), ReadStatus::record);
  EXPECT_EQ(reader.read(r, &error), ReadStatus::malformed);
  EXPECT_EQ(error.to_string(), "line 2: line is longer than 100 characters");
  ASSERT_EQ(reader.read(r, &error), ReadStatus::record);
  EXPECT_EQ(r.frame.id, 0x125u);
  EXPECT_EQ(r.line, 3u);
}

TEST(CandumpReader, AFailedStreamIsAnErrorNotAnEmptyLog) {
  std::ifstream missing("/nonexistent/autoshaper/candump.log");
  CandumpReader reader(missing);
  CandumpRecord r;
  EXPECT_EQ(reader.read(r), ReadStatus::stream_error);
  try {
    reader.next(r);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "candump log: the input stream failed after line 0");
  }
  std::istringstream empty("");
  CandumpReader empty_reader(empty);
  EXPECT_EQ(empty_reader.read(r), ReadStatus::end_of_input);
}

// Every frame form candump writes, canonical: reading then writing gives the same bytes.
constexpr const char* kCanonicalLog =
    "(1436509052.249713) vcan0 044#2A366C2BBA\n"
    "(1436509052.249714) vcan0 080#\n"
    "(1436509052.250000) vcan1 1F334455#1122334455667788\n"
    "(1436509052.250001) vcan0 123#R\n"
    "(1436509052.250002) vcan0 123#R7\n"
    "(1436509052.250003) vcan0 1F334455#R8_E\n"
    "(1436509052.250004) vcan0 123##0\n"
    "(1436509052.250005) vcan0 123##1112233445566778899AABBCC\n"
    "(1436509052.250006) vcan0 123##4\n"
    "(1436509052.250007) vcan0 00000123##5"
    "00112233445566778899AABBCCDDEEFF"
    "00112233445566778899AABBCCDDEEFF"
    "00112233445566778899AABBCCDDEEFF"
    "00112233445566778899AABBCCDDEEFF\n"
    "(1436509052.250008) vcan0 20000040#0000000000000000\n"
    "(1436509052.250009) vcan0 20000004#0020000000000000\n"
    "(1436509052.250010) vcan0 123#1122334455667788_9\n"
    "(1436509052.250011) vcan0 7FF#00 T\n"
    "(1436509052.250012) vcan0 000#FF R\n"
    "(1436509052.250012345) can10 1ABCDEF0#0102\n"
    "(0000000000.000000) can0 123#\n";

TEST(CandumpRoundTrip, ReadThenWriteIsByteIdenticalForCanonicalLines) {
  std::istringstream in(kCanonicalLog);
  std::ostringstream out;
  CandumpReader reader(in);
  CandumpWriter writer(out);
  CandumpRecord r;
  while (reader.next(r)) writer.write(r);
  EXPECT_EQ(out.str(), kCanonicalLog);
  EXPECT_EQ(writer.lines_written(), reader.stats().records);
  EXPECT_EQ(reader.stats().records, 17u);
}

TEST(CandumpRoundTrip, NonCanonicalInputIsWrittenCanonically) {
  std::istringstream in(
      "(1.500000)   can0 123#11.22 T\n"
      "(12.000000) can0 1f334455#aa\n");
  std::ostringstream out;
  CandumpReader reader(in);
  CandumpWriter writer(out);
  CandumpRecord r;
  while (reader.next(r)) writer.write(r);
  EXPECT_EQ(out.str(),
            "(0000000001.500000) can0 123#1122 T\n"
            "(0000000012.000000) can0 1F334455#AA\n");
}

CanFrame random_frame(std::mt19937& rng) {
  std::uniform_int_distribution<int> kind(0, 5);
  std::uniform_int_distribution<int> byte(0, 255);
  CanFrame f;
  switch (kind(rng)) {
    case 0:  // standard
      f.id = static_cast<std::uint32_t>(rng() % 0x800);
      f.len = static_cast<std::uint8_t>(rng() % 9);
      break;
    case 1:  // extended
      f.extended = true;
      f.id = static_cast<std::uint32_t>(rng() % 0x20000000);
      f.len = static_cast<std::uint8_t>(rng() % 9);
      if (f.len == 8 && rng() % 2) f.raw_dlc = static_cast<std::uint8_t>(9 + rng() % 7);
      break;
    case 2:  // remote
      f.remote = true;
      f.id = static_cast<std::uint32_t>(rng() % 0x800);
      f.len = static_cast<std::uint8_t>(rng() % 9);
      return f;
    case 3:  // FD
      f.fd = true;
      f.fd_flags = static_cast<std::uint8_t>(rng() % 16);
      f.id = static_cast<std::uint32_t>(rng() % 0x800);
      f.len = fd_dlc_to_len(static_cast<std::uint8_t>(rng() % 16));
      break;
    case 4:  // error
      f.error = true;
      f.id = static_cast<std::uint32_t>(rng() % 0x400);
      f.len = 8;
      break;
    default:
      f.id = 0x080;
      break;
  }
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(byte(rng));
  return f;
}

TEST(CandumpRoundTrip, WriteThenReadGivesBackEveryRecord) {
  std::mt19937 rng(7);
  std::vector<CandumpRecord> written;
  std::ostringstream out;
  CandumpWriter writer(out);
  for (int i = 0; i < 2000; ++i) {
    CandumpRecord r;
    r.interface = (i % 3) ? "vcan0" : "can12";
    r.frame = random_frame(rng);
    r.precision = (i % 5) ? TimestampPrecision::microseconds : TimestampPrecision::nanoseconds;
    r.timestamp = std::chrono::nanoseconds{1'700'000'000'000'000'000LL + i * 1'234'567LL};
    if (r.precision == TimestampPrecision::microseconds) {
      r.timestamp = std::chrono::duration_cast<std::chrono::microseconds>(r.timestamp);
    }
    r.direction = static_cast<Direction>(i % 3);
    writer.write(r);
    written.push_back(r);
  }
  std::istringstream in(out.str());
  CandumpReader reader(in);
  CandumpRecord r;
  std::size_t n = 0;
  while (reader.next(r)) {
    ASSERT_LT(n, written.size());
    const CandumpRecord& w = written[n];
    EXPECT_EQ(r.frame, w.frame) << "line " << r.line << ": " << format_frame_text(r.frame);
    EXPECT_EQ(r.frame.fd_flags, w.frame.fd_flags);
    EXPECT_EQ(r.timestamp, w.timestamp);
    EXPECT_EQ(r.precision, w.precision);
    EXPECT_EQ(r.interface, w.interface);
    EXPECT_EQ(r.direction, w.direction);
    ++n;
  }
  EXPECT_EQ(n, written.size());
}

TEST(CandumpWriter, ChannelFramesAndRefusals) {
  std::ostringstream out;
  CandumpWriter writer(out);
  ReceivedFrame rx;
  rx.frame = parse_frame_text("181#0102");
  rx.timestamp = 5s + 1234567ns;
  rx.own = true;
  writer.write("can0", rx, TimestampPrecision::nanoseconds, /*mark_direction=*/true);
  writer.write("can0", rx);  // microseconds truncate
  EXPECT_EQ(out.str(),
            "(0000000005.001234567) can0 181#0102 T\n"
            "(0000000005.001234) can0 181#0102\n");
  EXPECT_THROW(writer.write("", rx), std::invalid_argument);
  EXPECT_THROW(writer.write("can 0", rx), std::invalid_argument);
  rx.timestamp = -1s;
  EXPECT_THROW(writer.write("can0", rx), std::invalid_argument);

  std::ostringstream bare;
  CandumpWriter no_time(bare, CandumpWriterOptions{.timestamps = false});
  no_time.write("can0", rx);
  EXPECT_EQ(bare.str(), "can0 181#0102\n");
  std::istringstream in(bare.str());
  CandumpReader reader(in);
  CandumpRecord r;
  ASSERT_TRUE(reader.next(r));
  EXPECT_FALSE(r.has_timestamp);
  EXPECT_EQ(r.frame, rx.frame);
}

// Generates `lines` candump lines on demand: an input far larger than anything buffered.
class GeneratedLog : public std::streambuf {
 public:
  explicit GeneratedLog(std::uint64_t lines) : remaining_(lines) {}

 protected:
  int_type underflow() override {
    if (gptr() < egptr()) return traits_type::to_int_type(*gptr());
    if (remaining_ == 0) return traits_type::eof();
    // Formats the next line into the fixed buffer (no allocation).
    CandumpRecord& r = record_;
    r.interface = "vcan0";
    r.timestamp = std::chrono::seconds{1'700'000'000} + std::chrono::microseconds{count_ * 100};
    r.frame.id = static_cast<std::uint32_t>(0x180 + count_ % 8);
    r.frame.len = 8;
    for (std::size_t i = 0; i < 8; ++i) r.frame.data[i] = static_cast<std::uint8_t>(count_ + i);
    const std::size_t n = format_candump_line(r, buffer_);
    ++count_;
    --remaining_;
    setg(buffer_, buffer_, buffer_ + n);
    return traits_type::to_int_type(*gptr());
  }

 private:
  std::uint64_t remaining_;
  std::uint64_t count_ = 0;
  CandumpRecord record_;
  char buffer_[kMaxCandumpLineLength];
};

TEST(CandumpReader, MillionLineStreamReadsInBoundedMemory) {
  constexpr std::uint64_t kLines = 1'000'000;
  GeneratedLog log(kLines);
  std::istream in(&log);
  CandumpReader reader(in);
  CandumpRecord r;
  ASSERT_TRUE(reader.next(r));  // warm-up: the record's interface string takes its capacity
  const auto before = testing::allocation_count();
  std::uint64_t n = 1;
  std::uint64_t checksum = 0;
  while (reader.next(r)) {
    ++n;
    checksum += r.frame.data[0];
  }
  EXPECT_EQ(testing::allocation_count(), before) << "the reader allocated while streaming";
  EXPECT_EQ(n, kLines);
  EXPECT_EQ(reader.stats().records, kLines);
  EXPECT_EQ(r.line, kLines);
  EXPECT_EQ(r.timestamp,
            std::chrono::seconds{1'700'000'000} + std::chrono::microseconds{(kLines - 1) * 100});
  std::uint64_t expected = 0;
  for (std::uint64_t i = 1; i < kLines; ++i) expected += static_cast<std::uint8_t>(i);
  EXPECT_EQ(checksum, expected);
}

}  // namespace
}  // namespace autoshaper::can_io
