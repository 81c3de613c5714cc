// ServoPlant: a servo axis with FlexiblePlant's interface, in user units, with the closed loop's
// truth.
#include <cmath>

#include <gtest/gtest.h>

#include "autoshaper/scenarios/servo_plant.hpp"

namespace autoshaper::scenarios {
namespace {

ServoPlantOptions two_mode_plant() {
  ServoPlantOptions o;
  o.mechanics.modes = {
      FlexibleMode{.mass_kg = 6.0, .frequency_hz = 5.0, .damping_ratio = 0.02},
      FlexibleMode{.mass_kg = 2.0, .frequency_hz = 13.0, .damping_ratio = 0.02, .weight = 0.6}};
  o.mechanics.servo = ServoGains::tuned(o.mechanics.total_mass_kg(), 80.0, 8.0);
  o.units_per_m = 1000.0;
  o.initial_position = 2.0;
  return o;
}

TEST(ServoPlant, TruthIsTheClosedLoopsModePairs) {
  const ServoPlant p(two_mode_plant());
  ASSERT_EQ(p.mode_count(), 2u);
  double gains = 0.0;
  for (std::size_t i = 0; i < 2; ++i) {
    bool found = false;
    for (const ClosedLoopPole& pole : p.poles())
      if (pole.structural_mode >= 0 && pole.frequency_hz == p.truth()[i].frequency_hz) found = true;
    EXPECT_TRUE(found) << "mode " << i + 1;
    gains += p.truth()[i].gain;
  }
  EXPECT_LT(p.truth()[0].frequency_hz, p.truth()[1].frequency_hz);
  EXPECT_NEAR(gains, 1.0, 1e-12);
  // The closed loop is not the locked mode: the servo holds the motor, but not rigidly.
  EXPECT_NE(p.truth()[0].frequency_hz, 5.0);
}

TEST(ServoPlant, FollowsAMoveInUserUnitsAndComesToRestAtTheTarget) {
  ServoPlant p(two_mode_plant());
  EXPECT_DOUBLE_EQ(p.position(), 2.0);
  // A 10 mm ramp over 0.1 s, then hold for 15 s (the 5 Hz mode, ζ 0.02, rings for seconds).
  for (int k = 1; k <= 100; ++k) p.step(2.0 + 10.0 * k / 100.0);
  EXPECT_DOUBLE_EQ(p.target(), 12.0);
  for (int k = 0; k < 15000; ++k) p.step(12.0);
  EXPECT_NEAR(p.time_s(), 15.1, 1e-9);
  EXPECT_NEAR(p.position(), 12.0, 1e-3);
  EXPECT_NEAR(p.motor_position(), 12.0, 1e-3);
}

TEST(ServoPlant, ACopyRingsAsTheOriginalAndStepForMatchesStep) {
  ServoPlant a(two_mode_plant());
  for (int k = 1; k <= 50; ++k) a.step(2.0 + 0.2 * k);
  ServoPlant b = a, c = a;
  for (int k = 0; k < 200; ++k) {
    const double ya = a.step(12.0);
    EXPECT_EQ(ya, b.step(12.0));
    EXPECT_NEAR(ya, c.step_for(12.0, 1e-3), 1e-9);
  }
}

TEST(ServoPlant, InvalidOptionsAreRefused) {
  ServoPlantOptions o = two_mode_plant();
  o.units_per_m = 0.0;
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));
  EXPECT_NE(error.find("units_per_m"), std::string::npos);
  EXPECT_THROW(ServoPlant{o}, std::invalid_argument);
  o = two_mode_plant();
  o.mechanics.motor_mass_kg = -1.0;
  EXPECT_THROW(ServoPlant{o}, std::invalid_argument);
}

}  // namespace
}  // namespace autoshaper::scenarios
