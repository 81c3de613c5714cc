// Shaping benchmarks: the streaming step per sample (one axis and 64 axes), closed-form
// design, discretization.
#include <benchmark/benchmark.h>

#include <array>
#include <memory>
#include <vector>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/streaming.hpp"

namespace {

using namespace autoshaper::shaping;

constexpr double kTs = 1e-3;

DiscreteShaper make(int derivatives) {
  // 7.3 Hz: impulse times off the grid, so each impulse becomes two taps.
  const Mode m = Mode::from_hz(7.3, 0.05);
  return DiscreteShaper(zv_dn_shaper(m, derivatives), kTs, {.design_modes = {m}});
}

// A command that is mostly moves: a triangle wave, so that the values change every sample.
double command(std::size_t k) {
  const std::size_t p = k % 2000;
  return static_cast<double>(p < 1000 ? p : 2000 - p) * 1e-3;
}

void BM_StepOneAxis(benchmark::State& state) {
  const DiscreteShaper d = make(static_cast<int>(state.range(0)));
  StreamingShaper s(d.length_samples());
  s.set_shaper(&d);
  std::size_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(s.step(command(k++)));
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()));
  state.counters["taps"] = static_cast<double>(d.taps().size());
}
BENCHMARK(BM_StepOneAxis)->DenseRange(0, 3)->ArgName("derivatives");

void BM_Step64Axes(benchmark::State& state) {
  constexpr std::size_t kAxes = 64;
  const DiscreteShaper d = make(static_cast<int>(state.range(0)));
  std::vector<StreamingShaper> axes;
  axes.reserve(kAxes);
  for (std::size_t a = 0; a < kAxes; ++a) {
    axes.emplace_back(d.length_samples());
    axes.back().set_shaper(&d);
  }
  std::array<double, kAxes> out{};
  std::size_t k = 0;
  for (auto _ : state) {
    const double x = command(k++);
    for (std::size_t a = 0; a < kAxes; ++a) out[a] = axes[a].step(x + static_cast<double>(a));
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  // Items: axis-samples, so the time per item is per sample per axis.
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * kAxes));
}
BENCHMARK(BM_Step64Axes)->DenseRange(0, 3)->ArgName("derivatives");

void BM_ClosedFormZvd(benchmark::State& state) {
  double f = 10.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(zvd_shaper(Mode::from_hz(f, 0.05)));
    f = f < 100.0 ? f + 0.01 : 10.0;
  }
}
BENCHMARK(BM_ClosedFormZvd);

void BM_ClosedFormZvddd(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(zvddd_shaper(Mode::from_hz(10.0, 0.05)));
}
BENCHMARK(BM_ClosedFormZvddd);

void BM_DampedEi(benchmark::State& state) {
  const int humps = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const Mode m = Mode::from_hz(10.0, 0.1);
    benchmark::DoNotOptimize(humps == 1 ? ei_shaper(m) : humps == 2 ? two_hump_ei_shaper(m)
                                                                    : three_hump_ei_shaper(m));
  }
}
BENCHMARK(BM_DampedEi)->DenseRange(1, 3)->ArgName("humps")->Unit(benchmark::kMicrosecond);

void BM_DiscretizeZvd(benchmark::State& state) {
  const Mode m = Mode::from_hz(73.0, 0.05);
  const Shaper s = zvd_shaper(m);
  for (auto _ : state) benchmark::DoNotOptimize(discretize(s, kTs, {.design_modes = {m}}));
}
BENCHMARK(BM_DiscretizeZvd)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
