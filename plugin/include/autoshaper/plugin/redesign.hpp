// Redesign: the shortest shaper whose residual vibration V stays under the tolerance over the
// uncertainty band of every shaped mode, placed on the cycle, within the configured bounds.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/identification/types.hpp"
#include "autoshaper/plugin/config.hpp"
#include "autoshaper/shaping/shortest_design.hpp"
#include "autoshaper/shaping/streaming.hpp"

namespace autoshaper::plugin {

// The plants a shaper must handle for one estimate: ω̂ (1 ± drift) ± 3σ_ω, ζ̂ ± 3σ_ζ (as
// shaping::design_robust_shaper), σ_ω from design_frequency_std_hz.
struct UncertaintyBand {
  double omega_lo_rad_s = 0.0;
  double omega_hi_rad_s = 0.0;
  double zeta_lo = 0.0;
  double zeta_hi = 0.0;
};
// σ of the frequency a design must cover: the estimate's, or for an amplitude-dependent mode
// (a hardening or softening spring) enough that ±3σ spans its whole band ±3σ of each end: the
// band's half-width is frequency uncertainty to the shaper, so a wide band selects a more
// robust family (ZVDD...) and one wider than any family covers is declined.
double design_frequency_std_hz(const identification::ModeEstimate& estimate);

// The estimate as the shaping module's uncertain mode: design_frequency_std_hz, random (it
// adds to the drift margin in quadrature) unless the mode has a band of its own.
shaping::UncertainMode uncertain_mode(const identification::ModeEstimate& estimate);

// The estimate's ±3σ and the drift margin, combined as shaping::frequency_half_width_rad_s.
UncertaintyBand uncertainty_band(const identification::ModeEstimate& estimate,
                                 double drift_margin);

// Worst V of `shaper` over the band of each estimate (the largest of them).
double worst_vibration(const shaping::Shaper& shaper,
                       std::span<const identification::ModeEstimate> modes, double drift_margin);

// A candidate the choice beat (or that failed), for reports.
struct DesignAlternative {
  std::string family;
  double duration_s = 0.0;       // infinity when the design produced nothing
  double worst_vibration = 0.0;  // over the bands (continuous)
  bool meets_tolerance = false;
  std::string note;
};

struct Design {
  shaping::Shaper shaper;                 // continuous design (convolution over the modes)
  shaping::DiscreteShaper discrete;       // on the cycle
  std::vector<shaping::Mode> design_modes;
  std::string description;                // e.g. "zvd@4.012Hz*zv@11.03Hz", "insensitivity@4Hz"
  std::string family;                     // e.g. "zvd*zv", "insensitivity", "joint-insensitivity"
  double worst_vibration = 0.0;           // over the bands, of the discrete shaper
  std::vector<DesignAlternative> alternatives;  // what else was tried, shortest first
  double design_time_s = 0.0;             // wall-clock time of the search
  bool budget_exhausted = false;          // a numerical design was cut by the time budget
};

// What the worker keeps between redesigns.
struct RedesignContext {
  shaping::DesignCache* cache = nullptr;  // designs by band (the worker's; not shared)
  std::optional<double> drift_margin;     // the margin in force; unset: config.drift_margin
};

struct DesignOutcome {
  std::optional<Design> design;
  std::string reason;  // when rejected: frequency_out_of_bounds, no_shaper_within_tolerance,
                       // too_long, change_too_large, discretization_failed
  std::string detail;  // what was measured against which limit
};

// One-to-one pairing of estimates with the design modes of the shaper in use, the closest
// pairs in |ln(f / f_prev)| first: for each estimate the index of its partner in `previous`,
// or kNoPartner when there are more estimates than previous modes and it is left over (a
// mode the shaper in use did not know).
inline constexpr std::size_t kNoPartner = static_cast<std::size_t>(-1);
std::vector<std::size_t> pair_with_previous(std::span<const identification::ModeEstimate> modes,
                                            std::span<const shaping::Mode> previous);

// `modes`: the estimates to shape (already filtered by contribution). `previous`: the design
// modes of the shaper in use (empty for none), for the largest-change bound: an estimate paired
// with a previous mode (pair_with_previous) may move at most bounds.max_change_ratio from it; an
// estimate without a partner is a new mode and is shaped as it is.
// config.redesign.search chooses among every family (shortest, the default) or the ZV-D^n
// ladder; the shortest candidate whose discretized form keeps V under the tolerance wins, the
// ladder's pick being the last resort.
DesignOutcome design_shaper(std::span<const identification::ModeEstimate> modes,
                            const AxisConfig& config, double cycle_period_s,
                            std::span<const shaping::Mode> previous,
                            const RedesignContext& context = {});

// A shaper from the configuration (or the identity) on the cycle. Throws InvalidArgument.
shaping::DiscreteShaper discretize_configured(const shaping::Shaper& shaper,
                                              double cycle_period_s);

}  // namespace autoshaper::plugin
