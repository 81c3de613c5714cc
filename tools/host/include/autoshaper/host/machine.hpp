// The simulated machine behind a virtual axis and the demo's copies of it: the identification's
// own model (sim::FlexiblePlant, a sum of modes driven by the target) or a realistic servo axis
// that is not that model (scenarios::ServoPlant: motor, servo loop, friction, modal load; its
// truth is the closed loop's). Both step once per cycle in user units; copies are values.
#pragma once

#include <cstddef>
#include <variant>
#include <vector>

#include "autoshaper/scenarios/servo_plant.hpp"
#include "autoshaper/sim/plant.hpp"

namespace autoshaper::host {

class Machine {
 public:
  explicit Machine(sim::FlexiblePlant plant) : plant_(std::move(plant)) {}
  explicit Machine(scenarios::ServoPlant plant) : plant_(std::move(plant)) {}

  double step(double target) {
    return std::visit([&](auto& p) { return p.step(target); }, plant_);
  }
  double step_for(double target, double duration_s) {
    return std::visit([&](auto& p) { return p.step_for(target, duration_s); }, plant_);
  }
  double position() const {
    return std::visit([](const auto& p) { return p.position(); }, plant_);
  }
  double target() const {
    return std::visit([](const auto& p) { return p.target(); }, plant_);
  }
  double time_s() const {
    return std::visit([](const auto& p) { return p.time_s(); }, plant_);
  }
  // The modes the tuner should find (for a servo axis: closed-loop, sorted by frequency).
  std::vector<sim::ModeTruth> truth() const {
    return std::visit([](const auto& p) { return std::vector<sim::ModeTruth>(p.truth()); }, plant_);
  }
  bool is_servo() const noexcept { return std::holds_alternative<scenarios::ServoPlant>(plant_); }
  // nullptr for a servo axis: drifts and payload changes act on a FlexiblePlant's modes.
  sim::FlexiblePlant* flexible() noexcept { return std::get_if<sim::FlexiblePlant>(&plant_); }
  const sim::FlexiblePlant* flexible() const noexcept {
    return std::get_if<sim::FlexiblePlant>(&plant_);
  }

 private:
  std::variant<sim::FlexiblePlant, scenarios::ServoPlant> plant_;
};

}  // namespace autoshaper::host
