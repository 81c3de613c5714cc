#include "autoshaper/shaping/numerical_design.hpp"

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>
#include <numeric>
#include <numbers>
#include <string>
#include <vector>

namespace autoshaper::shaping {
namespace {

constexpr double kPi = std::numbers::pi;

// Independent reference implementations (not the designer's residual code).

// R(ω) = C + iS (3)-(4) with the plant's actual ω and ζ.
std::complex<double> reference_residual(const Shaper& s, double omega, double zeta) {
  const double wd = omega * std::sqrt(1.0 - zeta * zeta);
  std::complex<double> r = 0.0;
  for (const Impulse& p : s.impulses()) {
    r += p.amplitude * std::exp(zeta * omega * p.time_s) * std::polar(1.0, wd * p.time_s);
  }
  return r;
}

// V (12).
double reference_vibration(const Shaper& s, double omega, double zeta) {
  return std::exp(-zeta * omega * s.duration_s()) * std::abs(reference_residual(s, omega, zeta));
}

// The p-th derivative residual (9)-(10) as a complex number, made dimensionless.
std::complex<double> reference_derivative_residual(const Shaper& s, const Mode& m, int p) {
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
  EXPECT_LT(reference_vibration(b.shaper, kPaperMode.natural_frequency_rad_s, 0.2), 1e-9);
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
  for (int p = 0; p <= 2; ++p) EXPECT_LT(std::abs(reference_derivative_residual(r.shaper, m, p)), 1e-9);
  EXPECT_GT(std::abs(reference_derivative_residual(r.shaper, m, 3)), 1e-3);  // not more than asked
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
      ModeConstraint::specified_insensitivity(Mode::from_hz(2.0, 0.0), 0.81, 1.19, 0.05), 3);
  const NumericalDesignSummary a = design_numerical(o);
  const NumericalDesignSummary b = design_numerical(o);
  EXPECT_EQ(a.shaper, b.shaper);
  EXPECT_EQ(a.iterations, b.iterations);
}

// V on a fine grid, independent of the designer's samples: the largest value over the band.
double max_reference_vibration(const Shaper& s, double lo, double hi, double zeta, int points = 20001) {
  double worst = 0.0;
  for (int j = 0; j < points; ++j) {
    worst = std::max(worst, reference_vibration(s, lo + (hi - lo) * j / (points - 1), zeta));
  }
  return worst;
}

TEST(NumericalDesign, SpecifiedInsensitivityBeatsZvdWhereEiDoes) {
  // ζ = 0, V <= 5 % over 0.81 - 1.19 of ω_m: inside EI's exact 5 % band (0.8007 - 1.1993 at one
  // period), so a 3-impulse shaper a little shorter than ZVD exists; ZVD itself (0.857 - 1.143)
  // does not meet it.
  const Mode m = Mode::from_hz(1.0, 0.0);
  const double w = m.natural_frequency_rad_s;
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::specified_insensitivity(m, 0.81, 1.19, 0.05), 3));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_LE(max_reference_vibration(r.shaper, 0.81 * w, 1.19 * w, 0.0), 0.05);
  EXPECT_LE(r.shaper.duration_s(), 1.0);  // ZVD at 1 Hz, ζ = 0: one period
  EXPECT_GT(max_reference_vibration(Shaper("zvd", zvdn(m, 1)), 0.81 * w, 1.19 * w, 0.0), 0.05);
}

TEST(NumericalDesign, SpecifiedInsensitivityHoldsOverTheBandOnAFineGrid) {
  // The brief's case, ζ = 0, V <= 5 % over 0.8 - 1.2 of ω_m. EI's exact 5 % band at one
  // period is 0.8007 - 1.1993, so this band needs a shaper a little longer than ZVD, and more
  // than 3 impulses: the designer's answer with 4 is within 1 % of one period (ZVD's
  // duration).
  const Mode m = Mode::from_hz(1.0, 0.0);
  const double w = m.natural_frequency_rad_s;
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::specified_insensitivity(m, 0.8, 1.2, 0.05), 4));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_LE(max_reference_vibration(r.shaper, 0.8 * w, 1.2 * w, 0.0), 0.05);
  EXPECT_LE(r.shaper.duration_s(), 1.01);
  EXPECT_LE(r.constraint_violation, 0.0);  // the design margin keeps V strictly inside
}

TEST(NumericalDesign, SpecifiedInsensitivityHoldsOverADampingRange) {
  const Mode m = Mode::from_hz(5.0, 0.05);
  ModeConstraint c = ModeConstraint::specified_insensitivity(m, 0.85, 1.15, 0.05);
  c.frequency_samples = 13;
  c.damping_lo = 0.0;
  c.damping_hi = 0.1;
  c.damping_samples = 3;
  const NumericalDesignSummary r = design_numerical(single(c, 4));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  const double w = m.natural_frequency_rad_s;
  for (double zeta : {0.0, 0.05, 0.1}) {  // the damping samples
    EXPECT_LE(max_reference_vibration(r.shaper, 0.85 * w, 1.15 * w, zeta), 0.05) << zeta;
  }
  // A design for the nominal damping only is allowed to be shorter, not longer.
  ModeConstraint n = ModeConstraint::specified_insensitivity(m, 0.85, 1.15, 0.05);
  n.frequency_samples = 13;
  const NumericalDesignSummary nominal = design_numerical(single(n, 4));
  ASSERT_TRUE(nominal.converged()) << nominal.brief_report();
  EXPECT_LE(nominal.shaper.duration_s(), r.shaper.duration_s() * (1.0 + 1e-6));
}

TEST(NumericalDesign, ReportsNoConvergenceWhenTheConstraintsCannotBeMet) {
  // Two impulses cannot hold V under 5 % over ±20 % (ZV's band is ±3 %).
  const Mode m = Mode::from_hz(1.0, 0.0);
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::specified_insensitivity(m, 0.8, 1.2, 0.05), 2));
  EXPECT_FALSE(r.converged());
  EXPECT_EQ(r.termination, DesignTermination::kNoConvergence);
  EXPECT_GT(r.constraint_violation, 1e-3);
  EXPECT_FALSE(r.message.empty());
  EXPECT_NE(r.brief_report().find("NO_CONVERGENCE"), std::string::npos);
  EXPECT_NEAR(std::accumulate(r.shaper.impulses().begin(), r.shaper.impulses().end(), 0.0,
                              [](double acc, const Impulse& p) { return acc + p.amplitude; }),
              1.0, 1e-12);  // still a valid shaper
}

TEST(NumericalDesign, TwoModesAtOnceMeetBothAndBeatConvolvedZvds) {
  const Mode low = Mode::from_hz(4.0, 0.02);
  const Mode high = Mode::from_hz(11.0, 0.05);
  NumericalDesignOptions o;
  o.constraints = {ModeConstraint::zero_derivatives(low, 1),
                   ModeConstraint::zero_derivatives(high, 1)};
  o.impulse_count = 5;  // 1 + 2 + 2, the fewest
  const NumericalDesignSummary r = design_numerical(o);
  ASSERT_TRUE(r.converged()) << r.brief_report();
  for (const Mode& m : {low, high}) {
    EXPECT_LT(reference_vibration(r.shaper, m.natural_frequency_rad_s, m.damping_ratio), 1e-9);
    EXPECT_LT(vibration_derivative_limit(r.shaper.impulses(), m, 1), 1e-9);
    // And V stays small near each mode (flat, not just zero at one point).
    EXPECT_LT(reference_vibration(r.shaper, 1.02 * m.natural_frequency_rad_s, m.damping_ratio), 0.01);
  }
  const Shaper convolved = Shaper("zvd4", zvdn(low, 1)).convolve(Shaper("zvd11", zvdn(high, 1)));
  EXPECT_LE(r.shaper.duration_s(), convolved.duration_s());
  EXPECT_FALSE(r.shaper.has_negative_amplitudes());
}

TEST(NumericalDesign, NegativeAmplitudesGiveAShorterShaper) {
  const Mode m = Mode::from_hz(1.0, 0.0);
  for (int order : {0, 1}) {
    NumericalDesignOptions o = single(ModeConstraint::zero_derivatives(m, order), 2 * order + 3);
    const NumericalDesignSummary positive = design_numerical(o);
    o.amplitude_lower_bound = -1.0;
    o.amplitude_upper_bound = 1.0;
    const NumericalDesignSummary negative = design_numerical(o);
    ASSERT_TRUE(positive.converged()) << positive.brief_report();
    ASSERT_TRUE(negative.converged()) << negative.brief_report();
    EXPECT_FALSE(positive.shaper.has_negative_amplitudes());
    EXPECT_TRUE(negative.shaper.has_negative_amplitudes());
    EXPECT_LT(negative.shaper.duration_s(), 0.8 * positive.shaper.duration_s()) << order;
    for (const Impulse& p : negative.shaper.impulses()) {
      EXPECT_GE(p.amplitude, -1.0 - 1e-12);
      EXPECT_LE(p.amplitude, 1.0 + 1e-12);
    }
    for (int p = 0; p <= order; ++p) {
      EXPECT_LT(std::abs(reference_derivative_residual(negative.shaper, m, p)), 1e-9);
    }
  }
}

TEST(NumericalDesign, UnityMagnitudeZvIsAThirdOfAPeriod) {
  // The known unity-magnitude ZV shaper for ζ = 0: 1, -1, 1 at 0, T/6, T/3.
  const Mode m = Mode::from_hz(2.0, 0.0);
  NumericalDesignOptions o = single(ModeConstraint::zero_derivatives(m, 0), 3);
  o.amplitude_lower_bound = -1.0;
  o.amplitude_upper_bound = 1.0;
  const NumericalDesignSummary r = design_numerical(o);
  ASSERT_TRUE(r.converged()) << r.brief_report();
  expect_same_impulses(r.shaper, {{0.0, 1.0}, {1.0 / 12.0, -1.0}, {1.0 / 6.0, 1.0}}, 1e-7);
}

TEST(NumericalDesign, ExtraImpulsesDoNotLengthenThePositiveZvd) {
  // ZVD is the shortest positive shaper for (a) with p = 1 whatever the number of impulses.
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::zero_derivatives(kPaperMode, 1), 5));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_NEAR(r.shaper.duration_s(), 2.0 * kPi / kPaperMode.damped_frequency_rad_s(), 1e-6);
}

// The limit of d^kV/dω^k at the design point, against finite differences of V.
TEST(VibrationDerivativeLimit, FirstOrderIsEq25AndMatchesAOneSidedDifference) {
  // ZV for ζ = 0.2, ω = 2π: (25) = 0.17604 (DESIGN.md).
  const Shaper zv("zv", zvdn(kPaperMode, 0));
  const double limit = vibration_derivative_limit(zv.impulses(), kPaperMode, 1);
  EXPECT_NEAR(limit, 0.17604, 5e-6);
  const double w = kPaperMode.natural_frequency_rad_s;
  const double h = 1e-6 * w;
  EXPECT_NEAR((reference_vibration(zv, w + h, 0.2) - reference_vibration(zv, w, 0.2)) / h, limit, 1e-5);
}

TEST(VibrationDerivativeLimit, SecondOrderMatchesTheCurvatureOfZvd) {
  // ZVD: R and R' vanish, so V(ω_m + h) ≈ V''|h|²/2 on both sides.
  const Shaper zvd("zvd", zvdn(kPaperMode, 1));
  const double limit = vibration_derivative_limit(zvd.impulses(), kPaperMode, 2);
  EXPECT_GT(limit, 0.01);
  const double w = kPaperMode.natural_frequency_rad_s;
  for (double h : {1e-4 * w, -1e-4 * w}) {
    EXPECT_NEAR(2.0 * reference_vibration(zvd, w + h, 0.2) / (h * h), limit, 1e-3 * limit) << h;
  }
  // Lower orders vanish for ZVD, V itself too.
  EXPECT_LT(vibration_derivative_limit(zvd.impulses(), kPaperMode, 0), 1e-12);
  EXPECT_LT(vibration_derivative_limit(zvd.impulses(), kPaperMode, 1), 1e-12);
}

TEST(VibrationDerivativeLimit, ThirdOrderMatchesZvdd) {
  const Shaper zvdd("zvdd", zvdn(kPaperMode, 2));
  const double limit = vibration_derivative_limit(zvdd.impulses(), kPaperMode, 3);
  const double w = kPaperMode.natural_frequency_rad_s;
  const double h = 1e-3 * w;
  EXPECT_NEAR(6.0 * reference_vibration(zvdd, w + h, 0.2) / (h * h * h), limit, 1e-2 * limit);
}

TEST(VibrationDerivativeLimit, RejectsBadInput) {
  const Shaper zv("zv", zvdn(kPaperMode, 0));
  EXPECT_THROW(vibration_derivative_limit(zv.impulses(), kPaperMode, -1), InvalidArgument);
  EXPECT_THROW(vibration_derivative_limit(zv.impulses(), Mode{-1.0, 0.1}, 1), InvalidArgument);
}

// Against the closed forms and the sensitivity module of the library.
TEST(NumericalDesign, MatchesTheLibrarysClosedFormZvFamily) {
  for (const Mode& m : {kPaperMode, Mode::from_hz(12.0, 0.0), Mode::from_hz(0.5, 0.4)}) {
    for (int p : {0, 1, 2}) {
      for (ConstraintType type :
           {ConstraintType::kZeroDerivatives, ConstraintType::kZeroVibrationDerivatives}) {
        ModeConstraint c = ModeConstraint::zero_derivatives(m, p);
        c.type = type;
        const NumericalDesignSummary r = design_numerical(single(c, p + 2));
        ASSERT_TRUE(r.converged()) << r.brief_report();
        const Shaper closed = zv_dn_shaper(m, p);
        const double scale = closed.duration_s();
        ASSERT_EQ(r.shaper.size(), closed.size());
        for (std::size_t i = 0; i < closed.size(); ++i) {
          EXPECT_NEAR(r.shaper.impulses()[i].time_s, closed.impulses()[i].time_s, 1e-7 * scale);
          EXPECT_NEAR(r.shaper.impulses()[i].amplitude, closed.impulses()[i].amplitude, 1e-7);
        }
      }
    }
  }
}

TEST(VibrationDerivativeLimit, FirstOrderAgreesWithTheSensitivityModule) {
  for (const Shaper& s : {zv_shaper(kPaperMode), mzv_shaper(kPaperMode)}) {
    EXPECT_NEAR(vibration_derivative_limit(s.impulses(), kPaperMode, 1),
                residual_vibration_domega(s, kPaperMode), 1e-9);
  }
}

TEST(NumericalDesign, SpecifiedInsensitivityOverTwoHumpEisBandIsNoLongerThanIt) {
  // A multi-hump EI-like shaper from (c): 4 impulses over 2-hump EI's 5 % band, with damping.
  const Mode m = Mode::from_hz(3.0, 0.1);
  const Shaper ei2 = two_hump_ei_shaper(m, 0.05);
  const std::optional<InsensitivityBand> band = insensitivity_band(ei2, m, 0.05);
  ASSERT_TRUE(band.has_value());
  const double lo = band->low_ratio + 1e-4;
  const double hi = band->high_ratio - 1e-4;
  const NumericalDesignSummary r =
      design_numerical(single(ModeConstraint::specified_insensitivity(m, lo, hi, 0.05), 4));
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_LE(r.shaper.duration_s(), ei2.duration_s() * (1.0 + 1e-4));
  const double w = m.natural_frequency_rad_s;
  EXPECT_LE(max_reference_vibration(r.shaper, lo * w, hi * w, m.damping_ratio), 0.05);
}

TEST(NumericalDesign, SpecifiedInsensitivityOverEisBandIsNoLongerThanEi) {
  // EI meets V <= 5 % over its own band, so the shortest 3-impulse shaper for that band
  // (slightly narrowed for the design margin) is no longer than EI; with damping too.
  for (const Mode& m : {Mode::from_hz(1.0, 0.0), Mode::from_hz(3.0, 0.1)}) {
    const Shaper ei = ei_shaper(m, 0.05);
    const std::optional<InsensitivityBand> band = insensitivity_band(ei, m, 0.05);
    ASSERT_TRUE(band.has_value());
    const double lo = band->low_ratio + 1e-4;
    const double hi = band->high_ratio - 1e-4;
    const NumericalDesignSummary r = design_numerical(
        single(ModeConstraint::specified_insensitivity(m, lo, hi, 0.05), 3));
    ASSERT_TRUE(r.converged()) << r.brief_report();
    EXPECT_LE(r.shaper.duration_s(), ei.duration_s() * (1.0 + 1e-4));
    const double w = m.natural_frequency_rad_s;
    EXPECT_LE(max_reference_vibration(r.shaper, lo * w, hi * w, m.damping_ratio), 0.05);
  }
}

// (c) over a spread of bands, impulse counts, tolerances and damping: the design meets V <= V_tol
// on a check grid of 20001 frequencies over the whole band (50 times finer than the 385-point
// scan the designer itself uses to find V's peaks, so that enforcing V at those peaks only
// cannot hide a violation between them), at each damping sample, and it is no longer than the
// designer of commit cf2eeb0 (bisection on the duration over Ceres feasibility solves) made it:
// `reference_s` is that designer's duration, computed by running it on each case (not derived
// from the current code), and the bound allows 0.1 % over it. Two cases (3 Hz at N = 3, where
// SQP finds nothing feasible, and negative amplitudes) go through the Ceres strategies, the
// rest through SQP.
struct BandCase {
  double hz;
  double zeta;
  double lo;
  double hi;
  double tolerance;
  int impulses;  // 0: automatic
  double zeta_lo;  // < 0: the mode's damping only
  double zeta_hi;
  double amplitude_lower_bound;
  double reference_s;
};

TEST(NumericalDesign, SpecifiedInsensitivityHoldsOnAFineGridAndIsNoLongerThanBefore) {
  const BandCase cases[] = {
      {10.0, 0.05, 0.85, 1.15, 0.05, 3, -1.0, -1.0, 0.0, 0.0925523178455},  // the benchmark's
      {10.0, 0.05, 0.85, 1.15, 0.05, 4, -1.0, -1.0, 0.0, 0.0925521849971},
      {10.0, 0.05, 0.85, 1.15, 0.05, 5, -1.0, -1.0, 0.0, 0.0927198485373},
      {10.0, 0.05, 0.85, 1.15, 0.05, 0, -1.0, -1.0, 0.0, 0.0925523178455},
      {1.0, 0.0, 0.8, 1.2, 0.05, 4, -1.0, -1.0, 0.0, 1.00439289721},
      {1.0, 0.0, 0.8, 1.2, 0.05, 5, -1.0, -1.0, 0.0, 1.00397142159},
      {1.0, 0.0, 0.81, 1.19, 0.05, 3, -1.0, -1.0, 0.0, 0.988061523437},
      {1.0, 0.0, 0.81, 1.19, 0.05, 4, -1.0, -1.0, 0.0, 0.987993484803},
      {3.0, 0.1, 0.7, 1.3, 0.05, 3, -1.0, -1.0, 0.0, 1.23686939136},
      {3.0, 0.1, 0.7, 1.3, 0.05, 4, -1.0, -1.0, 0.0, 0.41969153986},
      {3.0, 0.1, 0.7, 1.3, 0.05, 5, -1.0, -1.0, 0.0, 0.419654416706},
      {5.0, 0.02, 0.9, 1.1, 0.02, 3, -1.0, -1.0, 0.0, 0.193282888515},
      {5.0, 0.02, 0.9, 1.1, 0.02, 4, -1.0, -1.0, 0.0, 0.19460105894},
      {5.0, 0.02, 0.9, 1.1, 0.02, 5, -1.0, -1.0, 0.0, 0.198969133782},
      {7.0, 0.05, 0.8, 1.25, 0.1, 3, -1.0, -1.0, 0.0, 0.12527274656},
      {7.0, 0.05, 0.8, 1.25, 0.1, 4, -1.0, -1.0, 0.0, 0.125267931383},
      {7.0, 0.05, 0.8, 1.25, 0.1, 5, -1.0, -1.0, 0.0, 0.127473840952},
      {5.0, 0.05, 0.85, 1.15, 0.05, 4, 0.0, 0.1, 0.0, 0.190311132612},
      {4.0, 0.03, 0.75, 1.2, 0.03, 4, -1.0, -1.0, 0.0, 0.337692476902},
      {4.0, 0.03, 0.75, 1.2, 0.03, 5, -1.0, -1.0, 0.0, 0.340129194723},
      {10.0, 0.05, 0.85, 1.15, 0.05, 4, -1.0, -1.0, -1.0, 0.081990344855},  // negative amplitudes
  };
  for (const BandCase& c : cases) {
    const Mode m = Mode::from_hz(c.hz, c.zeta);
    ModeConstraint mc = ModeConstraint::specified_insensitivity(m, c.lo, c.hi, c.tolerance);
    std::vector<double> zetas = {c.zeta};
    if (c.zeta_lo >= 0.0) {
      mc.damping_lo = c.zeta_lo;
      mc.damping_hi = c.zeta_hi;
      mc.frequency_samples = 13;
      zetas = {c.zeta_lo, 0.5 * (c.zeta_lo + c.zeta_hi), c.zeta_hi};  // the 3 damping samples
    }
    NumericalDesignOptions o = single(mc);
    if (c.impulses > 0) o.impulse_count = c.impulses;
    o.amplitude_lower_bound = c.amplitude_lower_bound;
    const NumericalDesignSummary r = design_numerical(o);
    const std::string where = fmt::format("{} Hz, zeta {}, [{}, {}], V_tol {}, N {}, lb {}", c.hz,
                                          c.zeta, c.lo, c.hi, c.tolerance, c.impulses,
                                          c.amplitude_lower_bound);
    ASSERT_TRUE(r.converged()) << where << ": " << r.brief_report();
    const double w = m.natural_frequency_rad_s;
    for (double zeta : zetas) {
      EXPECT_LE(max_reference_vibration(r.shaper, c.lo * w, c.hi * w, zeta), c.tolerance)
          << where << ", at zeta " << zeta;
    }
    EXPECT_LE(r.shaper.duration_s(), c.reference_s * 1.001) << where;
  }
}

// Every bad input gives InvalidArgument naming the field.
void expect_rejected(const NumericalDesignOptions& o, const std::string& field) {
  std::string error;
  EXPECT_FALSE(o.is_valid(&error)) << field;
  EXPECT_NE(error.find(field), std::string::npos) << "message '" << error << "' lacks " << field;
  try {
    design_numerical(o);
    ADD_FAILURE() << "no exception for " << field;
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(NumericalDesign, AFeasibleStartingGuessIsKeptWhenTheBudgetIsCut) {
  // ZVD meets V <= 5 % over ±5 % with room to spare. With a budget of one unit the designer
  // stops after the first SQP step: the generic starts are nowhere near feasible by then,
  // the given one was feasible from the start and is what comes back (or something shorter).
  const Mode m = Mode::from_hz(10.0, 0.05);
  NumericalDesignOptions o = single(ModeConstraint::specified_insensitivity(m, 0.95, 1.05, 0.05));
  const Shaper zvd = zvd_shaper(m);
  o.work_budget = 1;
  const NumericalDesignSummary cold = design_numerical(o);
  EXPECT_FALSE(cold.converged()) << cold.brief_report();  // what the guess is needed for
  o.initial_guesses = {zvd};
  const NumericalDesignSummary r = design_numerical(o);
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_TRUE(r.deadline_reached);
  EXPECT_LE(r.shaper.duration_s(), zvd.duration_s() * (1 + 1e-12));
  const double w = m.natural_frequency_rad_s;
  EXPECT_LE(max_reference_vibration(r.shaper, 0.95 * w, 1.05 * w, 0.05), 0.05);
}

TEST(NumericalDesign, InsensitivityWithTheSeedsFlatnessBySqpMeetsBothAndBeatsZvdd) {
  // (c) over ±20 % with (27) at the estimate: the SQP now takes the flatness as linearised
  // equalities (it used to fall to the Ceres bisection, 3-10 times the work). From ZVDD, the
  // shortest closed form that meets both, to a shaper shorter than it.
  const Mode m = Mode::from_hz(10.0, 0.05);
  NumericalDesignOptions o = single(ModeConstraint::specified_insensitivity(m, 0.8, 1.2, 0.05));
  o.constraints.push_back(ModeConstraint::zero_vibration_derivatives(m, 1));
  const Shaper zvdd = zv_dn_shaper(m, 2);
  o.initial_guesses = {zvdd};
  o.work_budget = 6'000'000;  // about the plugin's 15 ms
  const NumericalDesignSummary r = design_numerical(o);
  ASSERT_TRUE(r.converged()) << r.brief_report();
  EXPECT_LT(r.shaper.duration_s(), 0.95 * zvdd.duration_s());
  const double w = m.natural_frequency_rad_s;
  EXPECT_LE(max_reference_vibration(r.shaper, 0.8 * w, 1.2 * w, 0.05), 0.05);
  EXPECT_LE(reference_vibration(r.shaper, w, 0.05), 1e-6);
  EXPECT_LE(std::abs(vibration_derivative_limit(r.shaper.impulses(), m, 1)) * w, 1e-5);
}

TEST(NumericalDesign, RejectsEveryBadInputNamingTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const NumericalDesignOptions good = single(ModeConstraint::zero_derivatives(kPaperMode, 1));
  const NumericalDesignOptions good_c = single(
      ModeConstraint::specified_insensitivity(Mode::from_hz(1.0, 0.0), 0.8, 1.2, 0.05));
  std::string error;
  ASSERT_TRUE(good.is_valid(&error)) << error;
  ASSERT_TRUE(good_c.is_valid(&error)) << error;

  NumericalDesignOptions o;
  expect_rejected(o, "constraints");
  for (double w : {0.0, -1.0, nan, inf}) {
    o = good;
    o.constraints[0].mode.natural_frequency_rad_s = w;
    expect_rejected(o, "constraints[0].mode");
  }
  for (double z : {-0.1, 1.0, 1.5, nan}) {
    o = good;
    o.constraints[0].mode.damping_ratio = z;
    expect_rejected(o, "constraints[0].mode");
  }
  o = good;
  o.constraints.push_back(ModeConstraint::zero_derivatives(Mode{nan, 0.0}, 1));
  expect_rejected(o, "constraints[1].mode");
  o = good;
  o.constraints[0].derivative_order = -1;
  expect_rejected(o, "derivative_order");
  o = good;
  o.impulse_count = 2;  // ZVD needs 3
  expect_rejected(o, "impulse_count");
  o = good;
  o.impulse_count = 1000;
  expect_rejected(o, "impulse_count");
  o = good;
  o.constraints.push_back(ModeConstraint::zero_derivatives(Mode::from_hz(3.0, 0.0), 1));
  o.impulse_count = 4;  // two ZVD blocks need 5
  expect_rejected(o, "impulse_count");
  o = good;
  o.max_impulses = 100;
  expect_rejected(o, "max_impulses");
  for (double lo : {0.5, nan, -inf}) {
    o = good;
    o.amplitude_lower_bound = lo;
    expect_rejected(o, "amplitude_lower_bound");
  }
  for (double hi : {0.5, nan}) {
    o = good;
    o.amplitude_upper_bound = hi;
    expect_rejected(o, "amplitude_upper_bound");
  }
  for (double tol : {0.0, -1.0, nan}) {
    o = good;
    o.constraint_tolerance = tol;
    expect_rejected(o, "constraint_tolerance");
  }
  o = good;
  o.num_starts = 0;
  expect_rejected(o, "num_starts");
  o = good;
  o.max_outer_iterations = 0;
  expect_rejected(o, "max_outer_iterations");
  o = good;
  o.max_solver_iterations = 0;
  expect_rejected(o, "max_solver_iterations");

  // (c) fields.
  for (double v : {0.0, 1.0, -0.05, nan}) {
    o = good_c;
    o.constraints[0].vibration_tolerance = v;
    expect_rejected(o, "vibration_tolerance");
  }
  for (double lo : {0.0, -1.0, nan}) {
    o = good_c;
    o.constraints[0].frequency_lo_rad_s = lo;
    expect_rejected(o, "frequency_lo_rad_s");
  }
  o = good_c;
  o.constraints[0].frequency_hi_rad_s = o.constraints[0].frequency_lo_rad_s;  // ω_lo >= ω_hi
  expect_rejected(o, "frequency_hi_rad_s");
  o = good_c;
  o.constraints[0].frequency_hi_rad_s = inf;
  expect_rejected(o, "frequency_hi_rad_s");
  for (double z : {-0.1, 1.0, nan}) {
    o = good_c;
    o.constraints[0].damping_lo = z;
    expect_rejected(o, "damping_lo");
  }
  o = good_c;
  o.constraints[0].damping_lo = 0.1;
  o.constraints[0].damping_hi = 0.05;
  expect_rejected(o, "damping_hi");
  o = good_c;
  o.constraints[0].damping_hi = 1.0;
  expect_rejected(o, "damping_hi");
  o = good_c;
  o.constraints[0].frequency_samples = 1;
  expect_rejected(o, "frequency_samples");
  o = good_c;
  o.constraints[0].damping_samples = 0;
  expect_rejected(o, "damping_samples");
}

}  // namespace
}  // namespace autoshaper::shaping

namespace autoshaper::shaping {
namespace {

// Issue 15 row 11: modes 10,000 times apart gave NaN residuals (a thousand lines of Ceres
// warnings), 300 times apart amplitudes of ±12 against a bound of -1. Past
// kMaxNumericalModeSpread the design is not run: not converged, with the reason, no throw
// (the robust design then falls back to convolving per-mode shapers).
TEST(NumericalDesign, RefusesModesTooFarApartWithTheReason) {
  NumericalDesignOptions o;
  o.constraints = {ModeConstraint::zero_vibration_derivatives(Mode::from_hz(1.0, 0.01), 2),
                   ModeConstraint::zero_vibration_derivatives(Mode::from_hz(300.0, 0.01), 2)};
  o.amplitude_lower_bound = -1.0;
  ASSERT_TRUE(o.is_valid(nullptr));
  ASSERT_TRUE(numerical_design_refusal(o).has_value());
  const NumericalDesignSummary s = design_numerical(o);
  EXPECT_FALSE(s.converged());
  EXPECT_NE(s.message.find("300 times apart"), std::string::npos) << s.message;
  for (const Impulse& p : s.shaper.impulses()) EXPECT_LE(std::abs(p.amplitude), 1.0);
  o.constraints[1] = ModeConstraint::zero_vibration_derivatives(Mode::from_hz(90.0, 0.01), 2);
  EXPECT_FALSE(numerical_design_refusal(o).has_value());
}

}  // namespace
}  // namespace autoshaper::shaping
