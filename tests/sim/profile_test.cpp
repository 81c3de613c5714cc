#include <cmath>

#include <gtest/gtest.h>

#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/sim/profile.hpp"

namespace autoshaper::sim {
namespace {

struct Extremes {
  double v = 0, a = 0, j = 0;
};

// Finite differences on a fine grid.
Extremes sample(const PointToPointMove& m, double h) {
  Extremes e;
  const int n = static_cast<int>(m.duration_s() / h) + 20;
  for (int k = -10; k < n; ++k) {
    const double t = k * h;
    const double p0 = m.position(t), p1 = m.position(t + h), p2 = m.position(t + 2 * h),
                 p3 = m.position(t + 3 * h);
    e.v = std::max(e.v, std::abs(p1 - p0) / h);
    e.a = std::max(e.a, std::abs(p2 - 2 * p1 + p0) / (h * h));
    e.j = std::max(e.j, std::abs(p3 - 3 * p2 + 3 * p1 - p0) / (h * h * h));
  }
  return e;
}

TEST(PointToPointMove, TrapezoidRespectsLimitsAndEndsAtTheTarget) {
  const MoveLimits lim{200.0, 2000.0, 0.0};
  for (double distance : {50.0, 5.0, -30.0}) {
    PointToPointMove m(10.0, 10.0 + distance, ProfileKind::trapezoid, lim);
    const Extremes e = sample(m, 1e-4);
    EXPECT_LE(e.v, lim.velocity * (1 + 1e-6));
    EXPECT_LE(e.a, lim.acceleration * 1.01);
    EXPECT_DOUBLE_EQ(m.position(m.duration_s()), 10.0 + distance);
    EXPECT_DOUBLE_EQ(m.position(m.duration_s() + 1.0), 10.0 + distance);
    EXPECT_DOUBLE_EQ(m.position(-1.0), 10.0);
    EXPECT_NEAR(m.position(m.duration_s() - 1e-6), 10.0 + distance, 1e-6);
  }
  // 50 units at 200 units/s and 2000 units/s²: 0.1 s ramps, 0.15 s cruise.
  EXPECT_NEAR(PointToPointMove(0, 50, ProfileKind::trapezoid, lim).duration_s(), 0.35, 1e-12);
  // 5 units: triangular, peak velocity sqrt(5·2000) = 100.
  EXPECT_NEAR(PointToPointMove(0, 5, ProfileKind::trapezoid, lim).duration_s(), 0.1, 1e-12);
}

TEST(PointToPointMove, SCurveRespectsVelocityAccelerationAndJerk) {
  const MoveLimits lim{200.0, 2000.0, 40000.0};
  for (double distance : {50.0, 2.0, -30.0}) {
    PointToPointMove m(0.0, distance, ProfileKind::s_curve, lim);
    const Extremes e = sample(m, 2e-4);
    EXPECT_LE(e.v, lim.velocity * (1 + 1e-6)) << distance;
    EXPECT_LE(e.a, lim.acceleration * 1.01) << distance;
    EXPECT_LE(e.j, lim.jerk * 1.05) << distance;
    EXPECT_DOUBLE_EQ(m.position(m.duration_s()), distance);
    // At rest at the end: the last samples barely move.
    const double h = 1e-4;
    EXPECT_NEAR((m.position(m.duration_s()) - m.position(m.duration_s() - h)) / h, 0.0,
                lim.jerk * h * h);
  }
  // Longer than the trapezoid by a / j.
  EXPECT_NEAR(PointToPointMove(0, 50, ProfileKind::s_curve, lim).duration_s(), 0.35 + 0.05, 1e-12);
}

TEST(PointToPointMove, ZeroDistanceIsAMoveOfNoDuration) {
  PointToPointMove m(3.0, 3.0, ProfileKind::s_curve, MoveLimits{});
  EXPECT_EQ(m.duration_s(), 0.0);
  EXPECT_EQ(m.position(0.5), 3.0);
}

TEST(PointToPointMove, RefusesBadLimits) {
  EXPECT_THROW(PointToPointMove(0, 1, ProfileKind::trapezoid, MoveLimits{0.0, 1.0, 1.0}),
               shaping::InvalidArgument);
  EXPECT_THROW(PointToPointMove(0, 1, ProfileKind::s_curve, MoveLimits{1.0, 1.0, -1.0}),
               shaping::InvalidArgument);
  EXPECT_NO_THROW(PointToPointMove(0, 1, ProfileKind::trapezoid, MoveLimits{1.0, 1.0, -1.0}));
  EXPECT_EQ(profile_kind_from_string("s-curve"), ProfileKind::s_curve);
  EXPECT_THROW(profile_kind_from_string("sine"), shaping::InvalidArgument);
}

}  // namespace
}  // namespace autoshaper::sim
