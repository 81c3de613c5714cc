// Numerical input-shaper design: the shortest impulse sequence (A_i, t_i), t_1 = 0, sum A_i = 1,
// that satisfies a set of constraints at one or more flexible modes. Closed-form designs cover
// the textbook cases; this designer covers the rest (any derivative order, several modes at
// once, a vibration tolerance over a frequency band and a damping range, negative amplitudes).
//
// Constraint sets (one `ModeConstraint` block per mode; several blocks design a multi-mode
// shaper in one piece instead of convolving single-mode ones):
//  (a) kZeroDerivatives: C = S = 0 (3)-(4) and the derivative constraints (9)-(10) for every
//      order 1..p at the mode.
//  (b) kZeroVibrationDerivatives: V = 0 and d^kV/dω^k = 0 for k = 1..p at the mode, as in (27).
//      At the design point C = S = 0, so d^kV/dω^k is taken as its limit (see
//      `vibration_derivative_limit`); k = 1 is (25). By that limit (b) and (a) have the same
//      solutions, which is the paper's (26) and its higher-order analogue. (The solver is
//      handed each limit as the 2-vector whose Euclidean norm it is: the same sum of squares,
//      with a Jacobian of full rank where the bare norm, a cone at its zero, has rank 1.)
//  (c) kSpecifiedInsensitivity: V(ω, ζ) <= V_tol for every ω in [ω_lo, ω_hi] and ζ in
//      [ζ_lo, ζ_hi], enforced on a grid that is refined where V peaks between grid points.
//
// How the shortest shaper is found (all inner problems are bounded nonlinear least squares
// solved by Ceres, from several starting guesses, scaled ZV-D^n-like sequences; the shortest
// feasible result wins):
//  - (a), (b), (d) with the fewest impulses the equations need: as many equations as
//    unknowns, isolated solutions; each start is solved for feasibility.
//  - (a), (b), (d) with more impulses: the duration is minimised subject to the constraints
//    by an augmented Lagrangian method.
//  - (c) blocks with positive amplitudes, with or without (a)/(b) blocks beside them (the
//    seed's flatness (27) at an estimate): sequential quadratic programming (SQP) from the
//    given initial_guesses and then each start, min t_N subject to V <= V_tol at every local
//    maximum of V over the bands (the maxima re-found after every step) and the (a)/(b)
//    equalities, linearised; it converges to a local optimum (to about 1e-12 of the duration)
//    in tens of steps, 1-2 ms at 3-5 impulses. Only when no start and no impulse count gives
//    a feasible shaper this way, the strategy below.
//  - other problems with (c) blocks (negative amplitudes): bisection on a duration bound
//    t_N <= D, each D a feasibility problem, then an augmented-Lagrangian polish of the
//    shortest feasible solution.
#pragma once

#include <chrono>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping {

enum class ConstraintType {
  kZeroDerivatives,           // (a): C = S = 0 and (9)-(10) for orders 1..p
  kZeroVibrationDerivatives,  // (b): V = 0 and d^kV/dω^k = 0 (limit form) for k = 1..p
  kSpecifiedInsensitivity,    // (c): V <= vibration_tolerance over a band of ω (and of ζ)
};

// One constraint block: what the shaper must do for one flexible mode.
struct ModeConstraint {
  // Which constraint set this block imposes.
  ConstraintType type = ConstraintType::kZeroDerivatives;
  // The design point (ω_m, ζ_m). For (c) it sets the nominal damping ratio and the time scale
  // of the starting guesses; the band itself is given below.
  Mode mode;
  // (a), (b): the highest derivative order p (0 = ZV, 1 = ZVD, 2 = ZVDD, ...). Must be >= 0.
  int derivative_order = 1;
  // (c): the largest residual vibration V allowed over the band, 0 < V_tol < 1.
  double vibration_tolerance = 0.05;
  // (c): the frequency band [ω_lo, ω_hi] in rad/s where V <= V_tol; 0 < ω_lo < ω_hi.
  double frequency_lo_rad_s = 0.0;
  double frequency_hi_rad_s = 0.0;
  // (c): the damping range [ζ_lo, ζ_hi] where V <= V_tol; unset means mode.damping_ratio.
  std::optional<double> damping_lo;
  std::optional<double> damping_hi;
  // (c): frequency samples of the initial grid over the band (>= 2). V between them is
  // checked on a grid 16 times finer and its peaks are added as extra samples.
  int frequency_samples = 25;
  // (c): damping samples over [ζ_lo, ζ_hi] (>= 1; 1 when the range is a single value). V is
  // enforced at these damping values only.
  int damping_samples = 3;

  static ModeConstraint zero_derivatives(const Mode& mode, int order);
  static ModeConstraint zero_vibration_derivatives(const Mode& mode, int order);
  // V <= tolerance over [lo_ratio, hi_ratio] * ω_m at the mode's damping ratio.
  static ModeConstraint specified_insensitivity(const Mode& mode, double lo_ratio,
                                                double hi_ratio, double tolerance);
};

struct NumericalDesignOptions {
  // The constraint blocks, at least one; several blocks design for several modes at once (d).
  std::vector<ModeConstraint> constraints;
  // The number of impulses N. Unset: automatic. It starts at the fewest the constraints need,
  // 1 + sum over (a)/(b) blocks of (p + 1) + 1 per (c) block (at least 2), and grows, up to
  // max_impulses, while no feasible shaper has been found or one more impulse shortened the
  // shaper by more than 1 %.
  std::optional<int> impulse_count;
  // The largest N the automatic choice may reach.
  int max_impulses = 7;
  // Bounds on every amplitude A_i. 0 gives a positive shaper; a negative value (e.g. -1)
  // allows specified-negative-amplitude shapers. Must be <= 0 and finite.
  double amplitude_lower_bound = 0.0;
  // Must exceed amplitude_lower_bound and be >= 1; infinity means no upper bound (with
  // a lower bound of 0 the amplitudes cannot exceed 1 anyway).
  double amplitude_upper_bound = std::numeric_limits<double>::infinity();
  // Largest accepted constraint violation: equality residuals are dimensionless (amplitude
  // times powers of ω_d t / π); a (c) sample counts (V² - V_tol²) / (2 V_tol²), about the
  // relative excess of V over V_tol.
  double constraint_tolerance = 1e-10;
  // Starting guesses tried per impulse count (1..8): uniformly spaced times over durations
  // 1, 0.75 and 1.3 times the expected one, binomial then uniform amplitudes, then (with
  // negative amplitudes allowed) alternating signs.
  int num_starts = 3;
  // Further starting guesses, tried first, each at its own impulse count (up to 32; shifted to
  // t_1 = 0), by the SQP where it applies ((c) with (a)/(b) blocks, amplitudes >= 0) and ignored
  // otherwise. Why: a known feasible shaper (a closed form that meets the band, the
  // convolution of per-mode designs) leads the SQP to a local optimum no longer than itself,
  // where the generic starts can end in a worse one or run out of budget first.
  std::vector<Shaper> initial_guesses;
  // Where the SQP from initial_guesses ends feasible, skip the generic starts and impulse
  // counts. Why: from a guess that is the solution for a neighbouring problem (the offline
  // table's) they rarely find a shorter local optimum and cost most of a budget.
  bool initial_guesses_suffice = false;
  // Augmented-Lagrangian outer iterations per start.
  int max_outer_iterations = 30;
  // Ceres iterations per inner solve.
  int max_solver_iterations = 100;
  // The name given to the resulting Shaper.
  std::string name = "numeric";
  // Wall-clock limit (steady clock). Once it has passed, the designer stops at its next check
  // (between SQP steps, Ceres solves and starts; a Ceres solve is cut at the deadline too) and
  // returns the best result so far, flagged in the summary. Unset: no limit. Why: design (c)
  // has a slow tail (tens to hundreds of ms) that a redesign on a worker must bound.
  std::optional<std::chrono::steady_clock::time_point> deadline;
  // The same as a budget of the calling thread's CPU time from the call on (s): unlike the
  // deadline, the same on a loaded host and an idle one.
  std::optional<double> cpu_time_budget_s;
  // A budget of work, counted by the designer in units of one impulse's term of V at one
  // sample (a complex multiply-add; a Ceres Jacobian term, a Newton step and a QP row count as
  // many as they cost): once spent, it stops as at the deadline. Unlike a clock, the same
  // count on every machine, under any load and under sanitizers: the result depends on the
  // options alone. Unset: no limit.
  std::optional<std::uint64_t> work_budget;

  // False, with a message naming the offending field, for a value the designer cannot use.
  bool is_valid(std::string* error) const;
};

enum class DesignTermination {
  kConverged,     // constraints met to constraint_tolerance; the shortest of the starts
  kNoConvergence  // no start met the constraints; the shaper is the least-violating result
};

struct NumericalDesignSummary {
  DesignTermination termination = DesignTermination::kNoConvergence;
  std::string message;
  // The designed shaper (impulses closer than 1e-9 of a period merged, zero amplitudes
  // dropped, the sum made exactly 1 on the impulse farthest from its bounds). Always a valid
  // Shaper.
  Shaper shaper;
  // Euclidean norm of the constraint residuals of `shaper` (equalities, and the excess of
  // the (c) samples over their tolerance), evaluated after clean-up.
  double final_residual_norm = 0.0;
  // Largest single constraint violation of `shaper` in the same units; for (c) it includes
  // the fine verification grid.
  double constraint_violation = 0.0;
  // Ceres and SQP iterations over all starts, outer iterations and impulse counts.
  int iterations = 0;
  // Augmented-Lagrangian outer iterations and feasibility solves over all starts (an SQP run
  // counts one).
  int outer_iterations = 0;
  // Starts run (over all impulse counts tried).
  int starts = 0;
  // The impulse count N the solver used (the shaper may have fewer after clean-up).
  int impulse_count = 0;
  // The deadline of the options passed before the search finished: the result is the best
  // found in time (possibly not converged, possibly longer than the unhurried one).
  bool deadline_reached = false;
  // The work done, in the units of NumericalDesignOptions::work_budget.
  std::uint64_t work = 0;

  bool converged() const { return termination == DesignTermination::kConverged; }
  // One line: termination, N, duration, violation, iterations.
  std::string brief_report() const;
};

// Modes further apart than this (highest over lowest natural frequency) are not designed
// together: the residuals weigh impulses by e^{ζωt}, which over the slow mode's duration
// overflows or swamps every other term for the fast one (1 and 10,000 Hz: NaN residuals, a
// thousand lines of Ceres warnings; 1 and 300 Hz: amplitudes of ±12 against a bound of -1).
// Design each mode apart and convolve the shapers (as the robust design does).
inline constexpr double kMaxNumericalModeSpread = 100.0;

// Why the constraints cannot be designed together (their modes are more than
// kMaxNumericalModeSpread apart), or nothing.
std::optional<std::string> numerical_design_refusal(const NumericalDesignOptions& options);

// Designs the shortest shaper for `options`. Throws InvalidArgument (naming the field) when
// options.is_valid() fails; otherwise always returns, with the outcome in the summary (not
// converged, with the reason, when numerical_design_refusal() gives one or the solver
// diverges).
NumericalDesignSummary design_numerical(const NumericalDesignOptions& options);

// The k-th derivative of V (12) with respect to ω at the design point of a shaper for which
// R = C + iS and its first k-1 derivatives vanish there (a shaper meeting (a) up to order k-1):
//   d^kV/dω^k -> e^{-ζωt_N} |sum_i A_i t_i^k e^{(ζω + iω_d) t_i}|   as ω -> ω_m from above.
// Why: d^kR/dω^k = λ^k sum_i A_i t_i^k e^{λωt_i} with λ = ζ + i sqrt(1 - ζ²), |λ| = 1, so
// R(ω_m + h) = R^(k) h^k / k! + O(h^{k+1}) and V(ω_m + h) = e^{-ζω_m t_N} |R^(k)| |h|^k / k!
// + O(h^{k+1}): all lower derivatives of V vanish and the k-th (one-sided when k is odd, V has
// a |h|^k corner) is the expression above. k = 0 gives V, k = 1 is (25). Hence V, dV/dω, ...,
// d^pV/dω^p all vanish iff (9)-(10) hold for orders 0..p. Units: 1/(rad/s)^k.
double vibration_derivative_limit(std::span<const Impulse> impulses, const Mode& mode,
                                  int order);

}  // namespace autoshaper::shaping
