// The redesign over the whole design space: the shortest shaper whose residual vibration V
// stays under the tolerance for every plant of each mode's band (ω and ζ), chosen among
//  - the ZV-D^n ladder (design_robust_shaper's pick, always computed: the fallback),
//  - the other closed forms at the estimate: ZV ... ZVDDD, MZV, EI, 2-hump EI, 3-hump EI,
//  - specified insensitivity, design (c), for the band itself (rounded outwards onto a grid so
//    that a cached design is exact for every band it is reused for), with the seed's flatness
//    at the estimate (V = 0, dV/dω = 0 there, (27)) added when the band is wide,
//  - with several modes: the convolution of each mode's shortest shaper, the shortest shaper
//    with impulses on a time grid (a QP per duration, bisected: near the optimum with any
//    number of impulses, with the flatness too), and one design (c) over all the modes'
//    bands jointly, started from the grid's design with its neighbouring impulses merged.
// Every candidate is checked on a dense grid of its bands with sensitivity.cpp's V (12), not
// with the designer's own samples; the shortest that passes wins. Non-negative amplitudes by
// default. The numerical designs share a wall-clock budget per call; the closed forms need no
// budget, so a design always comes back.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <list>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/shaping/robust_design.hpp"
#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

// The plants one mode's shaper must handle: ω in [ω_lo, ω_hi], ζ in [ζ_lo, ζ_hi].
struct ModeBand {
  Mode estimate;
  double omega_lo_rad_s = 0.0;
  double omega_hi_rad_s = 0.0;
  double zeta_lo = 0.0;
  double zeta_hi = 0.0;
  // (ω_hi - ω_lo) / ω̂: 0.10 for ±5 %.
  double relative_width() const {
    return (omega_hi_rad_s - omega_lo_rad_s) / estimate.natural_frequency_rad_s;
  }
};

// The band design_robust_shaper uses: ω̂ (1 ± drift) ± k σ_ω (at least 1e-3 ω̂), ζ̂ ± k σ_ζ
// clipped to [0, 0.99].
ModeBand mode_band(const UncertainMode& mode, const RobustDesignOptions& options);

// When design (c) also imposes the seed's flatness at the estimate (27).
enum class Flatness {
  kAuto,  // when the band's relative width is at least flatness_min_width
  kOn,
  kOff,
};

// Design work (NumericalDesignOptions::work_budget) the reference machine does in a second of
// one core's time: the conversion of ShortestDesignOptions::time_budget_s. Measured with
// bench_shortest_design (README, "Benchmarks"): the median rate over its grid.
inline constexpr double kDesignWorkPerSecond = 4.1e8;

struct ShortestDesignOptions {
  // Tolerance, band (σ multiplier, drift margin), longest duration, and the ladder's grid.
  RobustDesignOptions band;
  // Lower bound on design (c)'s amplitudes: 0 keeps every amplitude >= 0 (the command never
  // overshoots); a negative value (e.g. -0.5) allows specified-negative-amplitude designs.
  double amplitude_lower_bound = 0.0;
  Flatness flatness = Flatness::kAuto;
  // kAuto: flatness from this relative band width on (0.3 = ±15 %).
  double flatness_min_width = 0.3;
  // Budget for the numerical designs of one call, in seconds of the reference machine: counted
  // as work (kDesignWorkPerSecond units a second, NumericalDesignOptions::work_budget), so that
  // the choice depends on the options alone, never on the machine, its load or a sanitizer.
  // 0: closed forms only; infinity: no limit.
  double time_budget_s = 0.015;
  // Hard limit of the numerical designs on the calling thread's CPU time and on wall-clock
  // time, as a multiple of time_budget_s: bounds the latency on a machine much slower than the
  // reference or a thread starved of CPU (only then can the choice differ).
  double wall_limit_factor = 8.0;
  // The check grid every candidate must pass on each of its bands.
  std::size_t check_frequency_points = 401;
  std::size_t check_damping_points = 9;
  // Several modes: also design (c) jointly over all bands.
  bool joint_design = true;
  // Evaluate every closed form even where a shorter candidate has passed already (for
  // reports such as `design --robust`); the choice is the same.
  bool evaluate_all = false;
  // V at the estimate itself (ω̂, ζ̂), as a fraction of the tolerance: the plant is most
  // likely there, and a design that is at the tolerance there (EI has its hump at ω̂) leaves
  // that much on every move. 0.2 of 5 % is 1 %. 1 disables it. The joint designs of several
  // modes (the time grid's and design (c) over every band at once) have V = 0 at each
  // estimate instead: each mode's remnant there adds to the others' on every move, and a
  // joint design at 1 % at an estimate left 0.9 % in the realistic demo's last move (the
  // convolution of per-mode designs, about 0.3 %, multiplies its factors' V).
  double estimate_tolerance_ratio = 0.2;
  // Design (c) and the EI family aim at tolerance × (1 - design_margin): room for the check
  // grid (finer in ζ than the designer's samples) and for placing the impulses on a cycle.
  double design_margin = 0.005;
  // Start design (c) of each mode also from the nearest entry of a table of normalised
  // design-(c) solutions computed offline (shaping/src/design_table.inc), scaled to the
  // estimate, before the shortest closed form that meets the band: from a neighbouring band's
  // solution the SQP converges within the budget and to a shorter local optimum where a closed
  // form's start runs out of budget or ends in a worse one.
  bool use_design_table = true;

  bool is_valid(std::string* error) const;
};

struct DesignCandidate {
  // "zvd", "mzv", "ei", "2hei", "3hei", "insensitivity", "insensitivity+flat",
  // "joint-insensitivity", "joint-grid", per-mode families joined by '*' for a convolution.
  std::string family;
  std::optional<Shaper> shaper;  // none when the design did not produce one
  double duration_s = std::numeric_limits<double>::infinity();
  // The largest V over the bands: on the check grid when `checked`, else on the coarse grid
  // of options.band (frequency_points × damping_points).
  double worst_vibration = std::numeric_limits<double>::infinity();
  bool meets_tolerance = false;  // V <= tolerance (on that grid), within max_duration_s
  bool checked = false;          // on the dense check grid
  std::string note;              // why not, or how it was obtained ("cached", "out of time")
};

// Designs by (c) for a band rounded outwards, kept by that band; least recently used ones go
// first. Not thread-safe: one per worker.
class DesignCache {
 public:
  explicit DesignCache(std::size_t capacity = 64) : capacity_(capacity) {}
  struct Entry {
    std::optional<Shaper> shaper;  // none: the design found nothing feasible
    bool deadline_reached = false;
    double grid_step_s = 0.0;  // of a time-grid design (its impulses' times are multiples)
  };
  const Entry* find(const std::string& key);
  void insert(const std::string& key, Entry entry);
  std::size_t size() const { return entries_.size(); }
  std::uint64_t hits() const { return hits_; }
  std::uint64_t misses() const { return misses_; }

 private:
  std::size_t capacity_;
  std::list<std::pair<std::string, Entry>> entries_;  // most recent first
  std::map<std::string, std::list<std::pair<std::string, Entry>>::iterator> index_;
  std::uint64_t hits_ = 0;
  std::uint64_t misses_ = 0;
};

struct ShortestDesign {
  Shaper shaper;        // the choice (the ladder's pick when nothing shorter passed)
  std::string family;   // of the choice
  double worst_vibration = 0.0;  // of the choice on the check grid
  bool meets_tolerance = false;
  std::string reason;   // when not: why (the ladder's reason)
  RobustDesign ladder;  // the ZV-D^n pick
  // Every candidate tried: those meeting the tolerance shortest first, then the others. The
  // check grid is run in that order until one passes (the choice); the rest carry the coarse
  // verdict (check_candidate completes it).
  std::vector<DesignCandidate> candidates;
  std::vector<ModeBand> bands;  // as designed for
  bool budget_exhausted = false;  // a numerical design was cut by the time budget
  std::uint64_t work = 0;         // of the numerical designs (NumericalDesignOptions::work_budget)
  double elapsed_s = 0.0;
};

// Runs the dense check grid on a candidate (no-op when done).
void check_candidate(DesignCandidate& candidate, std::span<const ModeBand> bands,
                     const ShortestDesignOptions& options);

// Throws InvalidArgument for invalid options or modes (as design_robust_shaper).
ShortestDesign design_shortest_shaper(std::span<const UncertainMode> modes,
                                      const ShortestDesignOptions& options = {},
                                      DesignCache* cache = nullptr);

}  // namespace autoshaper::shaping
