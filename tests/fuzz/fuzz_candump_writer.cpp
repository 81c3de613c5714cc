// libFuzzer target: the candump writer on records of any content: any id, kind, flags,
// length, raw DLC and payload (valid on a bus or not), any timestamp (negative and near the
// int64 limits included), any interface bytes, both precisions, every direction, with and
// without timestamps. A line written is one line within kMaxCandumpLineLength that reads back
// as the same record (interface, timestamp at its precision, frame, direction); a refused
// record writes nothing, and CandumpWriter throws std::invalid_argument for it.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

#include "autoshaper/can_io/candump.hpp"
#include "fuzz_input.hpp"

using namespace autoshaper::can_io;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  autoshaper::fuzz::FuzzInput in(data, size);
  CandumpRecord rec;
  const std::uint8_t kind = in.u8();
  rec.frame.extended = (kind & 1u) != 0;
  rec.frame.remote = (kind & 2u) != 0;
  rec.frame.fd = (kind & 4u) != 0;
  rec.frame.error = (kind & 8u) != 0;
  rec.precision = (kind & 16u) != 0 ? TimestampPrecision::nanoseconds : TimestampPrecision::microseconds;
  rec.direction = static_cast<Direction>((kind >> 5) % 3);
  const bool timestamps = (kind & 128u) == 0;
  rec.frame.id = in.u32();
  rec.frame.fd_flags = in.u8();
  rec.frame.len = in.u8();
  rec.frame.raw_dlc = in.u8();
  rec.timestamp = std::chrono::nanoseconds(static_cast<std::int64_t>(in.u64()));
  const std::size_t name_length = in.u8() % 24;
  for (std::size_t i = 0; i < name_length; ++i) rec.interface.push_back(static_cast<char>(in.u8()));
  in.bytes(rec.frame.data.data(), rec.frame.data.size());

  std::array<char, kMaxCandumpLineLength> out{};
  const std::size_t n = format_candump_line(rec, out, timestamps);
  FUZZ_CHECK(n <= out.size());
  std::ostringstream stream;
  CandumpWriter writer(stream, {.timestamps = timestamps});
  bool thrown = false;
  try {
    writer.write(rec);
  } catch (const std::invalid_argument& e) {
    thrown = true;
    FUZZ_CHECK(std::string_view(e.what()).size() > 0);
  }
  FUZZ_CHECK(thrown == (n == 0));
  if (n == 0) {
    FUZZ_CHECK(stream.str().empty());
    return 0;
  }
  const std::string_view line(out.data(), n);
  FUZZ_CHECK(stream.str() == line);
  FUZZ_CHECK(line.back() == '\n');
  FUZZ_CHECK(line.find('\n') == n - 1);
  CandumpRecord again;
  std::string error;
  const bool parsed = parse_candump_line(line.substr(0, n - 1), again, &error);
  if (!parsed) std::fprintf(stderr, "written: %.*s  read back: %s\n", static_cast<int>(n - 1), line.data(), error.c_str());
  FUZZ_CHECK(parsed);
  FUZZ_CHECK(again.interface == rec.interface);
  FUZZ_CHECK(again.has_timestamp == timestamps);
  if (timestamps) {
    FUZZ_CHECK(again.precision == rec.precision);
    const std::int64_t unit = rec.precision == TimestampPrecision::nanoseconds ? 1 : 1000;
    FUZZ_CHECK(again.timestamp.count() == rec.timestamp.count() / unit * unit);
  }
  FUZZ_CHECK(again.direction == rec.direction);
  // The frame as written: a frame the bus would not carry is written as what it says (an id
  // masked to its width, a length capped) or refused; what reads back writes the same line.
  std::array<char, kMaxCandumpLineLength> twice{};
  const std::size_t m = format_candump_line(again, twice, timestamps);
  FUZZ_CHECK(m == n && std::string_view(twice.data(), m) == line);
  return 0;
}
