// libFuzzer target: the plugin's JSON configuration. Any bytes are either a valid
// configuration or refused with a message; never a crash, never an exception.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "autoshaper/plugin/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::string error;
  const auto config = autoshaper::plugin::parse_config(text, &error);
  if (!config && error.empty()) std::abort();  // a refusal names its reason
  return 0;
}
