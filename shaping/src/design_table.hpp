// Warm starts for design (c) from a table of normalised solutions computed offline
// (bench/gen_design_table.cpp writes design_table.inc; tests/shaping/design_table_test.cpp
// checks that it still does). Why: the SQP from a closed form can end in a worse local optimum
// or run out of the redesign's budget before it is back inside the feasible set; from the
// solution of a neighbouring band it converges in a few steps.
//
// An entry is the design (c) of shortest_design.cpp, without a budget, for one mode with the
// band ω̂ (1 ± half_width) and ζ̂ (1 ± 10 %), with or without the flatness (27) at the
// estimate, at one tolerance. Times are in damped periods of ω̂: V depends on ω t and ζ ω t
// alone, so at the same ζ the entry scaled to another ω̂ is the same design for the scaled band.
#pragma once

#include <array>
#include <optional>
#include <span>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"
#include "autoshaper/shaping/shortest_design.hpp"

namespace autoshaper::shaping::internal {

inline constexpr int kDesignTableMaxImpulses = 12;
// The damping band of every entry: ζ̂ (1 ± this).
inline constexpr double kDesignTableDampingHalfWidth = 0.1;

struct DesignTableEntry {
  double half_width = 0.0;      // of the frequency band, relative to ω̂
  double zeta = 0.0;            // ζ̂
  bool flat = false;            // with (27) at the estimate
  double tolerance = 0.0;       // V_tol over the band
  double estimate_ratio = 0.0;  // V(ω̂, ζ̂) <= estimate_ratio × V_tol
  int impulses = 0;             // 0: design (c) found no feasible shaper
  std::array<double, kDesignTableMaxImpulses> times_periods{};
  std::array<double, kDesignTableMaxImpulses> amplitudes{};
};

// The checked-in table.
std::span<const DesignTableEntry> design_table();

// The grid the generator covers: one entry (impulses not yet set) per point.
std::vector<DesignTableEntry> design_table_grid();

// Computes an entry (the generator's work; 1-500 ms each).
DesignTableEntry compute_design_table_entry(double half_width, double zeta, bool flat,
                                            double tolerance, double estimate_ratio);

// The entry to start the design of `band` from: of those with the same flatness, tolerance
// and estimate ratio, the narrowest whose half-width covers the band's (a design for a wider
// band is a feasible start when ζ matches; the widest when none covers it), at the nearest ζ̂
// (on a log scale). Null when the table has none.
const DesignTableEntry* design_table_start(const ModeBand& band, bool flat, double tolerance,
                                           double estimate_ratio);

// The entries around `band` (half-width and ζ̂ on a log scale, each clamped to the grid)
// interpolated bilinearly, where the four have the same impulse count: a start nearer the
// band's own local optimum than either neighbour. None otherwise.
std::optional<DesignTableEntry> design_table_interpolated(const ModeBand& band, bool flat,
                                                          double tolerance, double estimate_ratio);

// The entry's impulses at `estimate` (times scaled by its damped period).
Shaper scaled_design(const DesignTableEntry& entry, const Mode& estimate);

}  // namespace autoshaper::shaping::internal
