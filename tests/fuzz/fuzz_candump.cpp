// libFuzzer target: one candump log line, and a whole log through the streaming reader in both
// modes. Whatever the bytes, parsing never crashes, and a line that parses writes back to
// text that parses to the same frame.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>
#include <string_view>

#include "autoshaper/can_io/candump.hpp"

using namespace autoshaper::can_io;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  CandumpRecord rec;
  std::string error;
  if (parse_candump_line(text, rec, &error)) {
    std::array<char, kMaxCandumpLineLength> out{};
    const std::size_t n = format_candump_line(rec, out);
    if (n > 0) {
      CandumpRecord again;
      std::string_view line(out.data(), n);
      if (!line.empty() && line.back() == '\n') line.remove_suffix(1);
      if (!parse_candump_line(line, again, &error) || !(again.frame == rec.frame)) std::abort();
    }
  }
  for (bool strict : {true, false}) {
    std::istringstream in{std::string(text)};
    CandumpReader reader(in, {.strict = strict});
    CandumpParseError e;
    for (int i = 0; i < 10000; ++i) {
      const ReadStatus st = reader.read(rec, &e);
      if (st == ReadStatus::end_of_input || st == ReadStatus::stream_error) break;
      if (st == ReadStatus::malformed && e.line == 0) std::abort();  // errors say where
    }
  }
  return 0;
}
