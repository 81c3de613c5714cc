// The redesign's choice over a grid of bands (issue 14), against a reference minimum-time
// design, and the redesign's time.
//
// Grid: half-widths ±1 % ... ±30 % (from 3σ, no drift margin), ζ 0.005 ... 0.2 ± 10 % (3σ_ζ = ζ/10),
// one mode (10 Hz) and two modes (10 Hz and 27 Hz, the same relative band), V <= 5 % and
// V(estimate) <= 1 %.
//
// Reference: a brute-force minimum-time design computed here, offline. Impulses may sit at
// every point of a grid of K + 1 times over [0, D] (so every impulse count up to K + 1 and
// every time on the grid is searched at once); for a fixed D the amplitudes (>= 0, ΣA = 1)
// that keep V under the tolerance at the band's samples form a convex set (each V <= tol is
// |linear| <= tol; the circle is replaced by the 16-gon around it, which allows up to 2 % more,
// and only the samples are constrained: both make the reference, if anything, shorter), whose
// emptiness a small QP decides (shaping/src/grid_design.hpp, at K = 48 and 40 frequency
// samples per damping bound; the redesign's own grid design, a coarser one with the inscribed
// polygon, is a candidate). Where the design imposes the seed's flatness at the estimate
// (bands of ±15 % and wider) the reference does too ((9)-(10) for p = 0, 1 as equalities); its
// cost is shown against the reference without it. D is bisected to 0.2 %.
//
// Times: design_shortest_shaper with the plugin's budget (15 ms), without and with the cache.
// Prints a table; then runs the registered Google benchmarks.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "../shaping/src/grid_design.hpp"  // the bench's reference solver
#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/shaping/shortest_design.hpp"

namespace {

using namespace autoshaper::shaping;
constexpr double kTol = 0.05;

struct Case {
  double half = 0.0;
  double zeta = 0.0;
  int modes = 1;
};

std::vector<UncertainMode> modes_of(const Case& c) {
  std::vector<UncertainMode> out;
  for (double f : {10.0, 27.0}) {
    if (static_cast<int>(out.size()) == c.modes) break;
    const Mode m = Mode::from_hz(f, c.zeta);
    out.push_back({m, c.half / 3.0 * m.natural_frequency_rad_s, c.zeta / 30.0});
  }
  return out;
}

using autoshaper::shaping::internal::GridSample;

// Is there a non-negative shaper on the grid of K + 1 times over [0, d] meeting every sample
// (the circle replaced by the 16-gon around it) and, when the design imposes it (a wide band),
// the seed's flatness at `flat` ((9)-(10) for p = 0, 1)?
bool feasible_on_grid(const std::vector<GridSample>& samples, const std::vector<Mode>& flat, double d, int k) {
  autoshaper::shaping::internal::GridDesignOptions o;
  o.intervals = k;
  o.polygon_sides = 16;
  o.inscribed = false;
  o.flat = flat;
  return autoshaper::shaping::internal::grid_amplitudes(samples, d, o).has_value();
}

std::vector<GridSample> samples_of(const std::vector<UncertainMode>& modes) {
  std::vector<GridSample> out;
  RobustDesignOptions ro;
  for (const UncertainMode& m : modes) {
    const ModeBand b = mode_band(m, ro);
    for (double z : {b.zeta_lo, b.zeta_hi}) {
      for (int i = 0; i < 40; ++i) {
        out.push_back({b.omega_lo_rad_s + (b.omega_hi_rad_s - b.omega_lo_rad_s) * i / 39.0, z, kTol});
      }
    }
    out.push_back({m.estimate.natural_frequency_rad_s, m.estimate.damping_ratio, 0.2 * kTol});
  }
  return out;
}

std::vector<Mode> flat_of(const std::vector<UncertainMode>& modes, bool with_flatness) {
  std::vector<Mode> out;
  if (!with_flatness) return out;
  RobustDesignOptions ro;
  for (const UncertainMode& m : modes) {
    if (mode_band(m, ro).relative_width() >= ShortestDesignOptions{}.flatness_min_width)
      out.push_back(m.estimate);
  }
  return out;
}

// The reference minimum duration (s), or infinity when none up to `upper` × 2.
double reference_duration(const std::vector<UncertainMode>& modes, double upper, bool with_flatness) {
  const std::vector<GridSample> samples = samples_of(modes);
  const std::vector<Mode> flat = flat_of(modes, with_flatness);
  constexpr int kGrid = 48;
  double hi = upper;
  int grow = 0;
  while (!feasible_on_grid(samples, flat, hi, kGrid)) {
    if (++grow > 4) return std::numeric_limits<double>::infinity();
    hi *= 1.2;
  }
  const double period = 2 * std::numbers::pi / modes.front().estimate.damped_frequency_rad_s();
  double lo = std::min(0.45 * period, 0.5 * hi);
  while (hi - lo > 2e-3 * hi) {
    const double mid = 0.5 * (lo + hi);
    (feasible_on_grid(samples, flat, mid, kGrid) ? hi : lo) = mid;
  }
  return hi;
}

// V over each band from sensitivity curves (2001 frequencies × 9 damping ratios).
double worst_by_curves(const Shaper& s, const std::vector<UncertainMode>& modes) {
  double worst = 0.0;
  RobustDesignOptions ro;
  for (const UncertainMode& m : modes) {
    const ModeBand b = mode_band(m, ro);
    const double w = b.estimate.natural_frequency_rad_s;
    for (int k = 0; k <= 8; ++k) {
      const double z = b.zeta_lo + (b.zeta_hi - b.zeta_lo) * k / 8.0;
      for (const SensitivityPoint& p : sensitivity_curve(s, w, z, b.omega_lo_rad_s / w, b.omega_hi_rad_s / w, 2001))
        worst = std::max(worst, p.v);
    }
  }
  return worst;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())) - 1);
  return v[std::min(i, v.size() - 1)];
}

int g_only_modes = 0;  // --modes N: that class alone (0: both)

std::vector<Case> grid() {
  std::vector<Case> out;
  for (int modes : {1, 2})
    if (g_only_modes == 0 || modes == g_only_modes)
    for (double half : {0.01, 0.02, 0.03, 0.05, 0.07, 0.10, 0.15, 0.20, 0.30})
      for (double zeta : {0.005, 0.02, 0.05, 0.1, 0.2}) out.push_back({half, zeta, modes});
  return out;
}

void quality_report() {
  std::printf("case            chosen (unlimited)      periods  ratio   ladder ratio  budget ratio  V_max%%\n");
  std::vector<double> ratio[2], ratio_budget[2], ladder_ratio[2];
  int longer_than_ladder = 0, over_tolerance = 0, unmet = 0, no_reference = 0;
  std::vector<double> flat_cost;
  for (const Case& c : grid()) {
    const std::vector<UncertainMode> modes = modes_of(c);
    ShortestDesignOptions unlimited;
    unlimited.time_budget_s = std::numeric_limits<double>::infinity();
    const ShortestDesign d = design_shortest_shaper(modes, unlimited);
    const ShortestDesign db = design_shortest_shaper(modes, ShortestDesignOptions{});
    const double period = 2 * std::numbers::pi / modes.front().estimate.damped_frequency_rad_s();
    if (!d.meets_tolerance) {
      ++unmet;
      std::printf("±%4.1f%% ζ %5.3f %dm: no shaper meets (ladder %s)\n", 100 * c.half, c.zeta, c.modes,
                  d.ladder.meets_tolerance ? "meets" : "fails");
      continue;
    }
    const bool flat = !flat_of(modes, true).empty();
    const double ref = reference_duration(modes, std::max(d.shaper.duration_s(), 0.5 * period), true);
    // What the flatness (27) costs: the reference without it.
    const double ref_free = flat ? reference_duration(modes, std::max(d.shaper.duration_s(), 0.5 * period), false) : ref;
    if (flat && std::isfinite(ref_free)) flat_cost.push_back(d.shaper.duration_s() / ref_free);
    const double v = worst_by_curves(d.shaper, modes);
    if (v > kTol + 1e-9) ++over_tolerance;
    if (d.ladder.meets_tolerance && d.shaper.duration_s() > d.ladder.shaper.duration_s() * (1 + 1e-9))
      ++longer_than_ladder;
    if (db.ladder.meets_tolerance && db.shaper.duration_s() > db.ladder.shaper.duration_s() * (1 + 1e-9))
      ++longer_than_ladder;
    const int g = c.modes - 1;
    double r = std::numeric_limits<double>::quiet_NaN(), rb = r, rl = r;
    if (std::isfinite(ref)) {
      r = d.shaper.duration_s() / ref;
      rb = db.shaper.duration_s() / ref;
      ratio[g].push_back(r);
      ratio_budget[g].push_back(rb);
      if (d.ladder.meets_tolerance) {
        rl = d.ladder.shaper.duration_s() / ref;
        ladder_ratio[g].push_back(rl);
      }
    } else {
      ++no_reference;
    }
    std::printf("±%4.1f%% ζ %5.3f %dm: %-22s %7.3f  %6.3f  %6.3f        %6.3f        %5.2f\n", 100 * c.half,
                c.zeta, c.modes, d.family.c_str(), d.shaper.duration_s() / period, r, rl, rb, 100 * v);
  }
  for (int g = 0; g < 2; ++g) {
    std::printf("%d mode(s): duration / reference: unlimited median %.3f worst %.3f; at the 15 ms budget "
                "median %.3f worst %.3f; the ladder median %.3f worst %.3f (%zu cases)\n",
                g + 1, percentile(ratio[g], 0.5), percentile(ratio[g], 1.0), percentile(ratio_budget[g], 0.5),
                percentile(ratio_budget[g], 1.0), percentile(ladder_ratio[g], 0.5),
                percentile(ladder_ratio[g], 1.0), ratio[g].size());
  }
  std::printf("flat designs (band >= ±15 %%) against the reference without flatness: median %.3f worst %.3f (%zu cases)\n",
              percentile(flat_cost, 0.5), percentile(flat_cost, 1.0), flat_cost.size());
  std::printf("longer than the ladder: %d; V over the tolerance (sensitivity curves): %d; no shaper: %d; "
              "no reference: %d\n",
              longer_than_ladder, over_tolerance, unmet, no_reference);
  std::fflush(stdout);
}

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void time_report() {
  std::vector<double> wall[2], cpu[2];
  int exhausted = 0;
  DesignCache cache(256);
  for (int pass = 0; pass < 2; ++pass) {
    for (const Case& c : grid()) {
      const std::vector<UncertainMode> modes = modes_of(c);
      const double c0 = thread_cpu_s();
      const auto t0 = std::chrono::steady_clock::now();
      const ShortestDesign d = design_shortest_shaper(modes, ShortestDesignOptions{}, &cache);
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      cpu[pass].push_back(thread_cpu_s() - c0);
      benchmark::DoNotOptimize(d);
      wall[pass].push_back(dt);
      if (pass == 0 && d.budget_exhausted) ++exhausted;
    }
  }
  // The rate of design work on this machine, without a budget (kDesignWorkPerSecond is the
  // median of it on the reference machine): how a time budget becomes a work budget.
  std::vector<double> rate;
  ShortestDesignOptions unlimited;
  unlimited.time_budget_s = std::numeric_limits<double>::infinity();
  for (const Case& c : grid()) {
    const double c0 = thread_cpu_s();
    const ShortestDesign d = design_shortest_shaper(modes_of(c), unlimited);
    const double dt = thread_cpu_s() - c0;
    if (d.work > 0 && dt > 0.0) rate.push_back(static_cast<double>(d.work) / dt);
  }
  std::printf("design work rate, no budget, %zu bands: median %.3g units/s (p10 %.3g, p90 %.3g); "
              "the budget counts %.3g units/s\n",
              rate.size(), percentile(rate, 0.5), percentile(rate, 0.1), percentile(rate, 0.9),
              kDesignWorkPerSecond);
  for (int pass = 0; pass < 2; ++pass) {
    std::printf("redesign time (15 ms budget), %zu bands%s: wall p50 %.2f ms, p99 %.2f ms, worst %.2f ms; "
                "CPU p50 %.2f ms, p99 %.2f ms, worst %.2f ms",
                wall[pass].size(), pass ? ", cached" : "", 1e3 * percentile(wall[pass], 0.5),
                1e3 * percentile(wall[pass], 0.99), 1e3 * percentile(wall[pass], 1.0),
                1e3 * percentile(cpu[pass], 0.5), 1e3 * percentile(cpu[pass], 0.99),
                1e3 * percentile(cpu[pass], 1.0));
    if (pass == 0) std::printf("; budget reached in %d", exhausted);
    std::printf("\n");
  }
  std::fflush(stdout);
}

void BM_ShortestRedesign_Cold(benchmark::State& state) {
  const std::vector<UncertainMode> modes = modes_of({0.05, 0.02, 1});
  for (auto _ : state) benchmark::DoNotOptimize(design_shortest_shaper(modes));
}
BENCHMARK(BM_ShortestRedesign_Cold)->Unit(benchmark::kMillisecond);

void BM_ShortestRedesign_Cached(benchmark::State& state) {
  const std::vector<UncertainMode> modes = modes_of({0.05, 0.02, 1});
  DesignCache cache;
  for (auto _ : state) benchmark::DoNotOptimize(design_shortest_shaper(modes, {}, &cache));
}
BENCHMARK(BM_ShortestRedesign_Cached)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  setvbuf(stdout, nullptr, _IOLBF, 0);
  // --times-only: the redesign's time alone; --quality-only: the table of ratios alone (both
  // deterministic in everything but the times).
  // --modes 1|2 (after them): one class of the grid alone.
  const std::string mode = argc > 1 ? argv[1] : "";
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--modes") g_only_modes = std::atoi(argv[i + 1]);
  if (mode != "--quality-only") time_report();
  if (mode != "--times-only") quality_report();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
