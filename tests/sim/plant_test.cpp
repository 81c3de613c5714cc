#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/sim/plant.hpp"
#include "autoshaper/sim/residual.hpp"

namespace autoshaper::sim {
namespace {

constexpr double kPi = 3.141592653589793;

// RK4 with `substeps` per cycle on the same piecewise-linear target: the reference for the
// exact first-order-hold discretization.
struct Rk4Mode {
  double w, z, x = 0.0, v = 0.0;
  void advance(double u0, double u1, double period, int substeps) {
    const double h = period / substeps;
    auto u = [&](double s) { return u0 + (u1 - u0) * s / period; };
    auto acc = [&](double xx, double vv, double uu) { return -w * w * xx - 2 * z * w * vv + w * w * uu; };
    for (int i = 0; i < substeps; ++i) {
      const double s = i * h;
      const double k1x = v, k1v = acc(x, v, u(s));
      const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v, u(s + 0.5 * h));
      const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v, u(s + 0.5 * h));
      const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v, u(s + h));
      x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
      v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    }
  }
};

TEST(FlexiblePlant, FirstOrderHoldMatchesFineStepIntegration) {
  PlantOptions o;
  o.modes = {ModeSpec{7.0, 0.03, 1.0}};
  o.cycle_period_s = 2e-3;  // a coarse cycle makes a zero-order hold visibly wrong
  FlexiblePlant plant(o);
  Rk4Mode ref{2 * kPi * 7.0, 0.03};
  double max_err = 0.0, max_pos = 0.0, u_prev = 0.0;
  for (int k = 1; k <= 1500; ++k) {
    const double t = k * o.cycle_period_s;
    const double u = 10.0 * std::sin(2 * kPi * 1.3 * t) + (t > 1.0 ? 5.0 * (t - 1.0) : 0.0);
    const double y = plant.step(u);
    ref.advance(u_prev, u, o.cycle_period_s, 200);
    u_prev = u;
    max_err = std::max(max_err, std::abs(y - ref.x));
    max_pos = std::max(max_pos, std::abs(ref.x));
  }
  EXPECT_LT(max_err, 1e-9 * max_pos);
}

// A virtual axis whose SYNCs come irregularly advances its plant by each gap (step_for):
// against RK4 on the same targets, with gaps of 0.3 to 2.7 periods and held segments.
TEST(FlexiblePlant, StepForAnyDurationMatchesFineStepIntegration) {
  PlantOptions o;
  o.modes = {ModeSpec{7.0, 0.03, 1.0}};
  o.cycle_period_s = 0.004;
  FlexiblePlant plant(o);
  Rk4Mode ref{2 * kPi * 7.0, 0.03};
  double u = 0.0;
  const double gaps[] = {0.3, 1.0, 2.7, 0.9, 1.6};
  for (int k = 0; k < 200; ++k) {
    const double dt = gaps[k % 5] * o.cycle_period_s;
    const double next = k < 60 ? 0.1 * k : (k % 7 == 0 ? u : 6.0);  // a ramp, holds, a step
    const double y = plant.step_for(next, dt);
    ref.advance(u, next, dt, 400);
    u = next;
    ASSERT_NEAR(y, ref.x, 1e-9) << "step " << k;
  }
  // One period by step_for is the fixed step.
  FlexiblePlant a(o), b(o);
  for (int k = 0; k < 50; ++k) EXPECT_NEAR(a.step(0.2 * k), b.step_for(0.2 * k, o.cycle_period_s), 1e-12);
  EXPECT_NEAR(a.time_s(), b.time_s(), 1e-12);
}

TEST(FlexiblePlant, StepResponseOvershootFollowsDamping) {
  for (double zeta : {0.0, 0.02, 0.1, 0.3}) {
    PlantOptions o;
    o.modes = {ModeSpec{5.0, zeta, 1.0}};
    o.cycle_period_s = 1e-4;
    FlexiblePlant plant(o);
    double peak = 0.0;
    for (int k = 0; k < 5000; ++k) peak = std::max(peak, plant.step(1.0));
    // The first step is a ramp over one cycle: close to a step for 5 Hz at 10 kHz.
    const double expected = std::exp(-zeta * kPi / std::sqrt(1 - zeta * zeta));
    EXPECT_NEAR(peak - 1.0, expected, 2e-3) << "zeta " << zeta;
  }
}

TEST(FlexiblePlant, FrequencyStepKeepsPositionAndVelocity) {
  PlantOptions o;
  o.modes = {ModeSpec{4.0, 0.02, 1.0}};
  FlexiblePlant plant(o);
  double y = 0.0;
  for (int k = 0; k < 137; ++k) y = plant.step(k < 50 ? k * 0.1 : 5.0);
  const double v = plant.velocity();
  plant.set_frequency_hz(0, 2.8);
  EXPECT_EQ(plant.position(), y);
  EXPECT_EQ(plant.velocity(), v);
  EXPECT_DOUBLE_EQ(plant.truth(0).frequency_hz, 2.8);
  // The next step moves the position by about v·T, not more.
  const double next = plant.step(5.0);
  EXPECT_LT(std::abs(next - y), std::abs(v) * 1e-3 * 1.1 + 1e-6);
  // And it now rings at the new frequency: zero crossings of the error about 1/2.8 s apart.
  std::vector<double> crossings;
  double prev = next - 5.0;
  for (int k = 1; k < 4000; ++k) {
    const double e = plant.step(5.0) - 5.0;
    if ((prev < 0) != (e < 0)) crossings.push_back(k * 1e-3);
    prev = e;
  }
  ASSERT_GE(crossings.size(), 5u);
  const double period = 2.0 * (crossings[4] - crossings[2]) / 2.0;
  EXPECT_NEAR(period, 1.0 / (2.8 * std::sqrt(1 - 0.02 * 0.02)), 3e-3);
}

TEST(FlexiblePlant, GainsAreNormalizedSoTheLoadSettlesAtTheTarget) {
  PlantOptions o;
  o.modes = {ModeSpec{4.0, 0.2, 3.0}, ModeSpec{11.0, 0.2, 1.0}};
  FlexiblePlant plant(o);
  EXPECT_DOUBLE_EQ(plant.truth(0).gain, 0.75);
  double y = 0.0;
  for (int k = 0; k < 10000; ++k) y = plant.step(2.5);
  EXPECT_NEAR(y, 2.5, 1e-9);
}

TEST(FlexiblePlant, RefusesBadOptionsNamingTheField) {
  PlantOptions o;
  o.modes = {ModeSpec{4.0, 0.02, 1.0}, ModeSpec{11.0, 1.5, 1.0}};
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("mode 2: damping_ratio"), std::string::npos) << error;
  EXPECT_THROW(FlexiblePlant{o}, shaping::InvalidArgument);
  o.modes = {ModeSpec{600.0, 0.02, 1.0}};
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("Nyquist"), std::string::npos) << error;
  o.modes.clear();
  EXPECT_FALSE(o.is_valid(&error));
}

TEST(Encoder, QuantizesToCountsAndSaturates) {
  Encoder enc(EncoderOptions{1000.0, 0.0, 1});
  EXPECT_EQ(enc.counts(1.23449), 1234);
  EXPECT_EQ(enc.counts(1.2346), 1235);
  EXPECT_EQ(enc.counts(-0.0004), 0);
  EXPECT_EQ(enc.counts(1e12), std::numeric_limits<std::int32_t>::max());
  EXPECT_EQ(enc.counts(-1e12), std::numeric_limits<std::int32_t>::min());
}

TEST(Encoder, NoiseHasTheGivenSpreadAndIsReproducible) {
  Encoder a(EncoderOptions{1.0, 3.0, 42}), b(EncoderOptions{1.0, 3.0, 42});
  double sum = 0.0, sum2 = 0.0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const auto c = a.counts(100.0);
    EXPECT_EQ(c, b.counts(100.0));
    sum += c - 100.0;
    sum2 += (c - 100.0) * (c - 100.0);
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.1);
  EXPECT_NEAR(sd, std::sqrt(9.0 + 1.0 / 12.0), 0.1);  // noise plus quantization
}

TEST(Encoder, Ar1NoiseHasTheGivenSpreadAndLagOneCorrelation) {
  EncoderOptions o{1.0, 3.0, 42};
  o.noise_ar1_coefficient = 0.6;
  Encoder a(o), b(o);
  const int n = 40000;
  std::vector<double> e(n);
  for (int i = 0; i < n; ++i) {
    const auto c = a.counts(100.0);
    EXPECT_EQ(c, b.counts(100.0));
    e[i] = c - 100.0;
  }
  double sum = 0.0, sum2 = 0.0, lag1 = 0.0;
  for (int i = 0; i < n; ++i) sum += e[i];
  const double mean = sum / n;
  for (int i = 0; i < n; ++i) sum2 += (e[i] - mean) * (e[i] - mean);
  for (int i = 1; i < n; ++i) lag1 += (e[i] - mean) * (e[i - 1] - mean);
  const double var = sum2 / n;
  EXPECT_NEAR(mean, 0.0, 0.15);
  EXPECT_NEAR(std::sqrt(var), std::sqrt(9.0 + 1.0 / 12.0), 0.1);  // noise plus quantization
  // Quantization adds white noise of 1/12 count²: the correlation is φ σ² / (σ² + 1/12).
  EXPECT_NEAR(lag1 / n / var, 0.6 * 9.0 / (9.0 + 1.0 / 12.0), 0.02);
}

TEST(Encoder, Ar1CoefficientZeroIsTheWhiteNoiseAndOutOfRangeIsRefused) {
  EncoderOptions o{1.0, 3.0, 42};
  Encoder white(o);
  o.noise_ar1_coefficient = 0.0;
  Encoder same(o);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(white.counts(5.0), same.counts(5.0));
  std::string error;
  o.noise_ar1_coefficient = 1.0;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("noise_ar1_coefficient"), std::string::npos);
  o.noise_ar1_coefficient = -0.1;
  EXPECT_FALSE(o.is_valid(&error));
}

TEST(ResidualMeter, RmsAndPeakToPeakOfTheErrorAboutTheEnd) {
  ResidualMeter m;
  m.begin(10.0);
  for (int k = 0; k < 1000; ++k) m.add(10.0 + 2.0 * std::sin(2 * kPi * k / 100.0));
  const auto r = m.result();
  EXPECT_NEAR(r.rms, 2.0 / std::sqrt(2.0), 1e-6);
  EXPECT_NEAR(r.peak_to_peak, 4.0, 1e-6);
  ResidualVibration half = r;
  half.rms /= 2;
  EXPECT_DOUBLE_EQ(residual_percent(half, r), 50.0);
  EXPECT_EQ(residual_percent(half, ResidualVibration{}), 0.0);
}

}  // namespace
}  // namespace autoshaper::sim
