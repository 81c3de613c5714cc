// Internal: the two basis functions of one damped component, continuous through ζ = 1.
#pragma once

#include <cmath>

namespace autoshaper::identification::detail {

// A component (ω_n, ζ) spans, with u = (1 - ζ²) ω_n² τ² and E = e^{-ζω_n τ}:
//   P = E · C(u),           C(u) = cos √u  (u > 0),  cosh √-u  (u < 0),  1 at u = 0,
//   Q = ω_n τ E · S(u),     S(u) = sin √u / √u,      sinh √-u / √-u,      1 at u = 0.
// For ζ < 1 that is e^{-ατ} cos ω_d τ and e^{-ατ} sin(ω_d τ) / √(1 - ζ²); at ζ = 1 the critically
// damped e^{-ατ} and ω_n τ e^{-ατ}; for ζ > 1 two real exponentials at ω_n (ζ ∓ √(ζ² - 1)).
// C and S are entire in u, so P, Q and their derivatives are smooth in (ω_n, ζ) everywhere: a
// servo tail of two real poles is fitted as one pair with ζ > 1 instead of being pinned at a
// bound below 1. R = E · dS/du serves the Jacobian (below).
struct ComponentBasis {
  double p = 0.0;
  double q = 0.0;
  double r = 0.0;
};

inline ComponentBasis component_basis(double wn, double zeta, double tau) {
  const double alpha = zeta * wn;
  const double u = (1.0 - zeta * zeta) * wn * wn * tau * tau;
  ComponentBasis b;
  if (std::abs(u) < 1e-2) {
    // Series: the next terms are below 1e-13 relative.
    const double e = std::exp(-alpha * tau);
    const double c = 1.0 - u / 2.0 + u * u / 24.0 - u * u * u / 720.0 + u * u * u * u / 40320.0;
    const double s = 1.0 - u / 6.0 + u * u / 120.0 - u * u * u / 5040.0 + u * u * u * u / 362880.0;
    const double ds = -1.0 / 6.0 + u / 60.0 - u * u / 1680.0 + u * u * u / 90720.0;
    b.p = e * c;
    b.q = wn * tau * e * s;
    b.r = e * ds;
    return b;
  }
  double es = 0.0;  // E · S(u)
  if (u > 0.0) {
    const double x = std::sqrt(u);
    const double e = std::exp(-alpha * tau);
    b.p = e * std::cos(x);
    es = e * std::sin(x) / x;
  } else {
    // E cosh y and E sinh y from the two real exponentials (cosh alone overflows for long τ).
    const double y = std::sqrt(-u);
    const double slow = std::exp(-alpha * tau + y), fast = std::exp(-alpha * tau - y);
    b.p = 0.5 * (slow + fast);
    es = 0.5 * (slow - fast) / y;
  }
  b.q = wn * tau * es;
  b.r = (b.p - es) / (2.0 * u);  // dS/du = (C - S) / 2u
  return b;
}

// The scale between the stored sine coefficient (WindowCoefficients::sin_coeff) and Q's: below
// ζ = 1 the stored one multiplies e^{-ατ} sin ω_d τ (so that hypot(cos, sin) is the amplitude),
// from ζ = 1 on it multiplies Q itself. stored = q_coefficient / sine_scale.
inline double sine_scale(double zeta) { return zeta < 1.0 ? std::sqrt(1.0 - zeta * zeta) : 1.0; }

}  // namespace autoshaper::identification::detail
