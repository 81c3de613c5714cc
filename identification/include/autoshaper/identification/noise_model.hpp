// Coloured measurement noise: an autoregressive model of the residuals, and the whitening
// that turns the fit into generalized least squares.
//
// Real measurements are rarely white: an encoder interpolator, a velocity filter in the drive,
// electrical pick-up and the servo's own small corrections colour them. Fitted as if white, a
// decay leaves residuals that fail the whiteness check (and σ from σ̂²(JᵀJ)⁻¹ is too small by
// about √((1+φ)/(1-φ)) for AR(1) noise near the mode). With an AR(p) model
//   r_i = Σ_{j=1..p} φ_j r_{i-j} + e_i,  e white with variance v_p,
// every residual and every Jacobian column is filtered by the model's whitening filter before
// the least-squares problem sees it; the first samples of each gap-free run use the order-j
// predictors (j < p) with their innovation variances v_j, scaled by √(v_p/v_j): this is the
// exact Cholesky factor of a stationary AR(p) run's inverse covariance, so no sample is lost.
// A run restarts where a sample is missing (the gap breaks the recursion).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace autoshaper::identification {

struct ArNoise {
  std::vector<double> ar;  // φ_1..φ_p; empty: white noise
  // predictors[j] (j = 0..p): the order-j linear predictor (j coefficients) of the model;
  // predictors[p] == ar. scale[j] = √(v_p / v_j), the innovation scale with j predecessors.
  std::vector<std::vector<double>> predictors;
  std::vector<double> scale;
  double innovation_variance = 0.0;  // v_p of the residuals it was estimated from
  double process_variance = 0.0;     // v_0: the residuals' own variance

  std::size_t order() const { return ar.size(); }
  bool white() const { return ar.empty(); }
};

// For each sample, how many immediately preceding samples belong to its gap-free run (capped
// at 255): a sample more than 1.5 median periods after the one before starts a run.
std::vector<std::uint8_t> run_history(std::span<const double> time_s);

// Fits AR(p) for p = 0..max_order to residual series (each with its run history; the runs are
// pooled) by Levinson-Durbin on the biased autocovariances, and keeps the order with the least
// BIC, N ln v_p + p ln N. Order 0 (white) when nothing is gained.
ArNoise estimate_ar_noise(std::span<const std::span<const double>> residuals,
                          std::span<const std::span<const std::uint8_t>> histories,
                          std::size_t max_order = 4);

// The model with given coefficients (for tests and configured noise): predictors and scales
// from the step-down recursion. Coefficients must describe a stable process.
ArNoise ar_noise_from_coefficients(std::vector<double> ar);

// Whitens x in place: x[k·stride] for k = 0..n-1, with history[k] the run history. White
// noise leaves x unchanged.
void whiten(const ArNoise& noise, std::span<const std::uint8_t> history, double* x,
            std::size_t n, std::size_t stride = 1);

}  // namespace autoshaper::identification
