// Real-time latency of the plugin in the reference host (issue 5, item 5). Not a Google
// Benchmark and not a test: it takes real time (10^6 cycles at 1 kHz is 17 minutes).
//
//   bench_latency [--rate-hz 1000] [--cycles 1000000] [--axes 2] [--priority 80] [--csv FILE]
//
// One thread runs the host's cycle at the SYNC period, woken by clock_nanosleep(TIMER_ABSTIME)
// on CLOCK_MONOTONIC: HostCycle::cycle (tools/host: the CiA 402 master, the move program, the
// plugin's process() per axis, SYNC and RPDOs) over the in-process bus, then the virtual
// drives (flexible plants with ringing modes) answer with their TPDOs for the next cycle. The
// plugin is loaded as the host loads it (dlopen, the C ABI) through a pass-through shim
// (timing_shim.cpp) that times each process() call. The moves ring, so the plugin's worker
// identifies after every move, and the first mode's frequency steps by ±25 % every 6 moves so
// that it also redesigns and swaps: real load on the other core, not a spin loop. A control
// thread reads status and events every 100 ms, as a host's would.
//
// Per cycle it records: the wake-up latency (actual - intended wake time, cyclictest-style),
// the time of HostCycle::cycle, and the time of each process() call. It prints, for each, a
// log2 histogram, p50, p99, p99.9, p99.99 and the maximum, and the number of cycles whose
// wake-up was late by more than one period. It asks for mlockall and SCHED_FIFO for the cycle
// thread (after the worker and control threads exist, which stay SCHED_OTHER) and says what
// it got; without SCHED_FIFO the figures are SCHED_OTHER's, and it says so with the errno.
#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <dlfcn.h>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"
#include "autoshaper/host/realtime.hpp"
#include "autoshaper/host/virtual_axis.hpp"

#ifndef AUTOSHAPER_PLUGIN_PATH
#error "AUTOSHAPER_PLUGIN_PATH must name libautoshaper_plugin.so"
#endif
#ifndef AUTOSHAPER_TIMING_SHIM_PATH
#error "AUTOSHAPER_TIMING_SHIM_PATH must name the timing shim"
#endif

namespace {

using namespace autoshaper;
using std::chrono::nanoseconds;

struct ShimState {
  std::uint32_t count;
  std::uint32_t ns[64];
};

struct Options {
  double rate_hz = 1000.0;
  std::uint64_t cycles = 1'000'000;
  std::size_t axes = 2;
  int priority = 80;
  std::string csv;
  std::string plugin = AUTOSHAPER_PLUGIN_PATH;
};

[[noreturn]] void usage(const char* why) {
  std::fprintf(stderr,
               "bench_latency: %s\nusage: bench_latency [--rate-hz HZ] [--cycles N] [--axes N] "
               "[--priority P] [--csv FILE] [--plugin PATH]\n",
               why);
  std::exit(2);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(("missing value after " + a).c_str());
      return argv[++i];
    };
    char* end = nullptr;
    if (a == "--rate-hz") {
      const std::string v = value();
      o.rate_hz = std::strtod(v.c_str(), &end);
      if (*end || !(o.rate_hz >= 10 && o.rate_hz <= 20000)) usage(("--rate-hz: bad value " + v).c_str());
    } else if (a == "--cycles") {
      const std::string v = value();
      o.cycles = std::strtoull(v.c_str(), &end, 10);
      if (*end || o.cycles < 1000) usage(("--cycles: bad value " + v + " (>= 1000)").c_str());
    } else if (a == "--axes") {
      const std::string v = value();
      o.axes = std::strtoul(v.c_str(), &end, 10);
      if (*end || o.axes < 1 || o.axes > 32) usage(("--axes: bad value " + v + " (1..32)").c_str());
    } else if (a == "--priority") {
      const std::string v = value();
      o.priority = static_cast<int>(std::strtol(v.c_str(), &end, 10));
      if (*end || o.priority < 1 || o.priority > 99) usage(("--priority: bad value " + v).c_str());
    } else if (a == "--csv") {
      o.csv = value();
    } else if (a == "--plugin") {
      o.plugin = value();
    } else {
      usage(("unknown argument " + a).c_str());
    }
  }
  return o;
}

std::int64_t mono_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

// The host's time base: CLOCK_REALTIME, like SocketCAN's receive timestamps and the in-process
// bus's SystemBusClock (the host command does the same); the sleeps are on CLOCK_MONOTONIC.
nanoseconds realtime_now() noexcept {
  timespec t{};
  clock_gettime(CLOCK_REALTIME, &t);
  return std::chrono::seconds(t.tv_sec) + nanoseconds(t.tv_nsec);
}

timespec to_timespec(std::int64_t ns) {
  timespec t{};
  t.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  t.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  return t;
}

// Durations in ns, with exact percentiles (sorted copy) and a log2 histogram.
struct Series {
  std::string name;
  std::vector<std::uint32_t> v;
  std::vector<std::uint32_t> sorted;
  void finish() {
    sorted = v;
    std::sort(sorted.begin(), sorted.end());
  }
  double pct(double p) const {
    if (sorted.empty()) return 0.0;
    const auto k = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(sorted.size()))) ;
    return sorted[std::min(sorted.size() - 1, k == 0 ? 0 : k - 1)];
  }
  std::uint32_t max() const { return sorted.empty() ? 0 : sorted.back(); }
  // bin b: [2^b, 2^(b+1)) ns; bin 0 also holds 0.
  std::vector<std::uint64_t> log2_bins() const {
    std::vector<std::uint64_t> bins(33, 0);
    for (std::uint32_t x : v) ++bins[x == 0 ? 0 : static_cast<std::size_t>(31 - __builtin_clz(x))];
    return bins;
  }
};

std::string human(double ns) {
  char b[32];
  if (ns < 1e3) std::snprintf(b, sizeof b, "%.0f ns", ns);
  else if (ns < 1e6) std::snprintf(b, sizeof b, "%.2f us", ns / 1e3);
  else std::snprintf(b, sizeof b, "%.2f ms", ns / 1e6);
  return b;
}

void print_series(const Series& s) {
  std::printf("\n%s (%zu samples)\n", s.name.c_str(), s.v.size());
  std::printf("  p50 %s   p99 %s   p99.9 %s   p99.99 %s   max %s\n", human(s.pct(50)).c_str(),
              human(s.pct(99)).c_str(), human(s.pct(99.9)).c_str(), human(s.pct(99.99)).c_str(),
              human(s.max()).c_str());
  const auto bins = s.log2_bins();
  std::size_t lo = 0, hi = 0;
  for (std::size_t b = 0; b < bins.size(); ++b)
    if (bins[b]) {
      if (!hi && !lo) lo = b;
      hi = b;
    }
  const std::uint64_t peak = *std::max_element(bins.begin(), bins.end());
  for (std::size_t b = lo; b <= hi; ++b) {
    const int bar = peak ? static_cast<int>(std::ceil(50.0 * static_cast<double>(bins[b]) / static_cast<double>(peak))) : 0;
    std::printf("  [%9s, %9s) %9llu %s\n", human(std::ldexp(1.0, static_cast<int>(b))).c_str(),
                human(std::ldexp(1.0, static_cast<int>(b) + 1)).c_str(),
                static_cast<unsigned long long>(bins[b]), std::string(bins[b] ? std::max(bar, 1) : 0, '#').c_str());
  }
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  const double period_s = 1.0 / o.rate_hz;
  const std::int64_t period_ns = std::llround(period_s * 1e9);

  try {
    // The shim first (it loads the real plugin), then the host opens the shim as its plugin.
    void* shim = dlopen(AUTOSHAPER_TIMING_SHIM_PATH, RTLD_NOW | RTLD_LOCAL);
    if (!shim) throw host::HostError(std::string("timing shim: ") + dlerror());
    auto shim_load = reinterpret_cast<bool (*)(const char*)>(dlsym(shim, "autoshaper_timing_shim_load"));
    auto shim_take = reinterpret_cast<ShimState* (*)()>(dlsym(shim, "autoshaper_timing_shim_take"));
    if (!shim_load || !shim_take || !shim_load(o.plugin.c_str()))
      throw host::HostError("timing shim: cannot load " + o.plugin);
    ShimState* shim_state = shim_take();

    // Configuration: like the demo (tools/host/src/demo.cpp), 1000 counts/mm.
    nlohmann::json cfg;
    cfg["host"] = {{"cycle_period_s", period_s}, {"heartbeat_ms", 100}};
    cfg["axes"] = nlohmann::json::array();
    for (std::size_t i = 0; i < o.axes; ++i)
      cfg["axes"].push_back({{"node_id", i + 1},
                             {"counts_per_unit", 1000.0},
                             {"bounds", {{"duration_max_s", 0.6}}},
                             {"identification", {{"window_s", 1.2}}}});
    const host::HostConfig host_config = host::parse_host_config(cfg.dump());
    host::PluginLibrary library(AUTOSHAPER_TIMING_SHIM_PATH);
    host::PluginInstance plugin(library, host_config.plugin_config_json);
    plugin.activate(period_s);  // the worker thread starts here (SCHED_OTHER)

    can_io::InProcessBus bus;
    can_io::EndpointOptions eo;
    eo.receive_capacity = 8192;
    can_io::CanChannel& host_channel = bus.add_endpoint("host", eo);
    can_io::CanChannel& drive_channel = bus.add_endpoint("drives", eo);
    std::vector<std::unique_ptr<host::VirtualAxis>> axes;
    std::vector<host::VirtualAxis*> axis_ptrs;
    std::vector<double> base_hz;
    for (std::size_t i = 0; i < o.axes; ++i) {
      host::VirtualAxisOptions vo;
      vo.node = static_cast<std::uint8_t>(i + 1);
      const double hz = i % 2 == 0 ? 4.0 + 0.5 * static_cast<double>(i) : 11.0 + 0.5 * static_cast<double>(i);
      base_hz.push_back(hz);
      vo.plant.modes = {{hz, i % 2 == 0 ? 0.02 : 0.05, 1.0}};
      vo.plant.cycle_period_s = period_s;
      vo.encoder = sim::EncoderOptions{1000.0, 0.5, 7 + i};
      axes.push_back(std::make_unique<host::VirtualAxis>(vo));
      axis_ptrs.push_back(axes.back().get());
    }
    host::VirtualAxisRunner drives(drive_channel, axis_ptrs);
    host::HostCycle host(host_config, host_channel, &plugin);

    // The control thread (SCHED_OTHER: created before the cycle thread asks for SCHED_FIFO).
    std::atomic<bool> stop{false};
    std::uint64_t status_reads = 0;
    std::string events;
    std::thread control([&] {
      while (!stop.load()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        (void)plugin.status_json();
        events += plugin.take_events();
        ++status_reads;
      }
    });

    const host::RealtimeReport rt = host::request_realtime(o.priority);
    std::printf("bench_latency: %.0f Hz (period %s), %llu cycles, %zu axes, plugin %s via the timing shim\n",
                o.rate_hz, human(static_cast<double>(period_ns)).c_str(),
                static_cast<unsigned long long>(o.cycles), o.axes, library.describe().c_str());
    std::printf("%s\n", rt.summary().c_str());
    if (!rt.fifo)
      std::printf("NOTE: SCHED_FIFO was not available (%s): the figures below are SCHED_OTHER's, on a "
                  "shared machine.\n", rt.scheduler.c_str());
    // Pre-fault the record buffers (they are locked too when mlockall succeeded).
    Series wake{"wake-up latency (actual - intended, cyclictest-style)", {}, {}};
    Series cycle{"HostCycle::cycle (master, program, process() per axis, SYNC + RPDOs)", {}, {}};
    Series process{"process() per call, through the C ABI (incl. one clock_gettime pair)", {}, {}};
    Series drive{"virtual drives' poll (not the host's: the simulated bus side)", {}, {}};
    wake.v.assign(o.cycles, 0);
    cycle.v.assign(o.cycles, 0);
    drive.v.assign(o.cycles, 0);
    process.v.assign(o.cycles * o.axes, 0);
    std::size_t process_n = 0;

    // The clock_gettime pair's own cost (subtract mentally from process()).
    std::vector<std::uint32_t> empty(10000);
    for (auto& e : empty) {
      const std::int64_t a = mono_ns();
      e = static_cast<std::uint32_t>(mono_ns() - a);
    }
    std::sort(empty.begin(), empty.end());

    // Bring-up, paced at the period like the rest.
    std::int64_t next = mono_ns() + period_ns;
    auto sleep_until = [&](std::int64_t t) {
      const timespec ts = to_timespec(t);
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
      }
    };
    drives.power_on(realtime_now());
    host.bring_up(realtime_now());
    const std::int64_t bring_up_deadline = next + 10'000'000'000;
    while (!host.master().all_enabled()) {
      for (std::size_t i = 0; i < host.axis_count(); ++i)
        if (!host.master().bring_up_error(i).empty())
          throw host::HostError("bring-up failed: " + host.master().bring_up_error(i));
      if (next > bring_up_deadline) throw host::HostError("bring-up did not finish within 10 s");
      sleep_until(next);
      host.cycle(realtime_now());
      drives.poll(realtime_now());
      next += period_ns;
    }

    // The program: 40 mm back and forth, 1.5 s dwell, enough moves for the run.
    const double run_s = static_cast<double>(o.cycles) * period_s;
    const int moves = static_cast<int>(run_s / 1.6) + 4;
    host::MoveProgram program;
    program.start_delay_s = 0.2;
    for (std::size_t i = 0; i < o.axes; ++i) {
      host::AxisProgram ap;
      ap.node_id = static_cast<std::uint8_t>(i + 1);
      for (int k = 0; k < moves; ++k)
        ap.moves.push_back(host::ProgramMove{k % 2 == 0 ? 40.0 : 0.0, sim::ProfileKind::trapezoid,
                                             sim::MoveLimits{200.0, 3000.0, 60000.0}, 1.5});
      program.axes.push_back(ap);
    }
    host.start_program(program);

    std::uint64_t late = 0, overruns = 0;
    int last_moves = 0;
    std::uint32_t calls_mismatch = 0;
    for (std::uint64_t k = 0; k < o.cycles; ++k) {
      sleep_until(next);
      const std::int64_t woke = mono_ns();
      const std::int64_t lat = woke - next;
      wake.v[k] = static_cast<std::uint32_t>(std::clamp<std::int64_t>(lat, 0, UINT32_MAX));
      if (lat > period_ns) ++late;
      shim_state->count = 0;
      const nanoseconds now = realtime_now();
      const std::int64_t c0 = mono_ns();
      host.cycle(now);
      const std::int64_t c1 = mono_ns();
      cycle.v[k] = static_cast<std::uint32_t>(c1 - c0);
      if (shim_state->count != o.axes) ++calls_mismatch;
      for (std::uint32_t j = 0; j < std::min<std::uint32_t>(shim_state->count, 64); ++j)
        if (process_n < process.v.size()) process.v[process_n++] = shim_state->ns[j];
      drives.poll(realtime_now());
      drive.v[k] = static_cast<std::uint32_t>(mono_ns() - c1);
      // A payload change every 6 moves (first mode ±25 %): the worker must redesign.
      const int m = axes[0]->moves();
      if (m != last_moves) {
        last_moves = m;
        if (m % 6 == 0)
          for (std::size_t i = 0; i < o.axes; ++i)
            axes[i]->plant().set_frequency_hz(0, base_hz[i] * ((m / 6) % 2 ? 0.75 : 1.0));
      }
      next += period_ns;
      if (mono_ns() > next) ++overruns;  // this cycle ran past the next wake-up
    }
    stop = true;
    control.join();
    const std::string status = plugin.status_json();
    plugin.deactivate();
    process.v.resize(process_n);

    wake.finish();
    cycle.finish();
    process.finish();
    drive.finish();
    print_series(wake);
    print_series(cycle);
    print_series(process);
    print_series(drive);
    std::printf("\nclock_gettime pair: p50 %u ns, p99 %u ns (included in each process() figure)\n",
                empty[empty.size() / 2], empty[empty.size() * 99 / 100]);
    std::printf("wake-ups late by more than one period (%s): %llu of %llu; cycles that ran past the "
                "next wake-up: %llu; cycles where process() was not called once per axis: %u\n",
                human(static_cast<double>(period_ns)).c_str(), static_cast<unsigned long long>(late),
                static_cast<unsigned long long>(o.cycles), static_cast<unsigned long long>(overruns),
                calls_mismatch);
    // What the worker did meanwhile (the load it was under).
    const auto j = nlohmann::json::parse(status, nullptr, false);
    if (!j.is_discarded() && j.contains("axes"))
      for (const auto& a : j["axes"])
        std::printf("axis %s: moves %s, identified %s, not identified %s (last note: %s), swaps %s, "
                    "rollbacks %s, rejections %s, ring overflows %s, shaper %s\n",
                    a.value("name", std::string("?")).c_str(), a["moves"].dump().c_str(),
                    a["identified_moves"].dump().c_str(), a["unidentified_moves"].dump().c_str(),
                    a["last_identification_note"].dump().c_str(), a["swaps"].dump().c_str(),
                    a["rollbacks"].dump().c_str(), a["rejections"].dump().c_str(),
                    a["ring_overflows"].dump().c_str(), a["shaper"]["description"].dump().c_str());
    std::printf("control thread: %llu status reads, %zu bytes of events\n",
                static_cast<unsigned long long>(status_reads), events.size());

    if (!o.csv.empty()) {
      std::ofstream f(o.csv);
      if (!f) throw host::HostError("--csv '" + o.csv + "': cannot write");
      f << "bin_lo_ns,bin_hi_ns,wake_latency,host_cycle,process,drives_poll\n";
      const auto bw = wake.log2_bins(), bc = cycle.log2_bins(), bp = process.log2_bins(),
                 bd = drive.log2_bins();
      for (std::size_t b = 0; b < 33; ++b)
        if (bw[b] || bc[b] || bp[b] || bd[b])
          f << (b == 0 ? 0.0 : std::ldexp(1.0, static_cast<int>(b))) << ','
            << std::ldexp(1.0, static_cast<int>(b) + 1) << ',' << bw[b] << ',' << bc[b] << ','
            << bp[b] << ',' << bd[b] << '\n';
      std::printf("histograms written to %s\n", o.csv.c_str());
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_latency: %s\n", e.what());
    return 1;
  }
  return 0;
}
