#include <gtest/gtest.h>

#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/sim/drift.hpp"

namespace autoshaper::sim {
namespace {

TEST(ParseDrift, ReadsStepsAndRamps) {
  FrequencyDrift d = parse_drift("-30%@move10");
  EXPECT_EQ(d.mode, 0u);
  EXPECT_DOUBLE_EQ(d.relative_change, -0.3);
  EXPECT_EQ(d.at_move, 10);
  EXPECT_FALSE(d.at_time_s);
  EXPECT_EQ(d.ramp_s, 0.0);
  d = parse_drift("2:+5%@20s+10s");
  EXPECT_EQ(d.mode, 1u);
  EXPECT_DOUBLE_EQ(d.relative_change, 0.05);
  EXPECT_DOUBLE_EQ(*d.at_time_s, 20.0);
  EXPECT_DOUBLE_EQ(d.ramp_s, 10.0);
  EXPECT_DOUBLE_EQ(parse_drift("-0.1@3.5").relative_change, -0.1);
}

TEST(ParseDrift, RefusesWhatItCannotRead) {
  for (const char* bad : {"-30%", "x@move1", "-30%@movex", "-130%@move1", "0:-30%@move1",
                          "-30%@move0", "-30%@1s+-1s"}) {
    EXPECT_THROW(parse_drift(bad), shaping::InvalidArgument) << bad;
  }
  try {
    parse_drift("-30%@later");
  } catch (const shaping::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("'-30%@later'"), std::string::npos) << e.what();
  }
}

TEST(DriftSchedule, StepAtAMoveAndRampOverTime) {
  PlantOptions o;
  o.modes = {ModeSpec{4.0, 0.02, 1.0}, ModeSpec{11.0, 0.05, 1.0}};
  FlexiblePlant plant(o);
  DriftSchedule s({parse_drift("-30%@move10"), parse_drift("2:+10%@1s+2s")}, plant);
  EXPECT_FALSE(s.update(plant, 0.5, 9));
  EXPECT_DOUBLE_EQ(plant.truth(0).frequency_hz, 4.0);
  s.update(plant, 1.0, 10);
  EXPECT_NEAR(plant.truth(0).frequency_hz, 2.8, 1e-12);
  EXPECT_DOUBLE_EQ(plant.truth(1).frequency_hz, 11.0);
  s.update(plant, 2.0, 10);
  EXPECT_NEAR(plant.truth(1).frequency_hz, 11.55, 1e-12);
  s.update(plant, 5.0, 11);
  EXPECT_NEAR(plant.truth(1).frequency_hz, 12.1, 1e-12);
  EXPECT_NEAR(plant.truth(0).frequency_hz, 2.8, 1e-12);  // applied once, not compounded
  EXPECT_THROW(DriftSchedule({parse_drift("3:-30%@move1")}, plant), shaping::InvalidArgument);
}

TEST(MoveCounter, CountsMovesAfterRest) {
  MoveCounter c(5, 0.5);
  int starts = 0;
  for (int k = 0; k < 10; ++k) starts += c.update(0.0);
  for (int k = 0; k < 10; ++k) starts += c.update(k * 10.0);
  for (int k = 0; k < 3; ++k) starts += c.update(90.0);
  starts += c.update(100.0);  // no rest in between: the same move
  for (int k = 0; k < 10; ++k) starts += c.update(100.0);
  starts += c.update(50.0);
  EXPECT_EQ(starts, 2);
  EXPECT_EQ(c.moves(), 2);
}

}  // namespace
}  // namespace autoshaper::sim
