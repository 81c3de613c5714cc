// Changes of a mode's frequency while the machine runs: a payload change (a step) or a slow
// drift (a ramp), starting at a time or at the start of a given move.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "autoshaper/sim/plant.hpp"

namespace autoshaper::sim {

struct FrequencyDrift {
  std::size_t mode = 0;             // index into the plant's modes
  double relative_change = -0.3;    // the frequency becomes (1 + change) x its value at start
  std::optional<double> at_time_s;  // start at this simulated time ...
  std::optional<int> at_move;       // ... or at the start of this move (1-based)
  double ramp_s = 0.0;              // 0: a step; else a linear ramp over this long
  bool is_valid(std::string* error) const;
};

// "[MODE:]CHANGE@WHEN[+RAMP]" with MODE 1-based (default 1), CHANGE a relative change
// ("-30%" or "-0.3"), WHEN "move10" or "12.5s" (or "12.5"), RAMP in seconds ("2s"):
// "-30%@move10", "2:+5%@20s+10s". Throws shaping::InvalidArgument saying what is wrong.
FrequencyDrift parse_drift(std::string_view spec);
std::string to_string(const FrequencyDrift& drift);

// Applies drifts to a plant as time passes and moves start.
class DriftSchedule {
 public:
  DriftSchedule() = default;
  // Throws shaping::InvalidArgument when a drift names a mode the plant does not have.
  DriftSchedule(std::vector<FrequencyDrift> drifts, const FlexiblePlant& plant);

  // Call once per cycle before the plant steps, with the 1-based index of the move in
  // progress (0 before the first). Returns true when it changed a frequency.
  bool update(FlexiblePlant& plant, double time_s, int move);
  const std::vector<FrequencyDrift>& drifts() const { return drifts_; }

 private:
  struct Active {
    FrequencyDrift drift;
    double base_hz = 0.0;
    std::optional<double> started_s;
    bool done = false;
  };
  std::vector<Active> active_;
  std::vector<FrequencyDrift> drifts_;
};

// Counts moves from the target stream alone (as the virtual axis sees it): a move starts
// when the target leaves a value it held for at least `rest_cycles` cycles.
class MoveCounter {
 public:
  explicit MoveCounter(std::size_t rest_cycles = 20, double tolerance = 0.5)
      : rest_cycles_(rest_cycles), tolerance_(tolerance) {}
  // Returns true on the cycle a new move starts.
  bool update(double target) noexcept;
  int moves() const noexcept { return moves_; }

 private:
  std::size_t rest_cycles_;
  double tolerance_;
  double held_ = 0.0;
  std::size_t still_ = 0;
  bool started_ = false;
  bool resting_ = true;
  int moves_ = 0;
};

}  // namespace autoshaper::sim
