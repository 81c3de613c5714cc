// candump log files (can-utils' `candump -l` / `candump -L`, replayed by canplayer):
//
//   (1436509052.249713) vcan0 044#2A366C2BBA
//   (1436509052.249713123) can1 1F334455##5.0011223344556677 T
//
// timestamp with 6 (or 9) fraction digits, interface, frame, and an optional T (sent by this
// host) or R (received) as `candump -x` adds. Frame forms, as can-utils' lib.c reads them:
//   123#              standard id (3 hex digits), no data
//   1F334455#1122     extended id (8 hex digits)
//   123#R  123#R7     remote request, optionally with its length (R8_E: with raw DLC 14)
//   123##1AABB        CAN FD: the nibble after '##' holds the flags (BRS 1, ESI 2, FDF 4)
//   20000040#...      error frame: 8 digits with CAN_ERR_FLAG (0x20000000) set
//   11.22.33          '.' may separate bytes
//   123#1122334455667788_9   raw DLC 9..F of a classic frame with 8 bytes
// The reader streams line by line in bounded memory; the writer produces the canonical form
// (10-digit seconds, uppercase hex, no separators), so reading a canonical line and writing it
// back gives the same bytes.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <istream>
#include <memory>
#include <ostream>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/can_io/frame.hpp"

namespace autoshaper::can_io {

// ---------------------------------------------------------------------------- frame text

// The longest frame text: 8-digit id, "##", flags, 64 bytes with separators, raw DLC.
inline constexpr std::size_t kMaxFrameTextLength = 8 + 2 + 1 + 64 * 3 + 2;

// Parses one frame as cansend takes it ("123#11223344", "1F334455#R", "123##1AABB"). Stricter
// than cansend where cansend silently drops input (more than 8 or 64 bytes, trailing text).
// On failure returns false and, if `error` is given, says what is wrong.
bool parse_frame_text(std::string_view text, CanFrame& out, std::string* error = nullptr);
// Throws std::invalid_argument with the message.
CanFrame parse_frame_text(std::string_view text);

// Writes the canonical text of a frame (as candump -l) into `out`, which must hold
// kMaxFrameTextLength characters; returns the length. Never allocates.
std::size_t format_frame_text(const CanFrame& frame, std::span<char> out) noexcept;
std::string format_frame_text(const CanFrame& frame);

// ---------------------------------------------------------------------------- records

enum class TimestampPrecision : std::uint8_t { microseconds = 6, nanoseconds = 9 };

// The optional trailing T/R of `candump -x`: T = sent from this host, R = received.
enum class Direction : std::uint8_t { unspecified, transmitted, received };

struct CandumpRecord {
  std::chrono::nanoseconds timestamp{0};  // since the Unix epoch (candump's CLOCK_REALTIME)
  TimestampPrecision precision = TimestampPrecision::microseconds;
  bool has_timestamp = true;  // false for a line "iface frame" without one
  std::string interface;
  CanFrame frame;
  Direction direction = Direction::unspecified;
  std::size_t line = 0;  // 1-based line in the input (reader only)

  // As a channel would have delivered it (`own` for direction T).
  ReceivedFrame to_received() const;
};

// ---------------------------------------------------------------------------- reader

struct CandumpParseError {
  std::size_t line = 0;
  std::string message;            // what is wrong, without the line number
  std::string to_string() const;  // "line 17: odd number of hex digits in data ..."
};

class CandumpError : public std::runtime_error {
 public:
  explicit CandumpError(CandumpParseError error);
  const CandumpParseError& error() const noexcept { return error_; }
  std::size_t line() const noexcept { return error_.line; }

 private:
  CandumpParseError error_;
};

struct CandumpReaderOptions {
  // A malformed line is an error (strict), or is skipped and counted (lenient).
  bool strict = true;
  // Lenient mode keeps the messages of the first few skipped lines.
  std::size_t kept_errors = 8;
  // Lines longer than this are malformed (bounds the reader's memory).
  std::size_t max_line_length = 4096;

  bool is_valid(std::string* error = nullptr) const;  // max_line_length >= 64
};

struct CandumpReaderStats {
  std::uint64_t lines = 0;    // lines read, blank and skipped ones included
  std::uint64_t records = 0;  // frames returned
  std::uint64_t blank_lines = 0;
  std::uint64_t malformed_lines = 0;  // skipped in lenient mode
  std::uint64_t dropcount_lines = 0;  // candump's "DROPCOUNT: dropped N CAN frames ..." notes
  std::uint64_t dropped_frames = 0;   // the sum of their N
};

enum class ReadStatus { record, end_of_input, malformed, stream_error };

class CandumpReader {
 public:
  // Throws std::invalid_argument for invalid options.
  explicit CandumpReader(std::istream& in, CandumpReaderOptions options = {});

  // The next record. `end_of_input` at the end; `malformed` (strict mode only) with `error`
  // filled; `stream_error` if the stream failed. Never throws for bad input. The record's
  // strings keep their capacity, so reading into the same record allocates nothing once the
  // interface name fits.
  ReadStatus read(CandumpRecord& out, CandumpParseError* error = nullptr);

  // The next record, false at the end. Throws CandumpError for a malformed line (strict) and
  // std::runtime_error if the stream fails.
  bool next(CandumpRecord& out);

  const CandumpReaderStats& stats() const noexcept { return stats_; }
  // Lenient mode: the first options.kept_errors skipped lines and why.
  const std::vector<CandumpParseError>& skipped() const noexcept { return skipped_; }

 private:
  std::istream& in_;
  CandumpReaderOptions options_;
  std::unique_ptr<char[]> line_;
  std::size_t line_capacity_;
  CandumpReaderStats stats_;
  std::vector<CandumpParseError> skipped_;
  std::string message_;  // reused for error messages
};

// Parses one log line (without its newline). Returns false with `error` set when it is not a
// frame line; blank lines and DROPCOUNT notes are not frame lines either.
bool parse_candump_line(std::string_view line, CandumpRecord& out, std::string* error = nullptr);

// ---------------------------------------------------------------------------- writer

// The largest timestamp seconds a log line may hold (any fraction then fits int64 nanoseconds).
inline constexpr std::uint64_t kMaxCandumpSeconds =
    static_cast<std::uint64_t>(INT64_MAX) / 1'000'000'000 - 1;

// The longest line format_candump_line() writes.
inline constexpr std::size_t kMaxCandumpLineLength =
    2 + 20 + 1 + 9 + 2 + 16 + kMaxFrameTextLength + 3;

// Writes a record as one canonical line with its newline into `out` (kMaxCandumpLineLength
// characters); returns the length, or 0 for a frame no bus carries (frame_problem()), a
// timestamp outside 0 .. kMaxCandumpSeconds or an interface name that is empty, too long, contains white space or
// (without timestamps) starts with '('. `timestamps` false omits the timestamp
// ("vcan0 123#11", not replayable by canplayer).
std::size_t format_candump_line(const CandumpRecord& record, std::span<char> out,
                                bool timestamps = true) noexcept;

struct CandumpWriterOptions {
  bool timestamps = true;  // false: "iface frame" lines without timestamps
};

class CandumpWriter {
 public:
  explicit CandumpWriter(std::ostream& out, CandumpWriterOptions options = {});

  // Writes the record with its own precision and direction. Throws std::invalid_argument for
  // a record format_candump_line() refuses.
  void write(const CandumpRecord& record);
  // A frame as a channel delivered it; `own` frames get a T when `mark_direction` is set.
  void write(std::string_view interface, const ReceivedFrame& frame,
             TimestampPrecision precision = TimestampPrecision::microseconds,
             bool mark_direction = false);

  std::uint64_t lines_written() const noexcept { return lines_; }

 private:
  std::ostream& out_;
  CandumpWriterOptions options_;
  std::uint64_t lines_ = 0;
  CandumpRecord scratch_;
};

}  // namespace autoshaper::can_io
