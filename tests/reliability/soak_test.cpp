// The soak (issue 5, item 4): the demo's machine (two axes, payload change at move 10) for
// AUTOSHAPER_SOAK_MINUTES of simulated time (60 in the release build, 5 under the sanitizers)
// on the in-process bus, with faults drawn at random (seeded, so a failure can be re-run) from
// the campaign's list, each followed by its recovery. It must hold:
//  - memory flat: the heap in use (mallinfo2), sampled every 5 simulated minutes after 10 of
//    warm-up (every minute after 1 in the short run), grows by at most 512 KiB;
//  - counters consistent: every frame sent is on the bus or accounted for by a fault; the
//    master got every error frame the host's endpoint did; the plugin's published, adopted and
//    rolled-back shapers match its event log and adopted <= published + rolled back;
//    identified + unidentified = moves judged;
//  - every stop has a stopping event; no NaN; no jump (set-point steps within twice the
//    program's step, the bound of host-side reordering); no shaper from a damaged window.
#include <cstdio>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/fault_scenario.hpp"

#ifndef AUTOSHAPER_SOAK_MINUTES
#define AUTOSHAPER_SOAK_MINUTES 5
#endif

namespace autoshaper::host {
namespace {

using can_io::FaultPlan;
using namespace std::chrono_literals;

constexpr double kProgramStep = 200.0;

TEST(Soak, DemoWithRandomBusFaultsStaysSafeAndFlat) {
#ifndef AUTOSHAPER_REAL_PLUGIN
  FAIL() << "the plugin (plugin/CMakeLists.txt) is not part of this build";
#else
  const double minutes = AUTOSHAPER_SOAK_MINUTES;
  const double duration_s = minutes * 60.0;
  const std::uint64_t seed = 20261213;
  FaultScenarioOptions o;
  o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
  o.duration_s = duration_s;
  o.seed = seed;
  o.payload_change_move = 10;
  o.schedule = random_bus_faults(duration_s, seed);
  o.memory_warmup_s = minutes >= 30 ? 600.0 : 60.0;
  o.memory_sample_period_s = minutes >= 30 ? 300.0 : 60.0;
  o.max_records = 100;  // the record's lists fill up during warm-up
  FaultScenario s(o);
  const FaultScenarioResult r = s.run();

  std::ostringstream why;
  for (const auto& a : r.actions) why << "  " << a << "\n";
  std::printf("soak: %.0f s simulated in %.1f s wall, %zu fault actions, %d program restarts\n", r.simulated_s,
              r.wall_s, o.schedule.size(), r.program_restarts);
  std::printf("soak: heap in use (MiB) at");
  for (const auto& m : r.memory) std::printf(" %.0fs=%.3f", m.time_s, static_cast<double>(m.heap_in_use_bytes) / 1048576.0);
  std::printf("\n");

  // Memory flat.
  ASSERT_GE(r.memory.size(), 3u);
  std::size_t lo = r.memory.front().heap_in_use_bytes, hi = lo;
  for (const auto& m : r.memory) {
    lo = std::min(lo, m.heap_in_use_bytes);
    hi = std::max(hi, m.heap_in_use_bytes);
  }
  EXPECT_LE(hi - r.memory.front().heap_in_use_bytes, 512u * 1024u) << why.str();
  EXPECT_LE(r.memory.back().heap_in_use_bytes, r.memory.front().heap_in_use_bytes + 512u * 1024u);

  // Bus counters: every accepted frame reached the bus once, or was dropped by a fault, or
  // duplicated; nothing is still in flight or held at the end.
  EXPECT_EQ(s.bus().in_flight(), 0u);
  EXPECT_EQ(r.bus.frames_on_bus, r.host_channel.frames_sent + r.drive_channel.frames_sent -
                                     r.bus.dropped_by_fault + r.bus.duplicated - r.bus.in_flight_overflow);
  EXPECT_EQ(r.bus.in_flight_overflow, 0u);
  EXPECT_EQ(r.host_channel.receive_dropped, 0u);
  EXPECT_EQ(r.drive_channel.receive_dropped, 0u);
  EXPECT_EQ(r.master.error_frames, r.host_channel.error_frames);
  EXPECT_EQ(r.master.events_dropped, 0u);
  EXPECT_EQ(r.lockstep_dropped, 0u);
  EXPECT_GT(r.bus.dropped_by_fault + r.bus.duplicated + r.bus.delayed + r.bus.reordered + r.bus.error_frames, 0u);

  // Plugin counters against its event log.
  const auto st = nlohmann::json::parse(r.final_status);
  EXPECT_EQ(st["events_dropped"].get<std::uint64_t>(), 0u);
  std::uint64_t adopted = 0, published = 0, rollbacks = 0, moves_total = 0, judged_total = 0, overflows = 0;
  for (const auto& a : st["axes"]) {
    adopted += a["swaps"].get<std::uint64_t>();
    published += a["swaps_published"].get<std::uint64_t>();
    rollbacks += a["rollbacks"].get<std::uint64_t>();
    const auto moves = a["moves"].get<std::uint64_t>();
    const auto judged = a["identified_moves"].get<std::uint64_t>() + a["unidentified_moves"].get<std::uint64_t>();
    EXPECT_LE(judged, moves);
    EXPECT_GT(a["identified_moves"].get<std::uint64_t>(), 0u) << a.dump();
    EXPECT_EQ(a["nan_targets_ignored"].get<std::uint64_t>(), 0u);
    moves_total += moves;
    judged_total += judged;
    // Not asserted: the harness runs ~50x faster than real time, and on a loaded machine the
    // worker thread can fall behind by more than the ring's 16 s of samples; reported.
    overflows += a["ring_overflows"].get<std::uint64_t>();
  }
  // Every move is judged (identified or not) or logged as not analysed (rest too short); at
  // most the last one per axis is still open.
  const std::uint64_t not_analysed = r.plugin_count("move_not_analysed");
  EXPECT_LE(judged_total + not_analysed, moves_total);
  EXPECT_GE(judged_total + not_analysed + r.axes.size(), moves_total);
  std::printf("soak: plugin moves %llu, judged %llu, not analysed %llu, ring overflows %llu\n",
              static_cast<unsigned long long>(moves_total), static_cast<unsigned long long>(judged_total),
              static_cast<unsigned long long>(not_analysed), static_cast<unsigned long long>(overflows));
  EXPECT_EQ(adopted, r.plugin_count("adopted"));
  EXPECT_EQ(published, r.plugin_count("publish"));
  EXPECT_EQ(rollbacks, r.plugin_count("rollback"));
  EXPECT_LE(adopted, published + rollbacks);
  EXPECT_GE(published, 2u);
  std::ostringstream uncovered;
  for (const auto& w : r.swaps)
    if (!w.rollback && !w.covered)
      uncovered << "  " << w.time_s << " s axis " << w.axis << " " << w.shaper << ": estimate "
                << w.estimate_hz << " ± " << w.estimate_std_hz << " Hz, truth " << w.true_hz
                << " Hz, allowed " << w.allowed_error_hz << " Hz\n";
  EXPECT_EQ(r.publishes_uncovered, 0u) << uncovered.str() << why.str();
  EXPECT_EQ(r.plugin_count("error"), 0u);

  // Safety.
  int stops = 0;
  for (std::size_t i = 0; i < r.axes.size(); ++i) {
    const auto& a = r.axes[i];
    SCOPED_TRACE("axis " + std::to_string(i + 1));
    stops += a.stops;
    EXPECT_EQ(a.nonfinite_shaped, 0u);
    EXPECT_LE(a.max_target_step_counts, kProgramStep + 1.0);
    EXPECT_LE(a.max_shaped_step_counts, a.max_target_step_counts + 1.0);
    EXPECT_LE(a.max_setpoint_step_counts, 2.0 * a.max_target_step_counts + 1.0) << why.str();
    EXPECT_LE(static_cast<std::uint64_t>(a.stops), a.stopping_events);
    EXPECT_GE(a.recoveries, a.stops - 1);
    EXPECT_GT(a.cycles, static_cast<std::uint64_t>(0.9 * duration_s * 1000.0));
  }
  EXPECT_GT(stops, 0) << "the faults stopped something";
  std::printf("soak: stops %d, restarts %d, publishes %llu, adopted %llu, rollbacks %llu\n", stops,
              r.program_restarts, static_cast<unsigned long long>(published),
              static_cast<unsigned long long>(adopted), static_cast<unsigned long long>(rollbacks));
#endif
}

}  // namespace
}  // namespace autoshaper::host
