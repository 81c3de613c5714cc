// Internals shared by the scenario sources.
#pragma once

#include <cstddef>
#include <cstdint>
#include <random>
#include <vector>

#include "autoshaper/scenarios/scenario.hpp"

namespace autoshaper::scenarios::detail {

// One random stream per purpose and index, so that one effect's draws never shift another's.
enum class Stream : std::uint32_t { motion = 1, noise = 2, sync_jitter = 3, latency = 4, loss = 5 };
std::mt19937_64 stream(std::uint64_t seed, Stream purpose, std::size_t index);

struct TimedMove {
  double start_s = 0.0;
  sim::PointToPointMove move;
};

struct MovePlan {
  double start_position_m = 0.0;
  std::vector<TimedMove> moves;
  double end_s = 0.0;
  double position(double t) const;  // the host's trajectory
};
MovePlan plan_moves(const MotionProgram& program, std::uint64_t seed, std::size_t axis_index);

// The host's targets on the SYNC grid, in counts.
std::vector<std::int32_t> target_counts(const MovePlan& plan, double resolution_m, double period_s,
                                        std::uint64_t cycles);

// What the drive makes of the targets: linear interpolation one period behind (see .cpp).
struct GridReference {
  const std::vector<std::int32_t>* counts = nullptr;
  double period_s = 1e-3;
  double resolution_m = 1e-6;
  int delay_cycles = 1;
  ReferenceSample operator()(double t) const;
};

double frame_duration_s(std::size_t len, double bitrate_bps);

// Peak load deviation from the end position 0.1-1 s after the first move, noise-free (m).
double first_move_residual(const AxisScenario& axis, const MovePlan& plan, double period_s);

}  // namespace autoshaper::scenarios::detail
