// libFuzzer target: the closed-form shaper designs and their discretization on a sample grid,
// for any type, frequency, damping, tolerance and period (NaN, infinities and denormals
// included). Either InvalidArgument, or a shaper whose amplitudes sum to 1 at increasing
// times, placed on the grid with V finite.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/discretization.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "fuzz_input.hpp"

namespace sh = autoshaper::shaping;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  autoshaper::fuzz::FuzzInput in(data, size);
  const auto& types = sh::all_shaper_types();
  const sh::ShaperType type = types[in.u8() % types.size()];
  // Half the inputs in a sensible range, half any bit pattern.
  const bool raw = in.flag();
  const double f = raw ? in.f64() : 0.1 + (in.u16() / 65535.0) * 500.0;
  const double z = raw ? in.f64() : (in.u16() / 65535.0) * 0.99;
  const double tol = raw ? in.f64() : 0.01 + (in.u8() / 255.0) * 0.5;
  const double period = raw ? in.f64() : 1e-5 + (in.u16() / 65535.0) * 0.05;
  sh::Shaper s;
  try {
    s = sh::design_shaper(type, sh::Mode::from_hz(f, z), tol);
  } catch (const sh::InvalidArgument&) {
    return 0;
  }
  double sum = 0.0, last = -1.0;
  for (const sh::Impulse& i : s.impulses()) {
    FUZZ_CHECK(std::isfinite(i.time_s) && std::isfinite(i.amplitude));
    FUZZ_CHECK(i.time_s > last);
    last = i.time_s;
    sum += i.amplitude;
  }
  FUZZ_CHECK(std::abs(sum - 1.0) < 1e-6);
  const sh::Mode mode = sh::Mode::from_hz(f, z);
  try {
    const sh::Shaper rounded = sh::round_to_samples(s, period);
    FUZZ_CHECK(std::isfinite(sh::residual_vibration(rounded, mode)));
    const sh::Shaper d = sh::discretize(s, period, {.design_modes = {mode}});
    FUZZ_CHECK(std::isfinite(sh::residual_vibration(d, mode)));
  } catch (const sh::InvalidArgument&) {
  }
  return 0;
}
