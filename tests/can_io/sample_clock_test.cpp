#include "autoshaper/can_io/sample_clock.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace autoshaper::can_io {
namespace {

TEST(TimeBase, NamesRoundTrip) {
  for (TimeBase b : {TimeBase::receive, TimeBase::sync, TimeBase::sync_grid, TimeBase::pdo_grid})
    EXPECT_EQ(time_base_from_string(to_string(b)), b);
  EXPECT_EQ(time_base_from_string("sync_grid"), TimeBase::sync_grid);
  EXPECT_EQ(time_base_from_string("pdo_grid"), TimeBase::pdo_grid);
  EXPECT_FALSE(time_base_from_string("grid"));
}

TEST(SyncTimelineOptions, DefaultsAreValidAndBadValuesAreNamed) {
  std::string error;
  EXPECT_TRUE(SyncTimelineOptions{}.is_valid(&error)) << error;
  SyncTimelineOptions o;
  o.sample_offset_s = std::nan("");
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("offset"), std::string::npos);
  o = {};
  o.grid_phase_gain = 1.5;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_THROW(SyncTimeline{o}, std::invalid_argument);
}

// A reply that arrives 60-200 µs after its SYNC is put on the SYNC's own time.
TEST(SynchronousStream, PutsEachJitteredReplyOnItsSyncTime) {
  SyncTimeline timeline;
  SynchronousStream stream(timeline);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> latency(60e-6, 200e-6);
  std::vector<TimedSample> got;
  TimedSample s;
  for (int k = 0; k < 1000; ++k) {
    const double t_sync = 10.0 + 1e-3 * k;
    timeline.on_sync(t_sync);
    if (stream.push(t_sync + latency(rng), k, s)) got.push_back(s);
  }
  if (stream.flush(s)) got.push_back(s);
  ASSERT_EQ(got.size(), 1000u);
  for (int k = 0; k < 1000; ++k) {
    EXPECT_EQ(got[k].value, k);
    EXPECT_DOUBLE_EQ(got[k].time_s, 10.0 + 1e-3 * k);
  }
  EXPECT_NEAR(stream.mean_latency_s(), 130e-6, 10e-6);
  EXPECT_EQ(stream.stats().bunched, 0u);
}

// The host was busy: the reply to SYNC k came after SYNC k+1, together with the reply to k+1.
TEST(SynchronousStream, GivesBunchedRepliesTheirOwnSyncs) {
  SyncTimeline timeline;
  SynchronousStream stream(timeline);
  std::vector<TimedSample> got;
  TimedSample s;
  for (int k = 0; k < 100; ++k) {
    const double t = 0.04 * k;
    timeline.on_sync(t);
    const bool late = k % 10 == 3;    // reply k is held back ...
    const bool bunch = k % 10 == 4;   // ... and arrives with reply k+1
    if (bunch && stream.push(t + 0.008, k - 1, s)) got.push_back(s);
    if (!late && stream.push(t + 0.009, k, s)) got.push_back(s);
  }
  if (stream.flush(s)) got.push_back(s);
  ASSERT_EQ(got.size(), 100u);
  for (int k = 0; k < 100; ++k) {
    EXPECT_EQ(got[k].value, k);
    EXPECT_EQ(got[k].sync_index, static_cast<std::uint64_t>(k));
    EXPECT_DOUBLE_EQ(got[k].time_s, 0.04 * k);
  }
  EXPECT_EQ(stream.stats().bunched, 10u);
}

// The capture lost SYNC frames (2 % here, and twice two in a row) that the drive received and
// answered: the replies to them follow the SYNC before in the log, a period after its reply.
// Each is put on the lost SYNC's instant, with and without the SYNC counter; before, the
// SYNC's own reply was dropped and the lost SYNC's put on its instant, one period early.
TEST(SynchronousStream, PutsTheReplyToASyncTheCaptureLostOnThatSyncsInstant) {
  for (const bool with_counter : {true, false}) {
    SCOPED_TRACE(with_counter ? "SYNC counter" : "no counter");
    SyncTimeline timeline;
    SynchronousStream stream(timeline);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> latency(50e-6, 250e-6);
    std::uniform_real_distribution<double> jitter(-20e-6, 20e-6);
    std::bernoulli_distribution lost(0.02);
    std::vector<TimedSample> got;
    std::vector<double> sync_time(2000);
    std::size_t lost_count = 0;
    TimedSample s;
    for (int k = 0; k < 2000; ++k) {
      sync_time[k] = 5.0 + 2e-3 * k + jitter(rng);
      const bool drop = k > 10 && (lost(rng) || k == 500 || k == 501 || k == 1200 || k == 1201);
      if (drop) {
        ++lost_count;
      } else if (with_counter) {
        timeline.on_sync(sync_time[k], static_cast<std::uint8_t>(1 + k % 240));
      } else {
        timeline.on_sync(sync_time[k]);
      }
      if (stream.push(sync_time[k] + latency(rng), k, s)) got.push_back(s);
    }
    if (stream.flush(s)) got.push_back(s);
    ASSERT_EQ(got.size(), 2000u);
    EXPECT_EQ(timeline.stats().missing_syncs, lost_count);
    EXPECT_EQ(stream.stats().unlogged_sync, lost_count);
    EXPECT_EQ(stream.stats().duplicates, 0u);
    for (int k = 0; k < 2000; ++k) {
      ASSERT_EQ(got[k].value, k);
      EXPECT_EQ(got[k].sync_index, static_cast<std::uint64_t>(k));
      // A lost SYNC's instant is interpolated between its logged neighbours: within their
      // jitter of the true one.
      EXPECT_NEAR(got[k].time_s, sync_time[k], 41e-6) << "sample " << k;
    }
  }
}

TEST(SynchronousStream, DropsAThirdReplyAfterOneSyncAndSamplesBeforeTheFirstSync) {
  SyncTimeline timeline;
  SynchronousStream stream(timeline);
  TimedSample s;
  EXPECT_FALSE(stream.push(0.0, 1.0, s));
  EXPECT_EQ(stream.stats().before_sync, 1u);
  timeline.on_sync(1.0);
  EXPECT_FALSE(stream.push(1.0001, 2.0, s));
  timeline.on_sync(1.001);
  EXPECT_TRUE(stream.push(1.0011, 3.0, s));  // the reply to SYNC 0
  EXPECT_EQ(s.value, 2.0);
  EXPECT_FALSE(stream.push(1.0012, 4.0, s));  // SYNC 0 is taken: the held one is extra
  EXPECT_EQ(stream.stats().duplicates, 1u);
  EXPECT_TRUE(stream.flush(s));
  EXPECT_EQ(s.value, 4.0);
  EXPECT_EQ(s.sync_index, 1u);
}

TEST(SyncTimeline, CountsMissingSyncsFromTheCounterAcrossItsWrap) {
  SyncTimeline timeline;
  std::uint8_t counter = 1;
  double t = 0.0;
  std::uint64_t expected = 0;
  for (int k = 0; k < 500; ++k) {
    const bool lost = k % 37 == 20;
    if (!lost) {
      timeline.on_sync(t, counter);
      EXPECT_EQ(timeline.latest_index(), expected);
    }
    counter = counter == 240 ? 1 : static_cast<std::uint8_t>(counter + 1);
    t += 1e-3;
    ++expected;
  }
  EXPECT_EQ(timeline.stats().missing_syncs, 500u / 37 + (500 % 37 > 20 ? 1 : 0));
}

TEST(SyncTimeline, ARepeatedCounterValueIsOneSyncNotAWrap) {
  SyncTimeline timeline;
  for (std::uint8_t c = 1; c <= 10; ++c) timeline.on_sync(1e-3 * c, c);
  timeline.on_sync(0.0105, 10);  // the same SYNC frame twice
  EXPECT_EQ(timeline.latest_index(), 10u);
  EXPECT_EQ(timeline.stats().missing_syncs, 0u);
}

TEST(SyncTimeline, CountsAStallOfTheMasterFromTheTimeGap) {
  SyncTimeline timeline;
  for (int k = 0; k < 100; ++k) timeline.on_sync(1e-3 * k);
  timeline.on_sync(0.099 + 0.051);  // 50 SYNCs missing
  EXPECT_EQ(timeline.latest_index(), 150u);
  EXPECT_EQ(timeline.stats().missing_syncs, 50u);
  EXPECT_NEAR(timeline.period_s(), 1e-3, 1e-9);
}

// An adapter that stamps frames on the host in 1 ms batches: every SYNC reads the end of its
// batch, so consecutive SYNCs seem 1 or 2 ms apart at a 1.37 ms period. On the rebuilt grid
// the error is smooth: what is left changes slowly (a constant offset, which moves no mode,
// and a time-scale error far below the 1 % a frequency may be off), where the raw timestamps
// jump by up to a batch from one SYNC to the next.
TEST(SyncTimeline, RebuildsAUniformGridFromBatchedTimestamps) {
  for (const double period : {1.37e-3, 2.5e-3, 4.3e-3}) {
    SyncTimelineOptions o;
    o.time_base = TimeBase::sync_grid;
    SyncTimeline timeline(o);
    std::mt19937_64 rng(7);
    std::normal_distribution<double> master_jitter(0.0, 5e-6);
    std::uniform_real_distribution<double> usb_jitter(0.0, 100e-6);
    std::vector<double> err_grid, err_raw;
    for (int k = 0; k < 20000; ++k) {
      const double truth = 1765600000.0 + 0.37e-3 + period * (1.0 + 20e-6) * k + master_jitter(rng);
      const double stamped = std::ceil((truth + usb_jitter(rng)) / 1e-3) * 1e-3;
      timeline.on_sync(stamped);
      if (k >= 1000) {
        err_grid.push_back(*timeline.time_of(timeline.latest_index()) - truth);
        err_raw.push_back(stamped - truth);
      }
    }
    auto step_rms = [](const std::vector<double>& e) {
      double s = 0.0;
      for (std::size_t i = 1; i < e.size(); ++i) s += (e[i] - e[i - 1]) * (e[i] - e[i - 1]);
      return std::sqrt(s / static_cast<double>(e.size() - 1));
    };
    double worst_scale = 0.0;  // |Δerror| / Δt over 400 SYNCs
    for (std::size_t i = 0; i + 400 < err_grid.size(); i += 50)
      worst_scale = std::max(worst_scale, std::abs(err_grid[i + 400] - err_grid[i]) / (400 * period));
    EXPECT_LT(step_rms(err_grid), 10e-6) << "period " << period;
    EXPECT_GT(step_rms(err_raw), 200e-6) << "period " << period;
    EXPECT_LT(worst_scale, 2e-3) << "period " << period;
    EXPECT_EQ(timeline.stats().missing_syncs, 0u);
    EXPECT_NEAR(timeline.period_s(), period, 1e-4 * period);
  }
}

TEST(SyncTimeline, TheGridRestartsAfterAStallAndStaysMonotonic) {
  SyncTimelineOptions o;
  o.time_base = TimeBase::sync_grid;
  SyncTimeline timeline(o);
  double last = -1.0;
  for (int k = 0; k < 3000; ++k) {
    const double t = 0.0003 + 0.001 * k + (k >= 1500 ? 0.2 : 0.0);  // a 200 ms stall
    timeline.on_sync(std::ceil(t / 1e-3) * 1e-3);
    const double g = *timeline.time_of(timeline.latest_index());
    EXPECT_GT(g, last);
    last = g;
  }
  EXPECT_EQ(timeline.stats().missing_syncs, 200u);
  EXPECT_NEAR(*timeline.time_of(timeline.latest_index()), 0.0003 + 0.001 * 2999 + 0.2, 2e-3);
}

// pdo_grid: a PDO sampled every 1 ms (an unlogged SYNC) and received 60-200 µs later, with 1 %
// of its frames lost. Each frame is the timeline's tick; on the grid the samples' times are off
// by a constant (the mean latency) and little else, where the receive times scatter by 40 µs;
// each lost frame is counted (a 2-period gap is clear against that jitter), so the grid keeps
// its phase instead of restarting.
TEST(SyncTimeline, APeriodicPdoWithoutSyncRebuildsItsOwnGrid) {
  SyncTimelineOptions o;
  o.time_base = TimeBase::pdo_grid;
  SyncTimeline timeline(o);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> latency(60e-6, 200e-6);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<double> err_grid, err_raw;
  std::uint64_t lost = 0;
  for (int k = 0; k < 20000; ++k) {
    const double sampled = 1765600000.0 + 1e-3 * (1.0 - 30e-6) * k;  // the drive's clock, 30 ppm slow
    const double received = sampled + latency(rng);
    if (k > 0 && u(rng) < 0.01) {
      ++lost;
      continue;
    }
    timeline.on_sync(received);
    if (k >= 2000) {
      err_grid.push_back(*timeline.time_of(timeline.latest_index()) - sampled);
      err_raw.push_back(received - sampled);
    }
  }
  auto spread = [](const std::vector<double>& e) {
    double mean = 0.0, s2 = 0.0;
    for (const double x : e) mean += x;
    mean /= static_cast<double>(e.size());
    for (const double x : e) s2 += (x - mean) * (x - mean);
    return std::pair{mean, std::sqrt(s2 / static_cast<double>(e.size()))};
  };
  const auto [grid_mean, grid_std] = spread(err_grid);
  const auto [raw_mean, raw_std] = spread(err_raw);
  EXPECT_NEAR(raw_std, 40e-6, 3e-6);
  EXPECT_LT(grid_std, 5e-6);
  EXPECT_NEAR(grid_mean, 130e-6, 10e-6);  // the mean latency: a constant, which moves no mode
  EXPECT_EQ(timeline.stats().missing_syncs, lost);
  EXPECT_EQ(timeline.stats().resyncs, 0u);
  EXPECT_NEAR(timeline.period_s(), 1e-3 * (1.0 - 30e-6), 1e-9);
}

}  // namespace
}  // namespace autoshaper::can_io
