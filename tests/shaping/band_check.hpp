// The shaping tests' own check of a design over its band, independent of the designer's.
#pragma once

#include <algorithm>

#include "autoshaper/shaping/sensitivity.hpp"
#include "autoshaper/shaping/shortest_design.hpp"

namespace autoshaper::shaping::testing {

// The worst V over a band from sensitivity curves (not the designer's check): 2001 frequencies
// at each of 11 damping ratios.
inline double worst_by_curves(const Shaper& s, const ModeBand& b) {
  double worst = 0.0;
  const double w = b.estimate.natural_frequency_rad_s;
  for (int k = 0; k <= 10; ++k) {
    const double z = b.zeta_lo + (b.zeta_hi - b.zeta_lo) * k / 10.0;
    for (const SensitivityPoint& p :
         sensitivity_curve(s, w, z, b.omega_lo_rad_s / w, b.omega_hi_rad_s / w, 2001))
      worst = std::max(worst, p.v);
  }
  return worst;
}

}  // namespace autoshaper::shaping::testing
