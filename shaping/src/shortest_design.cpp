#include "autoshaper/shaping/shortest_design.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <numbers>

#include <fmt/format.h>

#include "autoshaper/shaping/designs.hpp"
#include "autoshaper/shaping/numerical_design.hpp"
#include "autoshaper/shaping/sensitivity.hpp"
#include "design_table.hpp"
#include "grid_design.hpp"

namespace autoshaper::shaping {
namespace {

using Clock = std::chrono::steady_clock;

// Design (c) works on bands rounded outwards onto these grids: a cached design then covers
// exactly every band that rounds to the same key (it was designed for a superset), at a cost
// of at most 0.25 % of band width on each side.
constexpr double kFrequencyStep = 0.0025;  // relative (a logarithmic grid)
constexpr double kDampingStep = 0.001;

long frequency_index(double omega, bool up) {
  const double x = std::log(omega) / std::log1p(kFrequencyStep);
  return static_cast<long>(up ? std::ceil(x - 1e-9) : std::floor(x + 1e-9));
}
double frequency_at(long index) { return std::exp(static_cast<double>(index) * std::log1p(kFrequencyStep)); }
long damping_index(double zeta, bool up) {
  const double x = zeta / kDampingStep;
  return static_cast<long>(up ? std::ceil(x - 1e-9) : std::floor(x + 1e-9));
}

// A band rounded outwards onto those grids (its estimate to the nearest point inside).
struct RoundedBand {
  long ilo, ihi, iest, zlo, zhi, zest;
  explicit RoundedBand(const ModeBand& b)
      : ilo(frequency_index(b.omega_lo_rad_s, false)),
        ihi(frequency_index(b.omega_hi_rad_s, true)),
        iest(std::lround(std::log(b.estimate.natural_frequency_rad_s) / std::log1p(kFrequencyStep))),
        zlo(std::max(0L, damping_index(b.zeta_lo, false))),
        zhi(std::min(990L, std::max(zlo, damping_index(b.zeta_hi, true)))),
        zest(std::clamp(std::lround(b.estimate.damping_ratio / kDampingStep), zlo, zhi)) {}
  Mode estimate() const { return {frequency_at(iest), static_cast<double>(zest) * kDampingStep}; }
};

double worst_over(const Shaper& s, std::span<const ModeBand> bands, std::size_t frequency_points,
                  std::size_t damping_points) {
  double worst = 0.0;
  for (const ModeBand& b : bands) {
    worst = std::max(worst, worst_residual_vibration(s, b.omega_lo_rad_s, b.omega_hi_rad_s, b.zeta_lo,
                                                     b.zeta_hi, frequency_points, damping_points)
                                .v);
  }
  return worst;
}

double at_estimates(const Shaper& s, std::span<const ModeBand> bands) {
  double worst = 0.0;
  for (const ModeBand& b : bands) worst = std::max(worst, residual_vibration(s, b.estimate));
  return worst;
}

// The verdict of a candidate's worst V (tolerance, duration, signs) with its note.
void judge(DesignCandidate& c, std::span<const ModeBand> bands, const ShortestDesignOptions& o) {
  const double tol = o.band.vibration_tolerance;
  const double at_estimate = at_estimates(*c.shaper, bands);
  const double estimate_tol = o.estimate_tolerance_ratio * tol;
  const bool long_ok = c.duration_s <= o.band.max_duration_s * (1 + 1e-12);
  const bool sign_ok = o.amplitude_lower_bound < 0.0 || !c.shaper->has_negative_amplitudes();
  c.meets_tolerance = c.worst_vibration <= tol && long_ok && sign_ok && at_estimate <= estimate_tol;
  if (!long_ok) {
    c.note = fmt::format("longer than {:.4g} s", o.band.max_duration_s);
  } else if (!sign_ok) {
    c.note = "negative amplitudes";
  } else if (at_estimate > estimate_tol) {
    c.note += fmt::format("{}V at the estimate {:.2f} % > {:.2f} %", c.note.empty() ? "" : "; ",
                          100 * at_estimate, 100 * estimate_tol);
  } else if (c.worst_vibration > tol) {
    c.note += fmt::format("{}V {:.2f} % > {:.2f} %{}", c.note.empty() ? "" : "; ", 100 * c.worst_vibration,
                          100 * tol, c.checked ? " on the check grid" : "");
  }
}

bool wants_flatness(const ModeBand& b, const ShortestDesignOptions& o) {
  switch (o.flatness) {
    case Flatness::kOn: return true;
    case Flatness::kOff: return false;
    case Flatness::kAuto: return b.relative_width() >= o.flatness_min_width;
  }
  return false;
}

// The time grid of several modes' design (Search::grid): K, the polygon's sides (inscribed:
// 0.924 of the tolerance at the samples), the frequency samples per band and damping bound
// (at least, and at most this far apart relative to ω̂), the bisection's resolution
// (relative), and a bound on each QP's active-set steps (a feasible QP takes about K, an
// infeasible one up to a step per row). K = 24 puts a grid time every twelfth of the fast
// mode's period at 10 and 27 Hz: the grid's solution is within a few per cent of the
// continuous optimum and its merged impulses start the SQP near it; the bisection costs
// 2-4 ms (1-2 M units of work).
constexpr int kGridIntervals = 24;
// A joint design cut near its tolerance keeps V under this share of the tolerance at each
// estimate, where its equalities want 0 (Search::insensitivity).
constexpr double kNearlyZero = 0.02;
constexpr int kGridPolygonSides = 8;
constexpr int kGridFrequencySamples = 16;
constexpr double kGridSampleSpacing = 0.025;
constexpr double kGridResolution = 0.01;
constexpr int kGridQpSolves = 3 * (kGridIntervals + 1);

class Search {
 public:
  Search(const ShortestDesignOptions& o, DesignCache* cache)
      : o_(o), cache_(cache), start_(Clock::now()), cpu_start_s_(thread_cpu_s()) {
    if (std::isfinite(o.time_budget_s)) {
      deadline_ = start_ + std::chrono::duration_cast<Clock::duration>(
                               std::chrono::duration<double>(o.wall_limit_factor * o.time_budget_s));
      work_left_ = static_cast<std::uint64_t>(o.time_budget_s * kDesignWorkPerSecond);
    }
  }

  static double thread_cpu_s() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  }
  // The hard limit on the thread's CPU time (the budget itself is counted in work).
  double cpu_left_s() const {
    return o_.wall_limit_factor * o_.time_budget_s - (thread_cpu_s() - cpu_start_s_);
  }

  bool budget_exhausted() const { return exhausted_; }
  std::uint64_t work_done() const { return work_done_; }
  double elapsed_s() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

  DesignCandidate check(std::string family, std::optional<Shaper> shaper,
                        std::span<const ModeBand> bands, std::string note = {}) const {
    DesignCandidate c;
    c.family = std::move(family);
    c.note = std::move(note);
    if (!shaper) return c;
    c.duration_s = shaper->duration_s();
    c.worst_vibration = worst_over(*shaper, bands, o_.band.frequency_points, o_.band.damping_points);
    c.shaper = std::move(shaper);
    judge(c, bands, o_);
    return c;
  }

  // What a cached design of `bands` depends on: the options and the rounded bands.
  std::string cache_key(std::span<const ModeBand> bands, const std::vector<bool>& flat) const {
    std::string key = fmt::format("{}|{:.9g}|{:.9g}|{:.9g}|{:.9g}", bands.size(), o_.band.vibration_tolerance,
                                  o_.amplitude_lower_bound, o_.estimate_tolerance_ratio, o_.design_margin);
    for (std::size_t i = 0; i < bands.size(); ++i) {
      const RoundedBand r(bands[i]);
      key += fmt::format("|{},{},{},{},{},{},{}", r.ilo, r.ihi, r.zlo, r.zhi, r.iest, r.zest, flat[i] ? 1 : 0);
    }
    return key;
  }

  // Design (c) over `bands` (one block each), with (27) at each estimate where `flat`.
  // `work_cap`: at most this much of the budget (none: all that is left).
  DesignCandidate insensitivity(std::string family, std::span<const ModeBand> bands,
                                const std::vector<bool>& flat,
                                std::optional<std::uint64_t> work_cap = std::nullopt,
                                std::vector<Shaper> starts = {}, bool starts_suffice = false) {
    const double tol = o_.band.vibration_tolerance;
    NumericalDesignOptions n;
    n.amplitude_lower_bound = o_.amplitude_lower_bound;
    n.name = family;
    const std::string key = fmt::format("{}|{}", cache_key(bands, flat), starts_suffice ? 1 : 0);
    for (std::size_t i = 0; i < bands.size(); ++i) {
      const RoundedBand r(bands[i]);
      const Mode est = r.estimate();
      ModeConstraint c = ModeConstraint::specified_insensitivity(
          est, frequency_at(r.ilo) / est.natural_frequency_rad_s,
          frequency_at(r.ihi) / est.natural_frequency_rad_s, (1.0 - o_.design_margin) * tol);
      if (r.zhi > r.zlo) {
        c.damping_lo = static_cast<double>(r.zlo) * kDampingStep;
        c.damping_hi = static_cast<double>(r.zhi) * kDampingStep;
      }
      n.constraints.push_back(c);
      // With (27) V is 0 at the estimate: the narrow band there would only add an impulse to
      // the designer's count and samples to every step.
      if (bands.size() > 1 && !flat[i]) {
        // Several modes: V = 0 at each estimate (as the convolution of per-mode designs nearly
        // has it), the tolerance for the band around it.
        n.constraints.push_back(ModeConstraint::zero_vibration_derivatives(est, 0));
      } else if (o_.estimate_tolerance_ratio < 1.0 && !flat[i]) {
        // V at the estimate: a narrow band around it at the smaller tolerance.
        ModeConstraint e = ModeConstraint::specified_insensitivity(
            est, 1.0 - 1e-3, 1.0 + 1e-3, (1.0 - o_.design_margin) * o_.estimate_tolerance_ratio * tol);
        e.frequency_samples = 3;
        n.constraints.push_back(e);
      }
      if (flat[i]) n.constraints.push_back(ModeConstraint::zero_vibration_derivatives(est, 1));
    }
    n.initial_guesses = std::move(starts);
    n.initial_guesses_suffice = starts_suffice;
    if (cache_) {
      if (const DesignCache::Entry* e = cache_->find(key)) {
        return check(family, e->shaper, bands, e->deadline_reached ? "cached, cut by the budget" : "cached");
      }
    }
    if (spent()) {
      exhausted_ = true;
      return check(family, std::nullopt, bands, "not run: time budget spent");
    }
    n.deadline = deadline_;
    if (std::isfinite(o_.time_budget_s)) n.cpu_time_budget_s = cpu_left_s();
    n.work_budget = work_left_;
    if (work_cap && n.work_budget) n.work_budget = std::min(*n.work_budget, *work_cap);
    const NumericalDesignSummary s = design_numerical(n);
    charge(s.work);
    exhausted_ = exhausted_ || s.deadline_reached;
    std::optional<Shaper> shaper;
    // Also a result cut a hair outside the design's tolerance (its violation, about V's relative
    // excess, within half the design margin): the check grid has the last word at the
    // tolerance itself. Why: two modes' SQP can crawl there for the rest of the budget.
    // Not for the equalities of several modes (V = 0 at each estimate, in (C, S) absolute): a
    // near miss there is kept only with V under kNearlyZero of the tolerance at every rounded
    // estimate, a tenth of what a one-mode design may leave there.
    bool nearly = s.constraint_violation <= 0.5 * o_.design_margin;
    if (nearly && !s.converged() && bands.size() > 1) {
      for (std::size_t i = 0; i < bands.size(); ++i) {
        if (residual_vibration(s.shaper, RoundedBand(bands[i]).estimate()) > kNearlyZero * tol) nearly = false;
      }
    }
    if (s.converged() || nearly) shaper = Shaper(family, {s.shaper.impulses().begin(), s.shaper.impulses().end()});
    if (cache_) cache_->insert(key, {shaper, s.deadline_reached});
    std::string note = s.deadline_reached ? "cut by the time budget" : "";
    if (!shaper) note = s.deadline_reached ? "out of time" : "design (c) found no feasible shaper";
    return check(family, std::move(shaper), bands, note);
  }

  // The shortest shaper on the time grid (grid_design.hpp) meeting every band's samples (or
  // its flatness (27)), over a duration in [lo, hi] bisected to kGridResolution; none when hi
  // fails or the budget is spent first. With the grid's step; cached like design (c).
  // The key holds the bands themselves (the samples are theirs, not the rounded bands': rounded
  // outwards the designs grew, two modes ±5 % ζ 0.2 from 0.646 to 0.778 periods) and [lo, hi]:
  // a cached design is the one these bands and bounds give, whichever estimate came first.
  DesignCache::Entry grid(std::span<const ModeBand> bands, const std::vector<bool>& flat, double lo, double hi) {
    std::string key = fmt::format("grid|{}|{:.9g}|{:.9g}", cache_key(bands, flat), lo, hi);
    for (const ModeBand& b : bands)
      key += fmt::format("|{:.9g},{:.9g},{:.9g},{:.9g}", b.omega_lo_rad_s, b.omega_hi_rad_s, b.zeta_lo, b.zeta_hi);
    if (cache_) {
      if (const DesignCache::Entry* e = cache_->find(key)) return *e;
    }
    const double tol = (1.0 - o_.design_margin) * o_.band.vibration_tolerance;
    std::vector<internal::GridSample> samples;
    internal::GridDesignOptions g;
    g.intervals = kGridIntervals;
    g.polygon_sides = kGridPolygonSides;
    g.max_qp_solves = kGridQpSolves;
    for (std::size_t i = 0; i < bands.size(); ++i) {
      const double w_lo = bands[i].omega_lo_rad_s, w_hi = bands[i].omega_hi_rad_s;
      const double z_lo = bands[i].zeta_lo, z_hi = bands[i].zeta_hi;
      // Samples kGridSampleSpacing of ω̂ apart at most (V between them stays near theirs).
      const int count = std::max(kGridFrequencySamples,
                                 static_cast<int>(std::ceil(bands[i].relative_width() / kGridSampleSpacing)) + 1);
      for (double z : {z_lo, z_hi}) {
        for (int j = 0; j < count; ++j) samples.push_back({w_lo + (w_hi - w_lo) * j / (count - 1), z, tol});
        if (z_hi == z_lo) break;
      }
      // V = 0 at the estimate (with the flatness, its derivative too), at the estimate
      // design (c) and the cache key round it to.
      (flat[i] ? g.flat : g.zero).push_back(RoundedBand(bands[i]).estimate());
    }
    std::optional<Eigen::VectorXd> best;
    double best_d = hi;
    auto feasible = [&](double d) {
      std::uint64_t work = 0;
      std::optional<Eigen::VectorXd> a = internal::grid_amplitudes(samples, d, g, &work);
      charge(work);
      if (!a) return false;
      best = std::move(a);
      best_d = d;
      return true;
    };
    DesignCache::Entry out;
    if (spent()) {
      exhausted_ = true;
      return out;
    }
    if (feasible(hi)) {
      while (best_d - lo > kGridResolution * best_d && !spent()) {
        const double mid = 0.5 * (lo + best_d);
        if (!feasible(mid)) lo = mid;
      }
      out.shaper = internal::grid_shaper(*best, best_d, "joint-grid");
      out.grid_step_s = best_d / kGridIntervals;
    }
    out.deadline_reached = spent();
    exhausted_ = exhausted_ || out.deadline_reached;
    if (cache_) cache_->insert(key, out);
    return out;
  }

  // A fraction of the budget left (none without a budget).
  std::optional<std::uint64_t> remaining(double fraction) const {
    if (!work_left_) return std::nullopt;
    return static_cast<std::uint64_t>(fraction * static_cast<double>(*work_left_));
  }

  // A share of the whole budget in work (none without a budget).
  std::optional<std::uint64_t> share(double fraction) const {
    if (!work_left_) return std::nullopt;
    return static_cast<std::uint64_t>(fraction * o_.time_budget_s * kDesignWorkPerSecond);
  }

  // Every single-mode candidate for one band; design (c) within `work_cap`.
  std::vector<DesignCandidate> single(const ModeBand& b,
                                      std::optional<std::uint64_t> work_cap = std::nullopt) {
    std::vector<DesignCandidate> out;
    const std::span<const ModeBand> bands(&b, 1);
    const double tol = o_.band.vibration_tolerance;
    for (int d = 0; d <= o_.band.max_derivatives; ++d) {
      const Shaper s = zv_dn_shaper(b.estimate, d);
      out.push_back(check(std::string(d <= 3 ? to_string(static_cast<ShaperType>(d)) : "zv-dn"), s, bands));
    }
    out.push_back(check("mzv", mzv_shaper(b.estimate), bands));
    if (o_.time_budget_s > 0.0) {
      const bool flat = wants_flatness(b, o_);
      // The shortest closed form that already meets the band starts the design: its result
      // is no longer. With (27) only ZV-Dⁿ from ZVD on meet the flatness as well.
      const DesignCandidate* start = nullptr;
      for (const DesignCandidate& c : out) {
        const bool flat_ok = !flat || (c.family != "zv" && c.family != "mzv");
        if (c.meets_tolerance && flat_ok && (!start || c.duration_s < start->duration_s)) start = &c;
      }
      std::vector<Shaper> starts;
      // First the table's solutions interpolated to the band and for the narrowest band of
      // the table covering it, then the closed form; from the table's, the generic starts are
      // left out where the SQP ends feasible.
      bool from_table = false;
      if (o_.use_design_table) {
        if (const auto e = internal::design_table_interpolated(b, flat, tol, o_.estimate_tolerance_ratio)) {
          starts.push_back(internal::scaled_design(*e, b.estimate));
        }
        if (const internal::DesignTableEntry* e =
                internal::design_table_start(b, flat, tol, o_.estimate_tolerance_ratio)) {
          starts.push_back(internal::scaled_design(*e, b.estimate));
          from_table = true;
        }
      }
      if (start) starts.push_back(*start->shaper);
      out.push_back(insensitivity(flat ? "insensitivity+flat" : "insensitivity", bands, {flat}, work_cap,
                                  std::move(starts), from_table));
    }
    // The EI family at a hair under the tolerance (its humps are exactly at the design value).
    // Each is solved by Newton's method (0.3-0.6 ms): skipped unless evaluate_all when a
    // candidate that already passes is shorter than its 1, 1.5 or 2 damped periods.
    double best = std::numeric_limits<double>::infinity();
    for (const DesignCandidate& c : out)
      if (c.meets_tolerance) best = std::min(best, c.duration_s);
    const double period = 2.0 * std::numbers::pi / b.estimate.damped_frequency_rad_s();
    const double ei_tol = (1.0 - o_.design_margin) * tol;
    auto wanted = [&](double periods) { return o_.evaluate_all || 0.99 * periods * period < best; };
    if (wanted(1.0)) out.push_back(check("ei", ei_shaper(b.estimate, ei_tol), bands));
    if (wanted(1.5)) out.push_back(check("2hei", two_hump_ei_shaper(b.estimate, ei_tol), bands));
    if (wanted(2.0)) out.push_back(check("3hei", three_hump_ei_shaper(b.estimate, ei_tol), bands));
    return out;
  }

 private:
  bool spent() const {
    return (deadline_ && Clock::now() >= *deadline_) || cpu_left_s() <= 0.0 || (work_left_ && *work_left_ == 0);
  }
  void charge(std::uint64_t work) {
    if (work_left_) *work_left_ -= std::min(*work_left_, work);
    work_done_ += work;
  }

  const ShortestDesignOptions& o_;
  DesignCache* cache_;
  Clock::time_point start_;
  std::optional<Clock::time_point> deadline_;
  std::optional<std::uint64_t> work_left_;  // of the budget; none: no limit
  std::uint64_t work_done_ = 0;
  double cpu_start_s_;
  bool exhausted_ = false;
};

// The part of the budget the per-mode designs of a multi-mode redesign get, together.
constexpr double kPerModeBudgetShare = 0.4;
// A longer convolution or merged grid design does not start the joint design: every SQP
// step costs its square (and the budget is checked between steps: a step at 20 impulses
// and its line search can cost the whole budget).
constexpr std::size_t kMaxJointStartImpulses = 9;
// The joint design gets this much of the budget the others left: its SQP checks the budget
// between steps, and where it crawls outside the feasible set from the grid's start a step's
// line search costs up to 0.5 M units (two modes at ±2 %: 1.7 M over a cap of 4 M).
constexpr double kJointShareOfTheRest = 0.7;
// The grid's bisection starts this far under the longest per-mode design: those are local
// optima, not lower bounds.
constexpr double kGridLowerBound = 0.98;

DesignCandidate* shortest_meeting(std::vector<DesignCandidate>& cs) {
  DesignCandidate* best = nullptr;
  for (DesignCandidate& c : cs)
    if (c.meets_tolerance && (!best || c.duration_s < best->duration_s)) best = &c;
  return best;
}

}  // namespace

void check_candidate(DesignCandidate& c, std::span<const ModeBand> bands,
                     const ShortestDesignOptions& options) {
  if (c.checked || !c.shaper) return;
  c.checked = true;
  c.worst_vibration = worst_over(*c.shaper, bands, options.check_frequency_points,
                                 options.check_damping_points);
  judge(c, bands, options);
}

ModeBand mode_band(const UncertainMode& m, const RobustDesignOptions& options) {
  ModeBand b;
  b.estimate = m.estimate;
  const double w = m.estimate.natural_frequency_rad_s;
  const double dw = frequency_half_width_rad_s(m, options);
  b.omega_lo_rad_s = std::max(w - dw, 1e-3 * w);
  b.omega_hi_rad_s = w + dw;
  b.zeta_lo = std::max(0.0, m.estimate.damping_ratio - options.sigma_multiplier * m.damping_std);
  b.zeta_hi = std::min(0.99, m.estimate.damping_ratio + options.sigma_multiplier * m.damping_std);
  return b;
}

bool ShortestDesignOptions::is_valid(std::string* error) const {
  if (!band.is_valid(error)) return false;
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (!(std::isfinite(amplitude_lower_bound) && amplitude_lower_bound <= 0.0))
    return fail(fmt::format("amplitude_lower_bound must be finite and <= 0, got {}", amplitude_lower_bound));
  if (!(flatness_min_width > 0.0)) return fail(fmt::format("flatness_min_width must be > 0, got {}", flatness_min_width));
  if (!(design_margin >= 0.0 && design_margin < 0.5))
    return fail(fmt::format("design_margin must be in [0, 0.5), got {}", design_margin));
  if (!(estimate_tolerance_ratio > 0.0 && estimate_tolerance_ratio <= 1.0))
    return fail(fmt::format("estimate_tolerance_ratio must be in (0, 1], got {}", estimate_tolerance_ratio));
  if (!(wall_limit_factor >= 1.0)) return fail(fmt::format("wall_limit_factor must be >= 1, got {}", wall_limit_factor));
  if (!(time_budget_s >= 0.0)) return fail(fmt::format("time_budget_s must be >= 0, got {}", time_budget_s));
  if (check_frequency_points < 2 || check_damping_points < 1)
    return fail("the check grid needs at least 2 frequencies and 1 damping ratio");
  return true;
}

const DesignCache::Entry* DesignCache::find(const std::string& key) {
  const auto it = index_.find(key);
  if (it == index_.end()) {
    ++misses_;
    return nullptr;
  }
  ++hits_;
  entries_.splice(entries_.begin(), entries_, it->second);
  return &it->second->second;
}

void DesignCache::insert(const std::string& key, Entry entry) {
  if (capacity_ == 0) return;
  if (const auto it = index_.find(key); it != index_.end()) {
    it->second->second = std::move(entry);
    entries_.splice(entries_.begin(), entries_, it->second);
    return;
  }
  entries_.emplace_front(key, std::move(entry));
  index_[key] = entries_.begin();
  if (entries_.size() > capacity_) {
    index_.erase(entries_.back().first);
    entries_.pop_back();
  }
}

ShortestDesign design_shortest_shaper(std::span<const UncertainMode> modes,
                                      const ShortestDesignOptions& options, DesignCache* cache) {
  std::string error;
  if (!options.is_valid(&error)) throw InvalidArgument(error);
  ShortestDesign out;
  out.ladder = design_robust_shaper(modes, options.band);  // validates the modes
  Search search(options, cache);
  std::vector<ModeBand> bands;
  for (const UncertainMode& m : modes) bands.push_back(mode_band(m, options.band));

  std::vector<DesignCandidate> all;
  if (bands.size() == 1) {
    all = search.single(bands[0]);
  } else if (!bands.empty()) {
    all.push_back(search.check(out.ladder.name(), out.ladder.shaper, bands, "the ladder, convolved"));
    // The convolution of each mode's shortest: with amplitudes >= 0 every factor has |R| <= 1,
    // so each mode stays under its own factor's V (checked anyway).
    std::vector<Shaper> factors;
    std::string family;
    // Each mode's design (c) within its share, so that the grid and the joint design, nearly
    // always the shorter, are left the rest (the joint design used to find the budget spent:
    // two modes at ±1 %, 1.26 times the reference). Also where a band wants the flatness (27):
    // the joint design hardly ever converges there in the budget, but the grid's design is
    // 0.8 times the convolution of flat per-mode designs.
    const std::optional<std::uint64_t> per_mode = search.share(kPerModeBudgetShare / static_cast<double>(bands.size()));
    for (const ModeBand& b : bands) {
      std::vector<DesignCandidate> own = search.single(b, per_mode);
      DesignCandidate* best = nullptr;
      while ((best = shortest_meeting(own)) != nullptr && !best->checked) {
        check_candidate(*best, std::span(&b, 1), options);
      }
      if (!best) break;
      factors.push_back(*best->shaper);
      family += (family.empty() ? "" : "*") + best->family;
    }
    std::vector<Shaper> starts;
    if (factors.size() == bands.size()) {
      all.push_back(search.check(family, convolve_all(factors), bands, "per-mode shortest, convolved"));
      starts.push_back(convolve_all(factors));
    }
    if (options.joint_design && options.time_budget_s > 0.0) {
      std::vector<bool> flat;
      for (const ModeBand& b : bands) flat.push_back(wants_flatness(b, options));
      // From the convolution (feasible for every band; with flatness only when each factor
      // is flat at its estimate, else the SQP's elastic start mends it).
      // The grid's shortest (a candidate itself, near the optimum with any number of
      // impulses, flat or not) and its merged impulses, the first start: between the longest
      // factor (every band includes its mode's) and the convolution (feasible).
      bool grid_met = false;
      if (factors.size() == bands.size()) {
        double lo = 0.0;
        for (const Shaper& f : factors) lo = std::max(lo, kGridLowerBound * f.duration_s());
        DesignCache::Entry g = search.grid(bands, flat, lo, convolve_all(factors).duration_s());
        if (g.shaper) {
          starts.insert(starts.begin(), internal::merged_grid_shaper(*g.shaper, g.grid_step_s));
          all.push_back(search.check("joint-grid", std::move(g.shaper), bands));
          grid_met = all.back().meets_tolerance;
        }
      }
      std::erase_if(starts, [](const Shaper& s) { return s.size() > kMaxJointStartImpulses; });
      // Not with the flatness under a budget once the grid's design meets the bands: there the
      // joint SQP hardly ever converges in the budget and the Ceres strategies after it
      // overrun what is left (±30 %, ζ 0.05: 8 M units of work against 1 M); the grid's
      // design is within 1-4 % of the reference.
      const bool any_flat = std::ranges::find(flat, true) != flat.end();
      if (!(any_flat && grid_met && std::isfinite(options.time_budget_s))) {
        all.push_back(search.insensitivity("joint-insensitivity", bands, flat, search.remaining(kJointShareOfTheRest),
                                           std::move(starts)));
      }
    }
  }
  std::stable_sort(all.begin(), all.end(), [](const DesignCandidate& a, const DesignCandidate& b) {
    if (a.meets_tolerance != b.meets_tolerance) return a.meets_tolerance;
    return a.meets_tolerance && a.duration_s < b.duration_s;
  });
  // The dense check in order of duration, until one passes.
  const DesignCandidate* chosen = nullptr;
  for (DesignCandidate& c : all) {
    if (!c.meets_tolerance) continue;
    check_candidate(c, bands, options);
    if (c.meets_tolerance) {
      chosen = &c;
      break;
    }
  }
  std::stable_sort(all.begin(), all.end(), [](const DesignCandidate& a, const DesignCandidate& b) {
    if (a.meets_tolerance != b.meets_tolerance) return a.meets_tolerance;
    return a.meets_tolerance && a.duration_s < b.duration_s;
  });
  chosen = chosen ? &all.front() : nullptr;  // the shortest passing one sorts first
  out.candidates = std::move(all);
  out.bands = bands;
  out.budget_exhausted = search.budget_exhausted();
  out.work = search.work_done();
  if (chosen) {
    const DesignCandidate& c = out.candidates.front();
    out.shaper = *c.shaper;
    out.family = c.family;
    out.worst_vibration = c.worst_vibration;
    out.meets_tolerance = true;
  } else {
    // Nothing passed the check grid: the ladder's pick, with its own verdict.
    out.shaper = out.ladder.shaper;
    out.family = out.ladder.name();
    out.worst_vibration =
        worst_over(out.shaper, bands, options.check_frequency_points, options.check_damping_points);
    out.meets_tolerance = out.ladder.meets_tolerance;
    out.reason = out.ladder.meets_tolerance
                     ? fmt::format("no candidate under {:.2f} % on the check grid; the ladder's pick",
                                   100 * options.band.vibration_tolerance)
                     : out.ladder.reason;
  }
  out.elapsed_s = search.elapsed_s();
  return out;
}

}  // namespace autoshaper::shaping
