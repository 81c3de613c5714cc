// Test support for the fault campaign: one axis of an Instance (worker driven by hand, so a run
// is deterministic) on the exact plant of sim/, with hooks that corrupt the measurement or
// change the plant every cycle, and the checks every fault case shares.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "autoshaper/plugin/instance.hpp"
#include "autoshaper/sim/plant.hpp"
#include "autoshaper/sim/profile.hpp"

namespace autoshaper::plugin::testing {

// What reaches the plugin in one cycle; a fault hook may change any of it.
struct MeasuredCycle {
  int move = 0;           // 1-based
  std::int64_t cycle = 0;  // within the move (0 at its start)
  double position = 0.0;  // the encoder's counts
  std::int64_t timestamp_ns = 0;
  bool present = true;  // false: no measurement this cycle
};
using MeasurementFault = std::function<void(MeasuredCycle&)>;
// Called before the plant steps: may change the plant's mode (nonlinear or vanishing modes).
using PlantHook = std::function<void(sim::FlexiblePlant&, int move, std::int64_t cycle)>;

struct RigMove {
  std::uint32_t shaper_id = 0;     // in use at the end of the move
  double shaped_residual = 0.0;    // peak |load - end| after the shaped target rests
  double unshaped_residual = 0.0;  // the same on a twin plant fed the raw target
  double ratio() const { return unshaped_residual > 0 ? shaped_residual / unshaped_residual : 0; }
};

class FaultRig {
 public:
  static constexpr double kPeriodS = 1e-3;

  FaultRig(const std::string& config_json, std::vector<sim::ModeSpec> modes,
           double noise_counts = 2.0, std::uint64_t seed = 3)
      : shaped_(options(modes)), raw_(options(modes)),
        encoder_(sim::EncoderOptions{1.0, noise_counts, seed}) {
    std::string error;
    auto config = parse_config(config_json, &error);
    if (!config) throw std::runtime_error(error);
    instance_ = std::make_unique<Instance>(std::move(*config));
    if (instance_->activate(kPeriodS, &error, false) != Result::ok)
      throw std::runtime_error(error);
  }

  Instance& instance() { return *instance_; }
  AxisTuner& tuner() { return instance_->tuner(0); }
  sim::FlexiblePlant& plant() { return shaped_; }
  sim::FlexiblePlant& raw_plant() { return raw_; }

  // A trapezoid of `distance` counts (0.1 s ramps, 0.2 s cruise), then `rest_s` at rest.
  // settle: the move starts from rest (leftover vibration of the previous one removed).
  RigMove move(double distance, const MeasurementFault& fault = {}, const PlantHook& hook = {},
               double rest_s = 3.0, bool settle = true) {
    ++moves_;
    const double start = position_;
    if (settle) {
      shaped_.reset(start);
      raw_.reset(start);
    }
    sim::MoveLimits limits;
    limits.velocity = std::abs(distance) / 0.3;
    limits.acceleration = limits.velocity / 0.1;
    const sim::PointToPointMove profile(start, start + distance, sim::ProfileKind::trapezoid,
                                        limits);
    const auto cycles = static_cast<std::int64_t>((profile.duration_s() + rest_s) / kPeriodS);
    RigMove r;
    bool shaped_rest = false;
    for (std::int64_t k = 0; k < cycles; ++k) {
      const double target = std::round(profile.position(static_cast<double>(k) * kPeriodS));
      MeasuredCycle m{moves_, k, static_cast<double>(encoder_.counts(shaped_.position())), now_ns_,
                      true};
      if (fault) fault(m);
      RtMeasurement rm{m.position, m.timestamp_ns, true};
      double shaped = 0.0;
      if (instance_->process(0, now_ns_, target, m.present ? &rm : nullptr, &shaped) !=
          Result::ok)
        ++errors_;
      if (!std::isfinite(shaped)) ++non_finite_shaped_;
      if (have_last_) {
        max_target_step_ = std::max(max_target_step_, std::abs(target - last_target_));
        max_shaped_step_ = std::max(max_shaped_step_, std::abs(shaped - last_shaped_));
      }
      have_last_ = true;
      last_target_ = target;
      last_shaped_ = shaped;
      if (hook) hook(shaped_, moves_, k);
      shaped_.step(shaped);
      raw_.step(target);
      // Residuals: after the command (shaped or raw) has come to rest at the end.
      const bool profile_done = static_cast<double>(k) * kPeriodS >= profile.duration_s();
      if (!shaped_rest && profile_done && std::abs(shaped - (start + distance)) <= 1e-6)
        shaped_rest = true;
      if (shaped_rest)
        r.shaped_residual = std::max(r.shaped_residual, std::abs(shaped_.position() - shaped));
      if (profile_done)
        r.unshaped_residual =
            std::max(r.unshaped_residual, std::abs(raw_.position() - (start + distance)));
      now_ns_ += static_cast<std::int64_t>(kPeriodS * 1e9);
      if (k % 10 == 9) instance_->run_worker_once();
    }
    instance_->run_worker_once();
    position_ = start + distance;
    r.shaper_id = instance_->rt(0).active_id();
    take_events();
    return r;
  }

  // Every event so far (parsed JSON lines).
  const std::vector<nlohmann::json>& events() {
    take_events();
    return events_;
  }
  std::vector<nlohmann::json> events_named(const std::string& name) {
    std::vector<nlohmann::json> out;
    for (const auto& e : events())
      if (e.value("event", "") == name) out.push_back(e);
    return out;
  }

  double max_target_step() const { return max_target_step_; }
  double max_shaped_step() const { return max_shaped_step_; }
  std::uint64_t non_finite_shaped() const { return non_finite_shaped_; }
  std::uint64_t errors() const { return errors_; }
  std::int64_t now_ns() const { return now_ns_; }

 private:
  static sim::PlantOptions options(const std::vector<sim::ModeSpec>& modes) {
    sim::PlantOptions o;
    o.modes = modes;
    o.cycle_period_s = kPeriodS;
    return o;
  }
  void take_events() {
    std::vector<char> buffer(1 << 16);
    std::size_t n = 0;
    std::string all;
    while (instance_->events().take(buffer.data(), buffer.size(), &n) && n > 0)
      all.append(buffer.data(), n);
    std::size_t start = 0;
    for (std::size_t end = all.find('\n'); end != std::string::npos;
         start = end + 1, end = all.find('\n', start))
      events_.push_back(nlohmann::json::parse(all.substr(start, end - start)));
  }

  sim::FlexiblePlant shaped_, raw_;
  sim::Encoder encoder_;
  std::unique_ptr<Instance> instance_;
  std::vector<nlohmann::json> events_;
  int moves_ = 0;
  std::int64_t now_ns_ = 1'000'000'000;
  double position_ = 0.0;
  bool have_last_ = false;
  double last_target_ = 0.0, last_shaped_ = 0.0;
  double max_target_step_ = 0.0, max_shaped_step_ = 0.0;
  std::uint64_t non_finite_shaped_ = 0, errors_ = 0;
};

}  // namespace autoshaper::plugin::testing
