// Numerical design time for 3, 4 and 5 impulses (goal: <= 5 ms each).
//   (a) zero derivatives up to p = N - 2 (ZVD, ZVDD, ZVDDD) at 10 Hz, ζ = 0.05
//   (b) the same through V = 0 and d^kV/dω^k = 0
//   (c) V <= 5 % over 0.85 - 1.15 of 10 Hz, ζ = 0.05
//   (c) wide: V <= 5 % over 0.7 - 1.3 of 3 Hz, ζ = 0.1 (4 and 5 impulses; 3 cannot: that one
//       ends in the slow fallback strategy and is left out)
#include <benchmark/benchmark.h>

#include "autoshaper/shaping/numerical_design.hpp"

namespace {

using autoshaper::shaping::ConstraintType;
using autoshaper::shaping::Mode;
using autoshaper::shaping::ModeConstraint;
using autoshaper::shaping::NumericalDesignOptions;

NumericalDesignOptions options(ConstraintType type, int impulses) {
  const Mode mode = Mode::from_hz(10.0, 0.05);
  NumericalDesignOptions o;
  if (type == ConstraintType::kSpecifiedInsensitivity) {
    o.constraints = {ModeConstraint::specified_insensitivity(mode, 0.85, 1.15, 0.05)};
  } else {
    ModeConstraint c = ModeConstraint::zero_derivatives(mode, impulses - 2);
    c.type = type;
    o.constraints = {c};
  }
  o.impulse_count = impulses;
  return o;
}

void run(benchmark::State& state, ConstraintType type) {
  const NumericalDesignOptions o = options(type, static_cast<int>(state.range(0)));
  bool converged = true;
  for (auto _ : state) {
    auto summary = autoshaper::shaping::design_numerical(o);
    converged = converged && summary.converged();
    benchmark::DoNotOptimize(summary);
  }
  if (!converged) state.SkipWithError("design did not converge");
}

void BM_NumericalDesign_C_WideBand(benchmark::State& state) {
  NumericalDesignOptions o;
  o.constraints = {
      ModeConstraint::specified_insensitivity(Mode::from_hz(3.0, 0.1), 0.7, 1.3, 0.05)};
  o.impulse_count = static_cast<int>(state.range(0));
  bool converged = true;
  for (auto _ : state) {
    auto summary = autoshaper::shaping::design_numerical(o);
    converged = converged && summary.converged();
    benchmark::DoNotOptimize(summary);
  }
  if (!converged) state.SkipWithError("design did not converge");
}

void BM_NumericalDesign_A_ZeroDerivatives(benchmark::State& s) {
  run(s, ConstraintType::kZeroDerivatives);
}
void BM_NumericalDesign_B_ZeroVibrationDerivatives(benchmark::State& s) {
  run(s, ConstraintType::kZeroVibrationDerivatives);
}
void BM_NumericalDesign_C_SpecifiedInsensitivity(benchmark::State& s) {
  run(s, ConstraintType::kSpecifiedInsensitivity);
}

BENCHMARK(BM_NumericalDesign_A_ZeroDerivatives)->DenseRange(3, 5)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NumericalDesign_B_ZeroVibrationDerivatives)
    ->DenseRange(3, 5)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NumericalDesign_C_SpecifiedInsensitivity)
    ->DenseRange(3, 5)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NumericalDesign_C_WideBand)->DenseRange(4, 5)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
