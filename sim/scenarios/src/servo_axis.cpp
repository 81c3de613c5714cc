#include "autoshaper/scenarios/servo_axis.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

namespace autoshaper::scenarios {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

double locked_stiffness(const FlexibleMode& mode, double position_m, double reference_m) {
  const double f =
      mode.frequency_hz * (1.0 + mode.frequency_slope_per_m * (position_m - reference_m));
  const double w = kTwoPi * f;
  return mode.mass_kg * w * w;
}

double locked_damping(const FlexibleMode& mode) {
  const double w = kTwoPi * mode.frequency_hz;
  return 2.0 * mode.damping_ratio * mode.mass_kg * w;
}

}  // namespace

ServoGains ServoGains::tuned(double total_mass_kg, double velocity_bandwidth_hz,
                             double position_bandwidth_hz) {
  const double wv = kTwoPi * velocity_bandwidth_hz;
  ServoGains g;
  g.velocity_gain_n_s_per_m = 2.0 * wv * total_mass_kg;
  g.velocity_integral_gain_n_per_m = wv * wv * total_mass_kg;
  g.position_gain_per_s = kTwoPi * position_bandwidth_hz;
  return g;
}

double AxisMechanics::total_mass_kg() const {
  double m = motor_mass_kg;
  for (const auto& mode : modes) m += mode.mass_kg;
  return m;
}

bool AxisMechanics::is_valid(std::string* error) const {
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  auto non_negative = [](double v) { return std::isfinite(v) && v >= 0.0; };
  if (!positive(motor_mass_kg))
    return fail(fmt::format("motor_mass_kg must be > 0, got {}", motor_mass_kg));
  if (!(positive(integration_step_s) && integration_step_s <= 1e-3)) {
    return fail(fmt::format("integration_step_s must be in (0, 1e-3], got {}", integration_step_s));
  }
  if (!std::isfinite(reference_position_m)) return fail("reference_position_m must be finite");
  const FrictionModel& f = friction;
  if (!non_negative(f.coulomb_n))
    return fail(fmt::format("friction.coulomb_n must be >= 0, got {}", f.coulomb_n));
  if (!non_negative(f.static_n))
    return fail(fmt::format("friction.static_n must be >= 0, got {}", f.static_n));
  if (!positive(f.stribeck_velocity_m_s)) return fail("friction.stribeck_velocity_m_s must be > 0");
  if (!positive(f.smoothing_velocity_m_s))
    return fail("friction.smoothing_velocity_m_s must be > 0");
  if (!non_negative(f.viscous_n_s_per_m)) return fail("friction.viscous_n_s_per_m must be >= 0");
  const ServoGains& s = servo;
  if (!positive(s.position_gain_per_s))
    return fail(
        fmt::format("servo.position_gain_per_s must be > 0, got {}", s.position_gain_per_s));
  if (!positive(s.velocity_gain_n_s_per_m))
    return fail(fmt::format("servo.velocity_gain_n_s_per_m must be > 0, got {}",
                            s.velocity_gain_n_s_per_m));
  if (!non_negative(s.velocity_integral_gain_n_per_m))
    return fail("servo.velocity_integral_gain_n_per_m must be >= 0");
  if (!(std::isfinite(s.velocity_feedforward) && s.velocity_feedforward >= 0.0 &&
        s.velocity_feedforward <= 1.5)) {
    return fail(fmt::format("servo.velocity_feedforward must be in [0, 1.5], got {}",
                            s.velocity_feedforward));
  }
  if (!(std::isfinite(s.acceleration_feedforward) && s.acceleration_feedforward >= 0.0 &&
        s.acceleration_feedforward <= 1.5)) {
    return fail(fmt::format("servo.acceleration_feedforward must be in [0, 1.5], got {}",
                            s.acceleration_feedforward));
  }
  if (!positive(s.force_limit_n))
    return fail(fmt::format("servo.force_limit_n must be > 0, got {}", s.force_limit_n));
  if (modes.size() > 6) return fail(fmt::format("at most 6 modes, got {}", modes.size()));
  for (std::size_t i = 0; i < modes.size(); ++i) {
    const FlexibleMode& m = modes[i];
    const auto where = fmt::format("mode {}: ", i + 1);
    if (!positive(m.mass_kg))
      return fail(where + fmt::format("mass_kg must be > 0, got {}", m.mass_kg));
    if (!positive(m.frequency_hz))
      return fail(where + fmt::format("frequency_hz must be > 0, got {}", m.frequency_hz));
    if (!non_negative(m.damping_ratio))
      return fail(where + fmt::format("damping_ratio must be >= 0, got {}", m.damping_ratio));
    if (!positive(m.weight))
      return fail(where + fmt::format("weight must be > 0, got {}", m.weight));
    if (!std::isfinite(m.frequency_slope_per_m))
      return fail(where + "frequency_slope_per_m must be finite");
    if (!non_negative(m.hardening_per_m2)) return fail(where + "hardening_per_m2 must be >= 0");
    if (!non_negative(m.backlash_m)) return fail(where + "backlash_m must be >= 0");
    if (m.frequency_hz * kTwoPi * integration_step_s > 0.5) {
      return fail(where + fmt::format("frequency_hz {} is too high for integration_step_s {}",
                                      m.frequency_hz, integration_step_s));
    }
  }
  if (s.velocity_gain_n_s_per_m / motor_mass_kg * integration_step_s > 1.0) {
    return fail(fmt::format(
        "servo.velocity_gain_n_s_per_m / motor_mass_kg × integration_step_s = {:.3g} > 1: "
        "the velocity loop is too fast for the integration step",
        s.velocity_gain_n_s_per_m / motor_mass_kg * integration_step_s));
  }
  return true;
}

LinearizedAxis linearize(const AxisMechanics& m, double position_m) {
  const std::size_t n_modes = m.modes.size();
  const Eigen::Index n = static_cast<Eigen::Index>(3 + 2 * n_modes);
  LinearizedAxis lin;
  lin.a = Eigen::MatrixXd::Zero(n, n);
  lin.b = Eigen::MatrixXd::Zero(n, 3);
  lin.c = Eigen::RowVectorXd::Zero(n);
  const ServoGains& s = m.servo;
  const double M = m.motor_mass_kg;
  // v_ref = Kp (r − θ) + kvff ṙ; e = v_ref − v; F = Kv e + Ki I + kaff Mt r̈
  // θ̇ = v
  lin.a(0, 1) = 1.0;
  // v̇ = (F − b v − Σ f_i)/M
  lin.a(1, 0) = -s.velocity_gain_n_s_per_m * s.position_gain_per_s / M;
  // Friction's slope at rest: tanh(v/v_ε) makes Coulomb friction and stiction a damper of
  // max(F_c, F_s)/v_ε for motions under v_ε, which is what the motor does while the load rings.
  const FrictionModel& fr = m.friction;
  const double friction_slope =
      std::max(fr.coulomb_n, fr.static_n) / fr.smoothing_velocity_m_s + fr.viscous_n_s_per_m;
  lin.a(1, 1) = (-s.velocity_gain_n_s_per_m - friction_slope) / M;
  lin.a(1, 2) = s.velocity_integral_gain_n_per_m / M;
  lin.b(1, 0) = s.velocity_gain_n_s_per_m * s.position_gain_per_s / M;
  lin.b(1, 1) = s.velocity_gain_n_s_per_m * s.velocity_feedforward / M;
  lin.b(1, 2) = s.acceleration_feedforward * m.total_mass_kg() / M;
  // İ = e
  lin.a(2, 0) = -s.position_gain_per_s;
  lin.a(2, 1) = -1.0;
  lin.b(2, 0) = s.position_gain_per_s;
  lin.b(2, 1) = s.velocity_feedforward;
  double weight_sum = 0.0;
  for (const auto& mode : m.modes) weight_sum += mode.weight;
  for (std::size_t i = 0; i < n_modes; ++i) {
    const FlexibleMode& mode = m.modes[i];
    const double k = locked_stiffness(mode, position_m, m.reference_position_m);
    const double c = locked_damping(mode);
    const Eigen::Index xi = static_cast<Eigen::Index>(3 + 2 * i), ui = xi + 1;
    // f_i = k (θ − x_i) + c (v − u_i)
    lin.a(1, 0) -= k / M;
    lin.a(1, 1) -= c / M;
    lin.a(1, xi) += k / M;
    lin.a(1, ui) += c / M;
    lin.a(xi, ui) = 1.0;
    lin.a(ui, 0) = k / mode.mass_kg;
    lin.a(ui, 1) = c / mode.mass_kg;
    lin.a(ui, xi) = -k / mode.mass_kg;
    lin.a(ui, ui) = -c / mode.mass_kg;
    lin.c(xi) = mode.weight / weight_sum;
  }
  if (n_modes == 0) lin.c(0) = 1.0;
  return lin;
}

std::vector<ClosedLoopPole> closed_loop_poles(const AxisMechanics& m, double position_m) {
  const LinearizedAxis lin = linearize(m, position_m);
  Eigen::EigenSolver<Eigen::MatrixXd> es(lin.a, true);
  const Eigen::VectorXcd lambda = es.eigenvalues();
  const Eigen::MatrixXcd v = es.eigenvectors();
  const Eigen::MatrixXcd w = v.inverse();  // rows: left eigenvectors
  const Eigen::Index n = lambda.size();
  std::vector<ClosedLoopPole> poles;
  std::vector<double> weight;
  double total = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    const std::complex<double> l = lambda(j);
    if (l.imag() < -1e-9 * std::abs(l)) continue;  // the conjugate's twin is kept
    // Residue of G(s)/s³ (an acceleration step) at λ: C v_j w_j (B0 + B1 λ + B2 λ²) / λ³; a
    // pair counts twice.
    const std::complex<double> cv = (lin.c.cast<std::complex<double>>() * v.col(j))(0);
    const Eigen::VectorXcd bin = lin.b.col(0).cast<std::complex<double>>() +
                                 l * lin.b.col(1).cast<std::complex<double>>() +
                                 l * l * lin.b.col(2).cast<std::complex<double>>();
    const std::complex<double> wb = (w.row(j) * bin)(0);
    const double a =
        std::abs(cv * wb / (l * l * l)) * (std::abs(l.imag()) > 1e-9 * std::abs(l) ? 2.0 : 1.0);
    ClosedLoopPole p;
    p.real_per_s = l.real();
    p.imag_rad_s = std::abs(l.imag()) > 1e-9 * std::abs(l) ? l.imag() : 0.0;
    p.frequency_hz = std::abs(l) / kTwoPi;
    p.damping_ratio = p.imag_rad_s > 0.0 ? -l.real() / std::abs(l) : 1.0;
    p.step_amplitude_m_per_m_s2 = a;
    poles.push_back(p);
    weight.push_back(a);
    total += a;
  }
  for (std::size_t j = 0; j < poles.size(); ++j)
    poles[j].share = total > 0.0 ? weight[j] / total : 0.0;
  std::vector<std::size_t> order(poles.size());
  for (std::size_t j = 0; j < order.size(); ++j) order[j] = j;
  // Match structural modes to lightly damped pairs, nearest locked frequency first.
  std::vector<bool> taken(poles.size(), false);
  for (std::size_t i = 0; i < m.modes.size(); ++i) {
    const double f = m.modes[i].frequency_hz * (1.0 + m.modes[i].frequency_slope_per_m *
                                                          (position_m - m.reference_position_m));
    double best = 1e300;
    std::size_t best_j = poles.size();
    for (std::size_t j = 0; j < poles.size(); ++j) {
      if (taken[j] || !poles[j].is_complex() || poles[j].damping_ratio >= 0.9) continue;
      const double d = std::abs(std::log(poles[j].frequency_hz / f));
      if (d < best) best = d, best_j = j;
    }
    if (best_j < poles.size()) {
      taken[best_j] = true;
      poles[best_j].structural_mode = static_cast<int>(i);
    }
  }
  std::sort(poles.begin(), poles.end(), [](const ClosedLoopPole& a, const ClosedLoopPole& b) {
    return a.frequency_hz < b.frequency_hz;
  });
  return poles;
}

ServoAxis::ServoAxis(AxisMechanics mechanics, double position_m) : m_(std::move(mechanics)) {
  std::string error;
  if (!m_.is_valid(&error)) throw std::invalid_argument("axis mechanics: " + error);
  double sum = 0.0;
  for (const auto& mode : m_.modes) sum += mode.weight;
  for (const auto& mode : m_.modes) {
    weights_.push_back(mode.weight / sum);
    damping_.push_back(locked_damping(mode));
  }
  state_ = State::Zero(static_cast<Eigen::Index>(3 + 2 * m_.modes.size()));
  state_(0) = position_m;
  for (std::size_t i = 0; i < m_.modes.size(); ++i)
    state_(static_cast<Eigen::Index>(3 + 2 * i)) = position_m;
}

void ServoAxis::set_state(const State& state) {
  if (state.size() != state_.size())
    throw std::invalid_argument("ServoAxis::set_state: wrong size");
  state_ = state;
}

double ServoAxis::load_position() const noexcept {
  if (m_.modes.empty()) return state_(0);
  double y = 0.0;
  for (std::size_t i = 0; i < weights_.size(); ++i)
    y += weights_[i] * state_(static_cast<Eigen::Index>(3 + 2 * i));
  return y;
}

ServoAxis::State ServoAxis::derivative(const State& x, const ReferenceSample& r) const {
  const ServoGains& s = m_.servo;
  const FrictionModel& fr = m_.friction;
  const double theta = x(0), v = x(1), integral = x(2);
  const double v_ref =
      s.position_gain_per_s * (r.position_m - theta) + s.velocity_feedforward * r.velocity_m_s;
  const double e = v_ref - v;
  const double f_unsat = s.velocity_gain_n_s_per_m * e +
                         s.velocity_integral_gain_n_per_m * integral +
                         s.acceleration_feedforward * m_.total_mass_kg() * r.acceleration_m_s2;
  const double f = std::clamp(f_unsat, -s.force_limit_n, s.force_limit_n);
  // Conditional integration: no windup while saturated in the direction of the error.
  const bool saturated = std::abs(f_unsat) > s.force_limit_n && (f_unsat > 0.0) == (e > 0.0);
  const double stick =
      fr.static_n > fr.coulomb_n
          ? (fr.static_n - fr.coulomb_n) *
                std::exp(-(v / fr.stribeck_velocity_m_s) * (v / fr.stribeck_velocity_m_s))
          : 0.0;
  const double friction =
      (fr.coulomb_n + stick) * std::tanh(v / fr.smoothing_velocity_m_s) + fr.viscous_n_s_per_m * v;
  State dx(x.size());
  double coupling = 0.0;
  for (std::size_t i = 0; i < m_.modes.size(); ++i) {
    const FlexibleMode& mode = m_.modes[i];
    const Eigen::Index xi = static_cast<Eigen::Index>(3 + 2 * i), ui = xi + 1;
    const double d = theta - x(xi);
    const double half = 0.5 * mode.backlash_m;
    const double dz = d > half ? d - half : d < -half ? d + half : 0.0;
    const double k = locked_stiffness(mode, theta, m_.reference_position_m);
    const double fi = k * dz * (1.0 + mode.hardening_per_m2 * dz * dz) + damping_[i] * (v - x(ui));
    coupling += fi;
    dx(xi) = x(ui);
    dx(ui) = fi / mode.mass_kg;
  }
  dx(0) = v;
  dx(1) = (f - friction - coupling) / m_.motor_mass_kg;
  dx(2) = saturated ? 0.0 : e;
  return dx;
}

void ServoAxis::rk4(State& x, double t, double h, const ReferenceFunction& reference) const {
  const ReferenceSample r0 = reference(t), r1 = reference(t + 0.5 * h), r2 = reference(t + h);
  const State k1 = derivative(x, r0);
  const State k2 = derivative(x + 0.5 * h * k1, r1);
  const State k3 = derivative(x + 0.5 * h * k2, r1);
  const State k4 = derivative(x + h * k3, r2);
  x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

void ServoAxis::advance_to(double t_s, const ReferenceFunction& reference) {
  const double h = m_.integration_step_s;
  // Steps are counted, not accumulated, so that the grid does not drift over long logs.
  while (static_cast<double>(steps_ + 1) * h <= t_s + 1e-12) {
    rk4(state_, time_s_, h, reference);
    ++steps_;
    time_s_ = static_cast<double>(steps_) * h;
  }
}

double ServoAxis::load_position_at(double t_s, const ReferenceFunction& reference) const {
  const double h = t_s - time_s_;
  if (h <= 1e-15) return load_position();
  State x = state_;
  rk4(x, time_s_, h, reference);
  if (m_.modes.empty()) return x(0);
  double y = 0.0;
  for (std::size_t i = 0; i < weights_.size(); ++i)
    y += weights_[i] * x(static_cast<Eigen::Index>(3 + 2 * i));
  return y;
}

}  // namespace autoshaper::scenarios
