// The ground truth of a scenario: the closed-loop poles of each axis's linearization.
#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "autoshaper/scenarios/scenario.hpp"
#include "detail.hpp"

namespace autoshaper::scenarios {
namespace {

// Below this ζ a closed-loop pair rings long enough to be identified from a free decay.
constexpr double kMaxIdentifiableDamping = 0.3;
// A pair whose ringing is not this many times the noise floor is buried in it (20 dB).
constexpr double kMinAmplitudeOverNoise = 10.0;

}  // namespace

double detail::first_move_residual(const AxisScenario& a, const detail::MovePlan& plan,
                                   double period_s) {
  if (plan.moves.empty()) return 0.0;
  const detail::TimedMove& first = plan.moves.front();
  const double end_s = first.start_s + first.move.duration_s() + a.drive_delay_cycles * period_s;
  const auto cycles = static_cast<std::uint64_t>(std::ceil((end_s + 1.2) / period_s)) + 2;
  const std::vector<std::int32_t> targets =
      detail::target_counts(plan, a.measurement.resolution_m, period_s, cycles);
  const detail::GridReference grid{&targets, period_s, a.measurement.resolution_m,
                                   a.drive_delay_cycles};
  const ReferenceFunction ref = [&grid](double t) { return grid(t); };
  ServoAxis axis(a.mechanics, static_cast<double>(targets.front()) * a.measurement.resolution_m);
  double peak = 0.0;
  const double step = 2e-4;
  for (double t = end_s + 0.1; t < end_s + 1.0; t += step) {
    axis.advance_to(t, ref);
    peak = std::max(peak, std::abs(axis.load_position() - first.move.end()));
  }
  return peak;
}

ScenarioTruth compute_truth(const Scenario& s) {
  std::string error;
  if (!s.is_valid(&error)) throw std::invalid_argument("scenario " + s.name + ": " + error);
  ScenarioTruth truth;
  truth.name = s.name;
  truth.description = s.description;
  truth.seed = s.seed;
  truth.expect_refusal = s.expect_refusal;
  truth.sync_period_s = s.bus.sync_period_s;
  truth.duration_s = s.duration_s();
  for (std::size_t i = 0; i < s.axes.size(); ++i) {
    const AxisScenario& a = s.axes[i];
    const AxisMechanics& m = a.mechanics;
    const detail::MovePlan plan = detail::plan_moves(a.motion, s.seed, i);
    NodeTruth node;
    node.interface = a.interface;
    node.node = a.node;
    // Counts per mm, rounded to 1e-9 so that 1 µm reads 1000, not 1000.0000000000001.
    node.counts_per_unit = std::round(1e-3 / a.measurement.resolution_m * 1e9) / 1e9;
    // Rest positions the moves visit (the first decay's first).
    std::vector<double> rests;
    for (const auto& mv : plan.moves) rests.push_back(mv.move.end());
    const MeasurementModel& meas = a.measurement;
    node.noise_floor_m =
        std::sqrt(meas.resolution_m * meas.resolution_m / 12.0 +
                  meas.white_noise_m * meas.white_noise_m + meas.ar1_noise_m * meas.ar1_noise_m);
    const double first = rests.empty() ? plan.start_position_m : rests.front();
    const std::vector<ClosedLoopPole> poles = closed_loop_poles(m, first);
    const bool moves_with_position =
        std::any_of(m.modes.begin(), m.modes.end(),
                    [](const FlexibleMode& f) { return f.frequency_slope_per_m != 0.0; });
    std::vector<double> law_positions;
    if (moves_with_position && !rests.empty()) {
      const auto [lo, hi] = std::minmax_element(rests.begin(), rests.end());
      const std::set<double> distinct(rests.begin(), rests.end());
      if (distinct.size() <= 9) {
        law_positions.assign(distinct.begin(), distinct.end());
      } else {
        for (int j = 0; j < 9; ++j) law_positions.push_back(*lo + (*hi - *lo) * j / 8.0);
      }
    }
    std::vector<std::vector<ClosedLoopPole>> along;
    for (double p : law_positions) along.push_back(closed_loop_poles(m, p));
    for (const ClosedLoopPole& p : poles) {
      if (!p.is_complex()) {
        node.real_poles.push_back({-p.real_per_s, p.share});
        continue;
      }
      ModeTruth t;
      t.frequency_hz = p.frequency_hz;
      t.damping_ratio = p.damping_ratio;
      t.share = p.share;
      t.amplitude_m = p.step_amplitude_m_per_m_s2 * a.motion.limits.acceleration;
      t.structural_mode = p.structural_mode;
      t.frequency_min_hz = t.frequency_max_hz = p.frequency_hz;
      if (p.structural_mode < 0) {
        t.note = "servo-loop pole pair";
      } else {
        const FlexibleMode& f = m.modes[static_cast<std::size_t>(p.structural_mode)];
        if (!f.expected_identifiable)
          t.note = "not meant to be identified in this scenario";
        else if (p.damping_ratio >= kMaxIdentifiableDamping)
          t.note =
              fmt::format("too damped (ζ {:.2f} >= {})", p.damping_ratio, kMaxIdentifiableDamping);
        else if (t.amplitude_m < kMinAmplitudeOverNoise * node.noise_floor_m) {
          t.note =
              fmt::format("ringing ~{:.2g} µm is under {}× the noise floor {:.2g} µm",
                          t.amplitude_m * 1e6, kMinAmplitudeOverNoise, node.noise_floor_m * 1e6);
        } else
          t.identifiable = true;
        if (f.backlash_m > 0.0)
          t.note += fmt::format("{}backlash {:.0f} µm: linear only in contact",
                                t.note.empty() ? "" : "; ", f.backlash_m * 1e6);
        if (f.hardening_per_m2 > 0.0)
          t.note += fmt::format("{}hardening spring: frequency rises with amplitude",
                                t.note.empty() ? "" : "; ");
        for (std::size_t j = 0; j < law_positions.size(); ++j) {
          for (const ClosedLoopPole& q : along[j]) {
            if (q.structural_mode != p.structural_mode) continue;
            t.position_law.push_back({law_positions[j], q.frequency_hz, q.damping_ratio});
            t.frequency_min_hz = std::min(t.frequency_min_hz, q.frequency_hz);
            t.frequency_max_hz = std::max(t.frequency_max_hz, q.frequency_hz);
          }
        }
      }
      node.modes.push_back(t);
    }
    for (const FlexibleMode& f : m.modes) {
      if (f.backlash_m > 0.0)
        node.nonlinearities.push_back(fmt::format("backlash {:.0f} µm", f.backlash_m * 1e6));
      if (f.hardening_per_m2 > 0.0)
        node.nonlinearities.push_back(
            fmt::format("hardening spring h = {:.3g} 1/m²", f.hardening_per_m2));
      if (f.frequency_slope_per_m != 0.0)
        node.nonlinearities.push_back("position-dependent stiffness");
    }
    if (m.friction.coulomb_n > 0.0 || m.friction.static_n > 0.0) {
      node.nonlinearities.push_back(
          fmt::format("Coulomb friction {:.3g} N, stiction {:.3g} N", m.friction.coulomb_n,
                      std::max(m.friction.static_n, m.friction.coulomb_n)));
    }
    node.residual_amplitude_m = detail::first_move_residual(a, plan, s.bus.sync_period_s);
    truth.nodes.push_back(std::move(node));
  }
  return truth;
}

nlohmann::json to_json(const ScenarioTruth& t) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const NodeTruth& n : t.nodes) {
    nlohmann::json modes = nlohmann::json::array();
    for (const ModeTruth& m : n.modes) {
      nlohmann::json law = nlohmann::json::array();
      for (const PositionPoint& p : m.position_law) {
        law.push_back({{"position_mm", p.position_m * 1e3},
                       {"frequency_hz", p.frequency_hz},
                       {"damping_ratio", p.damping_ratio}});
      }
      nlohmann::json j = {{"frequency_hz", m.frequency_hz},
                          {"damping_ratio", m.damping_ratio},
                          {"share", m.share},
                          {"amplitude_mm", m.amplitude_m * 1e3},
                          {"origin", m.structural_mode < 0 ? std::string("servo")
                                                           : fmt::format("structural mode {}",
                                                                         m.structural_mode + 1)},
                          {"identifiable", m.identifiable},
                          {"note", m.note},
                          {"frequency_min_hz", m.frequency_min_hz},
                          {"frequency_max_hz", m.frequency_max_hz}};
      if (!law.empty()) j["position_law"] = law;
      modes.push_back(j);
    }
    nlohmann::json real = nlohmann::json::array();
    for (const RealPoleTruth& r : n.real_poles)
      real.push_back({{"rate_per_s", r.rate_per_s},
                      {"time_constant_s", 1.0 / r.rate_per_s},
                      {"share", r.share}});
    nodes.push_back({{"interface", n.interface},
                     {"node", n.node},
                     {"counts_per_unit", n.counts_per_unit},
                     {"unit", "mm"},
                     {"identifiable", n.identifiable()},
                     {"modes", modes},
                     {"real_poles", real},
                     {"nonlinearities", n.nonlinearities},
                     {"residual_amplitude_mm", n.residual_amplitude_m * 1e3},
                     {"noise_floor_mm", n.noise_floor_m * 1e3}});
  }
  return {{"name", t.name},
          {"description", t.description},
          {"seed", t.seed},
          {"expect_refusal", t.expect_refusal},
          {"sync_period_s", t.sync_period_s},
          {"duration_s", t.duration_s},
          {"nodes", nodes}};
}

}  // namespace autoshaper::scenarios
