// Closed-form shaper designs for one mode, 0 <= ζ < 1. Each validates its inputs and throws
// InvalidArgument naming the bad value.
#pragma once

#include <string_view>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

enum class ShaperType { kZv, kZvd, kZvdd, kZvddd, kMzv, kEi, kTwoHumpEi, kThreeHumpEi };

// K of (8): e^{-ζπ / sqrt(1-ζ²)}, the amplitude ratio of successive half-period impulses.
double zvd_k(double damping_ratio);

// ZV-D^n: zero vibration plus n derivative constraints (9)-(10). n + 2 impulses at
// t_i = iπ/ω_d with binomial amplitudes C(n+1, i) K^i / (1+K)^{n+1}; n = 1 is (7)-(8).
Shaper zv_dn_shaper(const Mode& mode, int derivatives);
inline Shaper zv_shaper(const Mode& mode) { return zv_dn_shaper(mode, 0); }
inline Shaper zvd_shaper(const Mode& mode) { return zv_dn_shaper(mode, 1); }
inline Shaper zvdd_shaper(const Mode& mode) { return zv_dn_shaper(mode, 2); }
inline Shaper zvddd_shaper(const Mode& mode) { return zv_dn_shaper(mode, 3); }

// MZV: three impulses over 3/4 of a damped period, zero vibration at ω_m; more robust than
// ZV, shorter than ZVD (the "modified ZV" used by 3D-printer firmware).
Shaper mzv_shaper(const Mode& mode);

// Extra-insensitive shapers (Singhose et al.): V may rise to `vibration_tolerance` (0 <
// V_tol < 1, typically 0.05) at h humps to widen the band. EI has h = 1 (3 impulses over one
// period), 2-hump EI h = 2 (4 impulses, 1.5 periods), 3-hump EI h = 3 (5 impulses, 2 periods).
// For ζ = 0 the undamped closed forms are exact. For ζ > 0 the same conditions (humps of
// height exactly V_tol with dV/dω = 0, zeros between and beside them, a hump or a zero at ω_m)
// are solved by Newton's method started from the undamped design, to 1e-12.
Shaper ei_shaper(const Mode& mode, double vibration_tolerance = 0.05);
Shaper two_hump_ei_shaper(const Mode& mode, double vibration_tolerance = 0.05);
Shaper three_hump_ei_shaper(const Mode& mode, double vibration_tolerance = 0.05);

// Any of the above by type (EI family with the given tolerance).
Shaper design_shaper(ShaperType type, const Mode& mode, double vibration_tolerance = 0.05);

// Names as the command line spells them: zv, zvd, zvdd, zvddd, mzv, ei, 2hei, 3hei.
std::string_view to_string(ShaperType type);
// Throws InvalidArgument listing the valid names.
ShaperType shaper_type_from_string(std::string_view name);
const std::vector<ShaperType>& all_shaper_types();

// A multi-mode shaper: the convolution of one shaper per mode.
Shaper convolve_all(const std::vector<Shaper>& shapers);

}  // namespace autoshaper::shaping
