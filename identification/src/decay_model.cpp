#include <Eigen/Dense>
#include <cmath>

#include "autoshaper/identification/refiner.hpp"

namespace autoshaper::identification {

double WindowCoefficients::amplitude(std::size_t mode) const {
  return std::hypot(cos_coeff.at(mode), sin_coeff.at(mode));
}

double mode_component(const DampedMode& mode, double cos_coeff, double sin_coeff, double tau) {
  const double wn = mode.natural_frequency_rad_s;
  const double z = mode.damping_ratio;
  const double wd = wn * std::sqrt(1.0 - z * z);
  if (mode.chirp_rad != 0.0 || mode.amplitude_correction != 0.0) {
    const double e = std::exp(-z * wn * tau);
    const double theta = wd * tau + mode.chirp_rad * (1.0 - e * e);
    return e * (1.0 + mode.amplitude_correction * e * e) *
           (cos_coeff * std::cos(theta) + sin_coeff * std::sin(theta));
  }
  return std::exp(-z * wn * tau) * (cos_coeff * std::cos(wd * tau) + sin_coeff * std::sin(wd * tau));
}

double harmonic_component(const DampedMode& mode, const WindowCoefficients& c, double tau) {
  const double wn = mode.natural_frequency_rad_s;
  const double z = mode.damping_ratio;
  const double wd = wn * std::sqrt(1.0 - z * z);
  const double e = std::exp(-z * wn * tau);
  const double theta = wd * tau + mode.chirp_rad * (1.0 - e * e);
  return e * e * e * (c.harmonic_cos * std::cos(3.0 * theta) + c.harmonic_sin * std::sin(3.0 * theta));
}

namespace {

bool has_harmonics(const WindowCoefficients& c) {
  return c.harmonic_cos != 0.0 || c.harmonic_sin != 0.0;
}

}  // namespace

double decay_model(std::span<const DampedMode> modes, const WindowCoefficients& c, double tau) {
  double s = c.offset + c.drift * tau;
  for (std::size_t m = 0; m < modes.size(); ++m) {
    s += mode_component(modes[m], c.cos_coeff[m], c.sin_coeff[m], tau);
  }
  if (has_harmonics(c) && c.harmonic_mode < modes.size())
    s += harmonic_component(modes[c.harmonic_mode], c, tau);
  return s;
}

WindowCoefficients fit_coefficients(const DecayView& window, std::span<const DampedMode> modes,
                                    bool fit_drift, double* rss, const ArNoise* noise) {
  const auto n = static_cast<Eigen::Index>(window.time_s.size());
  const auto nm = static_cast<Eigen::Index>(modes.size());
  const Eigen::Index p = 2 * nm + 1 + (fit_drift ? 1 : 0);
  Eigen::MatrixXd a(n, p);
  Eigen::VectorXd y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double tau = window.time_s[static_cast<std::size_t>(i)] - window.start_s;
    for (Eigen::Index m = 0; m < nm; ++m) {
      const DampedMode& md = modes[static_cast<std::size_t>(m)];
      const double wd = md.natural_frequency_rad_s * std::sqrt(1.0 - md.damping_ratio * md.damping_ratio);
      const double e = std::exp(-md.damping_ratio * md.natural_frequency_rad_s * tau);
      double theta = wd * tau;
      double envelope = e;
      if (md.chirp_rad != 0.0 || md.amplitude_correction != 0.0) {
        theta += md.chirp_rad * (1.0 - e * e);
        envelope *= 1.0 + md.amplitude_correction * e * e;
      }
      a(i, 2 * m) = envelope * std::cos(theta);
      a(i, 2 * m + 1) = envelope * std::sin(theta);
    }
    a(i, 2 * nm) = 1.0;
    if (fit_drift) a(i, 2 * nm + 1) = tau;
    y(i) = window.value[static_cast<std::size_t>(i)];
  }
  if (noise && !noise->white()) {
    const std::vector<std::uint8_t> h = run_history(window.time_s);
    for (Eigen::Index j = 0; j < p; ++j) whiten(*noise, h, a.col(j).data(), static_cast<std::size_t>(n));
    whiten(*noise, h, y.data(), static_cast<std::size_t>(n));
  }
  const Eigen::VectorXd x = a.colPivHouseholderQr().solve(y);
  WindowCoefficients c;
  for (Eigen::Index m = 0; m < nm; ++m) {
    c.cos_coeff.push_back(x(2 * m));
    c.sin_coeff.push_back(x(2 * m + 1));
  }
  c.offset = x(2 * nm);
  c.drift = fit_drift ? x(2 * nm + 1) : 0.0;
  if (rss) *rss = (a * x - y).squaredNorm();
  return c;
}

}  // namespace autoshaper::identification
