#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

#include "autoshaper/identification/crlb.hpp"

namespace autoshaper::identification {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

double model(const Eigen::Matrix<double, 5, 1>& p, double t) {
  return p(0) * std::exp(-p(2) * t) * std::cos(p(3) * t + p(1)) + p(4);
}

std::vector<double> jittered_times(std::size_t n) {
  std::vector<double> tau;
  for (std::size_t k = 0; k < n; ++k) {
    if (k % 10 == 7) continue;  // dropped frames
    tau.push_back(1e-3 * static_cast<double>(k) + 1e-4 * std::sin(0.37 * static_cast<double>(k)));
  }
  return tau;
}

TEST(Crlb, FisherMatchesAFiniteDifferenceJacobian) {
  const auto s = DampedSinusoid::from_mode(kTwoPi * 20.37, 0.03, 1.3, 0.4, 0.2);
  const std::vector<double> tau = jittered_times(1000);
  const double sigma = 0.05;
  const CrlbResult r = crlb_damped_sinusoid(tau, s, sigma);
  Eigen::Matrix<double, 5, 1> p;
  p << s.amplitude, s.phase_rad, s.decay_rate_per_s, s.damped_frequency_rad_s, s.offset;
  Eigen::MatrixXd j(static_cast<Eigen::Index>(tau.size()), 5);
  for (Eigen::Index c = 0; c < 5; ++c) {
    const double h = 1e-6 * std::max(1.0, std::abs(p(c)));
    Eigen::Matrix<double, 5, 1> hi = p, lo = p;
    hi(c) += h;
    lo(c) -= h;
    for (Eigen::Index i = 0; i < j.rows(); ++i) {
      const double t = tau[static_cast<std::size_t>(i)];
      j(i, c) = (model(hi, t) - model(lo, t)) / (2.0 * h);
    }
  }
  const Eigen::MatrixXd fisher = j.transpose() * j / (sigma * sigma);
  EXPECT_LT((fisher - r.fisher).norm() / r.fisher.norm(), 1e-6);
  // Independent mapping to (ω_n, ζ): finite-difference Jacobian of (α, ω_d) -> (ω_n, ζ).
  auto wn = [](double a, double w) { return std::hypot(a, w); };
  auto zeta = [](double a, double w) { return a / std::hypot(a, w); };
  const double a = s.decay_rate_per_s, w = s.damped_frequency_rad_s, h = 1e-6;
  Eigen::Matrix2d g;
  g << (wn(a + h, w) - wn(a - h, w)) / (2 * h), (wn(a, w + h) - wn(a, w - h)) / (2 * h),
      (zeta(a + h, w) - zeta(a - h, w)) / (2 * h), (zeta(a, w + h) - zeta(a, w - h)) / (2 * h);
  const Eigen::MatrixXd inv = fisher.inverse();
  const Eigen::Matrix2d natural = g * inv.block(2, 2, 2, 2) * g.transpose();
  EXPECT_NEAR(r.natural(0, 0) / natural(0, 0), 1.0, 1e-5);
  EXPECT_NEAR(r.natural(1, 1) / natural(1, 1), 1.0, 1e-5);
  EXPECT_NEAR(r.natural(0, 1) / natural(0, 1), 1.0, 1e-4);
}

TEST(Crlb, FrequencyBoundMatchesTheClosedFormForAnUndampedSinusoid) {
  const std::size_t n = 1000;
  std::vector<double> tau(n);
  for (std::size_t k = 0; k < n; ++k) tau[k] = 1e-3 * static_cast<double>(k);
  DampedSinusoid s;
  s.amplitude = 2.0;
  s.phase_rad = 0.7;
  s.decay_rate_per_s = 1e-9;
  s.damped_frequency_rad_s = kTwoPi * 20.37;
  const double sigma = 0.1;
  const CrlbResult r = crlb_damped_sinusoid(tau, s, sigma);
  const double closed = sinusoid_frequency_crlb(2.0, sigma, 1e-3, n);
  EXPECT_NEAR(r.bound(3, 3) / closed, 1.0, 0.02);
}

TEST(Crlb, DampingBoundFollowsTheLongRecordApproximation) {
  // std(ζ)/ζ ≈ 4 (σ/A) √(ζ ω_n T) for a record much longer than the time constant.
  const double wn = kTwoPi * 20.0, z = 0.03, sigma = 0.01, dt = 1e-3;
  std::vector<double> tau(3000);
  for (std::size_t k = 0; k < tau.size(); ++k) tau[k] = dt * static_cast<double>(k);
  const CrlbResult r = crlb_damped_sinusoid(tau, DampedSinusoid::from_mode(wn, z, 1.0), sigma);
  const double approx = 4.0 * sigma * std::sqrt(z * wn * dt);
  EXPECT_NEAR(r.damping_ratio_std() / z / approx, 1.0, 0.1);
}

}  // namespace
}  // namespace autoshaper::identification
