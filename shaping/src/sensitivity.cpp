#include "autoshaper/shaping/sensitivity.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <complex>
#include <span>
#include <vector>

#include <fmt/format.h>

namespace autoshaper::shaping {
namespace {

// Below this, relative to the largest term, C and S count as zero and V has its corner.
constexpr double kZeroResidual = 1e-11;

struct Plant {
  double zw;  // ζω
  double wd;  // ω_d
  double beta;
};

Plant plant_of(const Mode& m) {
  const double beta = std::sqrt(1.0 - m.damping_ratio * m.damping_ratio);
  return {m.damping_ratio * m.natural_frequency_rad_s, beta * m.natural_frequency_rad_s, beta};
}

// Σ A_i w_i e^{ζω (t_i - t_ref)} (cos, sin)(ω_d t_i) for a per-impulse weight w_i.
template <typename Weight>
ResidualComponents weighted_sum(const Shaper& shaper, const Plant& p, double t_ref,
                                Weight weight) {
  ResidualComponents r;
  for (const Impulse& imp : shaper.impulses()) {
    const double e = imp.amplitude * weight(imp.time_s) * std::exp(p.zw * (imp.time_s - t_ref));
    r.c += e * std::cos(p.wd * imp.time_s);
    r.s += e * std::sin(p.wd * imp.time_s);
  }
  return r;
}

double scale_of(const Shaper& shaper) {
  double s = 0.0;
  for (const Impulse& imp : shaper.impulses()) s += std::abs(imp.amplitude);
  return s;
}

// dV/dx given the decay-scaled residual R̃ = e^{-ζωt_N}(C, S), its derivative
// R̃' = e^{-ζωt_N}(C', S'), and the derivative of the decay exponent (-d(ζω t_N)/dx).
double derivative_of_v(ResidualComponents r, ResidualComponents dr, double decay_rate,
                       double scale) {
  const double norm = std::hypot(r.c, r.s);
  if (norm <= kZeroResidual * scale) return std::hypot(dr.c, dr.s);  // (25)
  return decay_rate * norm + (r.c * dr.c + r.s * dr.s) / norm;     // (13)
}

}  // namespace

ResidualComponents residual_components(const Shaper& shaper, const Mode& plant) {
  return derivative_residual(shaper, plant, 0);
}

ResidualComponents derivative_residual(const Shaper& shaper, const Mode& plant, int p) {
  assert(p >= 0);
  return weighted_sum(shaper, plant_of(plant), 0.0,
                      [p](double t) { return p == 0 ? 1.0 : std::pow(t, p); });
}

ResidualComponents residual_components_domega(const Shaper& shaper, const Mode& plant) {
  // d/dω [e^{ζωt}(cos, sin)(βωt)] = t e^{ζωt} (ζ cos - β sin, ζ sin + β cos)
  const Plant p = plant_of(plant);
  const ResidualComponents d1 = derivative_residual(shaper, plant, 1);
  const double z = plant.damping_ratio;
  return {z * d1.c - p.beta * d1.s, z * d1.s + p.beta * d1.c};
}

ResidualComponents residual_components_dzeta(const Shaper& shaper, const Mode& plant) {
  // d/dζ [e^{ζωt}(cos, sin)(βωt)] = ωt e^{ζωt} (cos + (ζ/β) sin, sin - (ζ/β) cos)
  const Plant p = plant_of(plant);
  const ResidualComponents d1 = derivative_residual(shaper, plant, 1);
  const double w = plant.natural_frequency_rad_s;
  const double k = plant.damping_ratio / p.beta;
  return {w * (d1.c + k * d1.s), w * (d1.s - k * d1.c)};
}

double residual_vibration(const Shaper& shaper, const Mode& plant) {
  const ResidualComponents r = weighted_sum(shaper, plant_of(plant), shaper.duration_s(),
                                            [](double) { return 1.0; });
  return std::hypot(r.c, r.s);
}

double residual_vibration_domega(const Shaper& shaper, const Mode& plant) {
  const Plant p = plant_of(plant);
  const double tn = shaper.duration_s();
  const double decay = std::exp(-p.zw * tn);
  const ResidualComponents r = residual_components(shaper, plant);
  const ResidualComponents dr = residual_components_domega(shaper, plant);
  return derivative_of_v({decay * r.c, decay * r.s}, {decay * dr.c, decay * dr.s},
                         -plant.damping_ratio * tn, scale_of(shaper));
}

double residual_vibration_dzeta(const Shaper& shaper, const Mode& plant) {
  const Plant p = plant_of(plant);
  const double tn = shaper.duration_s();
  const double decay = std::exp(-p.zw * tn);
  const ResidualComponents r = residual_components(shaper, plant);
  const ResidualComponents dr = residual_components_dzeta(shaper, plant);
  return derivative_of_v({decay * r.c, decay * r.s}, {decay * dr.c, decay * dr.s},
                         -plant.natural_frequency_rad_s * tn, scale_of(shaper));
}

std::vector<SensitivityPoint> sensitivity_curve(const Shaper& shaper, double design_omega_rad_s,
                                                double plant_damping, double from_ratio,
                                                double to_ratio, std::size_t points) {
  validate_mode({design_omega_rad_s, plant_damping}, "sensitivity design mode");
  if (!(std::isfinite(from_ratio) && std::isfinite(to_ratio) && from_ratio > 0.0 &&
        to_ratio > from_ratio)) {
    throw InvalidArgument(fmt::format(
        "frequency ratios must be finite with 0 < from < to, got from {} to {}", from_ratio,
        to_ratio));
  }
  if (points < 2) throw InvalidArgument(fmt::format("need at least 2 points, got {}", points));
  std::vector<SensitivityPoint> out;
  out.reserve(points);
  for (std::size_t i = 0; i < points; ++i) {
    const double ratio =
        from_ratio + (to_ratio - from_ratio) * static_cast<double>(i) / static_cast<double>(points - 1);
    const Mode plant{ratio * design_omega_rad_s, plant_damping};
    const ResidualComponents r = residual_components(shaper, plant);
    out.push_back({ratio, r.c, r.s, residual_vibration(shaper, plant)});
  }
  return out;
}

std::optional<InsensitivityBand> insensitivity_band(const Shaper& shaper, const Mode& design,
                                                    double tolerance) {
  validate_mode(design, "design mode");
  if (!(std::isfinite(tolerance) && tolerance > 0.0)) {
    throw InvalidArgument(fmt::format("tolerance must be finite and > 0, got {}", tolerance));
  }
  // A hair of slack so that a shaper whose hump sits exactly at the tolerance (EI) counts
  // as inside it.
  const double v_limit = tolerance * (1.0 + 1e-9);
  auto v_at = [&](double ratio) {
    return residual_vibration(shaper,
                              {ratio * design.natural_frequency_rad_s, design.damping_ratio});
  };
  if (v_at(1.0) > v_limit) return std::nullopt;
  // Walk outward in fine steps until V exceeds the tolerance, then bisect the crossing.
  auto edge = [&](double direction, double limit) {
    constexpr double kStep = 1e-3;
    double inside = 1.0;
    for (double r = 1.0 + direction * kStep; direction * (limit - r) >= 0.0;
         r += direction * kStep) {
      if (v_at(r) > v_limit) {
        double outside = r;
        while (std::abs(outside - inside) > 1e-10) {
          const double mid = 0.5 * (inside + outside);
          (v_at(mid) > v_limit ? outside : inside) = mid;
        }
        return inside;
      }
      inside = r;
    }
    return limit;
  };
  return InsensitivityBand{edge(-1.0, 0.01), edge(+1.0, 10.0)};
}

WorstCase worst_residual_vibration(const Shaper& shaper, double omega_lo, double omega_hi,
                                   double zeta_lo, double zeta_hi, std::size_t frequency_points,
                                   std::size_t damping_points) {
  validate_mode({omega_lo, zeta_lo}, "lower corner");
  validate_mode({omega_hi, zeta_hi}, "upper corner");
  if (omega_hi < omega_lo || zeta_hi < zeta_lo) {
    throw InvalidArgument("worst-case range: upper bounds must not be below lower bounds");
  }
  if (frequency_points == 0 || damping_points == 0) {
    throw InvalidArgument("worst-case range: grids need at least one point");
  }
  auto at = [](double lo, double hi, std::size_t i, std::size_t n) {
    return n == 1 ? lo : lo + (hi - lo) * static_cast<double>(i) / static_cast<double>(n - 1);
  };
  // Along each damping ratio's line the frequency grid is uniform, so each impulse's term
  // A e^{ζω(t - T)} e^{iβωt} = A e^{zω}, z = ζ(t - T) + iβt, moves from one point to the next
  // by the factor e^{zh}: one complex multiply per impulse and point instead of an exp, a cos
  // and a sin (the check of a 24-impulse design on 401 × 9 points: 2.5-3 ms before). Started
  // afresh from the exact terms every kReseed points, so that rounding cannot build up; the
  // worst point's V is computed exactly.
  constexpr std::size_t kReseed = 64;
  using Complex = std::complex<double>;
  const std::span<const Impulse> impulses = shaper.impulses();
  const double duration = shaper.duration_s();
  const double h = frequency_points > 1 ? (omega_hi - omega_lo) / static_cast<double>(frequency_points - 1) : 0.0;
  std::vector<Complex> term(impulses.size()), step(impulses.size());
  WorstCase worst{-1.0, {}};
  for (std::size_t j = 0; j < damping_points; ++j) {
    const double zeta = at(zeta_lo, zeta_hi, j, damping_points);
    const double beta = std::sqrt(1.0 - zeta * zeta);
    for (std::size_t i = 0; i < frequency_points; ++i) {
      const double omega = at(omega_lo, omega_hi, i, frequency_points);
      Complex sum = 0.0;
      for (std::size_t k = 0; k < impulses.size(); ++k) {
        const Complex z(zeta * (impulses[k].time_s - duration), beta * impulses[k].time_s);
        if (i % kReseed == 0) {
          term[k] = impulses[k].amplitude * std::exp(z * omega);
          step[k] = std::exp(z * h);
        } else {
          term[k] *= step[k];
        }
        sum += term[k];
      }
      const double v = std::abs(sum);
      if (v > worst.v) worst = {v, Mode{omega, zeta}};
    }
  }
  worst.v = residual_vibration(shaper, worst.plant);
  return worst;
}

}  // namespace autoshaper::shaping
