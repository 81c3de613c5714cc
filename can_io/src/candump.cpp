#include "autoshaper/can_io/candump.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <limits>

namespace autoshaper::can_io {
namespace {

constexpr char kHexDigits[] = "0123456789ABCDEF";
constexpr std::size_t kMaxInterfaceLength = 15;  // IFNAMSIZ - 1

int hex_value(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool is_space(char c) noexcept { return c == ' ' || c == '\t'; }

// Sets *error (if any) and returns false: the error path may allocate, the good path not.
template <typename... Args>
bool fail(std::string* error, fmt::format_string<Args...> format, Args&&... args) {
  if (error != nullptr) *error = fmt::format(format, std::forward<Args>(args)...);
  return false;
}

std::string printable(char c) {
  if (c >= 0x20 && c < 0x7F) return std::string(1, c);
  return fmt::format("\\x{:02X}", static_cast<unsigned char>(c));
}

bool parse_data(std::string_view data, CanFrame& f, std::string_view text, std::string* error) {
  const std::size_t max_len = f.fd ? kFdMaxLen : kClassicMaxLen;
  std::size_t n = 0;
  std::size_t i = 0;
  while (i < data.size()) {
    const char c = data[i];
    if (c == '.') {
      if (i + 1 < data.size() && data[i + 1] == '.') {
        return fail(error, "two '.' in a row in data (frame '{}')", text);
      }
      ++i;
      continue;
    }
    if (c == '_') {
      if (f.fd || f.error) {
        return fail(error, "a raw DLC ('_') is only allowed on classic data frames (frame '{}')",
                    text);
      }
      if (n != kClassicMaxLen) {
        return fail(error, "raw DLC '{}' needs exactly 8 data bytes, found {} (frame '{}')",
                    data.substr(i), n, text);
      }
      const std::string_view dlc = data.substr(i + 1);
      const int v = dlc.size() == 1 ? hex_value(dlc[0]) : -1;
      if (v < 9) {
        return fail(error, "raw DLC '_{}' must be a single hex digit 9..F (frame '{}')", dlc, text);
      }
      f.raw_dlc = static_cast<std::uint8_t>(v);
      break;
    }
    const int hi = hex_value(c);
    if (hi < 0)
      return fail(error, "invalid character '{}' in data (frame '{}')", printable(c), text);
    if (i + 1 >= data.size() || data[i + 1] == '.' || data[i + 1] == '_') {
      return fail(error, "odd number of hex digits in data (frame '{}')", text);
    }
    const int lo = hex_value(data[i + 1]);
    if (lo < 0) {
      return fail(error, "invalid character '{}' in data (frame '{}')", printable(data[i + 1]),
                  text);
    }
    if (n == max_len) {
      return f.fd ? fail(error, "more than 64 data bytes in a CAN FD frame (frame '{}')", text)
                  : fail(error,
                         "more than 8 data bytes in a classic frame (frame '{}'; CAN FD frames "
                         "use '##')",
                         text);
    }
    f.data[n++] = static_cast<std::uint8_t>(hi << 4 | lo);
    i += 2;
  }
  f.len = static_cast<std::uint8_t>(n);
  return true;
}

char* put_hex(char* p, std::uint32_t value, int digits) noexcept {
  for (int d = digits - 1; d >= 0; --d) *p++ = kHexDigits[(value >> (4 * d)) & 0xF];
  return p;
}

char* put_decimal(char* p, std::uint64_t value, int min_digits) noexcept {
  char tmp[24];
  int n = 0;
  do {
    tmp[n++] = static_cast<char>('0' + value % 10);
    value /= 10;
  } while (value != 0);
  for (int i = n; i < min_digits; ++i) *p++ = '0';
  while (n > 0) *p++ = tmp[--n];
  return p;
}

bool valid_interface(std::string_view name) noexcept {
  return !name.empty() && name.size() <= kMaxInterfaceLength &&
         std::none_of(name.begin(), name.end(),
                      [](char c) { return is_space(c) || c == '\n' || c == '\r'; });
}

}  // namespace

// ---------------------------------------------------------------------------- frame text

bool parse_frame_text(std::string_view text, CanFrame& out, std::string* error) {
  out = CanFrame{};
  const std::size_t hash = text.find('#');
  if (text.empty()) return fail(error, "empty frame text");
  if (hash == std::string_view::npos) {
    return fail(error, "missing '#' between identifier and data (frame '{}')", text);
  }
  const std::string_view id_text = text.substr(0, hash);
  if (id_text.size() != 3 && id_text.size() != 8) {
    return fail(error,
                "identifier '{}' has {} hex digits; it needs 3 (standard) or 8 (extended) "
                "(frame '{}')",
                id_text, id_text.size(), text);
  }
  std::uint32_t id = 0;
  for (char c : id_text) {
    const int v = hex_value(c);
    if (v < 0) {
      return fail(error, "invalid hex digit '{}' in identifier '{}' (frame '{}')", printable(c),
                  id_text, text);
    }
    id = id << 4 | static_cast<std::uint32_t>(v);
  }
  if (id_text.size() == 3) {
    if (id > kStandardIdMask) {
      return fail(error, "standard identifier 0x{:03X} exceeds 0x7FF (frame '{}')", id, text);
    }
    out.id = id;
  } else if (id & kErrorFlag) {
    if (id & (kExtendedFlag | kRemoteFlag)) {
      return fail(error, "error frame identifier 0x{:08X} has bits 30-31 set (frame '{}')", id,
                  text);
    }
    out.error = true;
    out.id = id & kErrorClassMask;
  } else {
    if (id > kExtendedIdMask) {
      return fail(error, "extended identifier 0x{:08X} exceeds 29 bits (frame '{}')", id, text);
    }
    out.extended = true;
    out.id = id;
  }

  std::string_view rest = text.substr(hash + 1);
  if (!rest.empty() && (rest[0] == 'R' || rest[0] == 'r')) {
    if (out.error)
      return fail(error, "an error frame cannot be a remote request (frame '{}')", text);
    out.remote = true;
    rest.remove_prefix(1);
    if (rest.empty()) return true;
    if (rest[0] < '0' || rest[0] > '8') {
      return fail(error, "remote frame length '{}' must be one digit 0..8 (frame '{}')", rest,
                  text);
    }
    out.len = static_cast<std::uint8_t>(rest[0] - '0');
    rest.remove_prefix(1);
    if (rest.empty()) return true;
    if (rest[0] != '_') {
      return fail(error, "unexpected '{}' after remote frame length (frame '{}')", rest, text);
    }
    if (out.len != 8) {
      return fail(error, "raw DLC '{}' needs remote length 8 (frame '{}')", rest, text);
    }
    const int v = rest.size() == 2 ? hex_value(rest[1]) : -1;
    if (v < 9) {
      return fail(error, "raw DLC '{}' must be '_' and one hex digit 9..F (frame '{}')", rest,
                  text);
    }
    out.raw_dlc = static_cast<std::uint8_t>(v);
    return true;
  }
  if (!rest.empty() && rest[0] == '#') {
    if (out.error) return fail(error, "an error frame cannot be a CAN FD frame (frame '{}')", text);
    if (rest.size() < 2)
      return fail(error, "missing FD flags nibble after '##' (frame '{}')", text);
    const int flags = hex_value(rest[1]);
    if (flags < 0) {
      return fail(error, "invalid FD flags nibble '{}' after '##' (frame '{}')", printable(rest[1]),
                  text);
    }
    out.fd = true;
    out.fd_flags = static_cast<std::uint8_t>(flags);
    rest.remove_prefix(2);
  }
  return parse_data(rest, out, text, error);
}

CanFrame parse_frame_text(std::string_view text) {
  CanFrame f;
  std::string error;
  if (!parse_frame_text(text, f, &error)) throw std::invalid_argument(error);
  return f;
}

std::size_t format_frame_text(const CanFrame& f, std::span<char> out) noexcept {
  if (out.size() < kMaxFrameTextLength) return 0;
  char* p = out.data();
  if (f.error) {
    p = put_hex(p, kErrorFlag | (f.id & kErrorClassMask), 8);
  } else if (f.extended) {
    p = put_hex(p, f.id & kExtendedIdMask, 8);
  } else {
    p = put_hex(p, f.id & kStandardIdMask, 3);
  }
  *p++ = '#';
  const std::size_t len = std::min<std::size_t>(f.len, f.fd ? kFdMaxLen : kClassicMaxLen);
  if (f.remote && !f.fd && !f.error) {
    *p++ = 'R';
    if (len > 0) *p++ = static_cast<char>('0' + len);
    if (len == 8 && f.raw_dlc > 8 && f.raw_dlc <= 15) {
      *p++ = '_';
      *p++ = kHexDigits[f.raw_dlc];
    }
    return static_cast<std::size_t>(p - out.data());
  }
  if (f.fd) {
    *p++ = '#';
    *p++ = kHexDigits[f.fd_flags & 0xF];
  }
  for (std::size_t i = 0; i < len; ++i) {
    *p++ = kHexDigits[f.data[i] >> 4];
    *p++ = kHexDigits[f.data[i] & 0xF];
  }
  if (!f.fd && !f.error && len == 8 && f.raw_dlc > 8 && f.raw_dlc <= 15) {
    *p++ = '_';
    *p++ = kHexDigits[f.raw_dlc];
  }
  return static_cast<std::size_t>(p - out.data());
}

std::string format_frame_text(const CanFrame& frame) {
  char buf[kMaxFrameTextLength];
  return std::string(buf, format_frame_text(frame, buf));
}

// ---------------------------------------------------------------------------- records

ReceivedFrame CandumpRecord::to_received() const {
  ReceivedFrame r;
  r.frame = frame;
  r.timestamp = timestamp;
  r.own = direction == Direction::transmitted;
  return r;
}

std::string CandumpParseError::to_string() const {
  return fmt::format("line {}: {}", line, message);
}

CandumpError::CandumpError(CandumpParseError error)
    : std::runtime_error(error.to_string()), error_(std::move(error)) {}

bool parse_candump_line(std::string_view line, CandumpRecord& out, std::string* error) {
  std::size_t i = 0;
  const std::size_t n = line.size();
  auto skip_space = [&] {
    const std::size_t start = i;
    while (i < n && is_space(line[i])) ++i;
    return i > start;
  };
  auto token = [&] {
    const std::size_t start = i;
    while (i < n && !is_space(line[i])) ++i;
    return line.substr(start, i - start);
  };
  skip_space();
  if (i == n) return fail(error, "blank line");

  out.has_timestamp = line[i] == '(';
  if (out.has_timestamp) {
    ++i;
    std::uint64_t seconds = 0;
    const std::size_t sec_start = i;
    while (i < n && line[i] >= '0' && line[i] <= '9') {
      if (i - sec_start >= 18) return fail(error, "timestamp seconds out of range");
      seconds = seconds * 10 + static_cast<std::uint64_t>(line[i] - '0');
      ++i;
    }
    if (i == sec_start) return fail(error, "timestamp: expected the seconds after '('");
    if (i == n || line[i] != '.') {
      return fail(error, "timestamp: expected '.' after the seconds, found {}",
                  i == n ? std::string("end of line") : "'" + printable(line[i]) + "'");
    }
    ++i;
    const std::size_t frac_start = i;
    std::uint64_t fraction = 0;
    while (i < n && line[i] >= '0' && line[i] <= '9' && i - frac_start < 10) {
      fraction = fraction * 10 + static_cast<std::uint64_t>(line[i] - '0');
      ++i;
    }
    const std::size_t digits = i - frac_start;
    if (i < n && line[i] >= '0' && line[i] <= '9') ++i;  // report the count below
    if (digits != 6 && digits != 9) {
      return fail(error,
                  "timestamp has {} fraction digits; expected 6 (microseconds) or 9 "
                  "(nanoseconds)",
                  digits);
    }
    if (i == n || line[i] != ')') {
      return fail(error, "timestamp: expected ')' after the fraction, found {}",
                  i == n ? std::string("end of line") : "'" + printable(line[i]) + "'");
    }
    ++i;
    if (seconds > kMaxCandumpSeconds) return fail(error, "timestamp seconds {} out of range", seconds);
    out.precision =
        digits == 6 ? TimestampPrecision::microseconds : TimestampPrecision::nanoseconds;
    const std::uint64_t ns = seconds * 1'000'000'000 + (digits == 6 ? fraction * 1000 : fraction);
    out.timestamp = std::chrono::nanoseconds{static_cast<std::int64_t>(ns)};
    if (!skip_space()) {
      return fail(error, "expected a space after the timestamp, found {}",
                  i == n ? std::string("end of line") : "'" + printable(line[i]) + "'");
    }
  } else {
    out.timestamp = std::chrono::nanoseconds{0};
    out.precision = TimestampPrecision::microseconds;
  }

  const std::string_view iface = token();
  if (iface.empty()) return fail(error, "missing interface name after the timestamp");
  if (iface.size() > kMaxInterfaceLength) {
    return fail(error, "interface name '{}' is longer than 15 characters", iface);
  }
  skip_space();
  const std::string_view frame_text = token();
  if (frame_text.empty()) return fail(error, "missing frame after interface '{}'", iface);
  if (!parse_frame_text(frame_text, out.frame, error)) return false;
  skip_space();
  out.direction = Direction::unspecified;
  if (i < n) {
    const std::string_view extra = token();
    if (extra == "T") {
      out.direction = Direction::transmitted;
    } else if (extra == "R") {
      out.direction = Direction::received;
    } else {
      return fail(error, "unexpected '{}' after the frame; only T or R may follow", extra);
    }
    skip_space();
    if (i < n) {
      return fail(error, "unexpected '{}' after the direction {}", line.substr(i),
                  out.direction == Direction::transmitted ? 'T' : 'R');
    }
  }
  out.interface.assign(iface);
  return true;
}

// ---------------------------------------------------------------------------- reader

bool CandumpReaderOptions::is_valid(std::string* error) const {
  if (max_line_length < 64) {
    if (error != nullptr) {
      *error = fmt::format("candump reader options: max_line_length must be >= 64, got {}",
                           max_line_length);
    }
    return false;
  }
  return true;
}

namespace {
const CandumpReaderOptions& validated(const CandumpReaderOptions& options) {
  std::string error;
  if (!options.is_valid(&error)) throw std::invalid_argument(error);
  return options;
}
}  // namespace

CandumpReader::CandumpReader(std::istream& in, CandumpReaderOptions options)
    : in_(in),
      options_(validated(options)),
      line_(new char[options.max_line_length + 2]),
      line_capacity_(options.max_line_length + 2) {}

ReadStatus CandumpReader::read(CandumpRecord& out, CandumpParseError* error) {
  for (;;) {
    // failbit without eofbit comes only from outside (e.g. a file that did not open).
    if (in_.bad() || (in_.fail() && !in_.eof())) return ReadStatus::stream_error;
    if (in_.eof()) return ReadStatus::end_of_input;
    in_.getline(line_.get(), static_cast<std::streamsize>(line_capacity_));
    const auto got = static_cast<std::size_t>(in_.gcount());
    bool too_long = false;
    std::size_t length = got;
    if (in_.bad()) return ReadStatus::stream_error;
    if (in_.fail()) {
      if (got == 0 && in_.eof()) return ReadStatus::end_of_input;  // nothing left
      if (!in_.eof()) {
        // The line did not fit: skip the rest of it.
        too_long = true;
        in_.clear();
        in_.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
      } else {
        in_.clear(std::ios::eofbit);
      }
    } else if (got > 0) {
      length = got - 1;  // the newline was extracted and counted
    }
    if (in_.eof() && !too_long) length = std::strlen(line_.get());
    ++stats_.lines;
    std::string_view line(line_.get(), std::min(length, line_capacity_));
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (too_long || line.size() > options_.max_line_length) {
      message_ = fmt::format("line is longer than {} characters", options_.max_line_length);
    } else {
      const bool blank = std::all_of(line.begin(), line.end(), is_space);
      if (blank) {
        ++stats_.blank_lines;
        continue;
      }
      if (line.starts_with("DROPCOUNT:")) {
        // "DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 7)"
        ++stats_.dropcount_lines;
        constexpr std::string_view kDropped = "dropped ";
        const std::size_t at = line.find(kDropped);
        if (at != std::string_view::npos) {
          std::uint64_t count = 0;
          for (std::size_t i = at + kDropped.size();
               i < line.size() && line[i] >= '0' && line[i] <= '9'; ++i) {
            count = count * 10 + static_cast<std::uint64_t>(line[i] - '0');
          }
          stats_.dropped_frames += count;
        }
        continue;
      }
      if (parse_candump_line(line, out, &message_)) {
        out.line = static_cast<std::size_t>(stats_.lines);
        ++stats_.records;
        return ReadStatus::record;
      }
    }
    CandumpParseError e{static_cast<std::size_t>(stats_.lines), message_};
    if (options_.strict) {
      if (error != nullptr) *error = std::move(e);
      return ReadStatus::malformed;
    }
    ++stats_.malformed_lines;
    if (skipped_.size() < options_.kept_errors) skipped_.push_back(std::move(e));
  }
}

bool CandumpReader::next(CandumpRecord& out) {
  CandumpParseError error;
  switch (read(out, &error)) {
    case ReadStatus::record:
      return true;
    case ReadStatus::end_of_input:
      return false;
    case ReadStatus::malformed:
      throw CandumpError(std::move(error));
    case ReadStatus::stream_error:
      break;
  }
  throw std::runtime_error(
      fmt::format("candump log: the input stream failed after line {}", stats_.lines));
}

// ---------------------------------------------------------------------------- writer

std::size_t format_candump_line(const CandumpRecord& record, std::span<char> out,
                                bool timestamps) noexcept {
  // A frame no bus carries (an FD error frame, an 11-bit id above 7FF, 9 classic bytes) was
  // written as text the reader refuses, or masked into another frame: refused here (fuzz).
  if (out.size() < kMaxCandumpLineLength || !valid_interface(record.interface) ||
      frame_problem(record.frame) != nullptr)
    return 0;
  // Without a timestamp a line starting with '(' reads as one.
  if (!timestamps && record.interface.front() == '(') return 0;
  char* p = out.data();
  if (timestamps) {
    if (record.timestamp.count() < 0 ||
        static_cast<std::uint64_t>(record.timestamp.count()) / 1'000'000'000 > kMaxCandumpSeconds)
      return 0;
    const auto ns = static_cast<std::uint64_t>(record.timestamp.count());
    *p++ = '(';
    p = put_decimal(p, ns / 1'000'000'000, 10);
    *p++ = '.';
    if (record.precision == TimestampPrecision::nanoseconds) {
      p = put_decimal(p, ns % 1'000'000'000, 9);
    } else {
      p = put_decimal(p, ns % 1'000'000'000 / 1000, 6);
    }
    *p++ = ')';
    *p++ = ' ';
  }
  std::memcpy(p, record.interface.data(), record.interface.size());
  p += record.interface.size();
  *p++ = ' ';
  p += format_frame_text(record.frame, std::span<char>(p, kMaxFrameTextLength));
  if (record.direction != Direction::unspecified) {
    *p++ = ' ';
    *p++ = record.direction == Direction::transmitted ? 'T' : 'R';
  }
  *p++ = '\n';
  return static_cast<std::size_t>(p - out.data());
}

CandumpWriter::CandumpWriter(std::ostream& out, CandumpWriterOptions options)
    : out_(out), options_(options) {}

void CandumpWriter::write(const CandumpRecord& record) {
  char buf[kMaxCandumpLineLength];
  const std::size_t n = format_candump_line(record, buf, options_.timestamps);
  if (n == 0) {
    if (const char* problem = frame_problem(record.frame)) {
      throw std::invalid_argument(fmt::format("candump writer: frame {:X}: {}", record.frame.id, problem));
    }
    if (!options_.timestamps && !record.interface.empty() && record.interface.front() == '(') {
      throw std::invalid_argument("candump writer: without timestamps an interface name cannot start with '('");
    }
    throw std::invalid_argument(
        options_.timestamps && (record.timestamp.count() < 0 ||
                                static_cast<std::uint64_t>(record.timestamp.count()) / 1'000'000'000 > kMaxCandumpSeconds)
            ? fmt::format("candump writer: timestamp {} ns is outside 0 .. {} s", record.timestamp.count(),
                          kMaxCandumpSeconds)
            : fmt::format("candump writer: invalid interface name '{}' (1..15 characters, no "
                          "white space)",
                          record.interface));
  }
  out_.write(buf, static_cast<std::streamsize>(n));
  ++lines_;
}

void CandumpWriter::write(std::string_view interface, const ReceivedFrame& frame,
                          TimestampPrecision precision, bool mark_direction) {
  scratch_.interface.assign(interface);
  scratch_.frame = frame.frame;
  scratch_.timestamp = frame.timestamp;
  scratch_.precision = precision;
  scratch_.direction = mark_direction ? (frame.own ? Direction::transmitted : Direction::received)
                                      : Direction::unspecified;
  write(scratch_);
}

}  // namespace autoshaper::can_io
