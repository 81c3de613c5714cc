#include <gtest/gtest.h>

#include <numbers>

#include "autoshaper/identification/matrix_pencil.hpp"
#include "synth.hpp"

namespace autoshaper::identification {
namespace {

using testing::SynthMode;
using testing::SynthOptions;
using testing::synth_decay;

constexpr double kTwoPi = 2.0 * std::numbers::pi;

TEST(MatrixPencil, FindsOneModeWithoutStartingGuess) {
  SynthOptions o;
  o.noise_std = 0.01;
  const FreeDecay d = synth_decay({{20.37, 0.03, 1.0, 0.4}}, o);
  const PencilResult r = matrix_pencil(d.value, 1e-3);
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s / kTwoPi, 20.37, 0.05);
  EXPECT_NEAR(r.modes[0].damping_ratio, 0.03, 0.003);
}

TEST(MatrixPencil, FindsBothModesOfATwoModeDecay) {
  SynthOptions o;
  o.noise_std = 0.01;
  const FreeDecay d = synth_decay({{20.0, 0.02, 1.0, 0.0}, {47.0, 0.03, 0.4, 1.0}}, o);
  const PencilResult r = matrix_pencil(d.value, 1e-3);
  ASSERT_EQ(r.modes.size(), 2u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s / kTwoPi, 20.0, 0.1);
  EXPECT_NEAR(r.modes[1].natural_frequency_rad_s / kTwoPi, 47.0, 0.2);
}

TEST(MatrixPencil, FindsNoModeInPureNoise) {
  int found = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    SynthOptions o;
    o.noise_std = 1.0;
    o.seed = seed;
    const FreeDecay d = synth_decay({}, o);
    found += matrix_pencil(d.value, 1e-3).modes.empty() ? 0 : 1;
  }
  EXPECT_LE(found, 1);
}

TEST(MatrixPencil, DropsModesOutsideTheBand) {
  SynthOptions o;
  const FreeDecay d = synth_decay({{20.0, 0.02, 1.0, 0.0}, {120.0, 0.02, 1.0, 0.0}}, o);
  PencilOptions po;
  po.max_frequency_hz = 60.0;
  const PencilResult r = matrix_pencil(d.value, 1e-3, po);
  ASSERT_EQ(r.modes.size(), 1u);
  EXPECT_NEAR(r.modes[0].natural_frequency_rad_s / kTwoPi, 20.0, 0.1);
}

TEST(MatrixPencil, DefaultOptionsAreValid) {
  std::string error;
  EXPECT_TRUE(PencilOptions{}.is_valid(&error)) << error;
  PencilOptions bad;
  bad.threshold_factor = 0.0;
  EXPECT_FALSE(bad.is_valid(&error));
  EXPECT_NE(error.find("threshold_factor"), std::string::npos);
}

}  // namespace
}  // namespace autoshaper::identification

#include "autoshaper/identification/refiner.hpp"

namespace autoshaper::identification {
namespace {

TEST(Refiner, NormalEquationCovarianceAgreesWithCeresCovariance) {
  std::vector<FreeDecay> decays;
  for (int k = 0; k < 2; ++k) {
    testing::SynthOptions o;
    o.noise_std = 0.05;
    o.jitter_s = 0.3e-3;
    o.drop_fraction = 0.1;
    o.seed = 40 + static_cast<std::uint64_t>(k);
    decays.push_back(testing::synth_decay({{20.0, 0.03, 1.0, 0.2}, {47.0, 0.02, 0.4, 1.0}}, o));
  }
  std::vector<DecayView> views;
  for (const auto& d : decays) views.push_back(DecayView{d.start_s, d.time_s, d.value});
  const std::vector<DampedMode> init = {{kTwoPi * 20.1, 0.028}, {kTwoPi * 46.8, 0.022}};
  RefinerOptions a;
  RefinerOptions b;
  b.covariance_algorithm = CovarianceAlgorithm::ceres;
  const RefinerResult ra = refine_decays(views, init, a);
  const RefinerResult rb = refine_decays(views, init, b);
  ASSERT_TRUE(ra.covariance_ok && rb.covariance_ok);
  for (std::size_t m = 0; m < 2; ++m) {
    EXPECT_NEAR(ra.modes[m].natural_frequency_rad_s, rb.modes[m].natural_frequency_rad_s, 1e-9);
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        EXPECT_NEAR(ra.covariance[m](i, j) / std::sqrt(ra.covariance[m](i, i) * ra.covariance[m](j, j)),
                    rb.covariance[m](i, j) / std::sqrt(rb.covariance[m](i, i) * rb.covariance[m](j, j)), 1e-6);
    EXPECT_NEAR(ra.covariance[m](0, 0) / rb.covariance[m](0, 0), 1.0, 1e-6);
    EXPECT_NEAR(ra.covariance[m](1, 1) / rb.covariance[m](1, 1), 1.0, 1e-6);
  }
}

}  // namespace
}  // namespace autoshaper::identification
