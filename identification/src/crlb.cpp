#include "autoshaper/identification/crlb.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <numbers>

namespace autoshaper::identification {

DampedSinusoid DampedSinusoid::from_mode(double natural_frequency_rad_s, double damping_ratio,
                                         double amplitude, double phase_rad, double offset) {
  return DampedSinusoid{amplitude, phase_rad, damping_ratio * natural_frequency_rad_s,
                        natural_frequency_rad_s * std::sqrt(1.0 - damping_ratio * damping_ratio),
                        offset};
}

double CrlbResult::natural_frequency_std_rad_s() const { return std::sqrt(natural(0, 0)); }
double CrlbResult::frequency_std_hz() const {
  return natural_frequency_std_rad_s() / (2.0 * std::numbers::pi);
}
double CrlbResult::damping_ratio_std() const { return std::sqrt(natural(1, 1)); }

CrlbResult crlb_damped_sinusoid(std::span<const double> tau, const DampedSinusoid& s,
                                double noise_std) {
  Eigen::Matrix<double, 5, 5> jtj = Eigen::Matrix<double, 5, 5>::Zero();
  for (const double t : tau) {
    const double e = std::exp(-s.decay_rate_per_s * t);
    const double psi = s.damped_frequency_rad_s * t + s.phase_rad;
    Eigen::Matrix<double, 5, 1> j;
    j << e * std::cos(psi), -s.amplitude * e * std::sin(psi), -s.amplitude * t * e * std::cos(psi),
        -s.amplitude * t * e * std::sin(psi), 1.0;
    jtj.selfadjointView<Eigen::Lower>().rankUpdate(j);
  }
  CrlbResult r;
  r.fisher = jtj.selfadjointView<Eigen::Lower>();
  r.fisher /= noise_std * noise_std;
  r.bound = r.fisher.fullPivLu().inverse();
  const double a = s.decay_rate_per_s;
  const double wd = s.damped_frequency_rad_s;
  const double wn = std::hypot(a, wd);
  Eigen::Matrix2d g;
  g << a / wn, wd / wn, wd * wd / (wn * wn * wn), -a * wd / (wn * wn * wn);
  r.natural = g * r.bound.block<2, 2>(2, 2) * g.transpose();
  return r;
}

double sinusoid_frequency_crlb(double amplitude, double noise_std, double sample_period_s,
                               std::size_t samples) {
  const double n = static_cast<double>(samples);
  return 24.0 * noise_std * noise_std /
         (amplitude * amplitude * sample_period_s * sample_period_s * n * (n * n - 1.0));
}

}  // namespace autoshaper::identification
