// process() latency with the worker busy at the same time.
//  1. One axis in closed loop with a plant (moves every 1.5 s, so the worker identifies and
//     redesigns), plus a second thread redesigning continuously: ns per process() call,
//     p50 / p99 / p99.9 (clock overhead subtracted).
//  2. 64 axes at 4 kHz: CPU time of the cycle thread per simulated second, as a share of one
//     core.
// Usage: bench_plugin [seconds_simulated_for_part_1 (default 60)] [--fifo]
#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include "autoshaper/plugin/instance.hpp"
#include "autoshaper/plugin/redesign.hpp"

using namespace autoshaper;
using namespace autoshaper::plugin;

namespace {

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

inline std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1'000'000'000LL + ts.tv_nsec;
}

double percentile(std::vector<double>& v, double p) {
  const auto k = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// A move of `distance` counts every `period` cycles (trapezoid-ish: a smoothstep).
double program(std::int64_t k, std::int64_t period, std::int64_t move, double distance) {
  const std::int64_t n = k / period, phase = k % period;
  const double base = distance * static_cast<double>(n % 2);
  const double dir = n % 2 ? -1.0 : 1.0;
  const double s = phase >= move ? 1.0 : static_cast<double>(phase) / static_cast<double>(move);
  return std::round(base + dir * distance * s * s * (3.0 - 2.0 * s));
}

// A 4 Hz, ζ = 0.02 mode driven by the shaped target (exact ZOH step).
struct Mode {
  double y = 0, v = 0;
  double step(double u, double t) {
    const double w = 2 * std::numbers::pi * 4.0, z = 0.02, a = z * w, wd = w * std::sqrt(1 - z * z);
    const double e0 = y - u, b = (v + a * e0) / wd, ex = std::exp(-a * t);
    const double c = std::cos(wd * t), s = std::sin(wd * t);
    y = u + ex * (e0 * c + b * s);
    v = ex * (-a * (e0 * c + b * s) + (-e0 * wd * s + b * wd * c));
    return y;
  }
};

// Asks for SCHED_FIFO on the calling (cycle) thread, as a host would; says what it got.
void try_fifo(bool want) {
  static bool said = false;
  if (!want) {
    if (!said) fmt::print("scheduling: SCHED_OTHER (pass --fifo for SCHED_FIFO on the cycle thread)\n");
    said = true;
    return;
  }
  sched_param p{};
  p.sched_priority = 10;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
  if (!said) fmt::print("scheduling: {}\n", rc == 0 ? "SCHED_FIFO 10 on the cycle thread"
                                           : fmt::format("SCHED_FIFO refused ({})", rc));
  said = true;
}

void back_to_other() {
  sched_param p{};
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &p);
}

void one_axis(double seconds, bool fifo) {
  const double period = 1e-3;
  std::string error;
  auto config = parse_config(R"({"axes": [{"node_id": 1}], "worker_period_s": 0.002})", &error);
  Instance instance(std::move(*config));
  instance.activate(period, &error);

  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> redesigns{0};
  std::thread designer([&] {  // continuous redesign load beside the instance's worker
    identification::ModeEstimate e;
    e.frequency_hz = 4.0;
    e.damping_ratio = 0.02;
    e.frequency_std_hz = 0.02;
    e.damping_ratio_std = 0.003;
    e.contribution = 1.0;
    const AxisConfig axis;
    while (!stop) {
      e.frequency_hz = 3.0 + static_cast<double>(redesigns % 100) * 0.02;
      const auto out = design_shaper(std::span(&e, 1), axis, period, {});
      (void)out;
      redesigns.fetch_add(1);
    }
  });

  // Clock overhead.
  std::vector<double> overhead(100000);
  for (auto& o : overhead) {
    const std::int64_t a = now_ns();
    const std::int64_t b = now_ns();
    o = static_cast<double>(b - a);
  }
  const double clock_ns = percentile(overhead, 0.5);

  const auto cycles = static_cast<std::int64_t>(seconds / period);
  std::vector<double> ns, after_sleep;
  ns.reserve(static_cast<std::size_t>(cycles));
  after_sleep.reserve(static_cast<std::size_t>(cycles / 50 + 1));
  Mode plant;
  double measured = 0.0;
  try_fifo(fifo);  // after the worker and the designer threads exist: they stay SCHED_OTHER
  const auto wall0 = std::chrono::steady_clock::now();
  for (std::int64_t k = 0; k < cycles; ++k) {
    const double target = program(k, 1500, 400, 20000.0);
    RtMeasurement m{measured, k * 1'000'000, true};
    double shaped = 0.0;
    const std::int64_t a = now_ns();
    instance.process(0, k * 1'000'000, target, &m, &shaped);
    const std::int64_t b = now_ns();
    ns.push_back(static_cast<double>(b - a) - clock_ns);
    if (k % 50 == 0) after_sleep.push_back(ns.back());
    measured = std::round(plant.step(shaped, period));
    // Pace loosely (every 50 cycles) so that the worker sees the moves at about real time / 5.
    if (k % 50 == 49) {
      const auto due = wall0 + std::chrono::duration<double>(static_cast<double>(k) * period / 5.0);
      std::this_thread::sleep_until(due);
    }
  }
  back_to_other();
  stop = true;
  designer.join();
  instance.run_worker_once();
  const std::string status = instance.status_json();
  instance.deactivate();
  double mean = 0.0;
  for (double x : ns) mean += x;
  mean /= static_cast<double>(ns.size());
  std::sort(ns.begin(), ns.end());
  auto at = [&](double p) { return ns[static_cast<std::size_t>(p * static_cast<double>(ns.size() - 1))]; };
  const auto j = nlohmann::json::parse(status)["axes"][0];
  fmt::print("one axis, 1 kHz, {} calls, worker live + {} redesigns beside it; swaps {}, "
             "identified moves {}\n",
             ns.size(), redesigns.load(), j["swaps"].get<int>(), j["identified_moves"].get<int>());
  fmt::print("  process ns/call: mean {:.0f}  p50 {:.0f}  p99 {:.0f}  p99.9 {:.0f}  max {:.0f}  "
             "(clock overhead {:.0f} ns subtracted)\n",
             mean, at(0.5), at(0.99), at(0.999), ns.back(), clock_ns);
  std::sort(after_sleep.begin(), after_sleep.end());
  fmt::print("  of which the first call after each sleep (cold caches, the worker has just read the "
             "ring): p50 {:.0f}  p99 {:.0f}  ({} calls)\n",
             after_sleep[after_sleep.size() / 2],
             after_sleep[static_cast<std::size_t>(0.99 * static_cast<double>(after_sleep.size() - 1))],
             after_sleep.size());
}

void many_axes(int axes, double rate_hz, double seconds, bool fifo) {
  const double period = 1.0 / rate_hz;
  std::string json = R"({"axes": [)";
  for (int i = 0; i < axes; ++i)
    json += fmt::format(R"({}{{"node_id": {}, "initial_shaper": {{"type": "zvd", "frequency_hz": {}}}}})",
                        i ? "," : "", i + 1, 3.0 + 0.1 * i);
  json += R"(], "ring_capacity": 16384})";
  std::string error;
  auto config = parse_config(json, &error);
  if (!config) {
    fmt::print("config: {}\n", error);
    return;
  }
  Instance instance(std::move(*config));
  instance.activate(period, &error);
  const auto cycles = static_cast<std::int64_t>(seconds * rate_hz);
  const std::int64_t period_ns = std::llround(period * 1e9);
  std::vector<double> shaped(static_cast<std::size_t>(axes), 0.0);
  double cpu = 0.0;
  std::vector<double> per_call;
  per_call.reserve(static_cast<std::size_t>(cycles / 10 * axes + axes));
  std::int64_t clock_ns = 0;
  {
    std::vector<std::int64_t> o(10000);
    for (auto& x : o) {
      const std::int64_t a = now_ns();
      x = now_ns() - a;
    }
    std::sort(o.begin(), o.end());
    clock_ns = o[o.size() / 2];
  }
  try_fifo(fifo);
  const auto wall0 = std::chrono::steady_clock::now();
  for (std::int64_t k = 0; k < cycles; ++k) {
    const bool timed = k % 10 == 5;  // every 10th cycle: each call timed on its own
    const double c0 = thread_cpu_s();
    for (int i = 0; i < axes; ++i) {
      const double target = program(k + 37 * i, 6000, 1600, 20000.0);
      RtMeasurement m{shaped[static_cast<std::size_t>(i)], k * period_ns, true};
      const std::int64_t a = timed ? now_ns() : 0;
      instance.process(static_cast<std::uint32_t>(i), k * period_ns, target, &m,
                       &shaped[static_cast<std::size_t>(i)]);
      if (timed) per_call.push_back(static_cast<double>(now_ns() - a - clock_ns));
    }
    cpu += thread_cpu_s() - c0;
    if (k % 400 == 399)  // real time, so that the worker keeps up as it would in production
      std::this_thread::sleep_until(wall0 + std::chrono::duration<double>(static_cast<double>(k) * period));
  }
  back_to_other();
  const std::string status = instance.status_json();
  instance.deactivate();
  std::uint64_t overflows = 0;
  for (const auto& a : nlohmann::json::parse(status)["axes"]) overflows += a["ring_overflows"].get<std::uint64_t>();
  fmt::print("{} axes at {:.0f} Hz for {} s: cycle thread CPU {:.3f} s per simulated s = {:.2f} % "
             "of one core ({:.0f} ns per axis call incl. the CPU-clock reads); ring overflows {}\n",
             axes, rate_hz, seconds, cpu / seconds, 100.0 * cpu / seconds,
             1e9 * cpu / static_cast<double>(cycles * axes), overflows);
  std::sort(per_call.begin(), per_call.end());
  auto at = [&](double p) {
    return per_call[static_cast<std::size_t>(p * static_cast<double>(per_call.size() - 1))];
  };
  fmt::print("  per axis call (every 10th cycle timed): p50 {:.0f}  p99 {:.0f}  p99.9 {:.0f} ns\n",
             at(0.5), at(0.99), at(0.999));
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 60.0;
  bool fifo = false;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--fifo") fifo = true;
    else seconds = std::atof(argv[i]);
  }
  one_axis(seconds, fifo);
  many_axes(64, 4000.0, std::max(1.0, seconds / 10.0), fifo);
  return 0;
}
