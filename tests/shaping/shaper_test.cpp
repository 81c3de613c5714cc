#include "autoshaper/shaping/shaper.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace autoshaper::shaping {
namespace {

TEST(Shaper, DefaultIsTheIdentity) {
  Shaper s;
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s.impulses()[0].time_s, 0.0);
  EXPECT_EQ(s.impulses()[0].amplitude, 1.0);
  EXPECT_EQ(s.duration_s(), 0.0);
}

TEST(Shaper, RejectsAmplitudesThatDoNotSumToOne) {
  EXPECT_THROW(Shaper("x", {{0.0, 0.5}, {0.1, 0.4}}), InvalidArgument);
}

TEST(Shaper, RejectsDecreasingTimes) {
  EXPECT_THROW(Shaper("x", {{0.0, 0.5}, {0.2, 0.25}, {0.1, 0.25}}), InvalidArgument);
}

TEST(Shaper, RejectsAFirstImpulseAfterZero) {
  EXPECT_THROW(Shaper("x", {{0.1, 1.0}}), InvalidArgument);
}

TEST(Shaper, RejectsNonFiniteValues) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(Shaper("x", {{0.0, nan}}), InvalidArgument);
  EXPECT_THROW(Shaper("x", {{0.0, 0.5}, {nan, 0.5}}), InvalidArgument);
  EXPECT_THROW(Shaper("x", {}), InvalidArgument);
}

TEST(Shaper, MergesCoincidentImpulses) {
  Shaper s("x", {{0.0, 0.25}, {0.0, 0.25}, {0.5, 0.5}});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_DOUBLE_EQ(s.impulses()[0].amplitude, 0.5);
}

TEST(Shaper, ConvolutionAddsTimesAndMultipliesAmplitudes) {
  Shaper a("a", {{0.0, 0.5}, {0.1, 0.5}});
  Shaper b("b", {{0.0, 0.25}, {0.3, 0.75}});
  Shaper c = a.convolve(b);
  ASSERT_EQ(c.size(), 4u);
  EXPECT_DOUBLE_EQ(c.impulses()[1].time_s, 0.1);
  EXPECT_DOUBLE_EQ(c.impulses()[1].amplitude, 0.125);
  EXPECT_DOUBLE_EQ(c.impulses()[3].time_s, 0.4);
  EXPECT_DOUBLE_EQ(c.impulses()[3].amplitude, 0.375);
  EXPECT_DOUBLE_EQ(c.duration_s(), 0.4);
}

TEST(Mode, ValidationNamesTheBadValue) {
  try {
    validate_mode(Mode{1.0, 1.2}, "mode 2");
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("mode 2: damping ratio"), std::string::npos) << e.what();
  }
  EXPECT_THROW(validate_mode(Mode{-1.0, 0.1}), InvalidArgument);
  EXPECT_THROW(validate_mode(Mode{std::nan(""), 0.1}), InvalidArgument);
  EXPECT_NO_THROW(validate_mode(Mode{1.0, 0.0}));
}

}  // namespace
}  // namespace autoshaper::shaping
