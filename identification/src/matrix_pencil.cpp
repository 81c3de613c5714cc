#include "autoshaper/identification/matrix_pencil.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <fmt/format.h>
#include <numbers>

namespace autoshaper::identification {

bool PencilOptions::is_valid(std::string* error) const {
  auto fail = [error](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (max_modes < 1 || max_modes > 8)
    return fail(fmt::format("pencil.max_modes must be in 1..8, got {}", max_modes));
  if (max_pencil_parameter < static_cast<std::size_t>(2 * max_modes + 6))
    return fail(fmt::format("pencil.max_pencil_parameter must be >= 2·max_modes + 6 = {}, got {}",
                            2 * max_modes + 6, max_pencil_parameter));
  if (!(threshold_factor > 0.0))
    return fail(fmt::format("pencil.threshold_factor must be > 0, got {}", threshold_factor));
  if (!(min_frequency_hz >= 0.0) || !(max_frequency_hz >= 0.0) ||
      (max_frequency_hz > 0.0 && max_frequency_hz <= min_frequency_hz))
    return fail(fmt::format("pencil band [{}, {}] Hz is not a valid band", min_frequency_hz,
                            max_frequency_hz));
  if (!(max_damping_ratio > 0.0 && max_damping_ratio < 1.0))
    return fail(
        fmt::format("pencil.max_damping_ratio must be in (0, 1), got {}", max_damping_ratio));
  if (noise_std && !(*noise_std > 0.0))
    return fail("pencil.noise_std must be > 0 when given");
  return true;
}

namespace {

struct Pole {
  double alpha;
  double omega_d;
};

// Poles of the pencil at model order m from the right singular vectors (columns of v for the
// m largest singular values): V1 Φ = V2 with V1, V2 the rows without the last / first.
std::vector<std::complex<double>> pencil_poles(const Eigen::MatrixXd& v_top, std::size_t m) {
  const Eigen::Index rows = v_top.rows();
  const Eigen::MatrixXd vm = v_top.leftCols(static_cast<Eigen::Index>(m));
  const Eigen::MatrixXd v1 = vm.topRows(rows - 1);
  const Eigen::MatrixXd v2 = vm.bottomRows(rows - 1);
  const Eigen::MatrixXd phi = v1.colPivHouseholderQr().solve(v2);
  Eigen::EigenSolver<Eigen::MatrixXd> es(phi, false);
  std::vector<std::complex<double>> z;
  if (es.info() != Eigen::Success) return z;
  for (Eigen::Index i = 0; i < es.eigenvalues().size(); ++i) z.push_back(es.eigenvalues()(i));
  return z;
}

std::vector<PencilMode> physical_modes(const std::vector<std::complex<double>>& z, double dt,
                                       double f_lo, double f_hi, double max_zeta,
                                       double duration_s) {
  std::vector<PencilMode> modes;
  for (const auto& zk : z) {
    if (zk.imag() <= 0.0) continue;  // one of each conjugate pair; real poles are offset/drift
    const double mag = std::abs(zk);
    if (!(mag > 0.0)) continue;
    // A persistent sinusoid (a floor vibration) sits on the unit circle; noise may put it just
    // outside. It is kept, barely damped, when it grows by under 25 % over the data (the
    // segmentation refuses windows whose vibration really grows).
    double alpha = -std::log(mag) / dt;
    if (alpha <= 0.0) {
      if (-alpha * duration_s > std::log(1.25)) continue;  // growing: not a free decay
      alpha = 1e-4 * std::arg(zk) / dt;
    }
    const double omega_d = std::arg(zk) / dt;
    const double wn = std::hypot(alpha, omega_d);
    const double zeta = alpha / wn;
    const double f = wn / (2.0 * std::numbers::pi);
    if (zeta > max_zeta || f < f_lo || f > f_hi) continue;
    modes.push_back(PencilMode{wn, zeta});
  }
  std::sort(modes.begin(), modes.end(), [](const PencilMode& a, const PencilMode& b) {
    return a.natural_frequency_rad_s < b.natural_frequency_rad_s;
  });
  return modes;
}

// Real poles 0 < z < 1 that decay by at least e over the data but over ten samples or more
// (faster ones are what coloured noise looks like), one per 20 % of rate.
std::vector<double> real_decays(const std::vector<std::complex<double>>& z, double dt,
                                double duration_s) {
  std::vector<double> rates;
  for (const auto& zk : z) {
    if (zk.imag() != 0.0 || !(zk.real() > 0.0 && zk.real() < 1.0)) continue;
    const double alpha = -std::log(zk.real()) / dt;
    if (alpha * duration_s >= 1.0 && alpha * dt < 0.1) rates.push_back(alpha);
  }
  std::sort(rates.begin(), rates.end());
  std::vector<double> distinct;
  for (const double r : rates)
    if (distinct.empty() || r > 1.2 * distinct.back()) distinct.push_back(r);
  return distinct;
}

}  // namespace

PencilResult matrix_pencil(std::span<const double> samples, double sample_period_s,
                           const PencilOptions& options) {
  PencilResult result;
  if (samples.size() < 16 || !(sample_period_s > 0.0)) return result;
  const double fs = 1.0 / sample_period_s;
  const double f_hi = options.max_frequency_hz > 0.0 ? std::min(options.max_frequency_hz, 0.5 * fs)
                                                     : 0.45 * fs;
  const double f_lo = options.min_frequency_hz;

  // Decimate when the band ends far below the sample rate (keeps ≥ 8 samples per period of
  // the band's top and ≥ 48 samples in all).
  std::size_t dec = static_cast<std::size_t>(std::floor(fs / (8.0 * f_hi)));
  dec = std::clamp<std::size_t>(dec, 1, std::max<std::size_t>(1, samples.size() / 48));
  const std::size_t n = samples.size() / dec;
  Eigen::VectorXd y(static_cast<Eigen::Index>(n));
  for (std::size_t k = 0; k < n; ++k) {
    double s = 0.0;
    for (std::size_t i = 0; i < dec; ++i) s += samples[k * dec + i];
    y(static_cast<Eigen::Index>(k)) = s / static_cast<double>(dec);
  }
  const double dt = sample_period_s * static_cast<double>(dec);
  result.decimation = dec;

  const std::size_t max_order = static_cast<std::size_t>(2 * options.max_modes + 2);
  std::size_t l = std::min(n / 3, options.max_pencil_parameter);
  if (l < max_order + 4) return result;
  result.pencil_parameter = l;
  const std::size_t rows = n - l;  // Hankel matrix rows × (l + 1) columns

  // Gram matrix YᵀY of the Hankel matrix Y[r][c] = y[r + c], by the shift recurrence
  // G[i+1][j+1] = G[i][j] - y[i]y[j] + y[rows+i]y[rows+j].
  const auto cols = static_cast<Eigen::Index>(l + 1);
  Eigen::MatrixXd g(cols, cols);
  const auto r = static_cast<Eigen::Index>(rows);
  for (Eigen::Index j = 0; j < cols; ++j) g(0, j) = y.segment(0, r).dot(y.segment(j, r));
  for (Eigen::Index i = 0; i + 1 < cols; ++i) {
    for (Eigen::Index j = i; j + 1 < cols; ++j) {
      g(i + 1, j + 1) = g(i, j) - y(i) * y(j) + y(r + i) * y(r + j);
    }
  }
  g = g.selfadjointView<Eigen::Upper>();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(g);
  if (es.info() != Eigen::Success) return result;
  // Descending order.
  const Eigen::VectorXd lambda = es.eigenvalues().reverse();
  const Eigen::MatrixXd v = es.eigenvectors().rowwise().reverse();
  result.singular_values.resize(l + 1);
  for (Eigen::Index k = 0; k < cols; ++k)
    result.singular_values[static_cast<std::size_t>(k)] = std::sqrt(std::max(lambda(k), 0.0));

  // Noise: E[s_k²] = rows·σ² for the noise-only singular values.
  double sigma = 0.0;
  if (options.noise_std) {
    sigma = *options.noise_std / std::sqrt(static_cast<double>(dec));
  } else {
    const std::size_t k0 = max_order + 1;
    double ss = 0.0;
    for (std::size_t k = k0; k <= l; ++k) ss += std::max(lambda(static_cast<Eigen::Index>(k)), 0.0);
    sigma = std::sqrt(ss / static_cast<double>((l + 1 - k0) * rows));
  }
  result.noise_std = sigma * std::sqrt(static_cast<double>(dec));
  const double threshold = options.threshold_factor * sigma *
                           (std::sqrt(static_cast<double>(rows)) + std::sqrt(static_cast<double>(l + 1)));
  std::size_t m = 0;
  while (m < result.singular_values.size() && result.singular_values[m] > threshold) ++m;
  m = std::min(m, max_order);
  result.model_order = m;
  if (m < 2) return result;

  const std::vector<std::complex<double>> poles = pencil_poles(v, m);
  const double duration_s = dt * static_cast<double>(n);
  std::vector<PencilMode> modes =
      physical_modes(poles, dt, f_lo, f_hi, options.max_damping_ratio, duration_s);
  result.transient_rates = real_decays(poles, dt, duration_s);
  if (options.check_order_stability && m + 2 <= l / 2) {
    const std::vector<PencilMode> more =
        physical_modes(pencil_poles(v, m + 2), dt, f_lo, f_hi, options.max_damping_ratio, duration_s);
    std::vector<PencilMode> stable;
    for (const PencilMode& md : modes) {
      const bool persists = std::any_of(more.begin(), more.end(), [&](const PencilMode& o) {
        return std::abs(o.natural_frequency_rad_s - md.natural_frequency_rad_s) <=
               0.05 * md.natural_frequency_rad_s;
      });
      if (persists) stable.push_back(md);
    }
    modes = std::move(stable);
  }
  if (modes.size() > static_cast<std::size_t>(options.max_modes)) {
    modes.resize(static_cast<std::size_t>(options.max_modes));
  }
  result.modes = std::move(modes);
  return result;
}

}  // namespace autoshaper::identification
