// Nonlinear least-squares refinement (Ceres) of a sum of exponentially damped sinusoids plus
// offset (and optionally a slow linear drift), evaluated at the real sample times, over
// several windows jointly: (ω_n, ζ) of each mode are shared by all windows, the linear
// coefficients (cosine, sine per mode, offset, drift) belong to each window.
//
//   s_w(τ) = Σ_m e^{-ζ_m ω_m τ} (a_wm cos(ω_dm τ) + b_wm sin(ω_dm τ)) + c_w + d_w τ,
//   τ = t - start_w,  ω_dm = ω_m √(1 - ζ_m²).
//
// A mode may carry a phase chirp β (see DampedMode::chirp_rad) for amplitude-dependent modes.
//
// (a, b) carry amplitude and phase (A = √(a² + b²)) without a phase wrap; the nonlinear
// parameters are (ω_n, ζ) directly, with analytic Jacobians.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/identification/noise_model.hpp"

namespace autoshaper::identification {

struct DampedMode {
  double natural_frequency_rad_s = 0.0;
  double damping_ratio = 0.0;
  // Amplitude-dependent (Duffing-like) mode: extra phase β (rad) accumulated over the decay,
  //   u(τ) = e^{-στ} (a cos θ + b sin θ),  θ = ω_d τ + β (1 - e^{-2στ}),  σ = ζ ω_n,
  // from a backbone ω(A) = ω_0 (1 + κ A²) with A = A_0 e^{-στ}: ∫ κ ω A² dτ = β (1 - e^{-2στ}).
  // The instantaneous frequency is ω_d + 2σβ e^{-2στ}. 0: the linear mode (the default).
  double chirp_rad = 0.0;
  // With a chirp: the envelope's correction γ, e^{-στ} (1 + γ e^{-2στ}) (the amplitude of a
  // nonlinear oscillator does not decay exactly exponentially). Fitted with β.
  double amplitude_correction = 0.0;
};

// Linear coefficients of one window's model.
struct WindowCoefficients {
  std::vector<double> cos_coeff;  // a_m, one per mode
  std::vector<double> sin_coeff;  // b_m
  double offset = 0.0;            // c
  double drift = 0.0;             // d (units/s); 0 when drift is not fitted
  // Third harmonic of a chirped mode (fitted with it), which a hardening or softening restoring
  // force adds (∝ A³): e^{-3στ} (p cos 3θ + q sin 3θ). 0 otherwise.
  std::size_t harmonic_mode = 0;
  double harmonic_cos = 0.0;  // p
  double harmonic_sin = 0.0;  // q

  double amplitude(std::size_t mode) const;  // √(a² + b²): the mode's amplitude at τ = 0
};

// A window's samples as seen by the estimators (no copy).
struct DecayView {
  double start_s = 0.0;
  std::span<const double> time_s;  // absolute
  std::span<const double> value;
};

// One mode's part of the model at τ.
double mode_component(const DampedMode& mode, double cos_coeff, double sin_coeff, double tau);
// The third harmonic of a chirped mode at τ (see WindowCoefficients::harmonic_mode).
double harmonic_component(const DampedMode& mode, const WindowCoefficients& c, double tau);
// The whole model of one window at τ.
double decay_model(std::span<const DampedMode> modes, const WindowCoefficients& c, double tau);

// Linear least squares of the coefficients for fixed modes (the variable-projection step; it
// initializes the refiner). Returns the residual sum of squares in *rss when not null.
// With a coloured `noise` model the problem is whitened first (generalized least squares) and
// *rss is the whitened residual sum of squares.
WindowCoefficients fit_coefficients(const DecayView& window, std::span<const DampedMode> modes,
                                    bool fit_drift, double* rss = nullptr,
                                    const ArNoise* noise = nullptr);

// How the covariance (JᵀJ)⁻¹ at the solution is computed (then scaled by σ̂²).
enum class CovarianceAlgorithm {
  // JᵀJ from the analytic Jacobian, Jacobi-scaled and inverted by an eigendecomposition
  // (refused when its condition number exceeds 1e14). ~0.1 ms for 2000 samples.
  normal_equations,
  // ceres::Covariance (SPARSE_QR). Same result (tested), about ten times slower here.
  ceres,
};

struct RefinerOptions {
  bool fit_drift = true;          // fit a linear drift per window (slow creep, thermal)
  int max_iterations = 60;        // Levenberg-Marquardt iterations
  double function_tolerance = 1e-10;  // relative; far below any statistical error
  double parameter_tolerance = 1e-10;
  // ζ is kept inside (0, max_damping_ratio) during the fit. Near 1 a pair is two close real
  // poles: that is how a servo loop's tail (a transient, see ComponentKind) is fitted.
  double max_damping_ratio = 0.999;
  bool compute_covariance = true;
  CovarianceAlgorithm covariance_algorithm = CovarianceAlgorithm::normal_equations;
  // Coloured noise (noise_model.hpp): residuals and Jacobians are whitened by it, so the fit is
  // generalized least squares, rss and noise_variance are of the whitened residuals (the
  // innovation variance) and the covariance is honest for that noise. White by default.
  ArNoise noise;

  bool is_valid(std::string* error) const;
};

struct RefinerResult {
  bool converged = false;  // the solver ended with a usable solution
  std::string message;     // solver's termination message, or why nothing was done
  std::vector<DampedMode> modes;
  // Per mode, covariance of (ω_n [rad/s], ζ) = σ̂²·[(JᵀJ)⁻¹] block, σ̂² = RSS / (N - P).
  std::vector<Eigen::Matrix2d> covariance;
  bool covariance_ok = false;
  std::vector<WindowCoefficients> windows;
  // With chirp_mode: covariance of (ω_n, ζ, β) of that mode (σ̂²-scaled, normal equations).
  Eigen::Matrix3d chirp_covariance = Eigen::Matrix3d::Zero();
  double rss = 0.0;
  std::size_t num_samples = 0;
  std::size_t num_parameters = 0;
  double noise_variance = 0.0;  // σ̂²
  int iterations = 0;
};

// chirp_mode: also fit the phase chirp β, envelope correction γ and third harmonic of
// initial[*chirp_mode] (one window only; its
// covariance is then always computed from the normal equations). Without it, β of every mode
// and γ of every mode are 0 (the linear model).
RefinerResult refine_decays(std::span<const DecayView> windows,
                            std::span<const DampedMode> initial,
                            const RefinerOptions& options = {},
                            std::optional<std::size_t> chirp_mode = std::nullopt);

}  // namespace autoshaper::identification
