// Test support: an exact second-order plant (a sum of modes ω²/(s²+2ζωs+ω²), zero-order hold
// per cycle) and a closed loop that runs an Instance on it with the worker driven by hand, so
// that every run is deterministic.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "autoshaper/plugin/instance.hpp"

namespace autoshaper::plugin::testing {

struct PlantMode {
  double frequency_hz = 4.0;
  double damping_ratio = 0.02;
  double gain = 1.0;  // share of the load position (gains should sum to 1)
};

class Plant {
 public:
  Plant(std::vector<PlantMode> modes, double period_s) : modes_(std::move(modes)), t_(period_s) {
    state_.resize(modes_.size());
  }
  void set_frequency(std::size_t mode, double hz) { modes_[mode].frequency_hz = hz; }
  void reset(double position) {
    for (auto& s : state_) s = {position, 0.0};
  }
  // Advances one cycle with the input held at u; returns the load position.
  double step(double u) {
    double p = 0.0;
    for (std::size_t i = 0; i < modes_.size(); ++i) {
      const double w = 2.0 * std::numbers::pi * modes_[i].frequency_hz;
      const double z = modes_[i].damping_ratio;
      const double a = z * w, wd = w * std::sqrt(1.0 - z * z);
      const double e0 = state_[i].y - u, v0 = state_[i].v;
      const double ex = std::exp(-a * t_), c = std::cos(wd * t_), s = std::sin(wd * t_);
      const double b = (v0 + a * e0) / wd;
      const double e = ex * (e0 * c + b * s);
      const double v = ex * (-a * (e0 * c + b * s) + (-e0 * wd * s + b * wd * c));
      state_[i] = {u + e, v};
      p += modes_[i].gain * state_[i].y;
    }
    return p;
  }
  double position() const {
    double p = 0.0;
    for (std::size_t i = 0; i < modes_.size(); ++i) p += modes_[i].gain * state_[i].y;
    return p;
  }

 private:
  struct State {
    double y = 0.0, v = 0.0;
  };
  std::vector<PlantMode> modes_;
  double t_;
  std::vector<State> state_;
};

// Trapezoid point-to-point profile from 0 to `distance` over accel + cruise + accel.
inline double trapezoid(double t, double distance, double accel_s, double cruise_s) {
  const double v = distance / (accel_s + cruise_s);
  const double a = v / accel_s;
  const double total = 2.0 * accel_s + cruise_s;
  if (t <= 0.0) return 0.0;
  if (t >= total) return distance;
  if (t < accel_s) return 0.5 * a * t * t;
  if (t < accel_s + cruise_s) return 0.5 * a * accel_s * accel_s + v * (t - accel_s);
  const double r = total - t;
  return distance - 0.5 * a * r * r;
}

struct MoveResult {
  double shaped_residual = 0.0;    // peak |load - rest| after the shaped target rests
  double unshaped_residual = 0.0;  // the same for the raw target on a twin plant
  double ratio() const { return unshaped_residual > 0 ? shaped_residual / unshaped_residual : 0; }
  std::uint32_t shaper_id = 0;
  double max_target_step = 0.0;
  double max_shaped_step = 0.0;
};

// One axis in closed loop with a twin plant fed the raw target (the unshaped reference).
class Loop {
 public:
  Loop(const std::string& config_json, std::vector<PlantMode> modes, double period_s = 1e-3,
       double noise_counts = 0.3, std::uint64_t seed = 1)
      : period_s_(period_s),
        shaped_plant_(modes, period_s),
        raw_plant_(modes, period_s),
        rng_(seed),
        noise_(0.0, noise_counts) {
    std::string error;
    auto config = parse_config(config_json, &error);
    if (!config) throw std::runtime_error(error);
    instance_ = std::make_unique<Instance>(std::move(*config));
    if (instance_->activate(period_s, &error, false) != Result::ok)
      throw std::runtime_error(error);
  }

  Instance& instance() { return *instance_; }
  AxisTuner& tuner() { return instance_->tuner(0); }
  void set_frequency(std::size_t mode, double hz) {
    shaped_plant_.set_frequency(mode, hz);
    raw_plant_.set_frequency(mode, hz);
  }

  // A move of `distance` from the current position, then `rest_s` at rest.
  // settle: each move starts from rest, as after a long dwell; vibration left over from the
  // previous move (ζ = 0.02 at 4 Hz decays with τ = 2 s) would otherwise count against this one.
  MoveResult move(double distance, double rest_s = 3.0, double accel_s = 0.1,
                  double cruise_s = 0.2, bool settle = true) {
    const double start = position_;
    if (settle) {
      shaped_plant_.reset(start);
      raw_plant_.reset(start);
      measured_ = start;
    }
    const double move_s = 2.0 * accel_s + cruise_s;
    const auto cycles = static_cast<std::int64_t>((move_s + rest_s) / period_s_);
    std::vector<double> shaped_load, raw_load, shaped_cmd, raw_cmd;
    MoveResult r;
    double prev_target = start, prev_shaped = last_shaped_;
    for (std::int64_t k = 0; k < cycles; ++k) {
      const double t = static_cast<double>(k) * period_s_;
      const double target = std::round(start + trapezoid(t, distance, accel_s, cruise_s));
      autoshaper::plugin::RtMeasurement m;
      m.position = std::round(measured_ + noise_(rng_));
      m.timestamp_ns = now_ns_;
      m.fresh = true;
      double shaped = 0.0;
      instance_->process(0, now_ns_, target, &m, &shaped);
      r.max_target_step = std::max(r.max_target_step, std::abs(target - prev_target));
      r.max_shaped_step = std::max(r.max_shaped_step, std::abs(shaped - prev_shaped));
      prev_target = target;
      prev_shaped = shaped;
      measured_ = shaped_plant_.step(shaped);
      const double raw = raw_plant_.step(target);
      shaped_load.push_back(measured_);
      raw_load.push_back(raw);
      shaped_cmd.push_back(shaped);
      raw_cmd.push_back(target);
      now_ns_ += static_cast<std::int64_t>(std::llround(period_s_ * 1e9));
      if (k % 10 == 9) instance_->run_worker_once();
      r.shaper_id = instance_->rt(0).active_id();
    }
    last_shaped_ = prev_shaped;
    position_ = start + distance;
    r.shaped_residual = residual(shaped_cmd, shaped_load);
    r.unshaped_residual = residual(raw_cmd, raw_load);
    instance_->run_worker_once();
    if (std::abs(distance) >= 1.0) ++moves_made_;
    check_no_phantom_move();
    return r;
  }

  // Every move the plugin counted is one this loop made (no move from a shaper swapped at
  // rest, whose output differs by rounding), and every move it judged went the whole way.
  void check_no_phantom_move() {
    const auto status = tuner().status();
    EXPECT_EQ(status["moves"].get<std::uint64_t>(), moves_made_)
        << "the plugin counted a move the loop did not make (a phantom move)";
    for (const MoveRecord& m : tuner().moves())
      EXPECT_GE(m.distance, 1.0) << "phantom move " << m.index << ": distance " << m.distance
                                 << ", residual ratio " << m.residual_ratio << "; moves counted "
                                 << status["moves"] << ", made " << moves_made_;
  }
  std::uint64_t moves_made() const { return moves_made_; }

 private:
  static double residual(const std::vector<double>& cmd, const std::vector<double>& load) {
    std::size_t end = 0;
    for (std::size_t k = 1; k < cmd.size(); ++k)
      if (cmd[k] != cmd[k - 1]) end = k;
    double peak = 0.0;
    for (std::size_t k = end + 1; k < load.size(); ++k)
      peak = std::max(peak, std::abs(load[k] - cmd.back()));
    return peak;
  }

  double period_s_;
  Plant shaped_plant_, raw_plant_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_;
  std::unique_ptr<Instance> instance_;
  std::int64_t now_ns_ = 1'000'000'000;
  double position_ = 0.0;
  double measured_ = 0.0;
  double last_shaped_ = 0.0;
  std::uint64_t moves_made_ = 0;
};

}  // namespace autoshaper::plugin::testing
