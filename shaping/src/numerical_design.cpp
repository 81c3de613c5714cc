// The numerical designer: the shortest impulse sequence meeting the constraint blocks, from
// bounded Ceres least-squares problems.
//
// Unknowns: the gaps δ_i = (t_{i+1} - t_i) / T_ref >= 0 (so t_1 = 0 and the times stay
// ordered) and the amplitudes A_i within their bounds, both as Ceres parameter blocks with
// box bounds. T_ref is the longest damped period among the blocks. Residuals are the
// templated functions of numerical_residuals.hpp, differentiated by Ceres (autodiff).
//
// Three ways to the shortest shaper, by problem:
//  - Square systems ((a), (b), (d) with the fewest impulses the equations need): the
//    solutions are isolated points; every start is solved for feasibility and the shortest
//    feasible solution is kept.
//  - More impulses than that, no (c): minimum duration subject to the equalities by an
//    augmented Lagrangian method (ALM). The objective ½ (t_N / T_ref)² and the terms
//    ½ μ |g + λ/μ|² (equalities) and ½ μ |max(0, h + ν/μ)|² (inequalities) are least-squares
//    residuals; λ += μ g, ν = max(0, ν + μ h), μ raised tenfold when the violation does not
//    fall by 4; a start is abandoned when the violation stalls at a large μ.
//  - (c), positive amplitudes (with (a)/(b) blocks as linearised equalities): SQP
//    (solve_band_sqp) from the given starts, then each generic one; the QPs are
//    solved exactly by small_qp.hpp, the gradients of V are written out
//    (sample_excess_gradient), V's peaks are found on a recurrence grid and refined by
//    Newton steps (find_peaks). The Ceres strategies below run only when it finds nothing
//    feasible. Why: the bisection below took 70-120 ms for 3-5 impulses, nearly all of it in
//    Ceres evaluating autodiff Jets (about 45 solves of 50 iterations each, every iteration
//    with a line search along the bounds), and its durations were 0.01-2 % off the local
//    optimum, depending on rounding.
//  - With (c) otherwise: bisection on a duration bound t_N <= D, each D a feasibility problem warm
//    started from the shortest feasible solution so far, then an ALM polish. V is scanned on
//    a fine grid after each solve, its peaks between the samples located by golden-section
//    search and added as samples until none exceeds the tolerance (an exchange method for
//    the semi-infinite constraint V <= V_tol over the band).
#include "autoshaper/shaping/numerical_design.hpp"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <complex>
#include <ctime>
#include <limits>
#include <memory>
#include <numbers>
#include <numeric>

#include "numerical_residuals.hpp"
#include "small_qp.hpp"

namespace autoshaper::shaping {
namespace {

using internal::ConstraintSpec;
using internal::EqualityBlock;
using internal::InsensitivitySample;

constexpr int kMaxImpulses = 32;
constexpr int kJetStride = 10;
// (c) samples are enforced at V_tol (1 - kDesignMargin) so the result is strictly inside.
constexpr double kDesignMargin = 1e-6;
constexpr int kFineFactor = 16;
// Larger amplitudes are a diverged solve, not a shaper (a 1-count step would command 1e6).
constexpr double kMaxSaneAmplitude = 1e6;
constexpr int kMaxExchanges = 8;
// Starting guesses: these multiples of the expected duration.
constexpr std::array<double, 4> kStartScales = {1.0, 0.85, 1.2, 0.7};
// (c): the bisection on the duration stops at this relative width.
constexpr double kDurationResolution = 1e-4;
constexpr double kFeasibilityFunctionTolerance = 1e-8;
// (c): augmented-Lagrangian polish rounds after the bisection (each re-checked on the fine
// grid).
constexpr int kMaxPolishRounds = 3;
// Initial ALM penalty μ: large enough that the multipliers converge in a few outer steps
// (the rate is about 1/μ), small enough for a well-conditioned first inner problem.
constexpr double kInitialPenalty = 1e3;
// (c) by SQP: iteration limit and the initial curvature of the gap and amplitude model.
constexpr int kMaxSqpIterations = 200;
constexpr double kSqpInitialCurvature = 30.0;
constexpr double kSqpStepTolerance = 1e-8;
constexpr int kSqpMaxShortSteps = 5;
// An SQP result this close to feasible (in constraint violation) is polished by the
// fixed-duration feasibility solve instead of being dropped.
constexpr double kSqpPolishViolation = 1e-2;
// An SQP result this close to feasible is first run through the SQP once more.
constexpr double kSqpRestartViolation = 0.1;
// Restoration steps per SQP run (each where the line search failed).
constexpr int kSqpMaxRestorations = 20;

struct AlmState {
  std::vector<double> lambda_eq;
  std::vector<double> lambda_in;
  double mu = 10.0;
};

// All residuals in one block: objective, equalities, inequalities, shifted by the multipliers.
class AlmResidual {
 public:
  AlmResidual(const ConstraintSpec* spec, const AlmState* state, int n, double t_ref_s)
      : spec_(spec), state_(state), n_(n), t_ref_s_(t_ref_s) {}

  template <typename T>
  bool operator()(T const* const* params, T* residuals) const {
    const T* delta = params[0];
    const T* amps = params[1];
    std::array<T, kMaxImpulses> t;
    t[0] = T(0.0);
    for (int i = 1; i < n_; ++i) {
      const auto k = static_cast<std::size_t>(i);
      t[k] = t[k - 1] + delta[k - 1] * t_ref_s_;
    }
    const std::size_t neq = spec_->equality_count();
    const std::size_t nin = spec_->inequality_count();
    std::vector<T> eq(neq);
    std::vector<T> in(nin);
    internal::evaluate_constraints(*spec_, t.data(), amps, n_, eq.data(), in.data());

    const double mu = state_->mu;
    const double root_mu = std::sqrt(mu);
    residuals[0] = t[static_cast<std::size_t>(n_ - 1)] / t_ref_s_;
    for (std::size_t j = 0; j < neq; ++j) {
      residuals[1 + j] = root_mu * (eq[j] + state_->lambda_eq[j] / mu);
    }
    for (std::size_t j = 0; j < nin; ++j) {
      const T shifted = in[j] + state_->lambda_in[j] / mu;
      residuals[1 + neq + j] = shifted > T(0.0) ? root_mu * shifted : T(0.0);
    }
    return true;
  }

 private:
  const ConstraintSpec* spec_;
  const AlmState* state_;
  int n_;
  double t_ref_s_;
};

// Feasibility within a duration D (in units of T_ref): the excess of t_N / T_ref over D, the
// equalities and the excess of every (c) sample over its tolerance, all zero at a feasible
// point. The bound is t_N <= D, not t_N = D: with a fixed impulse count a longer shaper is not
// always feasible (its band shifts), but a bound makes feasibility monotone in D.
class FeasibilityResidual {
 public:
  FeasibilityResidual(const ConstraintSpec* spec, int n, double t_ref_s, double duration)
      : spec_(spec), n_(n), t_ref_s_(t_ref_s), duration_(duration) {}

  template <typename T>
  bool operator()(T const* const* params, T* residuals) const {
    std::array<T, kMaxImpulses> t;
    t[0] = T(0.0);
    for (std::size_t k = 1; k < static_cast<std::size_t>(n_); ++k) {
      t[k] = t[k - 1] + params[0][k - 1] * t_ref_s_;
    }
    const std::size_t neq = spec_->equality_count();
    const std::size_t nin = spec_->inequality_count();
    std::vector<T> eq(neq);
    std::vector<T> in(nin);
    internal::evaluate_constraints(*spec_, t.data(), params[1], n_, eq.data(), in.data());
    const T over = t[static_cast<std::size_t>(n_ - 1)] / t_ref_s_ - duration_;
    residuals[0] = over > T(0.0) ? over : T(0.0);
    for (std::size_t j = 0; j < neq; ++j) residuals[1 + j] = eq[j];
    for (std::size_t j = 0; j < nin; ++j) {
      residuals[1 + neq + j] = in[j] > T(0.0) ? in[j] : T(0.0);
    }
    return true;
  }

 private:
  const ConstraintSpec* spec_;
  int n_;
  double t_ref_s_;
  double duration_;
};

struct Candidate {
  std::vector<double> delta;  // gaps in units of T_ref
  std::vector<double> amps;
  double duration = std::numeric_limits<double>::infinity();  // t_N / T_ref
  double violation = std::numeric_limits<double>::infinity();
  bool feasible = false;
};

std::vector<double> times_from(const std::vector<double>& delta, double t_ref_s) {
  std::vector<double> t(delta.size() + 1, 0.0);
  for (std::size_t i = 0; i < delta.size(); ++i) t[i + 1] = t[i] + delta[i] * t_ref_s;
  return t;
}

// CPU time of the calling thread (s): a budget in it is the same on a loaded host and an idle one.
double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double max_violation(const std::vector<double>& eq, const std::vector<double>& in) {
  double v = 0.0;
  for (double g : eq) v = std::max(v, std::abs(g));
  for (double h : in) v = std::max(v, h);
  return v;
}

// V (12) at (ω, ζ) for impulses at t (seconds) with amplitudes a.
double vibration(const std::vector<double>& t, const std::vector<double>& a, double omega,
                 double zeta) {
  const double wd = omega * std::sqrt(1.0 - zeta * zeta);
  double re = 0.0;
  double im = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double g = a[i] * std::exp(zeta * omega * (t[i] - t.back()));
    re += g * std::cos(wd * t[i]);
    im += g * std::sin(wd * t[i]);
  }
  return std::hypot(re, im);
}

struct Peak {
  double omega = 0.0;
  double zeta = 0.0;
  double value = 0.0;
};

int auto_damping_samples(const ModeConstraint& c, double z_lo, double z_hi) {
  return z_hi > z_lo ? std::max(c.damping_samples, 2) : 1;
}

double damping_lo(const ModeConstraint& c) {
  return c.damping_lo.value_or(c.mode.damping_ratio);
}
double damping_hi(const ModeConstraint& c) {
  return c.damping_hi.value_or(c.mode.damping_ratio);
}

std::vector<double> damping_grid(const ModeConstraint& c) {
  const double lo = damping_lo(c);
  const double hi = damping_hi(c);
  const int m = auto_damping_samples(c, lo, hi);
  std::vector<double> z;
  for (int j = 0; j < m; ++j) {
    z.push_back(m == 1 ? lo : lo + (hi - lo) * static_cast<double>(j) / (m - 1));
  }
  return z;
}

// v[k] is a local maximum of a scan (an end of the scan counts when it is not below its one
// neighbour).
bool is_scan_peak(const std::vector<double>& v, std::size_t k) {
  return (k == 0 || v[k] >= v[k - 1]) && (k + 1 == v.size() || v[k] >= v[k + 1]);
}

// The local maxima of V over a (c) block's band, on a grid kFineFactor times finer than the
// block's samples and refined by a safeguarded Newton search; the band ends count as
// candidates. With κ_i = ζ (t_i - t_N) + i sqrt(1 - ζ²) t_i, e^{-ζωt_N} R(ω) = Σ a_i e^{ω κ_i}
// (12): V² = |Σ a_i e^{ωκ_i}|² has the ω-derivatives 2 Re(R̄ R') and 2 (|R'|² + Re(R̄ R''))
// with R^(k) = Σ a_i κ_i^k e^{ωκ_i}, and on the uniform grid each e^{ωκ_i} is the last one
// times e^{hκ_i}: no transcendental function per grid point.
// Work units (NumericalDesignOptions::work_budget) of one transcendental term (exp, cos, sin)
// beside a multiply-add.
constexpr std::uint64_t kTranscendentalWork = 10;

// With `work_limit`: stops (the peaks found so far, *cut set) once *work passes it. Why: a
// line search's trial point far outside the feasible set can have hundreds of peaks, each
// refined by Newton's method (a single trial cost twice the whole budget: two modes ±3 %,
// ζ 0.2, 11.8 M units).
std::vector<Peak> find_peaks(const std::vector<double>& t, const std::vector<double>& a,
                             const ModeConstraint& c, std::uint64_t* work = nullptr,
                             std::uint64_t work_limit = std::numeric_limits<std::uint64_t>::max(),
                             bool* cut = nullptr) {
  using Complex = std::complex<double>;
  std::vector<Peak> peaks;
  const double lo = c.frequency_lo_rad_s;
  const double hi = c.frequency_hi_rad_s;
  const int m = kFineFactor * (c.frequency_samples - 1) + 1;
  const double h = (hi - lo) / (m - 1);
  const std::size_t n = t.size();
  std::vector<double> v(static_cast<std::size_t>(m));
  std::array<Complex, kMaxImpulses> kappa;
  std::array<Complex, kMaxImpulses> rot;
  std::array<Complex, kMaxImpulses> cur;
  for (double zeta : damping_grid(c)) {
    const double s = std::sqrt(1.0 - zeta * zeta);
    for (std::size_t i = 0; i < n; ++i) {
      kappa[i] = Complex(zeta * (t[i] - t.back()), s * t[i]);
      rot[i] = std::exp(h * kappa[i]);
      cur[i] = std::exp(lo * kappa[i]);
    }
    // Real arithmetic: std::complex's operator* guards against infinities at a cost here.
    std::array<double, kMaxImpulses> cr;
    std::array<double, kMaxImpulses> ci;
    for (std::size_t i = 0; i < n; ++i) {
      cr[i] = cur[i].real();
      ci[i] = cur[i].imag();
    }
    if (work) *work += n * (2 * kTranscendentalWork + static_cast<std::uint64_t>(m));
    for (int j = 0; j < m; ++j) {
      double re = 0.0;
      double im = 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        re += a[i] * cr[i];
        im += a[i] * ci[i];
        const double nr = cr[i] * rot[i].real() - ci[i] * rot[i].imag();
        ci[i] = cr[i] * rot[i].imag() + ci[i] * rot[i].real();
        cr[i] = nr;
      }
      v[static_cast<std::size_t>(j)] = std::sqrt(re * re + im * im);
    }
    for (int j = 0; j < m; ++j) {
      const auto k = static_cast<std::size_t>(j);
      if (!is_scan_peak(v, k)) continue;
      if (work && *work > work_limit) {
        if (cut) *cut = true;
        return peaks;
      }
      if (j == 0 || j == m - 1) {
        // The end value exactly, not the recurrence's.
        peaks.push_back({lo + h * j, zeta, vibration(t, a, j == 0 ? lo : hi, zeta)});
        continue;
      }
      // Newton on d(V²)/dω = 0 inside [ω_{j-1}, ω_{j+1}], bisecting when a step leaves the
      // bracket or the curvature is not negative.
      double left = lo + h * (j - 1);
      double right = lo + h * (j + 1);
      double x = lo + h * j;
      double best = 0.0;
      for (int it = 0; it < 40; ++it) {
        if (work) *work += 3 * kTranscendentalWork * n;
        double r0r = 0.0;
        double r0i = 0.0;
        double r1r = 0.0;
        double r1i = 0.0;
        double r2r = 0.0;
        double r2i = 0.0;
        for (std::size_t i = 0; i < n; ++i) {
          const double kr = kappa[i].real();
          const double ki = kappa[i].imag();
          const double mag = a[i] * std::exp(x * kr);
          const double er = mag * std::cos(x * ki);
          const double ei = mag * std::sin(x * ki);
          const double fr = kr * er - ki * ei;  // κ e
          const double fi = kr * ei + ki * er;
          r0r += er;
          r0i += ei;
          r1r += fr;
          r1i += fi;
          r2r += kr * fr - ki * fi;  // κ² e
          r2i += kr * fi + ki * fr;
        }
        best = std::sqrt(r0r * r0r + r0i * r0i);
        const double slope = r0r * r1r + r0i * r1i;
        const double curvature = r1r * r1r + r1i * r1i + r0r * r2r + r0i * r2i;
        if (slope > 0.0) {
          left = x;
        } else {
          right = x;
        }
        double next = curvature < 0.0 ? x - slope / curvature : 0.5 * (left + right);
        if (!(next > left && next < right)) next = 0.5 * (left + right);
        if (std::abs(next - x) <= 1e-14 * hi) break;
        x = next;
      }
      peaks.push_back({x, zeta, std::max(best, v[k])});
    }
  }
  return peaks;
}

// find_peaks as the Ceres strategies were tuned with: V by direct evaluation, peaks refined
// by golden-section search. Kept for them so that their results stay as they were (they
// depend on rounding: a trajectory of hundreds of Ceres steps amplifies it).
std::vector<Peak> find_peaks_golden(const std::vector<double>& t, const std::vector<double>& a,
                             const ModeConstraint& c, std::uint64_t* work = nullptr) {
  std::vector<Peak> peaks;
  const double lo = c.frequency_lo_rad_s;
  const double hi = c.frequency_hi_rad_s;
  const int m = kFineFactor * (c.frequency_samples - 1) + 1;
  const double h = (hi - lo) / (m - 1);
  std::vector<double> v(static_cast<std::size_t>(m));
  // Work of one direct evaluation of V.
  const std::uint64_t per_vibration = 3 * kTranscendentalWork * t.size();
  for (double zeta : damping_grid(c)) {
    for (int j = 0; j < m; ++j) {
      v[static_cast<std::size_t>(j)] = vibration(t, a, lo + h * j, zeta);
    }
    if (work) *work += per_vibration * static_cast<std::uint64_t>(m);
    for (int j = 0; j < m; ++j) {
      const auto k = static_cast<std::size_t>(j);
      if (!is_scan_peak(v, k)) continue;
      if (j == 0 || j == m - 1) {
        peaks.push_back({lo + h * j, zeta, v[k]});
        continue;
      }
      // Golden-section search for the maximum on [ω_{j-1}, ω_{j+1}].
      double x0 = lo + h * (j - 1);
      double x3 = lo + h * (j + 1);
      const double r = (std::sqrt(5.0) - 1.0) / 2.0;
      double x1 = x3 - r * (x3 - x0);
      double x2 = x0 + r * (x3 - x0);
      double f1 = vibration(t, a, x1, zeta);
      double f2 = vibration(t, a, x2, zeta);
      for (int it = 0; it < 60 && (x3 - x0) > 1e-13 * hi; ++it) {
        if (work) *work += per_vibration;
        if (f1 < f2) {
          x0 = x1;
          x1 = x2;
          f1 = f2;
          x2 = x0 + r * (x3 - x0);
          f2 = vibration(t, a, x2, zeta);
        } else {
          x3 = x2;
          x2 = x1;
          f2 = f1;
          x1 = x3 - r * (x3 - x0);
          f1 = vibration(t, a, x1, zeta);
        }
      }
      const double x = f1 > f2 ? x1 : x2;
      peaks.push_back({x, zeta, std::max({f1, f2, v[k]})});
    }
  }
  return peaks;
}

// Relative excess (V² - V_tol²) / (2 V_tol²), the unit of the (c) constraints.
double excess(double v, double tol) { return (v * v - tol * tol) / (2.0 * tol * tol); }

int required_impulses(const NumericalDesignOptions& o) {
  int n = 1;
  for (const ModeConstraint& c : o.constraints) {
    n += c.type == ConstraintType::kSpecifiedInsensitivity ? 1 : std::max(c.derivative_order, 0) + 1;
  }
  return n;
}

class Designer {
 public:
  explicit Designer(const NumericalDesignOptions& o) : o_(o) {
    t_ref_s_ = 0.0;
    for (const ModeConstraint& c : o_.constraints) {
      const double wd = c.type == ConstraintType::kSpecifiedInsensitivity
                            ? c.frequency_lo_rad_s *
                                  std::sqrt(1.0 - damping_hi(c) * damping_hi(c))
                            : c.mode.damped_frequency_rad_s();
      t_ref_s_ = std::max(t_ref_s_, 2.0 * std::numbers::pi / wd);
      if (c.type == ConstraintType::kSpecifiedInsensitivity) {
        for (double zeta : damping_grid(c)) {
          for (int j = 0; j < c.frequency_samples; ++j) {
            const double w = c.frequency_lo_rad_s + (c.frequency_hi_rad_s - c.frequency_lo_rad_s) *
                                                        static_cast<double>(j) /
                                                        (c.frequency_samples - 1);
            base_spec_.samples.push_back(
                {w, zeta, c.vibration_tolerance * (1.0 - kDesignMargin)});
          }
        }
      } else {
        base_spec_.blocks.push_back(
            {c.mode.natural_frequency_rad_s, c.mode.damping_ratio, c.derivative_order,
             c.type == ConstraintType::kZeroVibrationDerivatives});
      }
      // Expected duration: ZV-D^p's (p + 1) half periods for (a), (b); for (c) about what the
      // ZV-D^n and EI family need for the band's width w = (ω_hi - ω_lo) / ω_m at 5 %
      // (ZVD: w 0.29 in 1 period, EI 0.40 in 1, 2-hump EI 0.73 in 1.5): (0.5 + 1.25 w) periods.
      const double period = 2.0 * std::numbers::pi / c.mode.natural_frequency_rad_s;
      if (c.type == ConstraintType::kSpecifiedInsensitivity) {
        const double width =
            (c.frequency_hi_rad_s - c.frequency_lo_rad_s) / c.mode.natural_frequency_rad_s;
        band_span_s_ += (0.5 + 1.25 * width) * period;
      } else {
        derivative_span_s_ += 0.5 * (c.derivative_order + 1.0) * period;
      }
    }
  }

  NumericalDesignSummary run() {
    NumericalDesignSummary out;
    const int n_min = std::max(2, required_impulses(o_));
    std::vector<int> counts;
    if (o_.impulse_count) {
      counts.push_back(*o_.impulse_count);
    } else {
      for (int n = n_min; n <= std::max(n_min, o_.max_impulses); ++n) counts.push_back(n);
    }

    Candidate best;
    int best_n = counts.front();
    // The impulse counts in turn, until one more impulse shortens the sweep's own best by less
    // than 1 % (the given starts' result does not stop it).
    auto sweep = [&](auto&& solve) {
      Candidate own;
      for (int n : counts) {
        if (!(best.delta.empty() && own.delta.empty()) && expired()) break;
        Candidate c = solve(n);
        if (c.feasible && own.feasible && c.duration > 0.99 * own.duration) break;
        if (better(c, own)) own = c;
        if (better(c, best)) {
          best = std::move(c);
          best_n = n;
        }
      }
    };
    // (c) blocks, positive amplitudes: SQP, fast and converged to the local optimum; first
    // from the given starts. Without a feasible result (or for other problems) the Ceres
    // strategies below.
    if (sqp_applies()) {
      for (const Shaper& g : o_.initial_guesses) {
        if (!best.delta.empty() && expired()) break;
        if (g.size() < 2 || g.size() > static_cast<std::size_t>(kMaxImpulses)) continue;
        const int n = static_cast<int>(g.size());
        Candidate start;
        for (std::size_t i = 0; i < g.size(); ++i) {
          start.amps.push_back(g.impulses()[i].amplitude);
          if (i > 0) {
            start.delta.push_back((g.impulses()[i].time_s - g.impulses()[i - 1].time_s) / t_ref_s_);
          }
        }
        Candidate c = solve_band_sqp_from(n, std::move(start), best);
        ++starts_;
        if (better(c, best)) {
          best = std::move(c);
          best_n = n;
        }
      }
      if (!(o_.initial_guesses_suffice && best.feasible)) sweep([&](int n) { return solve_band_sqp_starts(n); });
    }
    if (!best.feasible && !expired()) {
      sweep([&](int n) { return has_insensitivity() ? solve_band(n) : solve_count(n); });
    }
    out.impulse_count = best_n;
    finish(best, &out);
    out.deadline_reached = expired_;
    return out;
  }

 private:
  // True once options.deadline has passed (and from then on): the loops stop at their next
  // check and the best result so far is returned.
  bool expired() const {
    if (!expired_ && o_.deadline && std::chrono::steady_clock::now() >= *o_.deadline) expired_ = true;
    if (!expired_ && o_.cpu_time_budget_s && thread_cpu_s() - cpu_start_s_ >= *o_.cpu_time_budget_s)
      expired_ = true;
    if (!expired_ && o_.work_budget && work_ >= *o_.work_budget) expired_ = true;
    return expired_;
  }

  static bool better(const Candidate& a, const Candidate& b) {
    if (a.feasible != b.feasible) return a.feasible;
    if (a.feasible) return a.duration < b.duration;
    return a.violation < b.violation;
  }

  // (a), (b) and (d) only: the best of the starts for n impulses. With the fewest impulses
  // the constraints need, the equations are as many as the unknowns and their solutions are
  // isolated points: each start is solved for feasibility alone and the shortest solution
  // wins (the ALM is the fallback). With more impulses the solutions form a family and the
  // duration is minimised over it by the ALM.
  Candidate solve_count(int n) {
    Candidate best;
    const bool square = n == std::max(2, required_impulses(o_));
    if (square) {
      const double unbounded = std::numeric_limits<double>::max();
      for (int s = 0; s < o_.num_starts; ++s) {
        if (s > 0 && expired()) break;
        Candidate c = solve_feasibility(base_spec_, n, unbounded, starting_guess(n, s));
        ++starts_;
        if (better(c, best)) best = std::move(c);
      }
      if (best.feasible) return best;
    }
    for (int s = 0; s < o_.num_starts; ++s) {
      if (s > 0 && expired()) break;
      Candidate c = run_alm(base_spec_, n, starting_guess(n, s));
      ++starts_;
      if (better(c, best)) best = std::move(c);
    }
    return best;
  }

  // With (c) blocks: the shortest duration D at which the feasibility problem (all
  // constraints, t_N = D) is solved, by bisection. A first feasible D is sought upwards from
  // the expected duration with every start; then D is bisected down, each trial warm-started
  // from the shortest feasible solution so far. The samples grow with the peaks found
  // between them (exchange method) and are kept across trials.
  // SQP (solve_band_sqp) covers designs of (c) blocks alone with positive amplitudes; from
  // the sign-alternating starts of negative-amplitude designs it tends to the positive
  // solution, longer than the bisection's.
  // (a)/(b) blocks beside them (the seed's flatness (27) at an estimate) are linearised
  // equalities of the same QPs.
  bool sqp_applies() const { return has_insensitivity() && o_.amplitude_lower_bound == 0.0; }

  // The (a)/(b) equalities at y (without the sum of amplitudes, which the SQP keeps apart) and,
  // when rows is given, their Jacobian over (gaps, amplitudes) by central differences: the
  // residuals are sums of n smooth terms, so the 4n - 2 evaluations cost little beside the
  // peaks' gradients, and the differences' error (about h² of the terms' curvature, 1e-12)
  // is far below the steps the SQP takes.
  void block_equalities(const Candidate& y, Eigen::VectorXd* values, Eigen::MatrixXd* rows) const {
    const std::size_t ne = base_spec_.equality_count() - 1;
    values->resize(static_cast<Eigen::Index>(ne));
    if (ne == 0) {
      if (rows) rows->resize(0, static_cast<Eigen::Index>(y.delta.size() + y.amps.size()));
      return;
    }
    ConstraintSpec spec;
    spec.blocks = base_spec_.blocks;
    const int n = static_cast<int>(y.amps.size());
    std::vector<double> eq(ne + 1);
    auto eval = [&](const std::vector<double>& delta, const std::vector<double>& amps) {
      const std::vector<double> t = times_from(delta, t_ref_s_);
      internal::evaluate_constraints<double>(spec, t.data(), amps.data(), n, eq.data(), nullptr, false);
      work_ += static_cast<std::uint64_t>(n) * (ne + 1) * kTranscendentalWork;
    };
    eval(y.delta, y.amps);
    for (std::size_t j = 0; j < ne; ++j) (*values)[static_cast<Eigen::Index>(j)] = eq[j + 1];
    if (!rows) return;
    const auto m = static_cast<Eigen::Index>(y.delta.size() + y.amps.size());
    rows->resize(static_cast<Eigen::Index>(ne), m);
    constexpr double kStep = 1e-6;
    std::vector<double> plus(ne);
    Candidate z = y;
    for (Eigen::Index col = 0; col < m; ++col) {
      const bool gap = col < static_cast<Eigen::Index>(y.delta.size());
      double& v = gap ? z.delta[static_cast<std::size_t>(col)]
                      : z.amps[static_cast<std::size_t>(col) - y.delta.size()];
      const double v0 = v;
      v = v0 + kStep;
      eval(z.delta, z.amps);
      for (std::size_t j = 0; j < ne; ++j) plus[j] = eq[j + 1];
      v = v0 - kStep;
      eval(z.delta, z.amps);
      for (std::size_t j = 0; j < ne; ++j) {
        (*rows)(static_cast<Eigen::Index>(j), col) = (plus[j] - eq[j + 1]) / (2.0 * kStep);
      }
      v = v0;
    }
  }

  // The shortest of solve_band_sqp from each start.
  Candidate solve_band_sqp_starts(int n) {
    Candidate best;
    for (int s = 0; s < o_.num_starts; ++s) {
      if (s > 0 && expired()) break;
      Candidate c = solve_band_sqp_from(n, starting_guess(n, s), best);
      ++starts_;
      if (better(c, best)) best = std::move(c);
    }
    return best;
  }

  // solve_band_sqp from x, and a result a hair outside the feasible set polished, unless even
  // feasible it would not beat `best`.
  Candidate solve_band_sqp_from(int n, Candidate x, const Candidate& best) {
    Candidate c = solve_band_sqp(n, std::move(x));
    // Stopped outside the feasible set: once more from there with a fresh curvature model
    // (the BFGS model of the first run often no longer describes where it stopped).
    if (!c.feasible && c.violation < kSqpRestartViolation && !expired()) {
      Candidate r = solve_band_sqp(n, c);
      if (better(r, c)) c = std::move(r);
    }
    // (Not when it would not be the shortest even if it became feasible where it is.)
    const bool could_win =
        !best.feasible || c.duration < best.duration * (1.0 - 10.0 * kDurationResolution);
    if (!c.feasible && could_win && c.violation < kSqpPolishViolation && !expired()) {
      // The SQP stalled a hair outside the feasible set (its last steps too short to close
      // the gap to constraint_tolerance): the fixed-duration feasibility solve from there,
      // at its duration and then a little longer, is a few iterations where the bisection
      // from scratch costs a hundred times more.
      for (double stretch : {1.0, 1.0 + 10.0 * kDurationResolution}) {
        ConstraintSpec spec = base_spec_;
        Candidate p = feasible_at(&spec, n, c.duration * stretch, c);
        if (p.feasible) {
          c = std::move(p);
          break;
        }
        if (expired()) break;
      }
    }
    return c;
  }

  // The peaks of V over every (c) band for impulses at t with amplitudes a, as samples at the
  // design tolerance; returns the largest excess (or -inf without peaks).
  // `capped`: a trial point's, its peak search stopped past the work budget.
  double band_peaks(const std::vector<double>& t, const std::vector<double>& a,
                    std::vector<InsensitivitySample>* out, bool capped = false) const {
    out->clear();
    double worst = -std::numeric_limits<double>::infinity();
    for (const ModeConstraint& c : o_.constraints) {
      if (c.type != ConstraintType::kSpecifiedInsensitivity) continue;
      const double tol = c.vibration_tolerance * (1.0 - kDesignMargin);
      bool cut = false;
      const std::uint64_t limit = capped && o_.work_budget ? *o_.work_budget : std::numeric_limits<std::uint64_t>::max();
      for (const Peak& p : find_peaks(t, a, c, &work_, limit, &cut)) {
        out->push_back({p.omega, p.zeta, tol});
        worst = std::max(worst, excess(p.value, tol));
      }
      // Past the budget: the point counts as infeasible (a trial refused, a run stopped).
      if (cut) {
        expired_ = true;
        return std::numeric_limits<double>::infinity();
      }
    }
    return worst;
  }

  // (c) blocks only: a local minimum of t_N subject to V <= V_tol at every peak of V over
  // the bands and sum A = 1, by SQP. Each step solves the QP of the linearised peaks (moved
  // with the iterate: an exchange method, one peak per local maximum of V), bounds and sum,
  // with an elastic slack for infeasible starts, on a damped-BFGS model of the Lagrangian's
  // Hessian; an L1 merit function over the band's peaks decides the step length.
  Candidate solve_band_sqp(int n, Candidate x) {
    const auto nn = static_cast<std::size_t>(n);
    const Eigen::Index m = 2 * n - 1;  // gaps, amplitudes
    const Eigen::Index mv = m + 1;      // and the elastic slack
    const double max_gap = 4.0 * std::max(1.0, expected_span_s(n) / t_ref_s_) + 1.0;
    constexpr double kElasticPenalty = 1e3;
    const auto ne = static_cast<Eigen::Index>(base_spec_.equality_count() - 1);
    Eigen::MatrixXd hess = Eigen::MatrixXd::Identity(mv, mv);
    hess.topLeftCorner(m, m) *= kSqpInitialCurvature;
    double rho = 1.0;
    std::vector<InsensitivitySample> peaks;
    std::vector<InsensitivitySample> trial_peaks;
    std::array<double, kMaxImpulses> gd;
    std::array<double, kMaxImpulses> ga;

    auto sum_error = [&](const Candidate& y) {
      return std::accumulate(y.amps.begin(), y.amps.end(), 0.0) - 1.0;
    };
    // `trial`: a line search's point, its peak search bounded by the budget (the start's is
    // not: a feasible start is kept however little budget is left).
    auto merit = [&](const Candidate& y, std::vector<InsensitivitySample>* pk, double* viol, bool trial) {
      const std::vector<double> t = times_from(y.delta, t_ref_s_);
      *viol = std::max({0.0, band_peaks(t, y.amps, pk, trial), std::abs(sum_error(y))});
      if (ne > 0) {
        Eigen::VectorXd e;
        block_equalities(y, &e, nullptr);
        *viol = std::max(*viol, e.lpNorm<Eigen::Infinity>());
      }
      return t.back() / t_ref_s_ + rho * *viol;
    };
    // The gradient of every sample's excess at y, as rows (gaps, amplitudes).
    auto gradients = [&](const Candidate& y, const std::vector<InsensitivitySample>& pk,
                         Eigen::MatrixXd* rows, Eigen::VectorXd* values) {
      const std::vector<double> t = times_from(y.delta, t_ref_s_);
      rows->resize(static_cast<Eigen::Index>(pk.size()), m);
      values->resize(static_cast<Eigen::Index>(pk.size()));
      for (std::size_t j = 0; j < pk.size(); ++j) {
        const auto r = static_cast<Eigen::Index>(j);
        (*values)[r] = internal::sample_excess_gradient(pk[j], t.data(), y.amps.data(), n,
                                                        t_ref_s_, gd.data(), ga.data());
        for (std::size_t k = 0; k + 1 < nn; ++k) (*rows)(r, static_cast<Eigen::Index>(k)) = gd[k];
        for (std::size_t i = 0; i < nn; ++i) {
          (*rows)(r, static_cast<Eigen::Index>(nn - 1 + i)) = ga[i];
        }
      }
    };

    double viol = 0.0;
    double phi = merit(x, &peaks, &viol, false);
    Eigen::MatrixXd grad;
    Eigen::VectorXd value;
    int short_steps = 0;
    int restorations = 0;
    // The shortest feasible iterate: what a run cut by the budget, or one that wanders out of
    // the feasible set and stalls there, returns (from a feasible start, never worse than it).
    std::optional<Candidate> best_feasible;
    auto keep_if_feasible = [&](const Candidate& y, double y_viol) {
      if (y_viol <= o_.constraint_tolerance && (!best_feasible || t_ref_span(y) < best_feasible->duration)) {
        best_feasible = y;
        best_feasible->duration = t_ref_span(y);
        best_feasible->violation = y_viol;
      }
    };
    keep_if_feasible(x, viol);
    for (int it = 0; it < kMaxSqpIterations; ++it) {
      if (it > 0 && expired()) break;
      ++iterations_;
      gradients(x, peaks, &grad, &value);
      Eigen::VectorXd eq_value;
      Eigen::MatrixXd eq_grad;
      block_equalities(x, &eq_value, &eq_grad);
      const Eigen::Index np = grad.rows();
      work_ += static_cast<std::uint64_t>(np) * 3 * kTranscendentalWork * nn * 2;
      const bool upper = std::isfinite(o_.amplitude_upper_bound);
      const Eigen::Index rows = np + 2 * ne + 2 + 2 * (n - 1) + (upper ? 2 : 1) * n + 1;
      Eigen::MatrixXd cm = Eigen::MatrixXd::Zero(rows, mv);
      Eigen::VectorXd d = Eigen::VectorXd::Zero(rows);
      Eigen::Index r = 0;
      // g + ∇g p <= σ, each row scaled to a unit gradient (the excess's gradient is of order
      // 1 / V_tol²: unscaled, the least-distance problem loses digits).
      Eigen::VectorXd row_scale(np);
      for (Eigen::Index j = 0; j < np; ++j, ++r) {
        row_scale[j] = 1.0 / std::max(grad.row(j).norm(), 1e-300);
        cm.row(r).head(m) = row_scale[j] * grad.row(j);
        cm(r, m) = -1.0;
        d[r] = -row_scale[j] * value[j];
      }
      // |e + ∇e p| <= σ for each (a)/(b) equality, as two scaled rows.
      Eigen::VectorXd eq_scale(ne);
      for (Eigen::Index j = 0; j < ne; ++j) {
        eq_scale[j] = 1.0 / std::max(eq_grad.row(j).norm(), 1e-300);
        for (double sign : {1.0, -1.0}) {
          cm.row(r).head(m) = sign * eq_scale[j] * eq_grad.row(j);
          cm(r, m) = -1.0;
          d[r++] = -sign * eq_scale[j] * eq_value[j];
        }
      }
      // sum - 1 + Σ p_A = 0 as two inequalities (no slack: the starts meet it and the steps
      // keep it).
      const double se = sum_error(x);
      for (double sign : {1.0, -1.0}) {
        for (Eigen::Index i = 0; i < n; ++i) cm(r, n - 1 + i) = sign;
        d[r++] = -sign * se;
      }
      for (std::size_t k = 0; k + 1 < nn; ++k) {  // 0 <= δ + p <= max_gap
        const auto col = static_cast<Eigen::Index>(k);
        cm(r, col) = -1.0;
        d[r++] = x.delta[k];
        cm(r, col) = 1.0;
        d[r++] = max_gap - x.delta[k];
      }
      for (std::size_t i = 0; i < nn; ++i) {  // lb <= A + p <= ub
        const auto col = static_cast<Eigen::Index>(nn - 1 + i);
        cm(r, col) = -1.0;
        d[r++] = x.amps[i] - o_.amplitude_lower_bound;
        if (upper) {
          cm(r, col) = 1.0;
          d[r++] = o_.amplitude_upper_bound - x.amps[i];
        }
      }
      cm(r, m) = -1.0;  // σ >= 0
      d[r++] = 0.0;
      Eigen::VectorXd c = Eigen::VectorXd::Zero(mv);
      c.head(n - 1).setOnes();
      c[m] = kElasticPenalty;
      work_ += static_cast<std::uint64_t>(rows * mv * mv);  // the QP's active-set steps
      const internal::QpResult qp = internal::solve_small_qp(hess, c, cm, d);
      if (!qp.ok) break;
      const Eigen::VectorXd step = qp.p.head(m);
      if (step.lpNorm<Eigen::Infinity>() <= 1e-13) break;
      // The multipliers of the unscaled constraints.
      Eigen::VectorXd lambda_peaks = qp.lambda.head(np).cwiseProduct(row_scale);
      Eigen::VectorXd lambda_eq(ne);
      for (Eigen::Index j = 0; j < ne; ++j) {
        lambda_eq[j] = (qp.lambda[np + 2 * j] - qp.lambda[np + 2 * j + 1]) * eq_scale[j];
      }
      const Eigen::Index sum_row = np + 2 * ne;
      double multipliers = lambda_peaks.sum() + lambda_eq.lpNorm<1>() +
                           std::abs(qp.lambda[sum_row] - qp.lambda[sum_row + 1]);
      // Powell's penalty update: above the multipliers, lowered when they fall (a penalty
      // stuck high after an infeasible start would make the line search crawl along the
      // constraints).
      rho = std::max(1.1 * multipliers + 1e-3, 0.5 * (rho + 1.1 * multipliers));
      phi = t_ref_span(x) + rho * viol;
      const double slope = c.head(m).dot(step) - rho * viol;
      Candidate y;
      double alpha = 1.0;
      double y_viol = 0.0;
      bool accepted = false;
      // The budget is checked at each trial point too (where the SQP crawls outside the
      // feasible set a line search of many impulses cost up to 0.5 M units past it): cut, the
      // step is refused and the run returns its best feasible iterate.
      for (int ls = 0; ls < 30 && !(ls > 0 && expired()); ++ls, alpha *= 0.5) {
        y = x;
        for (std::size_t k = 0; k + 1 < nn; ++k) {
          y.delta[k] = std::clamp(x.delta[k] + alpha * step[static_cast<Eigen::Index>(k)], 0.0,
                                  max_gap);
        }
        for (std::size_t i = 0; i < nn; ++i) {
          y.amps[i] = std::clamp(x.amps[i] + alpha * step[static_cast<Eigen::Index>(nn - 1 + i)],
                                 o_.amplitude_lower_bound, o_.amplitude_upper_bound);
        }
        const double phi_y = merit(y, &trial_peaks, &y_viol, true);
        if (phi_y <= phi + 1e-4 * alpha * std::min(slope, 0.0)) {
          accepted = true;
          break;
        }
      }
      if (!accepted && viol > o_.constraint_tolerance && !expired()) {
        // The merit refuses every step along the QP's direction (near the boundary the
        // duration's gain is undone by the curvature of V: Maratos' effect). A restoration
        // step instead: the least change (in the model's metric) that meets the linearised
        // constraints, kept when it at least halves the violation; then on from there.
        Eigen::VectorXd c0 = Eigen::VectorXd::Zero(mv);
        c0[m] = kElasticPenalty;
        work_ += static_cast<std::uint64_t>(rows * mv * mv);
        const internal::QpResult rq = internal::solve_small_qp(hess, c0, cm, d);
        if (rq.ok) {
          double beta = 1.0;
          for (int ls = 0; ls < 4 && !accepted && !(ls > 0 && expired()); ++ls, beta *= 0.5) {
            y = x;
            for (std::size_t k = 0; k + 1 < nn; ++k) {
              y.delta[k] = std::clamp(x.delta[k] + beta * rq.p[static_cast<Eigen::Index>(k)], 0.0, max_gap);
            }
            for (std::size_t i = 0; i < nn; ++i) {
              y.amps[i] = std::clamp(x.amps[i] + beta * rq.p[static_cast<Eigen::Index>(nn - 1 + i)],
                                     o_.amplitude_lower_bound, o_.amplitude_upper_bound);
            }
            merit(y, &trial_peaks, &y_viol, true);
            accepted = y_viol <= 0.5 * viol;
          }
        }
        if (accepted) {
          keep_if_feasible(y, y_viol);
          x = std::move(y);
          peaks.swap(trial_peaks);
          viol = y_viol;
          phi = t_ref_span(x) + rho * viol;
          ++restorations;
          if (restorations > kSqpMaxRestorations) break;
          continue;
        }
      }
      if (!accepted) break;
      // Converged: feasible well inside the tolerance and the step at rounding level (the
      // line search then only chases rounding noise in the peaks).
      const bool settled = y_viol <= 0.5 * o_.constraint_tolerance;
      if (settled && (step.lpNorm<Eigen::Infinity>() <= kSqpStepTolerance ||
                      std::abs(t_ref_span(y) - t_ref_span(x)) <= 1e-13 * t_ref_span(x))) {
        x = std::move(y);
        viol = y_viol;
        break;
      }
      // Damped BFGS on the Lagrangian's gradient change at the peaks the QP used.
      Eigen::MatrixXd grad_y;
      Eigen::VectorXd value_y;
      gradients(y, peaks, &grad_y, &value_y);
      Eigen::VectorXd sv(m);
      for (std::size_t k = 0; k + 1 < nn; ++k) {
        sv[static_cast<Eigen::Index>(k)] = y.delta[k] - x.delta[k];
      }
      for (std::size_t i = 0; i < nn; ++i) {
        sv[static_cast<Eigen::Index>(nn - 1 + i)] = y.amps[i] - x.amps[i];
      }
      Eigen::VectorXd yv = (grad_y - grad).transpose() * lambda_peaks;
      if (ne > 0) {
        Eigen::VectorXd eq_value_y;
        Eigen::MatrixXd eq_grad_y;
        block_equalities(y, &eq_value_y, &eq_grad_y);
        yv += (eq_grad_y - eq_grad).transpose() * lambda_eq;
      }
      Eigen::MatrixXd bk = hess.topLeftCorner(m, m);
      const Eigen::VectorXd bs = bk * sv;
      const double sbs = sv.dot(bs);
      if (sbs > 1e-300) {
        double sy = sv.dot(yv);
        if (sy < 0.2 * sbs) {
          const double theta = 0.8 * sbs / (sbs - sy);
          yv = theta * yv + (1.0 - theta) * bs;
          sy = sv.dot(yv);
        }
        bk += yv * yv.transpose() / sy - bs * bs.transpose() / sbs;
        hess.topLeftCorner(m, m) = bk;
      }
      keep_if_feasible(y, y_viol);
      x = std::move(y);
      peaks.swap(trial_peaks);
      viol = y_viol;
      // Stalled: only tiny steps accepted (at a point the QP model no longer describes).
      short_steps = alpha < 1e-3 ? short_steps + 1 : 0;
      if (short_steps >= kSqpMaxShortSteps) break;
    }
    ++outer_iterations_;
    if (viol > o_.constraint_tolerance && best_feasible) {
      x = *best_feasible;
      viol = best_feasible->violation;
    }
    x.duration = t_ref_span(x);
    x.violation = viol;
    x.feasible = viol <= o_.constraint_tolerance;
    return x;
  }

  double t_ref_span(const Candidate& x) const {
    return std::accumulate(x.delta.begin(), x.delta.end(), 0.0);
  }

  Candidate solve_band(int n) {
    ConstraintSpec spec = base_spec_;
    Candidate best;  // feasible, or the least violating
    double d = expected_span_s(n) / t_ref_s_;
    for (int k = 0; k < 8 && !best.feasible && !(k > 0 && expired()); ++k, d *= 1.25) {
      for (int s = 0; s < o_.num_starts; ++s) {
        if (s > 0 && expired()) break;
        Candidate start = starting_guess(n, s);
        const double span = std::accumulate(start.delta.begin(), start.delta.end(), 0.0);
        for (double& g : start.delta) g *= d / span * (start_scale(s));
        Candidate c = feasible_at(&spec, n, d, std::move(start));
        ++starts_;
        if (better(c, best)) best = std::move(c);
        if (best.feasible) break;
      }
    }
    if (!best.feasible) return best;
    double hi = best.duration;
    double lo = 0.7 * hi;
    for (int it = 0; it < 40 && hi - lo > kDurationResolution * hi && !expired(); ++it) {
      const double mid = 0.5 * (lo + hi);
      Candidate c = feasible_at(&spec, n, mid, best);
      for (int s = 0; s < std::min(o_.num_starts, 1) && !c.feasible; ++s) {
        c = feasible_at(&spec, n, mid, starting_guess(n, s));
        ++starts_;
      }
      if (c.feasible) {
        hi = std::min(mid, c.duration);
        best = std::move(c);
      } else {
        lo = mid;
      }
    }
    // Polish: a local minimisation of the duration from the bisection's answer, which can
    // slip along the narrow feasible set where the fixed-duration solves could not.
    for (int round = 0; round < kMaxPolishRounds && !expired(); ++round) {
      Candidate polished = run_alm(spec, n, best);
      if (!polished.feasible || polished.duration >= best.duration) break;
      const double shorter = polished.duration;
      Candidate checked = feasible_at(&spec, n, shorter, std::move(polished));
      if (!checked.feasible || checked.duration >= best.duration) break;
      best = std::move(checked);
    }
    return best;
  }

  // Solves the feasibility problem at duration d from x (rescaled to d), adding the peaks of
  // V between the samples of `spec` until none exceeds its tolerance.
  Candidate feasible_at(ConstraintSpec* spec, int n, double d, Candidate x) {
    const double span = std::accumulate(x.delta.begin(), x.delta.end(), 0.0);
    if (span > d) {
      for (double& g : x.delta) g *= d / span;
    }
    for (int round = 0; round < kMaxExchanges; ++round) {
      if (round > 0 && expired()) break;
      x = solve_feasibility(*spec, n, d, std::move(x));
      if (!x.feasible) return x;
      const std::vector<double> t = times_from(x.delta, t_ref_s_);
      bool added_violating = false;
      for (const ModeConstraint& c : o_.constraints) {
        if (c.type != ConstraintType::kSpecifiedInsensitivity) continue;
        const double tol = c.vibration_tolerance * (1.0 - kDesignMargin);
        for (const Peak& p : find_peaks_golden(t, x.amps, c, &work_)) {
          const double g = excess(p.value, tol);
          if (g < -1e-2) continue;  // far from active: no need to watch it
          const bool known = std::any_of(
              spec->samples.begin(), spec->samples.end(), [&](const InsensitivitySample& q) {
                return q.zeta == p.zeta && std::abs(q.omega - p.omega) <= 1e-9 * p.omega;
              });
          if (known) continue;
          spec->samples.push_back({p.omega, p.zeta, tol});
          if (g > o_.constraint_tolerance) added_violating = true;
        }
      }
      if (!added_violating) return x;
    }
    x.feasible = false;
    return x;
  }

  Candidate solve_feasibility(const ConstraintSpec& spec, int n, double d, Candidate x) {
    const std::size_t neq = spec.equality_count();
    const std::size_t nin = spec.inequality_count();
    ceres::Problem problem;
    auto* cost = new ceres::DynamicAutoDiffCostFunction<FeasibilityResidual, kJetStride>(
        new FeasibilityResidual(&spec, n, t_ref_s_, d));
    cost->AddParameterBlock(n - 1);
    cost->AddParameterBlock(n);
    cost->SetNumResiduals(static_cast<int>(1 + neq + nin));
    problem.AddResidualBlock(cost, nullptr, x.delta.data(), x.amps.data());
    set_bounds(&problem, n, &x);
    ceres::Solver::Summary summary;
    ceres::Solver::Options so = solver_options();
    // A feasible problem drives the cost to zero, fast; an infeasible one stalls at a positive
    // cost. A loose relative function tolerance stops the latter early and not the former.
    so.function_tolerance = kFeasibilityFunctionTolerance;
    limit_iterations(&so, spec, n);
    ceres::Solve(so, &problem, &summary);
    iterations_ += summary.num_successful_steps + summary.num_unsuccessful_steps;
    ++outer_iterations_;
    count_ceres_work(summary, spec, n);
    const std::vector<double> t = times_from(x.delta, t_ref_s_);
    std::vector<double> eq(neq);
    std::vector<double> in(nin);
    internal::evaluate_constraints(spec, t.data(), x.amps.data(), n, eq.data(), in.data());
    x.duration = t.back() / t_ref_s_;
    x.violation = std::max(max_violation(eq, in), x.duration - d);
    x.feasible = x.violation <= o_.constraint_tolerance;
    return x;
  }

  void set_bounds(ceres::Problem* problem, int n, Candidate* x) const {
    const double max_gap = 4.0 * std::max(1.0, expected_span_s(n) / t_ref_s_) + 1.0;
    for (int i = 0; i < n - 1; ++i) {
      problem->SetParameterLowerBound(x->delta.data(), i, 0.0);
      problem->SetParameterUpperBound(x->delta.data(), i, max_gap);
    }
    for (int i = 0; i < n; ++i) {
      problem->SetParameterLowerBound(x->amps.data(), i, o_.amplitude_lower_bound);
      if (std::isfinite(o_.amplitude_upper_bound)) {
        problem->SetParameterUpperBound(x->amps.data(), i, o_.amplitude_upper_bound);
      }
    }
  }

  // Work of one evaluation of a residual block over `spec` with n impulses: 3 units a term, in
  // Jets of dimension 2n - 1 for a Jacobian (measured with bench_shortest_design: at this weight
  // the Ceres strategies and SQP do the same work per CPU second, within 30 %).
  static std::uint64_t ceres_evaluation_work(const ConstraintSpec& spec, int n, bool jacobian) {
    const auto terms = static_cast<std::uint64_t>(spec.equality_count() + spec.inequality_count()) *
                       static_cast<std::uint64_t>(n);
    return terms * 3 * (jacobian ? static_cast<std::uint64_t>(2 * n) : 1);
  }
  void count_ceres_work(const ceres::Solver::Summary& summary, const ConstraintSpec& spec, int n) {
    work_ += static_cast<std::uint64_t>(std::max(summary.num_residual_evaluations, 0)) *
                 ceres_evaluation_work(spec, n, false) +
             static_cast<std::uint64_t>(std::max(summary.num_jacobian_evaluations, 0)) *
                 ceres_evaluation_work(spec, n, true);
  }
  // Ceres' iteration limit within what is left of the work budget (an iteration costs about
  // a Jacobian and a residual evaluation).
  void limit_iterations(ceres::Solver::Options* so, const ConstraintSpec& spec, int n) const {
    if (!o_.work_budget) return;
    const std::uint64_t left = *o_.work_budget > work_ ? *o_.work_budget - work_ : 0;
    const std::uint64_t per = ceres_evaluation_work(spec, n, true) + ceres_evaluation_work(spec, n, false);
    so->max_num_iterations = static_cast<int>(
        std::clamp<std::uint64_t>(left / std::max<std::uint64_t>(per, 1), 1,
                                  static_cast<std::uint64_t>(o_.max_solver_iterations)));
  }

  ceres::Solver::Options solver_options() const {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = o_.max_solver_iterations;
    so.function_tolerance = 1e-15;
    so.gradient_tolerance = 1e-16;
    so.parameter_tolerance = 1e-14;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    so.num_threads = 1;
    double left = std::numeric_limits<double>::infinity();
    if (o_.deadline) {
      left = std::chrono::duration<double>(*o_.deadline - std::chrono::steady_clock::now()).count();
    }
    if (o_.cpu_time_budget_s) left = std::min(left, *o_.cpu_time_budget_s - (thread_cpu_s() - cpu_start_s_));
    if (std::isfinite(left)) so.max_solver_time_in_seconds = std::max(left, 1e-4);
    return so;
  }

  bool has_insensitivity() const { return !base_spec_.samples.empty(); }

  // The scale start s applies to the expected duration.
  double start_scale(int s) const {
    const auto idx = static_cast<std::size_t>(s);
    return o_.amplitude_lower_bound < 0.0 ? kStartScales[(idx / 2) % kStartScales.size()]
                                          : kStartScales[idx % kStartScales.size()];
  }

  // The duration the starting guesses aim at: that of the convolution of the single-block
  // answers, which bounds the optimum from above whatever the impulse count (extra impulses
  // can only shorten it).
  double expected_span_s(int /*n*/) const { return derivative_span_s_ + band_span_s_; }

  // Start s for n impulses: equally spaced times over a scaled expected duration, with
  // binomial (undamped ZV-D^n), uniform or alternating-sign amplitudes.
  Candidate starting_guess(int n, int s) const {
    const bool negative = o_.amplitude_lower_bound < 0.0;
    double span = expected_span_s(n) / t_ref_s_;
    int pattern = 0;  // 0 binomial, 1 uniform, 2 alternating
    const auto idx = static_cast<std::size_t>(s);
    if (negative) {
      // Alternate: sign-alternating on a shorter span, then binomial.
      pattern = s % 2 == 0 ? 2 : 0;
      span *= (pattern == 2 ? 0.6 : 1.0) * start_scale(s);
    } else {
      pattern = static_cast<int>((idx / kStartScales.size()) % 2);
      span *= start_scale(s);
    }
    Candidate c;
    const auto count = static_cast<std::size_t>(n);
    c.delta.assign(count - 1, span / (n - 1));
    c.amps.assign(count, 1.0 / n);
    if (pattern == 0) {
      double binom = 1.0;
      double sum = 0.0;
      for (std::size_t i = 0; i < count; ++i) {
        c.amps[i] = binom;
        sum += binom;
        binom = binom * static_cast<double>(count - 1 - i) / static_cast<double>(i + 1);
      }
      for (double& a : c.amps) a /= sum;
    } else if (pattern == 2) {
      const double mag = std::min(1.0, -o_.amplitude_lower_bound);
      double sum = 0.0;
      for (std::size_t i = 0; i < count; ++i) {
        c.amps[i] = i % 2 == 0 ? 1.0 : -mag;
        sum += c.amps[i];
      }
      // Put the remainder on the first impulse so that the sum is 1.
      c.amps[0] += 1.0 - sum;
    }
    for (double& a : c.amps) {
      a = std::clamp(a, o_.amplitude_lower_bound, o_.amplitude_upper_bound);
    }
    return c;
  }

  Candidate run_alm(const ConstraintSpec& spec, int n, Candidate x) {
    const std::size_t neq = spec.equality_count();
    const std::size_t nin = spec.inequality_count();
    AlmState state;
    state.lambda_eq.assign(neq, 0.0);
    state.lambda_in.assign(nin, 0.0);
    state.mu = kInitialPenalty;

    ceres::Problem problem;
    auto* cost = new ceres::DynamicAutoDiffCostFunction<AlmResidual, kJetStride>(
        new AlmResidual(&spec, &state, n, t_ref_s_));
    cost->AddParameterBlock(n - 1);
    cost->AddParameterBlock(n);
    cost->SetNumResiduals(static_cast<int>(1 + neq + nin));
    problem.AddResidualBlock(cost, nullptr, x.delta.data(), x.amps.data());
    set_bounds(&problem, n, &x);
    ceres::Solver::Options so = solver_options();

    std::vector<double> eq(neq);
    std::vector<double> in(nin);
    double prev_violation = std::numeric_limits<double>::infinity();
    double prev_duration = std::numeric_limits<double>::infinity();
    int stalled = 0;
    for (int outer = 0; outer < o_.max_outer_iterations; ++outer) {
      if (outer > 0 && expired()) break;
      ceres::Solver::Summary summary;
      limit_iterations(&so, spec, n);
      ceres::Solve(so, &problem, &summary);
      iterations_ += summary.num_successful_steps + summary.num_unsuccessful_steps;
      ++outer_iterations_;
      count_ceres_work(summary, spec, n);

      const std::vector<double> t = times_from(x.delta, t_ref_s_);
      internal::evaluate_constraints(spec, t.data(), x.amps.data(), n, eq.data(), in.data());
      const double violation = max_violation(eq, in);
      const double duration = t.back() / t_ref_s_;
      for (std::size_t j = 0; j < neq; ++j) state.lambda_eq[j] += state.mu * eq[j];
      for (std::size_t j = 0; j < nin; ++j) {
        state.lambda_in[j] = std::max(0.0, state.lambda_in[j] + state.mu * in[j]);
      }
      x.violation = violation;
      x.duration = duration;
      if (!std::isfinite(violation)) break;
      if (violation <= o_.constraint_tolerance &&
          std::abs(duration - prev_duration) <= 1e-9 * std::max(1.0, duration)) {
        break;
      }
      // Stuck at an infeasible stationary point of the penalty: give this start up.
      stalled = state.mu >= 1e6 && violation > 0.9 * prev_violation ? stalled + 1 : 0;
      if (stalled >= 3) break;
      if (violation > 0.25 * prev_violation) state.mu = std::min(state.mu * 10.0, 1e12);
      prev_violation = violation;
      prev_duration = duration;
    }
    x.feasible = x.violation <= o_.constraint_tolerance;
    return x;
  }

  void finish(const Candidate& best, NumericalDesignSummary* out) const {
    // Clean up: merge coincident impulses, drop zero ones, shift to t_1 = 0 (a common delay
    // leaves (a), (b) and (c) unchanged), make the sum exactly 1.
    const std::vector<double> t = times_from(best.delta, t_ref_s_);
    std::vector<Impulse> impulses;
    for (std::size_t i = 0; i < t.size(); ++i) {
      if (!impulses.empty() && t[i] - impulses.back().time_s <= 1e-9 * t_ref_s_) {
        impulses.back().amplitude += best.amps[i];
      } else {
        impulses.push_back({t[i], best.amps[i]});
      }
    }
    std::erase_if(impulses, [](const Impulse& p) { return std::abs(p.amplitude) <= 1e-10; });
    // A diverged solve (amplitudes of 1e19 whose sum no longer rounds to anything) is no
    // shaper at all: the Shaper would refuse it with "amplitudes sum to -3.2e19".
    double largest = 0.0;
    for (const Impulse& p : impulses) {
      largest = std::isfinite(p.amplitude) && std::isfinite(p.time_s)
                    ? std::max(largest, std::abs(p.amplitude))
                    : std::numeric_limits<double>::infinity();
    }
    if (!(largest <= kMaxSaneAmplitude)) {
      out->shaper = Shaper(o_.name, {{0.0, 1.0}});
      out->constraint_violation = std::numeric_limits<double>::infinity();
      out->final_residual_norm = std::numeric_limits<double>::infinity();
      out->iterations = iterations_;
      out->outer_iterations = outer_iterations_;
      out->starts = starts_;
      out->termination = DesignTermination::kNoConvergence;
      out->message = fmt::format(
          "the solver diverged (an amplitude of {:.3g}, above {:g}): no shaper; try fewer "
          "impulses or modes closer together",
          largest, kMaxSaneAmplitude);
      return;
    }
    if (impulses.empty()) impulses.push_back({0.0, 1.0});
    const double shift = impulses.front().time_s;
    double sum = 0.0;
    for (Impulse& p : impulses) {
      p.time_s -= shift;
      sum += p.amplitude;
    }
    // The sum's rounding goes to the impulse farthest from its bounds, so none is pushed past
    // one.
    std::size_t roomiest = 0;
    double room = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < impulses.size(); ++i) {
      const double r = std::min(impulses[i].amplitude - o_.amplitude_lower_bound,
                                o_.amplitude_upper_bound - impulses[i].amplitude);
      if (r > room) {
        room = r;
        roomiest = i;
      }
    }
    impulses[roomiest].amplitude += 1.0 - sum;
    impulses.front().time_s = 0.0;
    out->shaper = Shaper(o_.name, impulses);

    // Residuals of the shaper as returned, with the real tolerances (no design margin).
    std::vector<double> ts;
    std::vector<double> as;
    for (const Impulse& p : out->shaper.impulses()) {
      ts.push_back(p.time_s);
      as.push_back(p.amplitude);
    }
    ConstraintSpec spec = base_spec_;
    for (InsensitivitySample& s : spec.samples) s.tolerance /= (1.0 - kDesignMargin);
    std::vector<double> eq(spec.equality_count());
    std::vector<double> in(spec.inequality_count());
    internal::evaluate_constraints(spec, ts.data(), as.data(), static_cast<int>(ts.size()),
                                   eq.data(), in.data());
    double norm2 = 0.0;
    double worst = 0.0;
    for (double g : eq) {
      norm2 += g * g;
      worst = std::max(worst, std::abs(g));
    }
    for (double h : in) {
      norm2 += std::max(0.0, h) * std::max(0.0, h);
      worst = std::max(worst, h);
    }
    for (const ModeConstraint& c : o_.constraints) {
      if (c.type != ConstraintType::kSpecifiedInsensitivity) continue;
      for (const Peak& p : find_peaks(ts, as, c, &work_)) {
        const double h = excess(p.value, c.vibration_tolerance);
        norm2 += std::max(0.0, h) * std::max(0.0, h);
        worst = std::max(worst, h);
      }
    }
    out->final_residual_norm = std::sqrt(norm2);
    out->constraint_violation = worst;
    out->iterations = iterations_;
    out->outer_iterations = outer_iterations_;
    out->starts = starts_;
    out->work = work_;
    const bool ok = best.feasible && worst <= 100.0 * o_.constraint_tolerance;
    out->termination = ok ? DesignTermination::kConverged : DesignTermination::kNoConvergence;
    out->message =
        ok ? fmt::format("converged: {} impulses, duration {:.6g} s", out->shaper.size(),
                         out->shaper.duration_s())
           : fmt::format(
                 "no start met the constraints (largest violation {:.3g} > tolerance {:.3g}); "
                 "try more impulses, more starts or negative amplitudes",
                 worst, o_.constraint_tolerance);
  }

  const NumericalDesignOptions& o_;
  ConstraintSpec base_spec_;
  double t_ref_s_ = 1.0;
  double derivative_span_s_ = 0.0;
  double band_span_s_ = 0.0;
  int iterations_ = 0;
  int outer_iterations_ = 0;
  int starts_ = 0;
  mutable bool expired_ = false;
  mutable std::uint64_t work_ = 0;
  double cpu_start_s_ = thread_cpu_s();
};

bool fail(std::string* error, std::string message) {
  if (error != nullptr) *error = std::move(message);
  return false;
}

}  // namespace

ModeConstraint ModeConstraint::zero_derivatives(const Mode& mode, int order) {
  ModeConstraint c;
  c.type = ConstraintType::kZeroDerivatives;
  c.mode = mode;
  c.derivative_order = order;
  return c;
}

ModeConstraint ModeConstraint::zero_vibration_derivatives(const Mode& mode, int order) {
  ModeConstraint c = zero_derivatives(mode, order);
  c.type = ConstraintType::kZeroVibrationDerivatives;
  return c;
}

ModeConstraint ModeConstraint::specified_insensitivity(const Mode& mode, double lo_ratio,
                                                       double hi_ratio, double tolerance) {
  ModeConstraint c;
  c.type = ConstraintType::kSpecifiedInsensitivity;
  c.mode = mode;
  c.vibration_tolerance = tolerance;
  c.frequency_lo_rad_s = lo_ratio * mode.natural_frequency_rad_s;
  c.frequency_hi_rad_s = hi_ratio * mode.natural_frequency_rad_s;
  return c;
}

bool NumericalDesignOptions::is_valid(std::string* error) const {
  if (constraints.empty()) return fail(error, "constraints: at least one block is needed");
  for (std::size_t i = 0; i < constraints.size(); ++i) {
    const ModeConstraint& c = constraints[i];
    const std::string where = fmt::format("constraints[{}]", i);
    try {
      validate_mode(c.mode, where + ".mode");
    } catch (const InvalidArgument& e) {
      return fail(error, e.what());
    }
    if (c.type != ConstraintType::kSpecifiedInsensitivity) {
      if (c.derivative_order < 0) {
        return fail(error, fmt::format("{}.derivative_order must be >= 0, got {}", where,
                                       c.derivative_order));
      }
      continue;
    }
    if (!std::isfinite(c.vibration_tolerance) || c.vibration_tolerance <= 0.0 ||
        c.vibration_tolerance >= 1.0) {
      return fail(error, fmt::format("{}.vibration_tolerance must be in (0, 1), got {}", where,
                                     c.vibration_tolerance));
    }
    if (!std::isfinite(c.frequency_lo_rad_s) || c.frequency_lo_rad_s <= 0.0) {
      return fail(error, fmt::format("{}.frequency_lo_rad_s must be finite and > 0, got {}",
                                     where, c.frequency_lo_rad_s));
    }
    if (!std::isfinite(c.frequency_hi_rad_s) || c.frequency_hi_rad_s <= c.frequency_lo_rad_s) {
      return fail(error,
                  fmt::format("{}.frequency_hi_rad_s must be finite and > frequency_lo_rad_s "
                              "({}), got {}",
                              where, c.frequency_lo_rad_s, c.frequency_hi_rad_s));
    }
    const double z_lo = c.damping_lo.value_or(c.mode.damping_ratio);
    const double z_hi = c.damping_hi.value_or(c.mode.damping_ratio);
    if (!std::isfinite(z_lo) || z_lo < 0.0 || z_lo >= 1.0) {
      return fail(error, fmt::format("{}.damping_lo must be in [0, 1), got {}", where, z_lo));
    }
    if (!std::isfinite(z_hi) || z_hi < z_lo || z_hi >= 1.0) {
      return fail(error, fmt::format("{}.damping_hi must be in [damping_lo ({}), 1), got {}",
                                     where, z_lo, z_hi));
    }
    if (c.frequency_samples < 2 || c.frequency_samples > 10000) {
      return fail(error, fmt::format("{}.frequency_samples must be in [2, 10000], got {}", where,
                                     c.frequency_samples));
    }
    if (c.damping_samples < 1 || c.damping_samples > 1000) {
      return fail(error, fmt::format("{}.damping_samples must be in [1, 1000], got {}", where,
                                     c.damping_samples));
    }
  }
  const int needed = std::max(2, required_impulses(*this));
  if (impulse_count) {
    if (*impulse_count < needed) {
      return fail(error, fmt::format("impulse_count {} is too few for the constraints (they "
                                     "need at least {})",
                                     *impulse_count, needed));
    }
    if (*impulse_count > kMaxImpulses) {
      return fail(error, fmt::format("impulse_count must be <= {}, got {}", kMaxImpulses,
                                     *impulse_count));
    }
  } else if (max_impulses > kMaxImpulses || needed > kMaxImpulses) {
    return fail(error, fmt::format("max_impulses must be <= {} and the constraints need {}, got "
                                   "{}",
                                   kMaxImpulses, needed, max_impulses));
  }
  if (!std::isfinite(amplitude_lower_bound) || amplitude_lower_bound > 0.0) {
    return fail(error, fmt::format("amplitude_lower_bound must be finite and <= 0, got {}",
                                   amplitude_lower_bound));
  }
  if (std::isnan(amplitude_upper_bound) || amplitude_upper_bound < 1.0) {
    return fail(error, fmt::format("amplitude_upper_bound must be >= 1, got {}",
                                   amplitude_upper_bound));
  }
  if (!std::isfinite(constraint_tolerance) || constraint_tolerance <= 0.0) {
    return fail(error, fmt::format("constraint_tolerance must be finite and > 0, got {}",
                                   constraint_tolerance));
  }
  if (num_starts < 1 || num_starts > 8) {
    return fail(error, fmt::format("num_starts must be in [1, 8], got {}", num_starts));
  }
  if (max_outer_iterations < 1) {
    return fail(error, fmt::format("max_outer_iterations must be >= 1, got {}",
                                   max_outer_iterations));
  }
  if (max_solver_iterations < 1) {
    return fail(error, fmt::format("max_solver_iterations must be >= 1, got {}",
                                   max_solver_iterations));
  }
  return true;
}

std::string NumericalDesignSummary::brief_report() const {
  return fmt::format(
      "{}: N = {} ({} after clean-up), duration {:.6g} s, violation {:.3g}, residual norm "
      "{:.3g}, {} starts, {} outer / {} solver iterations",
      converged() ? "CONVERGED" : "NO_CONVERGENCE", impulse_count, shaper.size(),
      shaper.duration_s(), constraint_violation, final_residual_norm, starts, outer_iterations,
      iterations);
}

std::optional<std::string> numerical_design_refusal(const NumericalDesignOptions& options) {
  if (options.constraints.empty()) return std::nullopt;
  const ModeConstraint* lo = &options.constraints.front();
  const ModeConstraint* hi = lo;
  for (const ModeConstraint& c : options.constraints) {
    if (c.mode.natural_frequency_rad_s < lo->mode.natural_frequency_rad_s) lo = &c;
    if (c.mode.natural_frequency_rad_s > hi->mode.natural_frequency_rad_s) hi = &c;
  }
  const double spread = hi->mode.natural_frequency_rad_s / lo->mode.natural_frequency_rad_s;
  if (!(spread > kMaxNumericalModeSpread)) return std::nullopt;
  return fmt::format(
      "the modes at {:.6g} Hz and {:.6g} Hz are {:.4g} times apart, more than the {:g} one "
      "numerical design can resolve (the e^(ζωt) weights of the fast mode over the slow mode's "
      "duration overflow): design a shaper for each and convolve them",
      lo->mode.frequency_hz(), hi->mode.frequency_hz(), spread, kMaxNumericalModeSpread);
}

NumericalDesignSummary design_numerical(const NumericalDesignOptions& options) {
  std::string error;
  if (!options.is_valid(&error)) throw InvalidArgument("numerical design: " + error);
  if (std::optional<std::string> refusal = numerical_design_refusal(options)) {
    NumericalDesignSummary out;
    out.shaper = Shaper(options.name, {{0.0, 1.0}});
    out.termination = DesignTermination::kNoConvergence;
    out.message = std::move(*refusal);
    out.constraint_violation = std::numeric_limits<double>::infinity();
    out.final_residual_norm = std::numeric_limits<double>::infinity();
    return out;
  }
  Designer designer(options);
  return designer.run();
}

double vibration_derivative_limit(std::span<const Impulse> impulses, const Mode& mode,
                                  int order) {
  validate_mode(mode);
  if (order < 0) {
    throw InvalidArgument(fmt::format("derivative order must be >= 0, got {}", order));
  }
  if (impulses.empty()) throw InvalidArgument("vibration_derivative_limit: no impulses");
  const double w = mode.natural_frequency_rad_s;
  const double z = mode.damping_ratio;
  const double wd = mode.damped_frequency_rad_s();
  const double t_n = impulses.back().time_s;
  std::complex<double> sum = 0.0;
  for (const Impulse& p : impulses) {
    sum += p.amplitude * std::pow(p.time_s, order) * std::exp(z * w * (p.time_s - t_n)) *
           std::polar(1.0, wd * p.time_s);
  }
  return std::abs(sum);
}

}  // namespace autoshaper::shaping
