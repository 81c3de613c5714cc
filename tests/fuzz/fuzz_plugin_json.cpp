// libFuzzer target: the plugin's status and event JSON. An instance (one of two
// configurations) runs moves of an arbitrary shape (steps, ramps, any bit pattern) through a
// mode of a frequency and damping from the input, with the worker in between; at points the
// input chooses, the status is read and the events are taken into buffers of any size.
// Invariants: every axis status holds only finite numbers (a NaN would be printed as null),
// the status text parses as one object with an "axes" array; take() writes whole lines
// (NUL-terminated, `written` bytes) or, when not even the first fits, nothing; every line is
// one JSON object naming its event.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/instance.hpp"
#include "autoshaper/plugin/tuner.hpp"
#include "fuzz_input.hpp"

namespace pl = autoshaper::plugin;

namespace {

const char* kConfigs[] = {
    R"({"axes": [{"node_id": 1, "identification": {"window_s": 0.6, "min_window_s": 0.2}}], "event_capacity": 64})",
    R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zvd", "frequency_hz": 8, "damping_ratio": 0.05}},
                 {"node_id": 2, "mode": "recommend"}], "ring_capacity": 256, "event_capacity": 16})",
};

void check_finite(const nlohmann::json& j) {
  if (j.is_number_float()) FUZZ_CHECK(std::isfinite(j.get<double>()));
  if (j.is_structured())
    for (const auto& v : j) check_finite(v);
}

void check_events(pl::Instance& inst, std::size_t size) {
  std::vector<char> buffer(size + 1, '\x7f');
  std::size_t written = 12345;
  const std::size_t pending = inst.events().pending();
  const bool ok = inst.events().take(buffer.data(), size, &written);
  FUZZ_CHECK(buffer[size] == '\x7f');  // nothing past the size given
  if (size == 0) return;
  FUZZ_CHECK(written < size && buffer[written] == '\0' && std::strlen(buffer.data()) == written);
  if (!ok) {
    FUZZ_CHECK(written == 0 && pending > 0);
    return;
  }
  std::size_t start = 0;
  while (start < written) {
    const char* end = static_cast<const char*>(std::memchr(buffer.data() + start, '\n', written - start));
    FUZZ_CHECK(end != nullptr);
    const char* first = buffer.data() + start;
    const auto line = nlohmann::json::parse(first, end, nullptr, false);
    FUZZ_CHECK(line.is_object() && line.contains("event") && line["event"].is_string());
    start = static_cast<std::size_t>(end - buffer.data()) + 1;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  autoshaper::fuzz::FuzzInput in(data, size);
  std::string error;
  auto config = pl::parse_config(kConfigs[in.u8() % 2], &error);
  FUZZ_CHECK(config.has_value());
  const auto axes = static_cast<std::uint32_t>(config->axes.size());
  pl::Instance inst(std::move(*config));
  const double period = (in.u8() & 1u) ? 1e-3 : 4e-3;
  if (inst.activate(period, &error, /*start_worker=*/false) != pl::Result::ok) return 0;
  const double f_hz = 2.0 + (in.u8() % 64) * 0.5;
  const double zeta = 0.005 + (in.u8() % 32) * 0.01;
  const double w = 2.0 * 3.14159265358979 * f_hz;
  double x[2] = {0, 0}, v[2] = {0, 0}, target[2] = {0, 0};
  std::int64_t t_ns = 1'000'000'000;
  const auto period_ns = static_cast<std::int64_t>(period * 1e9);
  std::uint32_t cycles = 0;
  while (!in.empty() && cycles < 6000) {
    const std::uint8_t op = in.u8();
    // A move: a step, a ramp of `len` cycles, or any bit pattern; then a rest.
    const double to = (op & 0xF0u) == 0xF0u ? in.f64() : static_cast<std::int8_t>(in.u8()) * 50.0;
    const std::uint32_t len = 1 + in.u8() % 64;
    const std::uint32_t rest = 50 + in.u8() * 4u;
    for (std::uint32_t k = 0; k < len + rest && cycles < 6000; ++k, ++cycles, t_ns += period_ns) {
      for (std::uint32_t a = 0; a < axes; ++a) {
        const double from = target[a];
        const double goal = k < len ? from + (to - from) / static_cast<double>(len - k) : to;
        target[a] = std::isfinite(goal) ? goal : from;
        double shaped = 0.0;
        pl::RtMeasurement m;
        m.position = x[a];
        m.timestamp_ns = t_ns;
        m.fresh = true;
        (void)inst.process(a, t_ns, (op & 0xF0u) == 0xF0u && k == 0 ? to : target[a], &m, 1, &shaped);
        if (std::isfinite(shaped)) {
          // The axis: x'' = ω²(u - x) - 2ζω x', at 10 substeps a cycle.
          for (int s = 0; s < 10; ++s) {
            const double h = period / 10.0;
            const double acc = w * w * (shaped - x[a]) - 2.0 * zeta * w * v[a];
            v[a] += h * acc;
            x[a] += h * v[a];
          }
          if (!std::isfinite(x[a]) || !std::isfinite(v[a])) x[a] = v[a] = 0.0;
        }
      }
      if (cycles % 128 == 0) inst.run_worker_once();
    }
    const std::uint8_t look = in.u8();
    if ((look & 3u) == 3u) {
      for (std::uint32_t a = 0; a < axes; ++a) check_finite(inst.tuner(a).status());
      const auto status = nlohmann::json::parse(inst.status_json(), nullptr, false);
      FUZZ_CHECK(status.is_object() && status.contains("axes") && status["axes"].is_array());
    }
    if ((look & 12u) != 0) check_events(inst, (look >> 4) == 15 ? in.u16() % 8192 : (look >> 4) * 40u);
  }
  inst.run_worker_once();
  for (std::uint32_t a = 0; a < axes; ++a) check_finite(inst.tuner(a).status());
  check_events(inst, 1 << 16);
  FUZZ_CHECK(inst.deactivate() == pl::Result::ok);
  return 0;
}
