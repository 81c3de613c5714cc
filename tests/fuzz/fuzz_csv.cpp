// libFuzzer target: a CSV recording (time_s,target,measured) through the streaming reader, in
// lenient and strict mode. Never crashes; every row it returns is finite and in time order.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "autoshaper/identification/csv_reader.hpp"

using namespace autoshaper::identification;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (bool strict : {false, true}) {
    std::istringstream in(text);
    try {
      CsvReader reader(in, {.strict = strict});
      CsvRow row;
      double last = -INFINITY;
      while (reader.next(row)) {
        if (!std::isfinite(row.time_s) || !std::isfinite(row.target) || !std::isfinite(row.measured)) std::abort();
        if (row.time_s < last) std::abort();
        last = row.time_s;
      }
    } catch (const CsvError& e) {
      if (std::string(e.what()).empty()) std::abort();  // errors say what
    }
  }
  return 0;
}
