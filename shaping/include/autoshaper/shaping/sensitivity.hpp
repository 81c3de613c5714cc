// Residual vibration of an impulse sequence applied to a second-order plant, and its
// sensitivity to errors in the plant's frequency and damping (Kang 2011, equations in
// brackets). All functions take the *actual* plant (ω_n, ζ); the shaper carries its design.
#pragma once

#include <optional>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

// C and S of (3)-(4): C = Σ A_i e^{ζω t_i} cos(ω_d t_i), S = Σ A_i e^{ζω t_i} sin(ω_d t_i).
struct ResidualComponents {
  double c = 0.0;
  double s = 0.0;
};

ResidualComponents residual_components(const Shaper& shaper, const Mode& plant);

// The p-th derivative residuals (9)-(10): Σ A_i t_i^p e^{ζω t_i} cos(ω_d t_i), and the sine
// sum. p = 0 gives (3)-(4). A shaper satisfies the derivative constraints up to order p
// when all of them vanish for 0..p.
ResidualComponents derivative_residual(const Shaper& shaper, const Mode& plant, int p);

// dC/dω_n and dS/dω_n at fixed ζ (the constraints (1)-(2)).
ResidualComponents residual_components_domega(const Shaper& shaper, const Mode& plant);

// dC/dζ and dS/dζ at fixed ω_n.
ResidualComponents residual_components_dzeta(const Shaper& shaper, const Mode& plant);

// V (12): the residual vibration amplitude with shaping relative to that of a unit step
// without, V = e^{-ζω t_N} sqrt(C² + S²). Computed with e^{ζω(t_i - t_N)} so that it does
// not overflow for long shapers.
double residual_vibration(const Shaper& shaper, const Mode& plant);

// dV/dω_n (13). Where V = 0 (C = S = 0, the design point of an exact shaper) V has a
// corner and (13) is 0/0: the value returned is the one-sided limit (25),
// e^{-ζω t_N} sqrt((dC/dω)² + (dS/dω)²).
double residual_vibration_domega(const Shaper& shaper, const Mode& plant);

// dV/dζ at fixed ω_n, with the same one-sided limit where V = 0.
double residual_vibration_dzeta(const Shaper& shaper, const Mode& plant);

// One point of a sensitivity curve: the plant at ratio·ω_m with the given damping.
struct SensitivityPoint {
  double frequency_ratio = 0.0;  // ω_n / ω_m
  double c = 0.0;                // C (3)
  double s = 0.0;                // S (4)
  double v = 0.0;                // V (12)
};

// V, C and S of `shaper` for plants from from_ratio·ω_m to to_ratio·ω_m (`points` >= 2,
// evenly spaced), all with damping `plant_damping`. Fig. 1 and Fig. 2 of the paper.
std::vector<SensitivityPoint> sensitivity_curve(const Shaper& shaper, double design_omega_rad_s,
                                                double plant_damping, double from_ratio,
                                                double to_ratio, std::size_t points);

// The contiguous band of frequency ratios around 1 where V <= tolerance.
struct InsensitivityBand {
  double low_ratio = 1.0;
  double high_ratio = 1.0;
  double width_ratio() const { return high_ratio - low_ratio; }
};

// Empty when V(ω_m) itself exceeds the tolerance. Edges are found by a fine scan then
// bisection (to 1e-9); the search stops at ratios 0.01 and 10.
std::optional<InsensitivityBand> insensitivity_band(const Shaper& shaper, const Mode& design,
                                                    double tolerance);

// The largest V over a grid of plants: ω_n in [omega_lo, omega_hi] and ζ in
// [zeta_lo, zeta_hi] (`frequency_points` x `damping_points`, both >= 1; one point means lo).
struct WorstCase {
  double v = 0.0;
  Mode plant;
};
WorstCase worst_residual_vibration(const Shaper& shaper, double omega_lo, double omega_hi,
                                   double zeta_lo, double zeta_hi,
                                   std::size_t frequency_points = 201,
                                   std::size_t damping_points = 11);

}  // namespace autoshaper::shaping
