// Placing a shaper's impulses on a servo cycle of period T_s.
//
// Rounding each impulse time to the nearest sample moves the impulses by up to T_s/2 and
// breaks the cancellation: at 73 Hz and T_s = 1 ms a ZVD shaper rounded this way leaves
// several percent of vibration at its own design frequency. Instead each impulse is split
// between the two samples around it, and the split is chosen by solving
//
//   minimise Σ_j (a_j - l_j)²  subject to  Σ_j a_j = 1  and, for p = 0..P and each design mode,
//   Σ_j a_j t_j^p e^{ζω t_j} (cos, sin)(ω_d t_j) = Σ_i A_i t_i^p e^{ζω t_i} (cos, sin)(ω_d t_i)
//
// over the amplitudes a_j at those samples t_j = k_j T_s, where l_j is the linear split
// (which keeps ΣA and the centroid) and P the derivative order to keep ((9)-(10)). The right
// side, the continuous shaper's own sums, is zero for exact designs (ZV-D^n, MZV): zero
// vibration and the derivative constraints survive. For an EI shaper it keeps the hump at
// ω_m (V = V_tol, dV/dω = 0) where it was. This is a small equality-constrained
// least-squares problem (a KKT system) solved exactly. A design without negative impulses
// gets none (samples that would go negative are pinned to zero and the problem solved
// again); when pinning leaves too few samples, the neighbours either side join in. Where the
// constraints still cannot all hold they are kept in the least-squares sense.
//
// The vibration left after the shaper, e^{-ζωt}·sqrt(C² + S²), is then that of the continuous
// design. V (12) also carries e^{-ζω t_N}, so where the last impulse moves by a fraction of a
// cycle V itself changes by that factor (e.g. 4.98 % instead of 5 % for EI at 10 Hz, ζ = 0.05).
#pragma once

#include <span>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

struct DiscretizationOptions {
  // The modes whose zero-vibration (and derivative) conditions must survive.
  std::vector<Mode> design_modes;
  // Highest derivative order p of (9)-(10) to keep: 0 for ZV, 1 for ZVD, 2 for ZVDD, ...
  // Negative: the highest order the continuous shaper itself satisfies (to 1e-9), at least 1.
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
