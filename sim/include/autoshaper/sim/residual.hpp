// Residual vibration of one move, the measure the demo and the acceptance tests share.
//
// After a move's commanded (unshaped) profile ends at t_end, the load position error
// e = y - end is taken over the window [t_end + delay_s, t_end + delay_s + length_s); the
// delay is the same for every variant and at least the longest shaper, so that a shaped
// command has finished too. The vibration is the RMS of e over the window, and a variant's
// residual is reported in % of the unshaped variant's RMS over the same window on the same
// move: for a lightly damped mode that is the seed's V (12) of the shaper at the true plant.
// Where earlier moves still ring, the demo feeds the meter the move's own response (the
// machine's position minus a copy of it left to ring freely with the target held), so that
// a move is judged by what it causes and not by what it inherited.
#pragma once

#include <cstddef>

namespace autoshaper::sim {

struct ResidualWindow {
  double delay_s = 0.6;   // after the end of the unshaped profile
  double length_s = 1.0;  // how long the error is measured
  // True when t (seconds after the move's profile end) lies in the window.
  bool contains(double t_after_end_s) const noexcept {
    return t_after_end_s >= delay_s && t_after_end_s < delay_s + length_s;
  }
};

struct ResidualVibration {
  double rms = 0.0;
  double peak_to_peak = 0.0;
  std::size_t samples = 0;
};

class ResidualMeter {
 public:
  // Starts a move that ends at `end_position`.
  void begin(double end_position) noexcept;
  // One load position sample inside the window.
  void add(double position) noexcept;
  ResidualVibration result() const noexcept;

 private:
  double end_ = 0.0;
  double sum_squares_ = 0.0;
  double min_ = 0.0, max_ = 0.0;
  std::size_t n_ = 0;
};

// 100 · shaped / unshaped (RMS); 0 when the unshaped move did not vibrate at all.
double residual_percent(const ResidualVibration& shaped, const ResidualVibration& unshaped) noexcept;

}  // namespace autoshaper::sim
