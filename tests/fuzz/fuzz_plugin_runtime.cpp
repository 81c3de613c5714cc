// libFuzzer target: the plugin's runtime path. An instance of one of a few configurations is
// activated at a cycle period from the input, then driven by an arbitrary stream of cycles
// (targets, measurements, timestamps in any order, NaN and infinities included) with the
// worker run in between and commands mixed in. Invariants: process() answers ok (or
// invalid_argument before a first finite target) with a finite shaped target, and never
// throws; the worker and the status never throw.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>

#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/instance.hpp"
#include "fuzz_input.hpp"

namespace pl = autoshaper::plugin;

namespace {

const char* kConfigs[] = {
    R"({"axes": [{"node_id": 1}]})",
    R"({"axes": [{"node_id": 1, "initial_shaper": {"type": "zvd", "frequency_hz": 8, "damping_ratio": 0.05}},
                 {"node_id": 2, "mode": "recommend", "signal": "following_error"}],
        "ring_capacity": 256})",
    R"({"axes": [{"node_id": 3, "initial_shaper": {"impulses": [{"time_s": 0, "amplitude": 1.5},
                 {"time_s": 0.02, "amplitude": -1.0}, {"time_s": 0.04, "amplitude": 0.5}]},
                 "identification": {"window_s": 0.8, "min_window_s": 0.2, "min_run_samples": 16},
                 "swap": {"crossfade_s": 0.01}}], "ring_capacity": 64, "event_capacity": 16})",
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  autoshaper::fuzz::FuzzInput in(data, size);
  std::string error;
  auto config = pl::parse_config(kConfigs[in.u8() % 3], &error);
  FUZZ_CHECK(config.has_value());
  const auto axes = static_cast<std::uint32_t>(config->axes.size());
  pl::Instance inst(std::move(*config));
  const double periods[] = {1e-5, 1e-4, 5e-4, 1e-3, 4e-3, 0.01, 0.04, 0.1};
  const double period = periods[in.u8() % 8];
  if (inst.activate(period, &error, /*start_worker=*/false) != pl::Result::ok) {
    FUZZ_CHECK(!error.empty());
    return 0;
  }
  const auto period_ns = static_cast<std::int64_t>(period * 1e9);
  std::int64_t t_ns = static_cast<std::int64_t>(in.u64());
  double target = 0.0;
  std::uint32_t cycles = 0;
  bool primed[2] = {false, false};
  while (!in.empty() && cycles < 4000) {
    const std::uint8_t op = in.u8();
    const std::uint32_t axis = op & 1u;
    // Mostly a step of the target; sometimes any bit pattern, a stamp jump or a command.
    if ((op & 0xF0u) == 0xF0u) {
      target = in.f64();
    } else {
      target += static_cast<double>(static_cast<std::int8_t>(in.u8())) * 10.0;
    }
    if ((op & 0x0Cu) == 0x0Cu) {
      t_ns = static_cast<std::int64_t>(in.u64());
    } else {
      t_ns = static_cast<std::int64_t>(static_cast<std::uint64_t>(t_ns) + static_cast<std::uint64_t>(period_ns));
    }
    pl::RtMeasurement m[3];
    const std::size_t count = (op >> 1) & 3u;
    for (std::size_t k = 0; k < count && k < 3; ++k) {
      m[k].position = (op & 0x20u) ? in.f64() : target + static_cast<std::int8_t>(in.u8());
      // Wrapping arithmetic: the stamp may lie anywhere, the harness must not overflow.
      m[k].timestamp_ns = static_cast<std::int64_t>(static_cast<std::uint64_t>(t_ns) -
                                                    static_cast<std::uint64_t>(in.u16()));
      m[k].fresh = in.flag();
    }
    double shaped = std::numeric_limits<double>::quiet_NaN();
    const pl::Result r = inst.process(axis, t_ns, target, m, count, &shaped);
    if (axis < axes) {
      if (std::isfinite(target)) primed[axis] = true;
      if (primed[axis]) {
        FUZZ_CHECK(r == pl::Result::ok);
        FUZZ_CHECK(std::isfinite(shaped));
      } else {
        FUZZ_CHECK(r == pl::Result::invalid_argument);
      }
    } else {
      FUZZ_CHECK(r == pl::Result::no_such_axis);
    }
    ++cycles;
    if (cycles % 256 == 0) inst.run_worker_once();
    if ((op & 0xC0u) == 0xC0u && in.u8() < 8) {
      const pl::TunerCommand cmds[] = {pl::TunerCommand::reidentify, pl::TunerCommand::freeze,
                                       pl::TunerCommand::roll_back, pl::TunerCommand::reset,
                                       pl::TunerCommand::set_mode};
      const char* args[] = {"", "on", "off", "auto", "recommend", "fixed", "x"};
      (void)inst.command(axis, cmds[in.u8() % 5], args[in.u8() % 7], &error);
    }
  }
  inst.run_worker_once();
  FUZZ_CHECK(!inst.status_json().empty());
  FUZZ_CHECK(inst.deactivate() == pl::Result::ok);
  return 0;
}
