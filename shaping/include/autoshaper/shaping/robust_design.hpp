// The redesign step: the shortest shaper that keeps the residual vibration under a tolerance
// for every plant the estimate allows. Given modes with their uncertainty, each mode gets the
// shortest member of the ZV-D^n family (ZV, ZVD, ZVDD, ...) whose worst V over its band
// (estimate ± k σ in ω and ζ, widened by a drift margin: frequency_half_width_rad_s) stays
// under the tolerance: the plant
// then sits on the flat dV/dω = 0 part of the curve, and no more robustness (delay) is bought
// than the estimate's accuracy calls for. Several modes: the per-mode shapers are convolved;
// with non-negative impulses each factor has |R| <= 1 at every frequency, so the product keeps
// every mode under its own factor's bound.
#pragma once

#include <limits>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

struct UncertainMode {
  Mode estimate;
  double frequency_std_rad_s = 0.0;  // standard deviation of ω_n
  double damping_std = 0.0;          // standard deviation of ζ
  // What frequency_std_rad_s stands for, and so how the band's k σ and the drift margin add
  // up. The estimate's random error (true) is independent of the drift between
  // identifications: the two add in quadrature, √((kσ)² + (margin ω)²). A spread the mode
  // really has, such as a position or amplitude band (false), adds to the margin: the mode
  // can drift from the band's edge.
  bool frequency_std_is_random = true;
};

struct RobustDesignOptions {
  // Largest V allowed anywhere in the band.
  double vibration_tolerance = 0.05;
  // The band is the estimate ± sigma_multiplier standard deviations ...
  double sigma_multiplier = 3.0;
  // ... widened by this fraction of ω on both sides (drift between identifications; how the
  // two combine: UncertainMode::frequency_std_is_random).
  double frequency_drift_margin = 0.0;
  // Highest derivative order tried (3 = ZVDDD).
  int max_derivatives = 3;
  // Longest acceptable shaper; a longer one makes the design fail.
  double max_duration_s = std::numeric_limits<double>::infinity();
  // Grid of the band check.
  std::size_t frequency_points = 61;
  std::size_t damping_points = 5;

  bool is_valid(std::string* error) const;
};

// Half-width of the ω band a design covers for `mode` (about its estimate; the band's lower
// end is kept above 0.001 ω by its users).
double frequency_half_width_rad_s(const UncertainMode& mode, const RobustDesignOptions& options);

struct RobustDesign {
  Shaper shaper;                       // the convolution of the per-mode shapers
  std::vector<int> derivatives;        // per mode: 0 ZV, 1 ZVD, ...
  std::vector<double> worst_vibration; // per mode: the largest V over its band
  bool meets_tolerance = false;        // every mode under the tolerance within max_duration_s
  std::string reason;                  // when not: which mode and why
  std::string name() const;            // "zvd", "zvd*zv", ...
};

// Throws InvalidArgument for invalid options or modes. When no member of the family meets
// the tolerance for a mode, the most robust one within max_duration_s is used and
// meets_tolerance is false with the reason.
RobustDesign design_robust_shaper(std::span<const UncertainMode> modes,
                                  const RobustDesignOptions& options = {});

}  // namespace autoshaper::shaping
