// Threads against each other, for ThreadSanitizer (label `concurrency`, scripts/build tsan):
// the SPSC ring under overrun, the samples of an axis, the hand-off and reclamation of shapers,
// and the whole plugin through its C ABI (dlopen) with the cycle on one thread, the worker
// identifying and swapping, and a control thread reading status, taking events and sending
// commands; then deactivate/activate cycles. Each test says what must hold and checks it; the
// sanitizers check the rest (no data race, no use of a freed shaper, no leak under ASan).
//
// Pacing waits (yield, short sleeps) only keep the threads roughly in step; no check depends on
// how long anything took.
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "autoshaper/plugin.h"
#include "autoshaper/plugin/axis_rt.hpp"
#include "autoshaper/plugin/spsc_ring.hpp"
#include "autoshaper/shaping/designs.hpp"
#include "plant.hpp"

#ifndef AUTOSHAPER_PLUGIN_PATH
#error "AUTOSHAPER_PLUGIN_PATH must name libautoshaper_plugin.so"
#endif

namespace autoshaper::plugin {
namespace {

using Clock = std::chrono::steady_clock;
constexpr double kPeriod = 1e-3;

// ---------------------------------------------------------------------------------------------
// SpscRing

// A value whose fields all derive from its sequence number: a torn read shows as a mismatch.
struct Stamped {
  std::uint64_t seq = 0;
  double a = 0.0;
  std::uint64_t b = 0;
  std::int64_t c = 0;
  static Stamped of(std::uint64_t s) {
    return {s, static_cast<double>(s) * 0.5, ~s, -static_cast<std::int64_t>(s)};
  }
  bool consistent() const { return *this == of(seq); }
  bool operator==(const Stamped&) const = default;
};

TEST(SpscRingThreads, UnderOverrunEveryAcceptedValueArrivesOnceInOrderAndWhole) {
  // The producer never waits: a push into a full ring fails and is counted. What must hold:
  // the consumer receives exactly the accepted values, in order, none duplicated or torn, and
  // accepted + refused = attempted.
  constexpr std::uint64_t kValues = 200000;
  SpscRing<Stamped> ring(8);
  std::vector<std::uint64_t> accepted, received;
  accepted.reserve(kValues);
  received.reserve(kValues);
  std::uint64_t refused = 0;
  std::atomic<bool> done{false};
  std::size_t torn = 0, bad_free_slots = 0;
  std::thread consumer([&] {
    Stamped v;
    std::uint64_t k = 0;
    for (;;) {
      const bool finished = done.load(std::memory_order_acquire);
      bool any = false;
      while (ring.try_pop(v)) {
        any = true;
        if (!v.consistent()) ++torn;
        received.push_back(v.seq);
      }
      if (finished && !any) break;
      if (++k % 3 == 0) std::this_thread::yield();  // slower than the producer: overruns
    }
  });
  for (std::uint64_t s = 0; s < kValues; ++s) {
    const std::size_t free = ring.free_slots();
    if (free > ring.capacity()) ++bad_free_slots;
    if (ring.try_push(Stamped::of(s)))
      accepted.push_back(s);
    else
      ++refused;
    if (s % 256 == 0) std::this_thread::yield();  // let the consumer in now and then
  }
  done.store(true, std::memory_order_release);
  consumer.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(bad_free_slots, 0u);
  EXPECT_EQ(accepted.size() + refused, kValues);
  EXPECT_EQ(received, accepted);  // none lost, none duplicated, in order
  EXPECT_GT(refused, 0u) << "the test did not overrun the ring";
  EXPECT_GT(accepted.size(), 0u);
  std::printf("ring of 8: %zu accepted, %llu refused\n", accepted.size(),
              static_cast<unsigned long long>(refused));
}

TEST(SpscRingThreads, ABlockingConsumerPairLosesNothing) {
  // When the producer retries instead of dropping, every value arrives exactly once in order.
  constexpr std::uint64_t kValues = 50000;
  SpscRing<Stamped> ring(1024);
  std::uint64_t next_expected = 0, torn = 0, out_of_order = 0;
  std::thread consumer([&] {
    Stamped v;
    while (next_expected < kValues) {
      if (!ring.try_pop(v)) {
        std::this_thread::yield();
        continue;
      }
      if (!v.consistent()) ++torn;
      if (v.seq != next_expected) ++out_of_order;
      next_expected = v.seq + 1;
    }
  });
  for (std::uint64_t s = 0; s < kValues; ++s)
    while (!ring.try_push(Stamped::of(s))) std::this_thread::yield();
  consumer.join();
  EXPECT_EQ(next_expected, kValues);
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(out_of_order, 0u);
}

// ---------------------------------------------------------------------------------------------
// AxisRt: samples, swaps and reclamation

std::unique_ptr<PublishedShaper> make_shaper(std::uint32_t id, double hz) {
  const shaping::Mode mode = shaping::Mode::from_hz(hz, 0.02);
  shaping::DiscretizationOptions o;
  o.design_modes = {mode};
  return std::make_unique<PublishedShaper>(
      PublishedShaper{id, shaping::DiscreteShaper(shaping::zv_dn_shaper(mode, 1), kPeriod, o)});
}

std::unique_ptr<PublishedShaper> identity(std::uint32_t id) {
  return std::make_unique<PublishedShaper>(PublishedShaper{id, shaping::DiscreteShaper()});
}

SwapOptions fast_swaps() {
  SwapOptions s;
  s.max_wait_s = 0.05;
  s.crossfade_s = 0.02;
  return s;
}

// Moves of 300 cycles and rests of 200: swaps happen both at rest and by crossfade.
double profile(std::uint64_t k) {
  const std::uint64_t phase = k % 500;
  return 2100.0 * static_cast<double>(k / 500) +
         (phase < 300 ? 7.0 * static_cast<double>(phase) : 2100.0);
}

TEST(AxisRtThreads, SamplesArriveInOrderAndOverflowsAccountForEveryMissingOne) {
  // A small ring and a slow worker: what must hold is that the worker sees the cycles in order,
  // each at most once and whole, and that received + ring_overflows = cycles.
  constexpr std::uint64_t kCycles = 100000;
  AxisRt rt(256, 64, kPeriod, fast_swaps(), identity(1));
  std::atomic<bool> done{false};
  std::vector<std::int64_t> times;
  times.reserve(kCycles);
  std::size_t torn = 0;
  std::thread worker([&] {
    Sample s;
    std::uint64_t k = 0;
    for (;;) {
      const bool finished = done.load(std::memory_order_acquire);
      bool any = false;
      while (rt.pop_sample(s)) {
        any = true;
        const double expected = profile(static_cast<std::uint64_t>(s.time_ns));
        if (s.target != expected || s.measured != expected ||
            s.measured_time_ns != s.time_ns + 7)
          ++torn;
        times.push_back(s.time_ns);
      }
      if (finished && !any) break;
      if (++k % 2 == 0) std::this_thread::yield();
    }
  });
  for (std::uint64_t k = 0; k < kCycles; ++k) {
    const double x = profile(k);
    const RtMeasurement m{x, static_cast<std::int64_t>(k) + 7, true};
    rt.process(static_cast<std::int64_t>(k), x, &m);
    if (k % 512 == 0) std::this_thread::yield();  // let the worker in now and then
  }
  done.store(true, std::memory_order_release);
  worker.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_TRUE(std::is_sorted(times.begin(), times.end()));
  EXPECT_EQ(std::adjacent_find(times.begin(), times.end()), times.end()) << "a duplicate";
  EXPECT_EQ(rt.counters().cycles.load(), kCycles);
  EXPECT_EQ(times.size() + rt.counters().ring_overflows.load(), kCycles);
  std::printf("%zu samples received, %llu overflowed\n", times.size(),
              static_cast<unsigned long long>(rt.counters().ring_overflows.load()));
}

// The cycle thread: runs cycles of profile() until `stop` (at most `max_cycles`, so that a
// broken worker cannot hang the test) and records the shaper id of each.
struct CycleThread {
  AxisRt& rt;
  std::vector<std::uint32_t> ids;  // each shaper id in use, in order of first use
  double max_step = 0.0;
  bool finite = true;
  std::uint64_t cycles = 0;
  void run(const std::atomic<bool>& stop, std::uint64_t max_cycles) {
    double last = 0.0;
    const std::uint64_t from = 0;
    for (std::uint64_t k = from; k < max_cycles && !stop.load(std::memory_order_relaxed); ++k) {
      cycles = k + 1;
      const double x = profile(k);
      const double y = rt.process(static_cast<std::int64_t>(k), x, nullptr);
      if (!std::isfinite(y)) finite = false;
      if (k > from) max_step = std::max(max_step, std::abs(y - last));
      last = y;
      const std::uint32_t id = rt.active_id();
      if (ids.empty() || ids.back() != id) ids.push_back(id);
      if (k % 1024 == 0) std::this_thread::yield();  // a loaded machine: let the worker in
    }
  }
};

TEST(AxisRtThreads, EveryShaperPublishedOneAtATimeIsAdoptedAndReclaimed) {
  // The worker publishes the next shaper only when no swap is pending. What must hold: each
  // published shaper is adopted (swaps = published), in the order published, the output never
  // steps more than the target does, and the retired shapers are freed by the worker while
  // the cycle goes on (a shaper freed too early would be a use after free: the sanitizers).
  constexpr std::uint64_t kMaxCycles = 4'000'000'000;  // a hang guard only
  AxisRt rt(1024, 1 << 12, kPeriod, fast_swaps(), identity(1));
  CycleThread cycle{rt, {}, 0.0, true};
  std::atomic<bool> stop{false}, done{false};
  std::thread rt_thread([&] {
    cycle.run(stop, kMaxCycles);
    done.store(true, std::memory_order_release);
  });
  std::uint32_t id = 1;
  std::vector<std::uint32_t> published;
  Sample s;
  while (!done.load(std::memory_order_acquire)) {
    while (rt.pop_sample(s)) {
    }
    rt.reclaim();
    if (!rt.swap_pending()) {
      if (published.size() == 100) break;  // the last one adopted
      ++id;
      ASSERT_TRUE(rt.publish(id % 2 ? make_shaper(id, 3.0 + id % 5) : identity(id)));
      published.push_back(id);
    }
    std::this_thread::yield();
  }
  stop = true;
  rt_thread.join();
  // The cycle has stopped: finish any swap in flight at rest, on this thread now.
  std::uint64_t k = cycle.cycles;
  for (const std::uint64_t end = k + 10000; rt.swap_pending() && k < end; ++k)
    rt.process(static_cast<std::int64_t>(k), profile(cycle.cycles - 1), nullptr);
  rt.reclaim();
  const std::uint64_t swaps =
      rt.counters().swaps_at_rest.load() + rt.counters().swaps_crossfade.load();
  ASSERT_EQ(published.size(), 100u) << "the cycle stopped after " << cycle.cycles;
  EXPECT_EQ(swaps, published.size());
  EXPECT_EQ(rt.active_id(), published.back());
  EXPECT_TRUE(cycle.finite);
  EXPECT_LE(cycle.max_step, 7.0 * (1 + 1e-6));  // to rounding at large positions
  // The ids the cycle used: non-decreasing, each one published (or the initial 1).
  EXPECT_TRUE(std::is_sorted(cycle.ids.begin(), cycle.ids.end()));
  std::set<std::uint32_t> allowed(published.begin(), published.end());
  allowed.insert(1);
  for (std::uint32_t used : std::set<std::uint32_t>(cycle.ids.begin(), cycle.ids.end()))
    EXPECT_TRUE(allowed.count(used)) << used;
  std::printf("%zu published, %llu at rest, %llu by crossfade\n", published.size(),
              static_cast<unsigned long long>(rt.counters().swaps_at_rest.load()),
              static_cast<unsigned long long>(rt.counters().swaps_crossfade.load()));
}

TEST(AxisRtThreads, ShapersPublishedFasterThanAdoptedReplaceEachOtherAndReclaimingLateStallsNothing) {
  // The worker publishes without waiting (a pending shaper not yet taken is replaced) and
  // reclaims only every 40 publications, so the retired ring (16) fills up: the cycle must then
  // keep its shaper (no swap without room to retire the old one), go on producing finite
  // output, and resume swapping once reclaimed. Ids used only increase; swaps ≤ published.
  constexpr std::uint64_t kMaxCycles = 4'000'000'000;  // a hang guard only
  AxisRt rt(1024, 1 << 12, kPeriod, fast_swaps(), identity(1));
  CycleThread cycle{rt, {}, 0.0, true};
  std::atomic<bool> stop{false}, done{false};
  std::thread rt_thread([&] {
    cycle.run(stop, kMaxCycles);
    done.store(true, std::memory_order_release);
  });
  std::uint32_t id = 1;
  Sample s;
  std::uint64_t publications = 0;
  while (!done.load(std::memory_order_acquire) && publications < 400) {
    while (rt.pop_sample(s)) {
    }
    ++id;
    ASSERT_TRUE(rt.publish(id % 2 ? make_shaper(id, 3.0 + id % 5) : identity(id)));
    if (++publications % 40 == 0) rt.reclaim();
    std::this_thread::yield();
  }
  stop = true;
  rt_thread.join();
  rt.reclaim();
  std::uint64_t k = cycle.cycles;
  for (const std::uint64_t end = k + 10000; rt.swap_pending() && k < end; ++k)
    rt.process(static_cast<std::int64_t>(k), profile(cycle.cycles - 1), nullptr);
  rt.reclaim();
  const std::uint64_t swaps =
      rt.counters().swaps_at_rest.load() + rt.counters().swaps_crossfade.load();
  EXPECT_FALSE(rt.swap_pending());
  EXPECT_EQ(rt.active_id(), id);  // the last published always wins
  EXPECT_EQ(publications, 400u) << "the cycle stopped after " << cycle.cycles;
  EXPECT_GT(swaps, 0u);
  EXPECT_LE(swaps, publications);
  EXPECT_TRUE(cycle.finite);
  EXPECT_LE(cycle.max_step, 7.0 * (1 + 1e-6));  // to rounding at large positions
  EXPECT_TRUE(std::is_sorted(cycle.ids.begin(), cycle.ids.end()));
  std::printf("%llu published, %llu adopted\n", static_cast<unsigned long long>(publications),
              static_cast<unsigned long long>(swaps));
}

TEST(AxisRtThreads, SwapPendingNeverReadsFalseWhileAShaperIsInFlight) {
  // A reader polling swap_pending() between publish() and the end of the swap must never see
  // false (the worker relies on it to publish one shaper at a time): check it from a third
  // thread that knows a shaper is in flight until active_id() shows it.
  AxisRt rt(1024, 1 << 12, kPeriod, fast_swaps(), identity(1));
  std::atomic<bool> stop{false}, done{false};
  std::thread rt_thread([&] {
    for (std::uint64_t k = 0; k < 4'000'000'000 && !stop.load(std::memory_order_relaxed); ++k) {
      rt.process(static_cast<std::int64_t>(k), profile(k), nullptr);
      if (k % 1024 == 0) std::this_thread::yield();  // a loaded machine: let the worker in
    }
    done.store(true, std::memory_order_release);
  });
  std::uint64_t false_reads = 0, checks = 0;
  std::uint32_t id = 1;
  Sample s;
  while (!done.load(std::memory_order_acquire) && id < 200) {
    ++id;
    rt.publish(identity(id));
    // In flight until adopted: swap_pending() must hold until active_id() == id.
    while (!done.load(std::memory_order_acquire)) {
      while (rt.pop_sample(s)) {
      }
      rt.reclaim();
      const bool pending = rt.swap_pending();
      const bool adopted = rt.active_id() == id;  // read after: adoption may happen between
      ++checks;
      if (!pending && !adopted && rt.active_id() != id) ++false_reads;
      if (adopted) break;
      std::this_thread::yield();
    }
  }
  stop = true;
  rt_thread.join();
  rt.reclaim();
  EXPECT_EQ(false_reads, 0u) << "of " << checks << " checks";
  EXPECT_EQ(id, 200u);
}

// ---------------------------------------------------------------------------------------------
// The plugin through its C ABI

struct Library {
  Library() : handle(dlopen(AUTOSHAPER_PLUGIN_PATH, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE)) {}
  ~Library() {
    if (handle) dlclose(handle);
  }
  const autoshaper_plugin_api* api() const {
    if (!handle) return nullptr;
    auto entry = reinterpret_cast<autoshaper_plugin_entry_fn>(
        dlsym(handle, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
    return entry ? entry(AUTOSHAPER_ABI_MAJOR) : nullptr;
  }
  void* handle;
};

// status_json into a growing buffer; the parsed document (discarded on a parse error, counted).
struct StatusReader {
  StatusReader(const autoshaper_plugin_api* a, autoshaper_instance* i) : api(a), inst(i) {}
  const autoshaper_plugin_api* api;
  autoshaper_instance* inst;
  std::vector<char> buffer = std::vector<char>(256);
  std::uint64_t parse_errors = 0, call_errors = 0;
  std::optional<nlohmann::json> read() {
    for (int attempt = 0; attempt < 4; ++attempt) {
      std::size_t needed = 0;
      const int r = api->status_json(inst, buffer.data(), buffer.size(), &needed);
      if (r == AUTOSHAPER_BUFFER_TOO_SMALL) {
        buffer.resize(needed * 2);
        continue;
      }
      if (r != AUTOSHAPER_OK) {
        ++call_errors;
        return std::nullopt;
      }
      auto j = nlohmann::json::parse(buffer.data(), nullptr, false);
      if (j.is_discarded()) {
        ++parse_errors;
        return std::nullopt;
      }
      return j;
    }
    ++call_errors;
    return std::nullopt;
  }
};

// take_events: every line must be a JSON object with "event"; counts them by name.
struct EventReader {
  EventReader(const autoshaper_plugin_api* a, autoshaper_instance* i) : api(a), inst(i) {}
  const autoshaper_plugin_api* api;
  autoshaper_instance* inst;
  std::vector<char> buffer = std::vector<char>(1 << 16);
  std::uint64_t bad_lines = 0, call_errors = 0;
  std::map<std::string, std::uint64_t> counts;
  void take() {
    std::size_t written = 0;
    const int r = api->take_events(inst, buffer.data(), buffer.size(), &written);
    if (r != AUTOSHAPER_OK) {
      ++call_errors;
      return;
    }
    std::istringstream lines(std::string(buffer.data(), written));
    std::string line;
    while (std::getline(lines, line)) {
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("event"))
        ++bad_lines;
      else
        ++counts[j["event"].get<std::string>()];
    }
  }
};

constexpr const char* kTwoAxes = R"({"axes": [{"node_id": 1}, {"node_id": 2}],
                                     "worker_period_s": 0.001})";

// One axis of the simulated machine: a plant with a ringing mode behind the shaper.
struct SimAxis {
  explicit SimAxis(testing::Plant p) : plant(std::move(p)) {}
  testing::Plant plant;
  double position = 0.0;
  double measured = 0.0;
  double last_shaped = 0.0;
  double max_target_step = 0.0;
  double max_shaped_step = 0.0;
};

TEST(PluginThreads, ProcessAtFullSpeedWhileTheWorkerIdentifiesSwapsAndAControlThreadPolls) {
  // Thread 1 (cycle): two axes with ringing modes (4 Hz ζ 0.02, 11 Hz ζ 0.05), moves of 0.4 s
  // and 2.6 s rests, process() as fast as it can go through the C ABI; between moves it holds
  // the axes at rest until the control thread has seen the move analysed. Thread 2: the
  // plugin's worker, identifying and redesigning. Thread 3 (control): status_json,
  // take_events and commands in a loop. What must hold: every process() returns OK with a
  // finite output that never steps more than the target does; every status parses, with
  // counters that never go back; every event line is JSON; swaps happen and are accounted the
  // same by the worker (swaps), the cycle (swaps_at_rest + swaps_crossfade) and the events
  // ("adopted"); the cycle count is exact.
  Library lib;
  const autoshaper_plugin_api* api = lib.api();
  ASSERT_NE(api, nullptr) << dlerror();
  char error[512] = "";
  autoshaper_instance* inst = api->create(kTwoAxes, error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;
  ASSERT_EQ(api->activate(inst, kPeriod, error, sizeof error), AUTOSHAPER_OK) << error;

  constexpr int kMoves = 6;
  std::vector<SimAxis> axes;
  axes.emplace_back(testing::Plant({{4.0, 0.02, 1.0}}, kPeriod));
  axes.emplace_back(testing::Plant({{11.0, 0.05, 1.0}}, kPeriod));
  std::atomic<std::uint64_t> analysed_min{0};  // min over axes of analysed moves (control)
  std::atomic<bool> swaps_settled{false};       // control: worker and cycle agree on swaps
  std::atomic<bool> cycle_done{false};
  std::atomic<int> bad_returns{0};
  std::atomic<bool> pacing_timed_out{false};
  std::uint64_t cycles = 0;

  std::thread cycle([&] {
    std::int64_t t = 1'000'000'000;
    // k: cycles since the move started (the profile holds its end after 0.4 s).
    auto one_cycle = [&](int move, std::size_t k) {
      for (std::uint32_t a = 0; a < axes.size(); ++a) {
        SimAxis& ax = axes[a];
        const double distance = (move % 2 ? -1.0 : 1.0) * (a == 0 ? 20000.0 : 8000.0);
        const double target = std::round(
            ax.position + testing::trapezoid(static_cast<double>(k) * kPeriod, distance, 0.1, 0.2));
        autoshaper_measurement m{std::round(ax.measured), t, AUTOSHAPER_MEASUREMENT_FRESH, 0};
        double shaped = 0.0;
        if (api->process(inst, a, t, target, &m, &shaped) != AUTOSHAPER_OK || !std::isfinite(shaped))
          bad_returns.fetch_add(1);
        if (cycles > 0) ax.max_shaped_step = std::max(ax.max_shaped_step, std::abs(shaped - ax.last_shaped));
        ax.last_shaped = shaped;
        ax.measured = ax.plant.step(shaped);
      }
      ++cycles;
      t += 1'000'000;
    };
    for (auto& ax : axes) {
      ax.plant.reset(0.0);
      ax.last_shaped = 0.0;
    }
    for (int move = 0; move < kMoves; ++move) {
      // The move and its free decay, at full speed.
      std::size_t k = 0;
      for (; k < 3000; ++k) one_cycle(move, k);
      // Hold at rest (paced) until the worker has analysed this move and any swap is done.
      const auto deadline = Clock::now() + std::chrono::seconds(120);
      while (analysed_min.load() < static_cast<std::uint64_t>(move + 1) || !swaps_settled.load()) {
        if (Clock::now() > deadline) {
          pacing_timed_out = true;
          break;
        }
        one_cycle(move, k++);
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
      for (auto& ax : axes) {
        const double distance = (move % 2 ? -1.0 : 1.0) * (&ax == &axes[0] ? 20000.0 : 8000.0);
        ax.max_target_step = std::max(ax.max_target_step, std::abs(distance) / 0.3 * kPeriod);
        ax.position += distance;
      }
    }
    cycle_done = true;
  });

  StatusReader status{api, inst};
  EventReader events{api, inst};
  std::vector<std::uint64_t> last_cycles(2, 0), last_swaps(2, 0);
  std::uint64_t went_back = 0, polls = 0, command_errors = 0;
  nlohmann::json last;
  while (!cycle_done.load()) {
    if (auto j = status.read()) {
      ++polls;
      std::uint64_t analysed = std::numeric_limits<std::uint64_t>::max();
      bool settled = true;
      for (std::size_t a = 0; a < 2; ++a) {
        const auto& ax = (*j)["axes"][a];
        const auto c = ax["cycles"].get<std::uint64_t>();
        const auto sw = ax["swaps"].get<std::uint64_t>();
        if (c < last_cycles[a] || sw < last_swaps[a]) ++went_back;
        last_cycles[a] = c;
        last_swaps[a] = sw;
        analysed = std::min(analysed, ax["identified_moves"].get<std::uint64_t>() +
                                          ax["unidentified_moves"].get<std::uint64_t>());
        settled = settled && ax["pending_shaper_id"].is_null() &&
                  sw == ax["swaps_at_rest"].get<std::uint64_t>() +
                            ax["swaps_crossfade"].get<std::uint64_t>();
      }
      analysed_min = analysed;
      swaps_settled = settled;
      last = *j;
    }
    events.take();
    // Commands that leave the tuning loop as it is, and one re-identification mid-run.
    if (api->command(inst, 0, AUTOSHAPER_COMMAND_SET_MODE, "auto", error, sizeof error) != AUTOSHAPER_OK)
      ++command_errors;
    if (api->command(inst, 1, AUTOSHAPER_COMMAND_FREEZE, "off", error, sizeof error) != AUTOSHAPER_OK)
      ++command_errors;
    if (polls == 5 &&
        api->command(inst, 1, AUTOSHAPER_COMMAND_REIDENTIFY, nullptr, error, sizeof error) != AUTOSHAPER_OK)
      ++command_errors;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  cycle.join();
  ASSERT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
  events.take();
  auto final_status = status.read();
  api->destroy(inst);

  EXPECT_FALSE(pacing_timed_out.load()) << "the worker did not analyse a move within 120 s";
  EXPECT_EQ(bad_returns.load(), 0);
  EXPECT_EQ(status.parse_errors + status.call_errors, 0u);
  EXPECT_EQ(events.bad_lines + events.call_errors, 0u);
  EXPECT_EQ(command_errors, 0u) << error;
  EXPECT_EQ(went_back, 0u);
  ASSERT_TRUE(final_status);
  std::uint64_t total_swaps = 0;
  for (std::size_t a = 0; a < 2; ++a) {
    const auto& ax = (*final_status)["axes"][a];
    EXPECT_EQ(ax["cycles"].get<std::uint64_t>(), cycles) << a;
    const auto swaps = ax["swaps"].get<std::uint64_t>();
    EXPECT_EQ(swaps, ax["swaps_at_rest"].get<std::uint64_t>() +
                         ax["swaps_crossfade"].get<std::uint64_t>())
        << ax.dump();
    EXPECT_GE(ax["identified_moves"].get<std::uint64_t>(), 1u) << ax.dump();
    EXPECT_LE(axes[a].max_shaped_step, axes[a].max_target_step * (1 + 1e-9) + 1.0) << a;
    total_swaps += swaps;
    std::printf("axis %zu: %llu cycles, %llu swaps, %llu identified moves, %llu ring overflows\n",
                a, static_cast<unsigned long long>(cycles), static_cast<unsigned long long>(swaps),
                static_cast<unsigned long long>(ax["identified_moves"].get<std::uint64_t>()),
                static_cast<unsigned long long>(ax["ring_overflows"].get<std::uint64_t>()));
  }
  EXPECT_GE(total_swaps, 2u) << final_status->dump();
  EXPECT_EQ(events.counts["adopted"], total_swaps);
  EXPECT_GE(events.counts["publish"], total_swaps);
  std::printf("%llu status polls, events: %llu publish, %llu adopted, %llu identification\n",
              static_cast<unsigned long long>(polls),
              static_cast<unsigned long long>(events.counts["publish"]),
              static_cast<unsigned long long>(events.counts["adopted"]),
              static_cast<unsigned long long>(events.counts["identification"]));
}

TEST(PluginThreads, DeactivateAndActivateCyclesWhileAnotherThreadReadsStatus) {
  // The control thread activates, lets the cycle thread run a move with ringing (the worker
  // busy identifying), deactivates while the worker may be mid-analysis, and again, 12 times;
  // meanwhile a third thread calls status_json ([any]) without pause. What must hold: process()
  // returns OK while active and WRONG_STATE after deactivate, every status parses and names
  // the state, each activation's cycle count is exact, and the shaper in use survives a
  // re-activation (re-published under a new id: the same description before and after).
  Library lib;
  const autoshaper_plugin_api* api = lib.api();
  ASSERT_NE(api, nullptr) << dlerror();
  char error[512] = "";
  autoshaper_instance* inst = api->create(kTwoAxes, error, sizeof error);
  ASSERT_NE(inst, nullptr) << error;

  std::atomic<bool> stop_reader{false};
  std::uint64_t reader_polls = 0, reader_bad = 0;
  std::thread reader([&] {
    StatusReader status{api, inst};
    while (!stop_reader.load()) {
      auto j = status.read();
      if (!j || !(*j)["active"].is_boolean() || !(*j)["axes"].is_array() ||
          (*j)["axes"].size() != 2)
        ++reader_bad;
      ++reader_polls;
    }
  });

  std::atomic<int> go{0};    // activation number the cycle thread may run
  std::atomic<int> ran{0};   // activation number it finished
  std::atomic<bool> quit{false};
  std::atomic<int> bad_returns{0};
  constexpr int kActivations = 12;
  constexpr std::uint64_t kCyclesPerActivation = 2600;
  std::thread cycle([&] {
    testing::Plant plant({{4.0, 0.02, 1.0}}, kPeriod);
    double position = 0.0, measured = 0.0;
    std::int64_t t = 1'000'000'000;
    int done = 0;
    while (!quit.load()) {
      if (go.load() == done) {
        std::this_thread::yield();
        continue;
      }
      const int n = done + 1;
      const double distance = n % 2 ? 20000.0 : -20000.0;
      plant.reset(position);
      measured = position;
      for (std::uint64_t k = 0; k < kCyclesPerActivation; ++k) {
        const double target = std::round(
            position + testing::trapezoid(static_cast<double>(k) * kPeriod, distance, 0.1, 0.2));
        autoshaper_measurement m{std::round(measured), t, AUTOSHAPER_MEASUREMENT_FRESH, 0};
        double shaped = 0.0, other = 0.0;
        if (api->process(inst, 0, t, target, &m, &shaped) != AUTOSHAPER_OK ||
            api->process(inst, 1, t, 0.0, nullptr, &other) != AUTOSHAPER_OK)
          bad_returns.fetch_add(1);
        measured = plant.step(shaped);
        t += 1'000'000;
        if (k % 500 == 499) std::this_thread::yield();
      }
      position += distance;
      done = n;
      ran.store(n);
    }
  });

  StatusReader status{api, inst};
  EventReader events{api, inst};
  std::uint64_t wrong_cycles = 0, shaper_changed_by_reactivation = 0, wrong_state_after = 0;
  std::optional<std::string> shaper_before;
  for (int n = 1; n <= kActivations; ++n) {
    ASSERT_EQ(api->activate(inst, kPeriod, error, sizeof error), AUTOSHAPER_OK) << error;
    auto after = status.read();
    ASSERT_TRUE(after);
    EXPECT_TRUE((*after)["active"].get<bool>());
    if (shaper_before &&
        (*after)["axes"][0]["shaper"]["description"].get<std::string>() != *shaper_before)
      ++shaper_changed_by_reactivation;
    go.store(n);
    while (ran.load() < n) {
      events.take();
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    // Give the worker a moment to start on the move's window (pacing only).
    std::this_thread::sleep_for(std::chrono::milliseconds(n % 3));
    ASSERT_EQ(api->deactivate(inst), AUTOSHAPER_OK);
    double y = 0.0;
    if (api->process(inst, 0, 0, 1.0, nullptr, &y) != AUTOSHAPER_WRONG_STATE) ++wrong_state_after;
    auto j = status.read();
    ASSERT_TRUE(j);
    EXPECT_FALSE((*j)["active"].get<bool>());
    if ((*j)["axes"][0]["cycles"].get<std::uint64_t>() != kCyclesPerActivation) ++wrong_cycles;
    shaper_before = (*j)["axes"][0]["shaper"]["description"].get<std::string>();
    events.take();
  }
  quit = true;
  cycle.join();
  stop_reader = true;
  reader.join();
  api->destroy(inst);

  EXPECT_EQ(bad_returns.load(), 0);
  EXPECT_EQ(wrong_state_after, 0u);
  EXPECT_EQ(wrong_cycles, 0u);
  EXPECT_EQ(shaper_changed_by_reactivation, 0u);
  EXPECT_EQ(reader_bad, 0u) << "of " << reader_polls;
  EXPECT_EQ(status.parse_errors + status.call_errors, 0u);
  EXPECT_EQ(events.bad_lines + events.call_errors, 0u);
  EXPECT_EQ(events.counts["activated"], 2u * kActivations);  // one per axis per activation
  std::printf("%llu status reads beside %d activations; events: %llu identification, %llu "
              "adopted\n",
              static_cast<unsigned long long>(reader_polls), kActivations,
              static_cast<unsigned long long>(events.counts["identification"]),
              static_cast<unsigned long long>(events.counts["adopted"]));
}

}  // namespace
}  // namespace autoshaper::plugin
