// A servo axis as a real machine has it, for the scenario library: a motor (with the screw and
// coupling reflected to the axis) driven by a P position loop around a PI velocity loop, with
// optional velocity and acceleration feedforward and a force limit, friction with stiction,
// and a load made of modal bodies, each coupled to the motor by a spring-damper that may have
// backlash, a mildly hardening characteristic and a stiffness that depends on where the axis is.
//
// This is deliberately NOT the identification's model (a sum of ω²/(s²+2ζωs+ω²) driven by the
// target): the residual vibration of the load is a CLOSED-LOOP mode of motor, servo and load,
// and the ground truth comes from the eigenvalues of the linearized closed-loop state matrix.
//
// State (SI units): [θ, θ̇, ∫e_v, x_1, ẋ_1, ..., x_N, ẋ_N] with θ the motor position (m), e_v the
// velocity-loop error (m/s · s = m) and x_i the position of modal body i (m). The measured load
// position is y = Σ w_i x_i (w normalized to sum 1; y = θ when there is no flexible mode).
//
//   v_ref = Kp (r − θ) + k_vff ṙ                       position loop
//   F     = clamp(Kv (v_ref − θ̇) + Ki ∫(v_ref − θ̇) + k_aff M_total r̈, ±F_max)
//   M θ̈   = F − F_friction(θ̇) − Σ f_i,    m_i ẍ_i = f_i
//   f_i   = k_i(θ) s(θ − x_i) + c_i (θ̇ − ẋ_i),   s(d) = dz(d)(1 + h dz(d)²), dz = dead band
//
// Integrated by classical RK4 at a fixed internal step (default 50 µs, 20 kHz); the reference
// r(t) is continuous and piecewise linear (the drive interpolates its CSP set-points).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Dense>

namespace autoshaper::scenarios {

// One modal body of the load.
struct FlexibleMode {
  double mass_kg = 8.0;  // modal mass (> 0)
  // Frequency and damping of the body on its coupling with the motor held still (the
  // "motor-locked" mode, > 0). NOT the closed-loop frequency: that is in the truth.
  double frequency_hz = 35.0;
  double damping_ratio = 0.02;  // c = 2 ζ sqrt(k m), >= 0
  double weight = 1.0;          // share in the measured load position (> 0; normalized)
  // Relative change of the locked frequency per metre of motor position away from
  // `AxisMechanics::reference_position_m`: f(θ) = f (1 + slope (θ − θ_ref)); k follows as f².
  double frequency_slope_per_m = 0.0;
  // Hardening: spring force k dz (1 + h dz²), h in 1/m² (>= 0; 0: linear).
  double hardening_per_m2 = 0.0;
  double backlash_m = 0.0;  // full width of the dead band in the coupling (>= 0)
  // Whether the scenario means this mode to be found (the truth also demands a lightly damped
  // closed-loop pole pair for it).
  bool expected_identifiable = true;
};

// Friction on the motor: (F_c + (F_s − F_c) e^{−(v/v_s)²}) tanh(v/v_ε) + b v, a smooth
// Stribeck curve with stiction F_s. v_ε keeps it integrable at the fixed step.
struct FrictionModel {
  double coulomb_n = 0.0;                // F_c, >= 0
  double static_n = 0.0;                 // F_s, >= F_c (0: no stiction peak beyond F_c)
  double stribeck_velocity_m_s = 2e-3;   // v_s, > 0
  double smoothing_velocity_m_s = 1e-3;  // v_ε, > 0: below it friction acts like a damper
  double viscous_n_s_per_m = 5.0;        // b, >= 0
};

struct ServoGains {
  // Defaults: tuned(10 kg, 80 Hz, 15 Hz).
  double position_gain_per_s = 94.25;               // Kp (1/s), > 0
  double velocity_gain_n_s_per_m = 10053.0;         // Kv (N per m/s), > 0
  double velocity_integral_gain_n_per_m = 2.527e6;  // Ki (N per m of integrated error), >= 0
  double velocity_feedforward = 1.0;                // k_vff in [0, 1.5]
  double acceleration_feedforward = 1.0;            // k_aff in [0, 1.5] (× the total moving mass)
  double force_limit_n = 400.0;                     // F_max, > 0

  // A PI velocity loop with a double real pole at the bandwidth on the total mass (Kv = 2ωM,
  // Ki = ω²M) and Kp = 2π position_bandwidth_hz.
  static ServoGains tuned(double total_mass_kg, double velocity_bandwidth_hz,
                          double position_bandwidth_hz);
};

struct AxisMechanics {
  double motor_mass_kg = 2.0;  // motor, screw and coupling reflected to the axis (> 0)
  FrictionModel friction;
  ServoGains servo;
  std::vector<FlexibleMode> modes;    // empty: a rigid axis (y = θ); at most 6
  double reference_position_m = 0.0;  // where FlexibleMode::frequency_slope_per_m is zero
  double integration_step_s = 50e-6;  // fixed RK4 step, in (0, 1e-3]

  double total_mass_kg() const;
  // Names the bad field: "mode 2: damping_ratio must be >= 0, got -1".
  bool is_valid(std::string* error) const;
};

// A pole of the linearized closed loop.
struct ClosedLoopPole {
  double real_per_s = 0.0;     // Re λ
  double imag_rad_s = 0.0;     // Im λ >= 0 (one per conjugate pair)
  double frequency_hz = 0.0;   // |λ| / 2π (undamped natural frequency)
  double damping_ratio = 1.0;  // −Re λ / |λ| (1 for a real pole)
  // Share of this pole in the load's response to an acceleration step of the reference:
  // |residue of G(s)/s³ at λ| normalized over all poles (G = reference → load position).
  double share = 0.0;
  // |residue of G(s)/s³ at λ| (twice for a pair): the amplitude of this pole's term in the
  // load's response to a unit acceleration step of the reference, m per m/s².
  double step_amplitude_m_per_m_s2 = 0.0;
  int structural_mode = -1;  // index of the FlexibleMode it belongs to, -1 for the servo's
  bool is_complex() const { return imag_rad_s > 0.0; }
};

// The linearization at rest at motor position θ: friction by its slope at zero velocity
// (max(F_c, F_s)/v_ε + b: the small-amplitude case, exact while the motor's velocity during the
// ringing stays well under v_ε), backlash closed, no hardening, no force limit. Input columns:
// r, ṙ, r̈.
struct LinearizedAxis {
  Eigen::MatrixXd a;     // state matrix (3 + 2N square)
  Eigen::MatrixXd b;     // 3 columns
  Eigen::RowVectorXd c;  // load position
};
LinearizedAxis linearize(const AxisMechanics& mechanics, double position_m);

// Poles of the linearized closed loop at `position_m`, complex pairs once (Im > 0), sorted by
// frequency. Each lightly damped pair (ζ < 0.9) is matched to the structural mode with the
// nearest locked frequency (each mode once).
std::vector<ClosedLoopPole> closed_loop_poles(const AxisMechanics& mechanics, double position_m);

// The reference the drive follows: position r(t) (m), its slope ṙ and the feedforward
// acceleration r̈, at time t (s).
struct ReferenceSample {
  double position_m = 0.0;
  double velocity_m_s = 0.0;
  double acceleration_m_s2 = 0.0;
};
using ReferenceFunction = std::function<ReferenceSample(double t_s)>;

class ServoAxis {
 public:
  // At most 6 flexible modes: the state lives in fixed storage (no allocation per step).
  static constexpr int kMaxModes = 6;
  using State = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3 + 2 * kMaxModes, 1>;

  // Everything at rest at `position_m`. Throws std::invalid_argument for invalid mechanics.
  ServoAxis(AxisMechanics mechanics, double position_m);

  // Advances the state to `t_s` (>= time_s()) in fixed steps.
  void advance_to(double t_s, const ReferenceFunction& reference);
  // The load position at `t_s` >= time_s() without changing the state (a partial RK4 step
  // from the last grid point: the drive samples between steps).
  double load_position_at(double t_s, const ReferenceFunction& reference) const;

  double time_s() const noexcept { return time_s_; }
  double load_position() const noexcept;
  double motor_position() const noexcept { return state_(0); }
  const State& state() const noexcept { return state_; }
  void set_state(const State& state);  // same size
  const AxisMechanics& mechanics() const noexcept { return m_; }

 private:
  State derivative(const State& x, const ReferenceSample& r) const;
  void rk4(State& x, double t, double h, const ReferenceFunction& reference) const;

  AxisMechanics m_;
  std::vector<double> weights_;  // normalized
  std::vector<double> damping_;
  State state_;
  double time_s_ = 0.0;
  std::uint64_t steps_ = 0;
};

}  // namespace autoshaper::scenarios
