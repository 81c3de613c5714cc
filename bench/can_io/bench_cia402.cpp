// Master cycle with 8 enabled CSP axes, in process: the 16 TPDOs of the previous SYNC are
// consumed, then cycle() builds SYNC + 8 RPDOs. Reported: the time of the whole call, and the
// SYNC-to-last-RPDO latency inside it (ns, median and p99 over the run).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <vector>

#include "autoshaper/can_io/cia402_drive.hpp"
#include "autoshaper/can_io/cia402_master.hpp"

namespace {

using namespace autoshaper::can_io;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// Records when the SYNC and the last RPDO were pushed.
class TimingSink final : public FrameSink {
 public:
  bool push(const CanFrame& f) noexcept override {
    const auto t = Clock::now();
    if (f.id == kSyncCobId)
      sync_time = t;
    else if (f.id >= kRpdo1Base && f.id < kRpdo1Base + 0x80)
      last_rpdo_time = t;
    frames[count++ % frames.size()] = f;
    return true;
  }
  Clock::time_point sync_time{};
  Clock::time_point last_rpdo_time{};
  std::array<CanFrame, 32> frames{};
  std::size_t count = 0;
};

struct Bus {
  static constexpr int kAxes = 8;
  Bus() : master(options(), axes()) {
    for (int n = 1; n <= kAxes; ++n) {
      drives.push_back(std::make_unique<Cia402Drive>(
          Cia402DriveOptions{.node = static_cast<std::uint8_t>(n)}, follow_target_plant()));
    }
    for (auto& d : drives) d->power_on(now, drive_out);
    deliver();
    master.bring_up_all(now);
    for (int i = 0; i < 5000 && master.any_bringing_up(); ++i) {
      now += 1ms;
      master.cycle(now, master_out);
      deliver();
    }
  }
  static Cia402MasterOptions options() { return {}; }
  static std::vector<Cia402AxisConfig> axes() {
    std::vector<Cia402AxisConfig> v;
    for (int n = 1; n <= kAxes; ++n) {
      Cia402AxisConfig c;
      c.node = static_cast<std::uint8_t>(n);
      c.heartbeat_producer_ms = 0;  // no heartbeat bookkeeping in the timed loop
      v.push_back(c);
    }
    return v;
  }
  void deliver() {
    for (int round = 0; round < 10 && (!master_out.empty() || !drive_out.empty()); ++round) {
      for (const auto& f : master_out.frames()) {
        for (auto& d : drives) d->on_frame(f, now, drive_out);
      }
      master_out.clear();
      for (const auto& f : drive_out.frames()) master.on_frame({f, now, false});
      drive_out.clear();
    }
  }

  std::chrono::nanoseconds now{1s};
  Cia402Master master;
  std::vector<std::unique_ptr<Cia402Drive>> drives;
  FrameOutbox master_out{256};
  FrameOutbox drive_out{256};
};

void report(benchmark::State& state, std::vector<double>& latencies) {
  if (latencies.empty()) return;
  std::sort(latencies.begin(), latencies.end());
  const auto at = [&](double q) {
    return latencies[std::min(latencies.size() - 1,
                              static_cast<std::size_t>(q * static_cast<double>(latencies.size())))];
  };
  state.counters["sync_to_rpdo_median_ns"] = at(0.5);
  state.counters["sync_to_rpdo_p99_ns"] = at(0.99);
  state.counters["sync_to_rpdo_max_ns"] = latencies.back();
}

// The master's share of a cycle: consume 16 TPDOs, build SYNC + 8 RPDOs.
void BM_MasterCycle8Axes(benchmark::State& state) {
  Bus bus;
  if (!bus.master.all_enabled()) {
    state.SkipWithError("bring-up failed");
    return;
  }
  std::vector<ReceivedFrame> tpdos;
  for (int n = 1; n <= Bus::kAxes; ++n) {
    const auto node = static_cast<std::uint8_t>(n);
    tpdos.push_back({encode_tpdo1(node, {0x1637, 0}), {}, false});
    tpdos.push_back({encode_tpdo2(node, {0}), {}, false});
  }
  std::vector<double> latencies;
  latencies.reserve(1 << 20);
  TimingSink sink;
  std::int32_t k = 0;
  for (auto _ : state) {
    ++k;
    bus.now += 1ms;
    for (auto& rx : tpdos) {
      rx.timestamp = bus.now;
      if (rx.frame.id < kRpdo1Base)
        put_le32(rx.frame.data.data() + 2, static_cast<std::uint32_t>(k));
      bus.master.on_frame(rx);
    }
    for (std::size_t i = 0; i < Bus::kAxes; ++i) bus.master.set_target(i, k);
    bus.master.cycle(bus.now, sink);
    if (latencies.size() < latencies.capacity()) {
      latencies.push_back(
          std::chrono::duration<double, std::nano>(sink.last_rpdo_time - sink.sync_time).count());
    }
  }
  benchmark::DoNotOptimize(sink.count);
  if (!bus.master.all_enabled()) state.SkipWithError("an axis stopped during the run");
  report(state, latencies);
}
BENCHMARK(BM_MasterCycle8Axes);

// Master and 8 drives in one process: cycle, drives answer SYNC/RPDO, master consumes TPDOs.
void BM_MasterAndDrivesLoop8Axes(benchmark::State& state) {
  Bus bus;
  if (!bus.master.all_enabled()) {
    state.SkipWithError("bring-up failed");
    return;
  }
  std::int32_t k = 0;
  for (auto _ : state) {
    ++k;
    bus.now += 1ms;
    for (std::size_t i = 0; i < Bus::kAxes; ++i) bus.master.set_target(i, k);
    bus.master.cycle(bus.now, bus.master_out);
    bus.deliver();
  }
  if (!bus.master.all_enabled()) state.SkipWithError("an axis stopped during the run");
}
BENCHMARK(BM_MasterAndDrivesLoop8Axes);

}  // namespace

BENCHMARK_MAIN();
