// libFuzzer target: the host's configuration and its move program, and the program planner
// on whatever parses. The first byte picks which. Bad input is a HostError with a message;
// a program that parses plays with every target finite.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/host/config.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"
#include "autoshaper/shaping/shaper.hpp"
#include "fuzz_input.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  using namespace autoshaper::host;
  if ((data[0] & 1u) == 0) {
    try {
      const HostConfig c = parse_host_config(text);
      FUZZ_CHECK(!c.plugin_config_json.empty());
    } catch (const HostError& e) {
      FUZZ_CHECK(std::string_view(e.what()).size() > 0);
    }
    return 0;
  }
  MoveProgram program;
  try {
    program = parse_program(text);
  } catch (const HostError& e) {
    FUZZ_CHECK(std::string_view(e.what()).size() > 0);
    return 0;
  }
  try {
    ProgramPlayer player(program, std::vector<double>(program.axes.size(), 0.0));
    const double end = player.end_s();
    FUZZ_CHECK(std::isfinite(end) && end >= 0.0);
    // A few hundred points over the whole program, in order per axis.
    for (int k = 0; k <= 256; ++k) {
      const double t = end * k / 256.0;
      for (std::size_t a = 0; a < player.axis_count(); ++a) FUZZ_CHECK(std::isfinite(player.target(a, t)));
    }
  } catch (const HostError&) {
  } catch (const autoshaper::shaping::InvalidArgument&) {
  }
  return 0;
}
