// Placing a shaper's impulses on a servo cycle of period T_s.
//
// Rounding each impulse time to the nearest sample moves the impulses by up to T_s/2 and
// breaks the cancellation: at 73 Hz and T_s = 1 ms a ZVD shaper rounded this way leaves
// several percent of vibration at its own design frequency. Instead each impulse is split
// between the two samples around it, and the split is chosen by solving
//
//     minimise  Σ_j (a_j - l_j)²   subject to   Σ_j a_j = 1   and, for p = 0..P and each
//     design mode:  Σ_j a_j t_j^p e^{ζω t_j} cos(ω_d t_j) = 0,  Σ_j a_j t_j^p e^{ζω t_j} sin(ω_d t_j) = 0
//
// over the amplitudes a_j at those samples t_j = k_j T_s, where l_j is the linear split
// (which keeps ΣA and the centroid) and P the derivative order to keep ((9)-(10)). This is a
// small equality-constrained least-squares problem (a KKT system) solved exactly; when there
// are more constraints than samples it keeps them in the least-squares sense instead. The
// result satisfies zero vibration and the derivative constraints at the design modes to
// rounding error while staying as close as possible to the linear split.
#pragma once

#include <span>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

struct DiscretizationOptions {
  // The modes whose zero-vibration (and derivative) conditions must survive.
  std::vector<Mode> design_modes;
  // Highest derivative order p of (9)-(10) to keep: 0 for ZV, 1 for ZVD, 2 for ZVDD, ...
  // Negative: the highest order the continuous shaper itself satisfies (to 1e-9).
  int derivative_order = -1;
  bool is_valid(std::string* error) const;
};

// Plain rounding of every impulse time to the nearest sample (for comparison).
Shaper round_to_samples(const Shaper& shaper, double sample_period_s);

// The method described above. Every impulse time of the result is a multiple of T_s.
Shaper discretize(const Shaper& shaper, double sample_period_s,
                  const DiscretizationOptions& options);

// The highest p such that (9)-(10) vanish for 0..p at `mode` (relative 1e-9), or -1.
int satisfied_derivative_order(const Shaper& shaper, const Mode& mode, int max_order = 8);

}  // namespace autoshaper::shaping
