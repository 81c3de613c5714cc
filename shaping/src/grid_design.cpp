#include "grid_design.hpp"

#include <cmath>
#include <complex>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "small_qp.hpp"

namespace autoshaper::shaping::internal {

std::optional<Eigen::VectorXd> grid_amplitudes(std::span<const GridSample> samples, double d,
                                               const GridDesignOptions& o, std::uint64_t* work) {
  const int k = o.intervals;
  const int n = k + 1;
  const int sides = o.polygon_sides;
  // The inscribed polygon's edges are cos(π / sides) from the centre.
  const double edge = o.inscribed ? std::cos(std::numbers::pi / sides) : 1.0;
  const auto rows = static_cast<Eigen::Index>(samples.size() * static_cast<std::size_t>(sides) +
                                              static_cast<std::size_t>(n) + 2 + o.flat.size() * 8 +
                                              o.zero.size() * 4);
  Eigen::MatrixXd cm = Eigen::MatrixXd::Zero(rows, n);
  Eigen::VectorXd dv = Eigen::VectorXd::Zero(rows);
  Eigen::Index r = 0;
  std::vector<std::complex<double>> terms(static_cast<std::size_t>(n));
  for (const GridSample& s : samples) {
    const double wd = s.omega * std::sqrt(1 - s.zeta * s.zeta);
    for (int j = 0; j < n; ++j) {
      const double t = d * j / k;
      terms[static_cast<std::size_t>(j)] =
          std::exp(s.zeta * s.omega * (t - d)) * std::complex<double>(std::cos(wd * t), std::sin(wd * t));
    }
    for (int a = 0; a < sides; ++a, ++r) {
      const std::complex<double> rot = std::polar(1.0, -2.0 * std::numbers::pi * a / sides);
      for (int j = 0; j < n; ++j) cm(r, j) = (rot * terms[static_cast<std::size_t>(j)]).real();
      dv[r] = edge * s.tolerance;
    }
  }
  // (9)-(10) up to p = `order` at `f`, each as two inequalities.
  auto equalities = [&](const Mode& f, int order) {
    const double w = f.natural_frequency_rad_s;
    const double wd = f.damped_frequency_rad_s();
    for (int p = 0; p <= order; ++p) {
      for (int part = 0; part < 2; ++part) {
        for (double sign : {1.0, -1.0}) {
          for (int j = 0; j < n; ++j) {
            const double t = d * j / k;
            const double g = std::pow(t / d, p) * std::exp(f.damping_ratio * w * (t - d));
            cm(r, j) = sign * g * (part == 0 ? std::cos(wd * t) : std::sin(wd * t));
          }
          dv[r++] = 1e-9;
        }
      }
    }
  };
  for (const Mode& f : o.flat) equalities(f, 1);
  for (const Mode& f : o.zero) equalities(f, 0);
  for (int j = 0; j < n; ++j, ++r) cm(r, j) = -1.0;  // A >= 0
  cm.row(r).setOnes(), dv[r] = 1.0, ++r;             // ΣA <= 1
  cm.row(r).setConstant(-1.0), dv[r] = -1.0, ++r;    // ΣA >= 1
  const QpResult qp =
      solve_small_qp(Eigen::MatrixXd::Identity(n, n), Eigen::VectorXd::Zero(n), cm, dv, o.max_qp_solves);
  // The terms (three transcendentals each, as numerical_design.cpp counts them) and the
  // NNLS's least-squares solves, each as the CPU time it takes at kDesignWorkPerSecond: about
  // rows × (n + 1) / 3 (12 µs at 24 intervals and 560 rows on the reference machine).
  if (work) {
    *work += static_cast<std::uint64_t>(samples.size()) * static_cast<std::uint64_t>(n) * 30 +
             static_cast<std::uint64_t>(qp.iterations) * static_cast<std::uint64_t>(rows * (n + 1) / 3);
  }
  if (!qp.ok || (cm * qp.p - dv).maxCoeff() > 1e-7) return std::nullopt;
  return qp.p;
}

namespace {

// From t = 0 (V depends on the differences of the times alone) with ΣA = 1 exactly (the QP
// meets it to its tolerance).
Shaper normalised(std::vector<Impulse> impulses, std::string name) {
  double total = 0.0;
  for (const Impulse& p : impulses) total += p.amplitude;
  const double t0 = impulses.front().time_s;
  for (Impulse& p : impulses) {
    p.time_s -= t0;
    p.amplitude /= total;
  }
  return Shaper(std::move(name), std::move(impulses));
}

}  // namespace

Shaper grid_shaper(const Eigen::VectorXd& amplitudes, double d, std::string name) {
  // Below this an amplitude is the QP's rounding, not an impulse.
  constexpr double kZero = 1e-9;
  std::vector<Impulse> out;
  const auto k = static_cast<double>(amplitudes.size() - 1);
  for (Eigen::Index j = 0; j < amplitudes.size(); ++j) {
    if (amplitudes[j] > kZero) out.push_back({d * static_cast<double>(j) / k, amplitudes[j]});
  }
  return normalised(std::move(out), std::move(name));
}

Shaper merged_grid_shaper(const Shaper& grid, double step) {
  std::vector<Impulse> out;
  double sum = 0.0;
  double moment = 0.0;
  double last = 0.0;
  for (const Impulse& p : grid.impulses()) {
    if (sum > 0.0 && p.time_s - last > 1.5 * step) {
      out.push_back({moment / sum, sum});
      sum = moment = 0.0;
    }
    sum += p.amplitude;
    moment += p.amplitude * p.time_s;
    last = p.time_s;
  }
  out.push_back({moment / sum, sum});
  return normalised(std::move(out), grid.name());
}

}  // namespace autoshaper::shaping::internal
