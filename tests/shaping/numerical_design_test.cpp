#include "autoshaper/shaping/numerical_design.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

namespace autoshaper::shaping {
namespace {

constexpr double kPi = std::numbers::pi;

// Independent reference implementations (not the designer's residual code).

// R(ω) = C + iS (3)-(4) with the plant's actual ω and ζ.
std::complex<double> residual(const Shaper& s, double omega, double zeta) {
  const double wd = omega * std::sqrt(1.0 - zeta * zeta);
  std::complex<double> r = 0.0;
  for (const Impulse& p : s.impulses()) {
    r += p.amplitude * std::exp(zeta * omega * p.time_s) * std::polar(1.0, wd * p.time_s);
  }
  return r;
}

// V (12).
double vibration(const Shaper& s, double omega, double zeta) {
  return std::exp(-zeta * omega * s.duration_s()) * std::abs(residual(s, omega, zeta));
}

// The p-th derivative residual (9)-(10) as a complex number, made dimensionless.
std::complex<double> derivative_residual(const Shaper& s, const Mode& m, int p) {
  const double wd = m.damped_frequency_rad_s();
  std::complex<double> r = 0.0;
  for (const Impulse& q : s.impulses()) {
    r += q.amplitude * std::pow(q.time_s * wd / kPi, p) *
         std::exp(m.damping_ratio * m.natural_frequency_rad_s * q.time_s) *
         std::polar(1.0, wd * q.time_s);
  }
  return r;
}

// ZV-D^n in closed form (7)-(8): binomial coefficients in K over (1 + K)^(n+1), t_i = iπ/ω_d.
std::vector<Impulse> zvdn(const Mode& m, int n) {
  const double z = m.damping_ratio;
  const double k = std::exp(-z * kPi / std::sqrt(1.0 - z * z));
  const double wd = m.damped_frequency_rad_s();
  std::vector<Impulse> out;
  double binom = 1.0;
  for (int i = 0; i <= n + 1; ++i) {
    out.push_back({i * kPi / wd, binom * std::pow(k, i) / std::pow(1.0 + k, n + 1)});
    binom = binom * (n + 1 - i) / (i + 1);
  }
  return out;
}

void expect_same_impulses(const Shaper& s, const std::vector<Impulse>& expected, double tol) {
  ASSERT_EQ(s.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(s.impulses()[i].time_s, expected[i].time_s, tol) << "impulse " << i;
    EXPECT_NEAR(s.impulses()[i].amplitude, expected[i].amplitude, tol) << "impulse " << i;
  }
}

NumericalDesignOptions single(const ModeConstraint& c, std::optional<int> n = std::nullopt) {
  NumericalDesignOptions o;
  o.constraints = {c};
  o.impulse_count = n;
  return o;
}

const Mode kPaperMode{2.0 * kPi, 0.2};  // section 5: ζ = 0.2, ω = 2π rad/s

TEST(NumericalDesignOptions, DefaultsWithOneBlockAreValid) {
  NumericalDesignOptions o;
  std::string error;
  EXPECT_FALSE(o.is_valid(&error));  // no constraint block yet
  EXPECT_NE(error.find("constraints"), std::string::npos);
  o.constraints.push_back(ModeConstraint::zero_derivatives(kPaperMode, 1));
  EXPECT_TRUE(o.is_valid(&error)) << error;
  o.constraints = {ModeConstraint::specified_insensitivity(Mode{10.0, 0.0}, 0.8, 1.2, 0.05)};
  EXPECT_TRUE(o.is_valid(&error)) << error;
}

TEST(NumericalDesign, ZeroDerivativesGiveThePapersZvd) {
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::zero_derivatives(kPaperMode, 1), 3));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_GT(r.iterations, 0);  // the starting guess is not the answer
  // (28), to the paper's 4 decimals.
  const double a[] = {0.4291, 0.4519, 0.1190};
  const double t[] = {0.0, 0.5103, 1.0206};
  ASSERT_EQ(r.shaper.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.shaper.impulses()[i].amplitude, a[i], 5e-5) << i;
    EXPECT_NEAR(r.shaper.impulses()[i].time_s, t[i], 5e-5) << i;
  }
  // (7)-(8), to the solver's precision; t_N = 2π/ω_d, not a longer 3-impulse solution.
  expect_same_impulses(r.shaper, zvdn(kPaperMode, 1), 1e-8);
  EXPECT_NEAR(r.shaper.duration_s(), 2.0 * kPi / kPaperMode.damped_frequency_rad_s(), 1e-8);
}

TEST(NumericalDesign, ZeroVibrationDerivativeGivesTheSameShaperAsZeroDerivatives) {
  const NumericalDesignSummary a =
      design_numerical(single(ModeConstraint::zero_derivatives(kPaperMode, 1), 3));
  const NumericalDesignSummary b =
      design_numerical(single(ModeConstraint::zero_vibration_derivatives(kPaperMode, 1), 3));
  ASSERT_TRUE(a.converged()) << a.brief_report();
  ASSERT_TRUE(b.converged()) << b.brief_report();
  expect_same_impulses(b.shaper, std::vector<Impulse>(a.shaper.impulses().begin(),
                                                      a.shaper.impulses().end()),
                       1e-7);
  expect_same_impulses(b.shaper, zvdn(kPaperMode, 1), 1e-7);
  // (b)'s own constraints: V = 0 and dV/dω = 0 (25) at the design point.
  EXPECT_LT(vibration(b.shaper, kPaperMode.natural_frequency_rad_s, 0.2), 1e-9);
  EXPECT_LT(vibration_derivative_limit(b.shaper.impulses(), kPaperMode, 1), 1e-9);
}

TEST(NumericalDesign, SecondOrderGivesZvddFromBothConstraintSets) {
  for (ConstraintType type :
       {ConstraintType::kZeroDerivatives, ConstraintType::kZeroVibrationDerivatives}) {
    ModeConstraint c = ModeConstraint::zero_derivatives(kPaperMode, 2);
    c.type = type;
    const NumericalDesignSummary r = design_numerical(single(c, 4));
    ASSERT_TRUE(r.converged()) << r.brief_report();
    // Binomial 1, 3, 3, 1 in K over (1 + K)^3, t_i = iπ/ω_d.
    expect_same_impulses(r.shaper, zvdn(kPaperMode, 2), 1e-7);
  }
}

TEST(NumericalDesign, ThirdOrderGivesZvddd) {
  const Mode m = Mode::from_hz(7.0, 0.05);
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::zero_derivatives(m, 3), 5));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  expect_same_impulses(r.shaper, zvdn(m, 3), 1e-7);
}

TEST(NumericalDesign, ResultMeetsTheDerivativeResidualsIndependently) {
  const Mode m = Mode::from_hz(3.0, 0.1);
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::zero_derivatives(m, 2), 4));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  for (int p = 0; p <= 2; ++p) EXPECT_LT(std::abs(derivative_residual(r.shaper, m, p)), 1e-9);
  EXPECT_GT(std::abs(derivative_residual(r.shaper, m, 3)), 1e-3);  // not more than asked
  EXPECT_LE(r.constraint_violation, 1e-9);
  EXPECT_LE(r.final_residual_norm, 1e-9);
}

TEST(NumericalDesign, AutomaticImpulseCountIsTheFewestNeeded) {
  NumericalDesignOptions o = single(ModeConstraint::zero_derivatives(kPaperMode, 1));
  const NumericalDesignSummary r = design_numerical(o);
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_EQ(r.impulse_count, 3);
  expect_same_impulses(r.shaper, zvdn(kPaperMode, 1), 1e-7);
}

TEST(NumericalDesign, IsDeterministic) {
  const NumericalDesignOptions o = single(
      ModeConstraint::specified_insensitivity(Mode::from_hz(2.0, 0.0), 0.8, 1.2, 0.05), 4);
  const NumericalDesignSummary a = design_numerical(o);
  const NumericalDesignSummary b = design_numerical(o);
  EXPECT_EQ(a.shaper, b.shaper);
  EXPECT_EQ(a.iterations, b.iterations);
}

}  // namespace
}  // namespace autoshaper::shaping
