// libFuzzer target: the command line's structured values, as a user types them: identify's
// --signal (first byte even; the node from the second) and design's --constraints blocks
// (odd). A spec parses into one the command can use (COB-ID <= 7FF, the bytes inside a classic
// frame, a finite non-zero scale; a valid mode, a derivative order 0..8) and the signal's value
// is extracted from any frame; or it is refused with a UsageError naming the flag and the
// spec. Nothing else is thrown.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "autoshaper/can_io/frame.hpp"
#include "fuzz_input.hpp"
#include "values.hpp"

namespace cli = autoshaper::cli;
namespace shaping = autoshaper::shaping;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  const bool signal = (data[0] & 1u) == 0;
  const int node = 1 + data[1] % 127;
  const std::string text(reinterpret_cast<const char*>(data + 2), size - 2);
  if (signal) {
    try {
      const cli::SignalSpec s = cli::parse_signal(text, node);
      FUZZ_CHECK(s.cob_id <= 0x7FF);
      FUZZ_CHECK(s.offset + s.size() <= 8);
      FUZZ_CHECK(std::isfinite(s.scale) && s.scale != 0.0);
      autoshaper::can_io::CanFrame f;
      f.len = 8;
      for (std::size_t i = 0; i < 8; ++i) f.data[i] = static_cast<std::uint8_t>(text.size() * 37 + i * 101);
      const double v = cli::extract(f, s);
      FUZZ_CHECK(s.type == "f32" || std::isfinite(v));
    } catch (const cli::UsageError& e) {
      FUZZ_CHECK(std::string_view(e.what()).starts_with("--signal '"));
    }
    return 0;
  }
  try {
    const shaping::ModeConstraint c = cli::parse_constraint(text);
    FUZZ_CHECK(std::isfinite(c.mode.natural_frequency_rad_s) && c.mode.natural_frequency_rad_s > 0.0);
    FUZZ_CHECK(c.mode.damping_ratio >= 0.0 && c.mode.damping_ratio < 1.0);
    FUZZ_CHECK(c.derivative_order >= 0 && c.derivative_order <= 8);
  } catch (const cli::UsageError& e) {
    FUZZ_CHECK(std::string_view(e.what()).starts_with("--constraints '"));
  }
  return 0;
}
