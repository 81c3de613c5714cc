// Minimum-time shaping on a time grid: impulses may sit at each of the K + 1 times
// t_j = j D / K over [0, D] (every impulse count and every grid time searched at once). For a
// fixed D the amplitudes (>= 0, ΣA = 1) with V <= tol at a set of samples form a convex set:
// each V <= tol is |Σ A_j e^{ζω(t_j - D)} e^{iω_d t_j}| <= tol, replaced by a polygon of
// linear constraints on the rotated real part. Its emptiness is one small QP (the least-norm
// point), so D can be bisected. Used
//  - by the redesign (shortest_design.cpp) with the polygon inscribed in the circle (a
//    solution meets V <= tol at the samples) as the start of a multi-mode design (c): the
//    SQP from the convolution of per-mode designs ends in a longer local optimum or spends
//    the budget on its many impulses, from the grid's solution it polishes a near-global one;
//  - by bench_shortest_design with the circumscribed polygon (a relaxation, a lower bound) on
//    a fine grid as the reference minimum-time design.
// Internal to shaping/src (and the bench).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "autoshaper/shaping/shaper.hpp"

namespace autoshaper::shaping::internal {

// V(ω, ζ) <= tolerance.
struct GridSample {
  double omega = 0.0;
  double zeta = 0.0;
  double tolerance = 0.0;
};

struct GridDesignOptions {
  int intervals = 24;      // K
  int polygon_sides = 16;
  // The polygon inside the circle |z| <= tol (conservative) or around it (a relaxation).
  bool inscribed = true;
  // Bounds the QP's least-squares solves (none when < 0): past them the duration counts as
  // infeasible. Why: on an infeasible D the NNLS can take a solve per constraint row.
  int max_qp_solves = -1;
  // The seed's flatness (27) at these modes, (9)-(10) for p = 0, 1 as equalities.
  std::vector<Mode> flat;
  // V = 0 at these modes: (9) for p = 0 alone, as equalities.
  std::vector<Mode> zero;
};

// The least-norm amplitudes on the grid over [0, d] meeting every sample, or none (also when
// the QP fails). `work`, when given, is increased by the QP's cost in the units of
// NumericalDesignOptions::work_budget.
std::optional<Eigen::VectorXd> grid_amplitudes(std::span<const GridSample> samples, double d,
                                               const GridDesignOptions& options,
                                               std::uint64_t* work = nullptr);

// The grid's non-zero amplitudes over [0, d] as a shaper (from its first, ΣA made exactly 1).
Shaper grid_shaper(const Eigen::VectorXd& amplitudes, double d, std::string name);

// A grid shaper (grid_shaper, grid times `step` apart) with each run of impulses on adjacent
// grid times merged into one: its amplitude the run's sum, its time the amplitude-weighted
// mean. Why: the least-norm solution spreads an impulse over neighbouring grid times, and the
// SQP's steps cost the square of the impulse count.
Shaper merged_grid_shaper(const Shaper& grid, double step);

}  // namespace autoshaper::shaping::internal
