// tsc_hz: the rate of the x86 time-stamp counter, in counts per second, on one line.
//
// LinuxCNC's uspace rtapi_get_clocks() is the raw TSC, and every HAL function's `.time` pin
// is a difference of two of its readings; hal_bench.py converts them to nanoseconds with this
// rate. Measured against CLOCK_MONOTONIC over 5 × 100 ms; the median is printed.
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <thread>

#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#endif

int main() {
#if defined(__x86_64__) || defined(__i386__)
  std::array<double, 5> rates{};
  for (double& rate : rates) {
    const auto t0 = std::chrono::steady_clock::now();
    const uint64_t c0 = __rdtsc();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const uint64_t c1 = __rdtsc();
    const auto t1 = std::chrono::steady_clock::now();
    rate = static_cast<double>(c1 - c0) / std::chrono::duration<double>(t1 - t0).count();
  }
  std::sort(rates.begin(), rates.end());
  std::printf("%.0f\n", rates[rates.size() / 2]);
  return 0;
#else
  std::fprintf(stderr, "tsc_hz: not an x86 machine: rtapi_get_clocks is not the TSC here\n");
  return 1;
#endif
}
