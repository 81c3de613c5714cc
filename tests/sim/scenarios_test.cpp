// The realistic scenario library: its truth against its own physics, its measurement and bus
// effects against their specification, and its logs against can_io's reader.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>
#include <sstream>
#include <vector>

#include <gtest/gtest.h>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/scenarios/scenario.hpp"
#include "autoshaper/scenarios/servo_axis.hpp"

namespace autoshaper::scenarios {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// A linear axis (no Coulomb friction, no backlash, no hardening) with two modes.
AxisMechanics linear_two_mode_axis() {
  AxisMechanics m;
  m.modes = {
      FlexibleMode{.mass_kg = 6.0, .frequency_hz = 18.0, .damping_ratio = 0.02},
      FlexibleMode{.mass_kg = 2.0, .frequency_hz = 55.0, .damping_ratio = 0.01, .weight = 0.5}};
  m.servo = ServoGains::tuned(m.total_mass_kg(), 80.0, 15.0);
  return m;
}

std::vector<CapturedFrame> frames_of(const Scenario& s) {
  std::vector<CapturedFrame> out;
  generate(s, [&](const CapturedFrame& f) { out.push_back(f); });
  return out;
}

// One axis at rest (no moves) for `seconds`.
Scenario quiet_scenario(double seconds) {
  Scenario s;
  s.name = "quiet";
  AxisScenario a;
  a.mechanics.modes = {FlexibleMode{}};
  a.motion.move_count = 0;
  a.motion.lead_in_s = seconds;
  a.motion.tail_s = 0.0;
  s.axes = {a};
  return s;
}

Scenario moving_scenario() {
  Scenario s;
  s.name = "moving";
  AxisScenario a;
  a.mechanics.modes = {FlexibleMode{}};
  a.mechanics.servo = ServoGains::tuned(a.mechanics.total_mass_kg(), 80.0, 15.0);
  a.motion.move_count = 4;
  a.motion.rest_s = 1.0;
  s.axes = {a};
  return s;
}

TEST(ScenarioDefaults, AreValid) {
  std::string error;
  EXPECT_TRUE(AxisMechanics{}.is_valid(&error)) << error;
  Scenario s;
  s.axes = {AxisScenario{}};
  EXPECT_TRUE(s.is_valid(&error)) << error;
}

TEST(ScenarioDefaults, InvalidFieldIsNamed) {
  Scenario s;
  s.axes = {AxisScenario{}};
  s.axes[0].mechanics.modes = {FlexibleMode{.mass_kg = 0.0}};
  std::string error;
  EXPECT_FALSE(s.is_valid(&error));
  EXPECT_NE(error.find("mode 1: mass_kg"), std::string::npos) << error;
  s.axes[0].mechanics.modes.clear();
  s.bus.sync_period_s = 0.1;
  EXPECT_FALSE(s.is_valid(&error));
  EXPECT_NE(error.find("sync_period_s"), std::string::npos) << error;
}

TEST(ScenarioDefaults, OverloadedBusIsRefused) {
  Scenario s;
  for (int n = 1; n <= 6; ++n) {
    AxisScenario a;
    a.node = n;
    s.axes.push_back(a);
  }
  std::string error;
  EXPECT_FALSE(s.is_valid(&error));
  EXPECT_NE(error.find("loaded"), std::string::npos) << error;
}

// Simulates a free response from deflected bodies and fits it by least squares on
// e^{σt}cos(ωt), e^{σt}sin(ωt) and e^{λt} with exactly the truth's poles; returns the largest
// misfit relative to the response's peak.
double modal_fit_misfit(const AxisMechanics& m, double deflection_m) {
  const std::vector<ClosedLoopPole> poles = closed_loop_poles(m, 0.0);
  ServoAxis axis(m, 0.0);
  ServoAxis::State x = axis.state();
  x(3) = deflection_m;                                 // body 1 deflected
  if (m.modes.size() > 1) x(5) = -0.5 * deflection_m;  // body 2 the other way
  axis.set_state(x);
  const ReferenceFunction hold = [](double) { return ReferenceSample{}; };
  std::vector<double> t, y;
  double peak = 0.0;
  for (int k = 0; k <= 1500; ++k) {
    const double tk = k * 1e-3;
    axis.advance_to(tk, hold);
    t.push_back(tk);
    y.push_back(axis.load_position());
    peak = std::max(peak, std::abs(y.back()));
  }
  Eigen::Index n_cols = 0;
  for (const auto& p : poles) n_cols += p.is_complex() ? 2 : 1;
  Eigen::MatrixXd basis(static_cast<Eigen::Index>(t.size()), n_cols);
  Eigen::VectorXd obs(static_cast<Eigen::Index>(t.size()));
  for (std::size_t k = 0; k < t.size(); ++k) {
    Eigen::Index c = 0;
    const auto r = static_cast<Eigen::Index>(k);
    for (const auto& p : poles) {
      const double e = std::exp(p.real_per_s * t[k]);
      if (p.is_complex()) {
        basis(r, c++) = e * std::cos(p.imag_rad_s * t[k]);
        basis(r, c++) = e * std::sin(p.imag_rad_s * t[k]);
      } else {
        basis(r, c++) = e;
      }
    }
    obs(r) = y[k];
  }
  const Eigen::VectorXd coef = basis.colPivHouseholderQr().solve(obs);
  return (basis * coef - obs).cwiseAbs().maxCoeff() / peak;
}

// The truth's poles explain the simulated free response of the linear plant (RK4 at 20 kHz
// against the eigenvalues of the state matrix).
TEST(ServoAxisTruth, EigenvaluesMatchSimulatedFreeResponse) {
  const AxisMechanics m = linear_two_mode_axis();
  EXPECT_LT(modal_fit_misfit(m, 1e-4), 1e-6);
  int structural = 0;
  for (const auto& p : closed_loop_poles(m, 0.0)) {
    if (p.structural_mode >= 0) {
      ++structural;
      EXPECT_LT(p.damping_ratio, 0.1);
    }
  }
  EXPECT_EQ(structural, 2);
}

// With Coulomb friction and stiction the truth linearizes friction by its slope at rest: a
// small ringing (motor velocity far under v_ε) follows those poles; without the slope the
// damping would be off by a third (the everything-together axes).
TEST(ServoAxisTruth, FrictionSlopeAtRestGivesTheSmallRingingPoles) {
  AxisMechanics m = linear_two_mode_axis();
  m.friction = {.coulomb_n = 15.0, .static_n = 20.0, .viscous_n_s_per_m = 8.0};
  EXPECT_LT(modal_fit_misfit(m, 1e-7), 1e-3);
  AxisMechanics viscous_only = m;
  viscous_only.friction = {.viscous_n_s_per_m = 8.0};
  const auto with = closed_loop_poles(m, 0.0), without = closed_loop_poles(viscous_only, 0.0);
  auto structural_damping = [](const std::vector<ClosedLoopPole>& poles) {
    for (const auto& p : poles) {
      if (p.structural_mode == 0) return p.damping_ratio;
    }
    return 0.0;
  };
  EXPECT_GT(structural_damping(with), 1.1 * structural_damping(without));
}

// A single lightly damped mode: the period of the simulated ringing is the truth's damped
// period (Im λ).
TEST(ServoAxisTruth, RingingPeriodMatchesTheTruth) {
  AxisMechanics m;
  m.modes = {FlexibleMode{.mass_kg = 8.0, .frequency_hz = 35.0, .damping_ratio = 0.02}};
  m.servo = ServoGains::tuned(m.total_mass_kg(), 80.0, 15.0);
  const std::vector<ClosedLoopPole> poles = closed_loop_poles(m, 0.0);
  const auto mode = std::find_if(poles.begin(), poles.end(),
                                 [](const ClosedLoopPole& p) { return p.structural_mode == 0; });
  ASSERT_NE(mode, poles.end());
  ServoAxis axis(m, 0.0);
  ServoAxis::State x = axis.state();
  x(3) = 1e-4;
  axis.set_state(x);
  const ReferenceFunction hold = [](double) { return ReferenceSample{}; };
  // Upward zero crossings of the load position after the servo's fast transient (0.2 s).
  std::vector<double> crossings;
  double prev = 0.0, prev_t = 0.0;
  for (int k = 0; k <= 40000; ++k) {
    const double tk = k * 50e-6;
    axis.advance_to(tk, hold);
    const double yk = axis.load_position();
    if (tk > 0.2 && prev < 0.0 && yk >= 0.0)
      crossings.push_back(prev_t + (tk - prev_t) * (-prev) / (yk - prev));
    prev = yk;
    prev_t = tk;
  }
  ASSERT_GT(crossings.size(), 20u);
  const double period =
      (crossings.back() - crossings.front()) / static_cast<double>(crossings.size() - 1);
  EXPECT_NEAR(1.0 / period, mode->imag_rad_s / kTwoPi, 1e-3 * mode->imag_rad_s / kTwoPi);
}

// A second way to the truth: the scenario's own noise-free decay after its first move (the
// true load position at the drive's sampling instants, from generate()), once the servo's real
// poles have died out, fitted by variable projection with one damped pair per truth mode and
// an offset. The fitted (f, ζ) must be the closed loop's eigenvalues (compute_truth) to far
// better than the identification's σ (σ_ζ/ζ ≈ 1e-3 on the clean baseline).
struct DecayFit {
  std::vector<double> frequency_hz, damping_ratio;
};

DecayFit fit_noise_free_decay(const std::vector<double>& t, const std::vector<double>& y,
                              std::vector<std::pair<double, double>> start /* (α, ω_d) */) {
  const auto n = static_cast<Eigen::Index>(t.size());
  const auto k = static_cast<Eigen::Index>(start.size());
  auto residual = [&](const Eigen::VectorXd& p) {
    Eigen::MatrixXd basis(n, 1 + 2 * k);
    for (Eigen::Index r = 0; r < n; ++r) {
      const double tr = t[static_cast<std::size_t>(r)] - t.front();
      basis(r, 0) = 1.0;
      for (Eigen::Index j = 0; j < k; ++j) {
        const double e = std::exp(-p(2 * j) * tr);
        basis(r, 1 + 2 * j) = e * std::cos(p(2 * j + 1) * tr);
        basis(r, 2 + 2 * j) = e * std::sin(p(2 * j + 1) * tr);
      }
    }
    const Eigen::VectorXd obs = Eigen::Map<const Eigen::VectorXd>(y.data(), n);
    const Eigen::VectorXd coef = basis.colPivHouseholderQr().solve(obs);
    return Eigen::VectorXd(obs - basis * coef);
  };
  Eigen::VectorXd p(2 * k);
  for (Eigen::Index j = 0; j < k; ++j) {
    p(2 * j) = start[static_cast<std::size_t>(j)].first;
    p(2 * j + 1) = start[static_cast<std::size_t>(j)].second;
  }
  for (int it = 0; it < 30; ++it) {
    const Eigen::VectorXd r0 = residual(p);
    Eigen::MatrixXd jac(n, 2 * k);
    for (Eigen::Index c = 0; c < 2 * k; ++c) {
      Eigen::VectorXd q = p;
      const double h = 1e-7 * std::max(1.0, std::abs(p(c)));
      q(c) += h;
      jac.col(c) = (residual(q) - r0) / h;
    }
    const Eigen::VectorXd step = jac.colPivHouseholderQr().solve(-r0);
    p += step;
    if (step.norm() < 1e-12 * p.norm()) break;
  }
  DecayFit out;
  for (Eigen::Index j = 0; j < k; ++j) {
    const double wn = std::hypot(p(2 * j), p(2 * j + 1));
    out.frequency_hz.push_back(wn / kTwoPi);
    out.damping_ratio.push_back(p(2 * j) / wn);
  }
  return out;
}

// The first rest of the scenario's first axis: true load positions of the TPDO1s from
// `after_s` past the move's end (the last sample more than 1 mm from the rest position) to
// 0.1 s before the next move.
void first_rest_decay(const Scenario& s, double after_s, std::vector<double>* t,
                      std::vector<double>* y) {
  std::vector<CapturedFrame> tpdo;
  generate(s, [&](const CapturedFrame& f) {
    if (f.kind == FrameKind::tpdo1 && f.node == s.axes[0].node) tpdo.push_back(f);
  });
  const double rest = s.axes[0].motion.targets_m.front();
  std::size_t end = 0;
  for (std::size_t i = 0; i < tpdo.size(); ++i) {
    if (tpdo[i].sample_time_s > 0.3 && std::abs(tpdo[i].load_position_m - rest) > 1e-3) end = i;
    if (end > 0 && tpdo[i].sample_time_s > tpdo[end].sample_time_s + 1.0) break;
  }
  const double t0 = tpdo[end].sample_time_s + after_s;
  const double t1 = tpdo[end].sample_time_s + s.axes[0].motion.rest_s - 0.1;
  for (const CapturedFrame& f : tpdo) {
    if (f.sample_time_s >= t0 && f.sample_time_s <= t1) {
      t->push_back(f.sample_time_s);
      y->push_back(f.load_position_m);
    }
  }
}

class TruthFromTheSimulatedDecay : public ::testing::TestWithParam<const char*> {};

TEST_P(TruthFromTheSimulatedDecay, AgreesWithTheLinearizedClosedLoop) {
  const auto s = make_scenario(GetParam(), 1);
  ASSERT_TRUE(s);
  const ScenarioTruth truth = compute_truth(*s);
  std::vector<std::pair<double, double>> start;
  std::vector<const ModeTruth*> modes;
  for (const ModeTruth& m : truth.nodes[0].modes) {
    if (m.structural_mode < 0 || m.damping_ratio > 0.3) continue;
    const double wn = kTwoPi * m.frequency_hz;
    // Started 0.5 % off the truth so that the fit has to find it.
    start.push_back({1.005 * m.damping_ratio * wn,
                     0.995 * wn * std::sqrt(1.0 - m.damping_ratio * m.damping_ratio)});
    modes.push_back(&m);
  }
  ASSERT_FALSE(modes.empty());
  std::vector<double> t, y;
  // 0.3 s after the move the slowest real pole of the servo (90/s) is down by e^{-27}.
  first_rest_decay(*s, 0.3, &t, &y);
  ASSERT_GT(t.size(), 500u);
  const DecayFit fit = fit_noise_free_decay(t, y, start);
  for (std::size_t j = 0; j < modes.size(); ++j) {
    std::ostringstream what;
    what.precision(8);
    what << GetParam() << ": mode " << j << " truth " << modes[j]->frequency_hz << " Hz ζ "
         << modes[j]->damping_ratio << ", fit " << fit.frequency_hz[j] << " Hz ζ "
         << fit.damping_ratio[j];
    SCOPED_TRACE(what.str());
    std::printf("%s\n", what.str().c_str());
    EXPECT_NEAR(fit.frequency_hz[j] / modes[j]->frequency_hz, 1.0, 1e-7);
    EXPECT_NEAR(fit.damping_ratio[j] / modes[j]->damping_ratio, 1.0, 1e-5);
  }
}

INSTANTIATE_TEST_SUITE_P(LinearScenarios, TruthFromTheSimulatedDecay,
                         ::testing::Values("clean-baseline", "three-modes-4-15-60hz",
                                           "close-modes-8pct", "ar1-noise-phi-0.6"));

TEST(ServoAxisTruth, OverdampedCouplingHasNoIdentifiableMode) {
  const auto s = make_scenario("no-mode-overdamped", 1);
  ASSERT_TRUE(s);
  const ScenarioTruth t = compute_truth(*s);
  ASSERT_EQ(t.nodes.size(), 1u);
  EXPECT_FALSE(t.nodes[0].identifiable());
}

TEST(ScenarioLibrary, EveryScenarioIsValidWithATruthThatAgreesWithItsIntent) {
  ASSERT_GE(scenario_list().size(), 17u);
  std::set<std::string_view> names;
  for (const ScenarioInfo& info : scenario_list()) {
    EXPECT_TRUE(names.insert(info.name).second) << info.name;
    EXPECT_FALSE(info.description.empty()) << info.name;
    const auto s = make_scenario(info.name, 7);
    ASSERT_TRUE(s) << info.name;
    std::string error;
    EXPECT_TRUE(s->is_valid(&error)) << info.name << ": " << error;
    const ScenarioTruth t = compute_truth(*s);
    for (const NodeTruth& n : t.nodes) {
      EXPECT_EQ(n.identifiable(), !s->expect_refusal) << info.name << " node " << n.node;
      if (n.identifiable()) {
        EXPECT_GT(n.residual_amplitude_m, 10 * n.noise_floor_m) << info.name;
      }
    }
  }
  EXPECT_FALSE(make_scenario("no-such-scenario", 1));
}

TEST(ScenarioLibrary, PositionDependentModeReportsItsLaw) {
  const ScenarioTruth t = compute_truth(*make_scenario("position-15pct", 1));
  const auto& modes = t.nodes.at(0).modes;
  const auto m =
      std::find_if(modes.begin(), modes.end(), [](const ModeTruth& x) { return x.identifiable; });
  ASSERT_NE(m, modes.end());
  ASSERT_EQ(m->position_law.size(), 2u);  // the two ends of the travel
  EXPECT_GT(m->frequency_max_hz / m->frequency_min_hz, 1.10);
  EXPECT_LT(m->frequency_max_hz / m->frequency_min_hz, 1.20);
}

TEST(ScenarioLibrary, ThreeModeScenarioHasThreeIdentifiableModes) {
  const ScenarioTruth t = compute_truth(*make_scenario("three-modes-4-15-60hz", 1));
  const auto& modes = t.nodes.at(0).modes;
  EXPECT_EQ(
      std::count_if(modes.begin(), modes.end(), [](const ModeTruth& x) { return x.identifiable; }),
      3);
}

TEST(Measurement, PositionIsQuantizedToTheEncoderCount) {
  Scenario s = moving_scenario();
  s.axes[0].measurement.white_noise_m = 0.0;
  s.axes[0].measurement.resolution_m = 5e-6;
  std::size_t n = 0;
  for (const CapturedFrame& f : frames_of(s)) {
    if (f.kind != FrameKind::tpdo1) continue;
    const auto counts =
        static_cast<std::int32_t>(f.data[2] | f.data[3] << 8 | f.data[4] << 16 | f.data[5] << 24);
    ASSERT_LE(std::abs(counts * 5e-6 - f.load_position_m), 2.5e-6 + 1e-12) << "cycle " << f.cycle;
    ++n;
  }
  EXPECT_GT(n, 1000u);
}

// φ and σ estimated from generated noise (the axis at rest, a fine encoder).
void check_ar1(double phi) {
  // 4 kHz SYNC: many samples for little simulated time (the test runs under ASan too).
  Scenario s = quiet_scenario(10.0);
  s.bus.sync_period_s = 250e-6;
  s.bus.tpdo_latency_min_s = s.bus.tpdo_latency_max_s = 60e-6;
  s.bus.rpdo_latency_s = 20e-6;
  s.axes[0].following_error_pdo = false;
  s.axes[0].sample_offset_s = 10e-6;
  s.axes[0].measurement = {
      .resolution_m = 1e-9, .white_noise_m = 0.0, .ar1_noise_m = 5e-6, .ar1_phi = phi};
  std::vector<double> e;
  for (const CapturedFrame& f : frames_of(s)) {
    if (f.kind != FrameKind::tpdo1) continue;
    const auto counts =
        static_cast<std::int32_t>(f.data[2] | f.data[3] << 8 | f.data[4] << 16 | f.data[5] << 24);
    e.push_back(counts * 1e-9 - f.load_position_m);
  }
  ASSERT_GT(e.size(), 39000u);
  double s0 = 0.0, s1 = 0.0;
  for (std::size_t k = 0; k < e.size(); ++k) {
    s0 += e[k] * e[k];
    if (k > 0) s1 += e[k] * e[k - 1];
  }
  const double phi_hat = s1 / s0;
  const double sigma_hat = std::sqrt(s0 / static_cast<double>(e.size()));
  // Standard error of φ̂ is sqrt((1 − φ²)/N) ≈ 0.005 here.
  EXPECT_NEAR(phi_hat, phi, 0.02) << "φ = " << phi;
  EXPECT_NEAR(sigma_hat, 5e-6, 0.05 * 5e-6) << "φ = " << phi;
}

TEST(Measurement, Ar1PhiIsRecoveredFromGeneratedNoise) {
  check_ar1(0.1);
  check_ar1(0.6);
}

TEST(Measurement, FloorVibrationIsPresentAtRest) {
  Scenario s = quiet_scenario(2.0);
  s.axes[0].measurement = {
      .resolution_m = 1e-9, .floor_vibration_m = 3e-6, .floor_vibration_hz = 50.0};
  double lo = 1e9, hi = -1e9;
  for (const CapturedFrame& f : frames_of(s)) {
    if (f.kind != FrameKind::tpdo1) continue;
    const auto counts =
        static_cast<std::int32_t>(f.data[2] | f.data[3] << 8 | f.data[4] << 16 | f.data[5] << 24);
    lo = std::min(lo, counts * 1e-9);
    hi = std::max(hi, counts * 1e-9);
  }
  EXPECT_NEAR(hi - lo, 6e-6, 0.1e-6);
}

TEST(CaptureTiming, HostBatchingGivesWholeMillisecondsNotBeforeTheFrame) {
  Scenario s = moving_scenario();
  s.bus.host_batch_s = 1e-3;
  s.bus.tpdo_latency_min_s = 60e-6;
  s.bus.tpdo_latency_max_s = 200e-6;
  const std::int64_t epoch_ns = s.bus.epoch_s * 1'000'000'000;
  std::map<std::int64_t, int> per_stamp;
  for (const CapturedFrame& f : frames_of(s)) {
    ASSERT_EQ(f.logged_ns % 1'000'000, 0) << "cycle " << f.cycle;
    const double true_ns = static_cast<double>(epoch_ns) + f.bus_time_s * 1e9;
    ASSERT_GE(static_cast<double>(f.logged_ns), true_ns - 1.0);
    ASSERT_LT(static_cast<double>(f.logged_ns), true_ns + 1e6);
    ++per_stamp[f.logged_ns];
  }
  int shared = 0;
  for (const auto& [stamp, n] : per_stamp) shared += n > 1 ? 1 : 0;
  EXPECT_GT(shared, static_cast<int>(per_stamp.size()) / 2)
      << "frames of one batch share a timestamp";
}

TEST(CaptureTiming, WithoutBatchingStampsAreTheReceiveTimeInMicroseconds) {
  const Scenario s = moving_scenario();
  const std::int64_t epoch_ns = s.bus.epoch_s * 1'000'000'000;
  for (const CapturedFrame& f : frames_of(s)) {
    ASSERT_EQ(f.logged_ns % 1000, 0);
    const double true_ns = static_cast<double>(epoch_ns) + f.bus_time_s * 1e9;
    ASSERT_GE(static_cast<double>(f.logged_ns), true_ns - 1.0);
    ASSERT_LT(static_cast<double>(f.logged_ns), true_ns + 1000.0);
  }
}

TEST(CaptureTiming, TpdoLatencyIsUniformBetweenItsBounds) {
  Scenario s = quiet_scenario(10.0);
  s.bus.tpdo_latency_min_s = 60e-6;
  s.bus.tpdo_latency_max_s = 200e-6;
  s.bus.rpdo_latency_s = 450e-6;  // the RPDOs after the TPDOs: no arbitration delay here
  const double frame_s = (47.0 + 48.0) / s.bus.bitrate_bps;
  std::vector<double> latency;
  for (const CapturedFrame& f : frames_of(s)) {
    if (f.kind == FrameKind::tpdo1) latency.push_back(f.bus_time_s - frame_s - f.sync_time_s);
  }
  ASSERT_GT(latency.size(), 9500u);
  std::sort(latency.begin(), latency.end());
  EXPECT_GE(latency.front(), 60e-6 - 1e-9);
  EXPECT_LE(latency.back(), 200e-6 + 1e-9);
  auto quantile = [&](double q) {
    return latency[static_cast<std::size_t>(q * static_cast<double>(latency.size() - 1))];
  };
  EXPECT_NEAR(quantile(0.25), 95e-6, 3e-6);
  EXPECT_NEAR(quantile(0.50), 130e-6, 3e-6);
  EXPECT_NEAR(quantile(0.75), 165e-6, 3e-6);
}

TEST(CaptureTiming, DriveSamplesAtTheSyncPlusItsOffset) {
  Scenario s = moving_scenario();
  s.bus.sync_jitter_s = 30e-6;
  s.axes[0].sample_offset_s = 25e-6;
  for (const CapturedFrame& f : frames_of(s)) {
    if (f.kind == FrameKind::tpdo1) {
      ASSERT_NEAR(f.sample_time_s - f.sync_time_s, 25e-6, 1e-12);
    }
  }
}

TEST(CaptureTiming, FramesAreLostAtTheConfiguredRate) {
  Scenario s = quiet_scenario(10.0);
  s.bus.sync_period_s = 250e-6;
  s.bus.tpdo_latency_min_s = s.bus.tpdo_latency_max_s = 60e-6;
  s.bus.rpdo_latency_s = 20e-6;
  s.axes[0].following_error_pdo = false;
  s.axes[0].sample_offset_s = 10e-6;
  s.bus.capture_loss_probability = 0.02;
  std::ostringstream log;
  const GenerationStats st = write_candump(s, log);
  ASSERT_GT(st.frames, 100000u);
  const double rate = static_cast<double>(st.frames_lost) / static_cast<double>(st.frames);
  // σ of the rate: sqrt(p (1 − p) / N) ≈ 0.0004.
  EXPECT_NEAR(rate, 0.02, 0.002);
  EXPECT_EQ(st.lines_written, st.frames - st.frames_lost);
}

TEST(CandumpLog, ParsesBackWithCanIoReader) {
  Scenario s = moving_scenario();
  s.bus.sync_counter_overflow = 240;
  std::ostringstream out;
  const GenerationStats st = write_candump(s, out);
  std::istringstream in(out.str());
  can_io::CandumpReader reader(in);  // strict: any malformed line throws
  can_io::CandumpRecord rec;
  std::uint64_t records = 0;
  std::map<std::uint32_t, std::uint64_t> per_id;
  std::int64_t last = 0;
  int last_counter = 0;
  while (reader.next(rec)) {
    ++records;
    ++per_id[rec.frame.id];
    EXPECT_EQ(rec.interface, "can0");
    ASSERT_GE(rec.timestamp.count(), last);
    last = rec.timestamp.count();
    if (rec.frame.id == 0x080) {
      ASSERT_EQ(rec.frame.len, 1);
      const int c = rec.frame.data[0];
      ASSERT_EQ(c, last_counter == 240 || last_counter == 0 ? 1 : last_counter + 1);
      last_counter = c;
    }
  }
  EXPECT_EQ(records, st.lines_written);
  EXPECT_EQ(per_id.size(), 4u);  // SYNC, RPDO1, TPDO1, TPDO2
  EXPECT_EQ(per_id[0x080], st.sync_cycles);
  EXPECT_EQ(per_id[0x201], st.sync_cycles);
  EXPECT_EQ(per_id[0x181], st.sync_cycles);
  EXPECT_EQ(per_id[0x281], st.sync_cycles);
}

TEST(CandumpLog, TwoInterfacesCarryTheSameNode) {
  std::ostringstream out;
  Scenario s = *make_scenario("two-interfaces", 3);
  for (AxisScenario& a : s.axes) a.motion.move_count = 2;
  write_candump(s, out);
  std::istringstream in(out.str());
  can_io::CandumpReader reader(in);
  can_io::CandumpRecord rec;
  std::map<std::string, std::uint64_t> tpdo1;
  while (reader.next(rec)) {
    if (rec.frame.id == 0x181) ++tpdo1[rec.interface];
  }
  ASSERT_EQ(tpdo1.size(), 2u);
  EXPECT_GT(tpdo1["can0"], 1000u);
  EXPECT_EQ(tpdo1["can0"],
            tpdo1["can1"]);  // one SYNC grid: both buses run to the longer axis's end
}

TEST(CandumpLog, SameSeedGivesTheSameLogAndAnotherSeedAnother) {
  auto log_of = [](std::uint64_t seed) {
    std::ostringstream out;
    Scenario s = *make_scenario("tpdo-jitter", seed);
    s.axes[0].motion.move_count = 3;
    write_candump(s, out);
    return out.str();
  };
  const std::string a = log_of(5), b = log_of(5), c = log_of(6);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(CandumpLog, TruthJsonHasTheFieldsAnIdentifierIsJudgedOn) {
  const nlohmann::json j = to_json(compute_truth(*make_scenario("clean-baseline", 1)));
  ASSERT_EQ(j["nodes"].size(), 1u);
  const auto& node = j["nodes"][0];
  EXPECT_EQ(node["node"], 1);
  EXPECT_EQ(node["interface"], "can0");
  EXPECT_DOUBLE_EQ(node["counts_per_unit"].get<double>(), 1000.0);
  bool found = false;
  for (const auto& m : node["modes"]) {
    if (!m["identifiable"].get<bool>()) continue;
    found = true;
    EXPECT_NEAR(m["frequency_hz"].get<double>(), 35.0, 5.0);
    EXPECT_LT(m["damping_ratio"].get<double>(), 0.1);
  }
  EXPECT_TRUE(found);
}

}  // namespace
}  // namespace autoshaper::scenarios
