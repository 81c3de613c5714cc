// Throughput of the in-process bus and the candump reader/writer.
#include <benchmark/benchmark.h>

#include <cstring>
#include <sstream>
#include <streambuf>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/can_io/transmit_queue.hpp"

namespace {

using namespace autoshaper::can_io;

CanFrame tpdo(std::uint32_t node, std::int32_t position) {
  CanFrame f;
  f.id = 0x180 + node;
  f.len = 6;
  f.data[0] = 0x27;
  std::memcpy(&f.data[2], &position, 4);
  return f;
}

// One frame sent by one endpoint and received by the other, per iteration.
void BM_InProcessSendReceive(benchmark::State& state) {
  InProcessBus bus(BusOptions{std::make_shared<ManualClock>(), 16, 1});
  auto& host = bus.add_endpoint("host");
  auto& drive = bus.add_endpoint("drive");
  std::error_code ec;
  ReceivedFrame rx;
  std::int32_t position = 0;
  for (auto _ : state) {
    drive.send(tpdo(1, ++position), ec);
    host.receive(rx, ec);
    benchmark::DoNotOptimize(rx);
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_InProcessSendReceive);

// A master cycle's worth of traffic: SYNC plus 8 RPDOs out, 8 TPDOs back, with own-message
// confirmation, a filter and a transmit queue.
void BM_InProcessCycle8Axes(benchmark::State& state) {
  InProcessBus bus(BusOptions{std::make_shared<ManualClock>(), 16, 1});
  auto& host = bus.add_endpoint("host", EndpointOptions{.receive_own = true});
  auto& drives = bus.add_endpoint("drives");
  const CanFilter tpdo1[] = {standard_id_mask(0x180, 0x780)};
  host.set_filters(tpdo1);
  TransmitQueue queue(32);
  std::error_code ec;
  ReceivedFrame rx;
  CanFrame sync;
  sync.id = 0x080;
  for (auto _ : state) {
    queue.send(host, sync, ec);
    for (std::uint32_t n = 1; n <= 8; ++n) queue.send(host, tpdo(n, 1) /*as RPDO*/, ec);
    while (drives.receive(rx, ec)) {
    }
    for (std::uint32_t n = 1; n <= 8; ++n) drives.send(tpdo(n, 2), ec);
    while (host.receive(rx, ec)) benchmark::DoNotOptimize(rx);
  }
  state.SetItemsProcessed(state.iterations() * 17);
}
BENCHMARK(BM_InProcessCycle8Axes);

class RepeatingLog : public std::streambuf {
 public:
  explicit RepeatingLog(std::string block) : block_(std::move(block)) { rewind(); }
  void rewind() { setg(block_.data(), block_.data(), block_.data() + block_.size()); }

 protected:
  int_type underflow() override {
    rewind();
    return traits_type::to_int_type(*gptr());
  }

 private:
  std::string block_;
};

void BM_CandumpParseLines(benchmark::State& state) {
  std::string block;
  for (int i = 0; i < 1000; ++i) {
    block += "(1700000000.";
    block += std::to_string(100000 + i);
    block += ") vcan0 ";
    block += (i % 4 == 3) ? "1F334455#11223344" : "181#2700E8030000";
    block += "\n";
  }
  RepeatingLog log(block);
  std::istream in(&log);
  CandumpReader reader(in);
  CandumpRecord r;
  for (auto _ : state) {
    reader.next(r);
    benchmark::DoNotOptimize(r.frame);
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["lines_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CandumpParseLines);

void BM_CandumpFormatLines(benchmark::State& state) {
  CandumpRecord r;
  r.interface = "vcan0";
  r.frame = tpdo(3, 12345);
  r.timestamp = std::chrono::seconds{1'700'000'000};
  char buf[kMaxCandumpLineLength];
  for (auto _ : state) {
    r.timestamp += std::chrono::microseconds{100};
    benchmark::DoNotOptimize(format_candump_line(r, buf));
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_CandumpFormatLines);

}  // namespace

BENCHMARK_MAIN();
