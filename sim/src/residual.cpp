#include "autoshaper/sim/residual.hpp"

#include <algorithm>
#include <cmath>

namespace autoshaper::sim {

void ResidualMeter::begin(double end_position) noexcept {
  end_ = end_position;
  sum_squares_ = 0.0;
  min_ = max_ = 0.0;
  n_ = 0;
}

void ResidualMeter::add(double position) noexcept {
  const double e = position - end_;
  if (n_ == 0) {
    min_ = max_ = e;
  } else {
    min_ = std::min(min_, e);
    max_ = std::max(max_, e);
  }
  sum_squares_ += e * e;
  ++n_;
}

ResidualVibration ResidualMeter::result() const noexcept {
  ResidualVibration r;
  r.samples = n_;
  if (n_ > 0) {
    r.rms = std::sqrt(sum_squares_ / static_cast<double>(n_));
    r.peak_to_peak = max_ - min_;
  }
  return r;
}

double residual_percent(const ResidualVibration& shaped, const ResidualVibration& unshaped) noexcept {
  if (!(unshaped.rms > 0.0)) return 0.0;
  return 100.0 * shaped.rms / unshaped.rms;
}

}  // namespace autoshaper::sim
