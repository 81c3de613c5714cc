// Cramér-Rao lower bound for one exponentially damped sinusoid plus offset in white Gaussian
// noise, at the real sample times:
//   s(τ) = A e^{-ατ} cos(ω_d τ + φ) + c,  θ = (A, φ, α, ω_d, c),  I = JᵀJ / σ²,
// mapped to (ω_n, ζ) by G = ∂(ω_n, ζ)/∂(α, ω_d): Cov(ω_n, ζ) ≥ G C_(α,ω_d) Gᵀ.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <span>

namespace autoshaper::identification {

struct DampedSinusoid {
  double amplitude = 1.0;               // A
  double phase_rad = 0.0;               // φ
  double decay_rate_per_s = 0.0;        // α = ζ ω_n
  double damped_frequency_rad_s = 0.0;  // ω_d = ω_n √(1 - ζ²)
  double offset = 0.0;                  // c

  static DampedSinusoid from_mode(double natural_frequency_rad_s, double damping_ratio,
                                  double amplitude, double phase_rad = 0.0, double offset = 0.0);
};

struct CrlbResult {
  Eigen::Matrix<double, 5, 5> fisher;  // over (A, φ, α, ω_d, c)
  Eigen::Matrix<double, 5, 5> bound;   // I⁻¹
  Eigen::Matrix2d natural;             // bound on the covariance of (ω_n [rad/s], ζ)

  double natural_frequency_std_rad_s() const;
  double frequency_std_hz() const;
  double damping_ratio_std() const;
};

// tau: sample times relative to the decay's origin (irregular allowed).
CrlbResult crlb_damped_sinusoid(std::span<const double> tau, const DampedSinusoid& signal,
                                double noise_std);

// Closed form for an undamped sinusoid sampled uniformly (α → 0, large N):
// var(ω) ≥ 24σ² / (A² T² N (N² - 1)).
double sinusoid_frequency_crlb(double amplitude, double noise_std, double sample_period_s,
                               std::size_t samples);

}  // namespace autoshaper::identification
