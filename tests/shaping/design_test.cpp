// Closed-form designs and their sensitivity, against the paper (Kang 2011) and DESIGN.md.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
const Mode kPaper{kTwoPi, 0.2};  // the seed's example: ζ = 0.2, ω = 2π rad/s

TEST(ClosedForm, ZvdMatchesThePapersExample28) {
  const Shaper s = zvd_shaper(kPaper);
  ASSERT_EQ(s.size(), 3u);
  const double a[] = {0.4291, 0.4519, 0.1190};
  const double t[] = {0.0, 0.5103, 1.0206};
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(s.impulses()[i].amplitude, a[i], 5e-5) << "A" << i + 1;
    EXPECT_NEAR(s.impulses()[i].time_s, t[i], 5e-5) << "t" << i + 1;
  }
}

TEST(ClosedForm, ZvdnHasBinomialAmplitudesInK) {
  const Mode m{10.0, 0.1};
  const double k = zvd_k(0.1);
  const Shaper s = zvddd_shaper(m);  // n = 3 derivatives: C(4, i) K^i / (1+K)^4
  ASSERT_EQ(s.size(), 5u);
  const double binom[] = {1, 4, 6, 4, 1};
  for (std::size_t i = 0; i < 5; ++i) {
    EXPECT_NEAR(s.impulses()[i].amplitude, binom[i] * std::pow(k, double(i)) / std::pow(1 + k, 4), 1e-14);
    EXPECT_NEAR(s.impulses()[i].time_s, double(i) * std::numbers::pi / m.damped_frequency_rad_s(), 1e-14);
  }
}

TEST(ClosedForm, EveryExactDesignHasZeroVibrationAtItsMode) {
  for (double zeta : {0.0, 0.05, 0.2, 0.5, 0.9}) {
    const Mode m{kTwoPi * 7.3, zeta};
    for (int n = 0; n <= 8; ++n) {
      EXPECT_LT(residual_vibration(zv_dn_shaper(m, n), m), 1e-12) << "zv-d" << n << " ζ " << zeta;
    }
    EXPECT_LT(residual_vibration(mzv_shaper(m), m), 1e-12) << "mzv ζ " << zeta;
  }
}

TEST(ClosedForm, ZvdnSatisfiesDerivativeConstraintsUpToItsOrder) {
  const Mode m{kTwoPi * 3.0, 0.15};
  for (int n = 0; n <= 5; ++n) {
    const Shaper s = zv_dn_shaper(m, n);
    for (int p = 0; p <= n; ++p) {
      const ResidualComponents r = derivative_residual(s, m, p);
      const double scale = std::pow(s.duration_s(), p) * 10.0;
      EXPECT_LT(std::hypot(r.c, r.s), 1e-11 * scale) << "n " << n << " p " << p;
    }
    // ... and not the next one: the constraint set is exactly (9)-(10) to order n.
    const ResidualComponents next = derivative_residual(s, m, n + 1);
    EXPECT_GT(std::hypot(next.c, next.s), 1e-6) << "n " << n;
  }
}

TEST(Sensitivity, Equation25IsTheOneSidedLimitOfTheDerivative) {
  // DESIGN.md: (25) matches a one-sided finite difference, ZV with ζ = 0.2: 0.17604.
  const Shaper zv = zv_shaper(kPaper);
  const double at_design = residual_vibration_domega(zv, kPaper);
  EXPECT_NEAR(at_design, 0.17604, 5e-6);
  const double h = 1e-7;
  const double fd = (residual_vibration(zv, {kTwoPi + h, 0.2}) - residual_vibration(zv, kPaper)) / h;
  EXPECT_NEAR(at_design, fd, 1e-6);
  // ZVD: the derivative constraints make the limit zero (26).
  EXPECT_LT(residual_vibration_domega(zvd_shaper(kPaper), kPaper), 1e-10);
}

TEST(Sensitivity, Equation13MatchesCentralDifferencesAwayFromTheDesign) {
  for (ShaperType type : all_shaper_types()) {
    const Shaper s = design_shaper(type, kPaper);
    for (double ratio : {0.7, 0.93, 1.11, 1.4}) {
      const Mode plant{ratio * kTwoPi, 0.2};
      const double h = 1e-6;
      const double fd = (residual_vibration(s, {plant.natural_frequency_rad_s + h, 0.2}) -
                         residual_vibration(s, {plant.natural_frequency_rad_s - h, 0.2})) / (2 * h);
      EXPECT_NEAR(residual_vibration_domega(s, plant), fd, 1e-7) << to_string(type) << " " << ratio;
    }
  }
}

TEST(Sensitivity, DampingDerivativeMatchesCentralDifferences) {
  const Shaper s = zvd_shaper(kPaper);
  for (double zeta : {0.05, 0.15, 0.3}) {
    for (double ratio : {0.8, 1.0, 1.2}) {
      const Mode plant{ratio * kTwoPi, zeta};
      if (ratio == 1.0 && zeta == 0.2) continue;  // the corner
      const double h = 1e-6;
      const double fd = (residual_vibration(s, {plant.natural_frequency_rad_s, zeta + h}) -
                         residual_vibration(s, {plant.natural_frequency_rad_s, zeta - h})) / (2 * h);
      EXPECT_NEAR(residual_vibration_dzeta(s, plant), fd, 1e-7) << zeta << " " << ratio;
    }
  }
}

TEST(Sensitivity, ZvdLimitRatio23AndCorrectedSecondDerivatives21And22) {
  const Shaper s = zvd_shaper(kPaper);
  // (23): S/C -> 2ζ√(1-ζ²)/(2ζ²-1) = -0.4260 for ζ = 0.2.
  const double expected = 2 * 0.2 * std::sqrt(1 - 0.04) / (2 * 0.04 - 1);
  EXPECT_NEAR(expected, -0.4260, 5e-5);
  for (double eps : {1e-5, -1e-5}) {
    const ResidualComponents r = residual_components(s, {kTwoPi * (1 + eps), 0.2});
    EXPECT_NEAR(r.s / r.c, expected, 1e-4) << eps;
  }
  // (21)-(22) with the common factor 2e^{2k}/(1+e^k)² (DESIGN.md errata).
  const double h = 1e-5;
  const ResidualComponents up = residual_components_domega(s, {kTwoPi + h, 0.2});
  const ResidualComponents dn = residual_components_domega(s, {kTwoPi - h, 0.2});
  EXPECT_NEAR((up.c - dn.c) / (2 * h), -0.2056, 5e-5);
  EXPECT_NEAR((up.s - dn.s) / (2 * h), 0.0876, 5e-5);
}

struct BandRow {
  ShaperType type;
  double low, high, v_at_30_percent;
};

TEST(Insensitivity, ReproducesTheTableOfDesignMd) {
  // ζ = 0, 5 % tolerance; V at ±30 % error where the table gives it.
  const BandRow rows[] = {{ShaperType::kZv, 0.968, 1.032, 0.45},
                          {ShaperType::kZvd, 0.857, 1.143, 0.21},
                          {ShaperType::kZvdd, 0.760, 1.240, 0.094},
                          {ShaperType::kZvddd, 0.687, 1.313, 0.042},
                          {ShaperType::kEi, 0.800, 1.200, -1}};
  const Mode m{kTwoPi * 10.0, 0.0};
  for (const BandRow& row : rows) {
    const Shaper s = design_shaper(row.type, m, 0.05);
    const auto band = insensitivity_band(s, m, 0.05);
    ASSERT_TRUE(band.has_value()) << to_string(row.type);
    EXPECT_NEAR(band->low_ratio, row.low, 6e-4) << to_string(row.type);
    EXPECT_NEAR(band->high_ratio, row.high, 6e-4) << to_string(row.type);
    if (row.v_at_30_percent > 0) {
      for (double r : {0.7, 1.3}) {
        EXPECT_NEAR(residual_vibration(s, {r * m.natural_frequency_rad_s, 0.0}), row.v_at_30_percent,
                    0.006) << to_string(row.type) << " at " << r;
      }
    }
  }
  // Durations: half a period per added derivative.
  EXPECT_NEAR(zvdd_shaper(m).duration_s(), 1.5 * 0.1, 1e-12);
}

TEST(Insensitivity, NoBandWhenTheDesignPointItselfVibrates) {
  const Shaper s = zv_shaper({kTwoPi, 0.0});
  EXPECT_FALSE(insensitivity_band(s, {kTwoPi * 1.2, 0.0}, 0.05).has_value());
}

class HumpShapers : public ::testing::TestWithParam<std::tuple<int, double, double>> {};

TEST_P(HumpShapers, HumpsReachTheToleranceAndNoHigher) {
  const auto [humps, zeta, v_tol] = GetParam();
  const Mode m{kTwoPi * 5.0, zeta};
  const ShaperType type = humps == 1 ? ShaperType::kEi
                          : humps == 2 ? ShaperType::kTwoHumpEi : ShaperType::kThreeHumpEi;
  const Shaper s = design_shaper(type, m, v_tol);
  EXPECT_EQ(s.size(), static_cast<std::size_t>(humps + 2));
  EXPECT_FALSE(s.has_negative_amplitudes());
  // Duration: (h + 1)/2 damped periods, close to it with damping.
  const double td = kTwoPi / m.damped_frequency_rad_s();
  EXPECT_NEAR(s.duration_s() / td, (humps + 1) / 2.0, 0.1);
  // Inside the band where V <= V_tol there are exactly h humps, each reaching V_tol.
  const auto band = insensitivity_band(s, m, v_tol);
  ASSERT_TRUE(band.has_value());
  int humps_found = 0;
  const double step = 1e-5;
  auto v_at = [&](double r) { return residual_vibration(s, {r * m.natural_frequency_rad_s, zeta}); };
  for (double r = band->low_ratio + step; r < band->high_ratio - step; r += step) {
    const double v = v_at(r);
    if (v > v_at(r - step) && v >= v_at(r + step)) {
      ++humps_found;
      EXPECT_NEAR(v, v_tol, 1e-6) << "hump at ratio " << r;
    }
  }
  EXPECT_EQ(humps_found, humps);
  // At ω_m: the middle hump (odd h) or the middle zero (even h).
  const double v_center = residual_vibration(s, m);
  if (humps % 2 == 1) {
    EXPECT_NEAR(v_center, v_tol, 1e-9);
  } else {
    EXPECT_LT(v_center, 1e-9);
  }
  // Wider than ZVD's band at the same tolerance.
  const auto zvd_band = insensitivity_band(zvd_shaper(m), m, v_tol);
  ASSERT_TRUE(zvd_band.has_value());
  EXPECT_GT(band->width_ratio(), zvd_band->width_ratio());
}

INSTANTIATE_TEST_SUITE_P(
    DampingAndTolerance, HumpShapers,
    ::testing::Combine(::testing::Values(1, 2), ::testing::Values(0.0, 0.02, 0.1, 0.2),
                       ::testing::Values(0.02, 0.05, 0.1)));
INSTANTIATE_TEST_SUITE_P(
    HeavilyDampedEi, HumpShapers,
    ::testing::Combine(::testing::Values(1), ::testing::Values(0.3),
                       ::testing::Values(0.02, 0.05, 0.1)));
// The 3-hump family exists up to about ζ = 0.24 at 5 % (0.16 at 10 %): its last two impulses
// merge beyond (the published curve fits stop at 0.2 for the same reason).
INSTANTIATE_TEST_SUITE_P(
    ThreeHumps, HumpShapers,
    ::testing::Combine(::testing::Values(3), ::testing::Values(0.0, 0.02, 0.1, 0.2),
                       ::testing::Values(0.02, 0.05)));

TEST(HumpShapers, BeyondTheFamilyTheErrorSaysWhatToDo) {
  try {
    three_hump_ei_shaper({10.0, 0.3}, 0.05);
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("numerical design"), std::string::npos) << e.what();
  }
}

TEST(HumpShapers, MatchSinghosePublishedFitsWhereTheyHold) {
  // Singhose's 3-hump fit at ζ = 0.1, V = 5 %: t2 = 0.5405/f, A1 = 0.2206 (before normalising).
  const Mode m = Mode::from_hz(1.0, 0.1);
  const Shaper s = three_hump_ei_shaper(m, 0.05);
  EXPECT_NEAR(s.impulses()[1].time_s, 0.49974 + 0.23834 * 0.1 + 0.44559 * 0.01 + 12.472 * 0.001,
              5e-4);
  EXPECT_NEAR(s.impulses()[0].amplitude, 0.11275 + 0.76632 * 0.1 + 3.2916 * 0.01 - 1.4438 * 0.001,
              2e-3);
}

TEST(MultiMode, ConvolvedShaperCancelsBothModes) {
  const Mode a = Mode::from_hz(4.0, 0.02), b = Mode::from_hz(11.0, 0.05);
  const Shaper s = convolve_all({zvd_shaper(a), zvd_shaper(b)});
  EXPECT_EQ(s.size(), 9u);
  EXPECT_LT(residual_vibration(s, a), 1e-12);
  EXPECT_LT(residual_vibration(s, b), 1e-12);
  EXPECT_NEAR(s.duration_s(), zvd_shaper(a).duration_s() + zvd_shaper(b).duration_s(), 1e-12);
}

TEST(Validation, BadInputsAreRejectedWithTheirName) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto message = [](auto&& f) {
    try {
      f();
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { zvd_shaper({nan, 0.1}); }).find("natural frequency"), std::string::npos);
  EXPECT_NE(message([&] { zvd_shaper({0.0, 0.1}); }).find("natural frequency"), std::string::npos);
  EXPECT_NE(message([&] { zvd_shaper({1.0, 1.0}); }).find("damping ratio"), std::string::npos);
  EXPECT_NE(message([&] { zvd_shaper({1.0, -0.1}); }).find("damping ratio"), std::string::npos);
  EXPECT_NE(message([&] { ei_shaper({1.0, 0.1}, 0.0); }).find("vibration tolerance"), std::string::npos);
  EXPECT_NE(message([&] { ei_shaper({1.0, 0.1}, nan); }).find("vibration tolerance"), std::string::npos);
  EXPECT_NE(message([&] { zv_dn_shaper({1.0, 0.1}, -1); }).find("derivative"), std::string::npos);
  EXPECT_NE(message([&] { shaper_type_from_string("zvq"); }).find("unknown shaper 'zvq'"),
            std::string::npos);
  EXPECT_EQ(shaper_type_from_string("3hei"), ShaperType::kThreeHumpEi);
}

}  // namespace
}  // namespace autoshaper::shaping
