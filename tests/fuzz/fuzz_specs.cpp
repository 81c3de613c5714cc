// libFuzzer target: the virtual axis's --drift specs ([MODE:]CHANGE@WHEN[+RAMP]). Any text
// parses into a valid drift or is refused with InvalidArgument naming the spec; never a
// cast out of range (UBSan) or another exception.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/sim/drift.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const autoshaper::sim::FrequencyDrift d = autoshaper::sim::parse_drift(text);
    std::string error;
    FUZZ_CHECK(d.is_valid(&error));
    FUZZ_CHECK(!autoshaper::sim::to_string(d).empty());
  } catch (const autoshaper::shaping::InvalidArgument& e) {
    FUZZ_CHECK(std::string_view(e.what()).find("drift") != std::string_view::npos);
  }
  return 0;
}
