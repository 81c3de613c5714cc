#include "autoshaper/shaping/discretization.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>

#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {
namespace {

void validate_period(double t) {
  if (!std::isfinite(t) || t <= 0.0) {
    throw InvalidArgument(fmt::format("sample period must be finite and > 0 s, got {}", t));
  }
}

// The most samples a shaper may span on its grid: beyond, the sample index is not exact in a
// double and, far beyond, not representable in an integer at all (a 1e-300 s period).
constexpr double kMaxSpanSamples = 1e9;

void validate_span(const Shaper& shaper, double period_s) {
  const double last = shaper.impulses().empty() ? 0.0 : shaper.impulses().back().time_s;
  if (!(last / period_s <= kMaxSpanSamples)) {
    throw InvalidArgument(fmt::format(
        "the shaper lasts {} s, {} samples of {} s: more than {} samples", last, last / period_s,
        period_s, kMaxSpanSamples));
  }
}

long long sample_of(double time_s, double period_s) {
  return static_cast<long long>(std::floor(time_s / period_s + 1e-9));
}

// The closest point to `l` on {C a = d} (see the header), with samples listed in `pinned`
// held at zero. The complete orthogonal decomposition gives the minimum-norm correction when
// C Cᵀ is singular (dependent constraints) and the least-squares one when the constraints
// cannot all hold.
Eigen::VectorXd closest_feasible(const std::vector<Eigen::VectorXd>& rows,
                                 const std::vector<double>& rhs, const Eigen::VectorXd& l,
                                 const std::vector<Eigen::Index>& pinned) {
  const Eigen::Index n = l.size();
  const auto m = static_cast<Eigen::Index>(rows.size() + pinned.size());
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(m, n);
  Eigen::VectorXd d = Eigen::VectorXd::Zero(m);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    c.row(static_cast<Eigen::Index>(i)) = rows[i].transpose();
    d[static_cast<Eigen::Index>(i)] = rhs[i];
  }
  for (std::size_t i = 0; i < pinned.size(); ++i) {
    c(static_cast<Eigen::Index>(rows.size() + i), pinned[i]) = 1.0;
  }
  const Eigen::MatrixXd cct = c * c.transpose();
  return l + c.transpose() * cct.completeOrthogonalDecomposition().solve(d - c * l);
}

}  // namespace

bool DiscretizationOptions::is_valid(std::string* error) const {
  for (std::size_t i = 0; i < design_modes.size(); ++i) {
    try {
      validate_mode(design_modes[i], fmt::format("design mode {}", i + 1));
    } catch (const InvalidArgument& e) {
      if (error) *error = e.what();
      return false;
    }
  }
  if (derivative_order > 16) {
    if (error) *error = fmt::format("derivative order must be <= 16, got {}", derivative_order);
    return false;
  }
  return true;
}

int satisfied_derivative_order(const Shaper& shaper, const Mode& mode, int max_order) {
  int order = -1;
  for (int p = 0; p <= max_order; ++p) {
    const ResidualComponents r = derivative_residual(shaper, mode, p);
    // Scale: the same sum with every term in phase.
    double scale = 0.0;
    for (const Impulse& imp : shaper.impulses()) {
      scale += std::abs(imp.amplitude) * std::pow(imp.time_s, p) *
               std::exp(mode.damping_ratio * mode.natural_frequency_rad_s * imp.time_s);
    }
    if (std::hypot(r.c, r.s) > 1e-9 * std::max(scale, 1e-300)) break;
    order = p;
  }
  return order;
}

Shaper round_to_samples(const Shaper& shaper, double sample_period_s) {
  validate_period(sample_period_s);
  validate_span(shaper, sample_period_s);
  std::vector<Impulse> out;
  for (const Impulse& imp : shaper.impulses()) {
    out.push_back({std::round(imp.time_s / sample_period_s) * sample_period_s, imp.amplitude});
  }
  return Shaper(shaper.name() + "@rounded", std::move(out));
}

namespace {

struct GridSolution {
  std::vector<Impulse> impulses;
  double violation = 0.0;  // |C a - d| of the constraints
};

GridSolution solve_on_grid(const Shaper& shaper, double sample_period_s,
                           const DiscretizationOptions& options, bool widen) {
  // Linear split onto the two neighbouring samples (one, for an impulse on the grid). When
  // `widen`, the samples either side may take amplitude too (prior 0): pinning a sample at
  // zero can otherwise leave fewer samples than constraints.
  std::map<long long, double> linear;
  for (const Impulse& imp : shaper.impulses()) {
    const long long k = sample_of(imp.time_s, sample_period_s);
    const double frac =
        std::clamp(imp.time_s / sample_period_s - static_cast<double>(k), 0.0, 1.0);
    linear[k] += imp.amplitude * (1.0 - frac);
    if (frac > 1e-9) linear[k + 1] += imp.amplitude * frac;
  }
  for (const Impulse& imp : shaper.impulses()) {
    if (!widen) break;
    const long long k = sample_of(imp.time_s, sample_period_s);
    if (k > 0) linear.try_emplace(k - 1, 0.0);
    linear.try_emplace(k + 1, 0.0);
    linear.try_emplace(k + 2, 0.0);
  }
  std::vector<long long> samples;
  Eigen::VectorXd l(static_cast<Eigen::Index>(linear.size()));
  for (const auto& [k, a] : linear) {
    l[static_cast<Eigen::Index>(samples.size())] = a;
    samples.push_back(k);
  }
  const auto n = static_cast<Eigen::Index>(samples.size());
  const double tn = static_cast<double>(samples.back()) * sample_period_s;

  // Constraint rows: ΣA = 1, then (9)-(10) for p = 0..P and every design mode, each row
  // scaled by t_N^-p e^{-ζω t_N} so that all are of order one.
  std::vector<Eigen::VectorXd> rows{Eigen::VectorXd::Ones(n)};
  std::vector<double> rhs{1.0};
  for (const Mode& m : options.design_modes) {
    // Order 1 at least: a design that is not zero-vibration at this mode (EI's hump) keeps
    // its value and slope there.
    const int order = options.derivative_order >= 0
                          ? options.derivative_order
                          : std::max(1, satisfied_derivative_order(shaper, m));
    const double wd = m.damped_frequency_rad_s();
    const double zw = m.damping_ratio * m.natural_frequency_rad_s;
    const double t_scale = std::max(tn, sample_period_s);
    auto weight = [&](double t, int p) { return std::pow(t / t_scale, p) * std::exp(zw * (t - tn)); };
    for (int p = 0; p <= order; ++p) {
      Eigen::VectorXd rc(n), rs(n);
      for (Eigen::Index j = 0; j < n; ++j) {
        const double t =
            static_cast<double>(samples[static_cast<std::size_t>(j)]) * sample_period_s;
        rc[j] = weight(t, p) * std::cos(wd * t);
        rs[j] = weight(t, p) * std::sin(wd * t);
      }
      // The continuous shaper's own values of (9)-(10): zero for an exact design.
      double c = 0.0, s = 0.0;
      for (const Impulse& imp : shaper.impulses()) {
        c += imp.amplitude * weight(imp.time_s, p) * std::cos(wd * imp.time_s);
        s += imp.amplitude * weight(imp.time_s, p) * std::sin(wd * imp.time_s);
      }
      rows.push_back(rc);
      rows.push_back(rs);
      rhs.push_back(c);
      rhs.push_back(s);
    }
  }

  // A shaper without negative impulses must not get any: a sample that comes out negative
  // is pinned to zero and the problem solved again (an active set; at most n rounds).
  const bool keep_positive = !shaper.has_negative_amplitudes();
  std::vector<Eigen::Index> pinned;
  Eigen::VectorXd a = closest_feasible(rows, rhs, l, pinned);
  while (keep_positive && pinned.size() + 1 < static_cast<std::size_t>(n)) {
    Eigen::Index worst = -1;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (a[j] < -1e-12 && (worst < 0 || a[j] < a[worst])) worst = j;
    }
    if (worst < 0) break;
    pinned.push_back(worst);
    a = closest_feasible(rows, rhs, l, pinned);
  }

  GridSolution out;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    out.violation = std::max(out.violation, std::abs(rows[i].dot(a) - rhs[i]));
  }
  const long long first = samples.front();
  double sum = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    double aj = keep_positive ? std::max(a[j], 0.0) : a[j];  // -1e-12 at most: rounding
    if (std::abs(aj) < 1e-14) aj = 0.0;
    if (aj == 0.0 && j != 0) continue;
    out.impulses.push_back(
        {static_cast<double>(samples[static_cast<std::size_t>(j)] - first) * sample_period_s, aj});
    sum += aj;
  }
  for (Impulse& p : out.impulses) p.amplitude /= sum;  // exact ΣA = 1 (to ~1e-15 before)
  return out;
}

}  // namespace

Shaper discretize(const Shaper& shaper, double sample_period_s,
                  const DiscretizationOptions& options) {
  validate_period(sample_period_s);
  validate_span(shaper, sample_period_s);
  std::string error;
  if (!options.is_valid(&error)) throw InvalidArgument(error);
  // Two samples per impulse where that is enough; a wider support where it is not.
  GridSolution s = solve_on_grid(shaper, sample_period_s, options, false);
  if (s.violation > 1e-12) {
    GridSolution wide = solve_on_grid(shaper, sample_period_s, options, true);
    if (wide.violation < s.violation) s = std::move(wide);
  }
  return Shaper(shaper.name() + fmt::format("@{}s", sample_period_s), std::move(s.impulses));
}

}  // namespace autoshaper::shaping
