#include "autoshaper/shaping/designs.hpp"

#include <Eigen/Dense>

#include <array>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::shaping {
namespace {

constexpr double kPi = std::numbers::pi;

void validate_tolerance(double v_tol) {
  if (!std::isfinite(v_tol) || v_tol <= 0.0 || v_tol >= 1.0) {
    throw InvalidArgument(
        fmt::format("vibration tolerance must be in (0, 1), got {}", v_tol));
  }
}

double damped_period_s(const Mode& mode) { return 2.0 * kPi / mode.damped_frequency_rad_s(); }

// Impulses at i·spacing with the given amplitudes, normalised to sum 1.
Shaper evenly_spaced(std::string name, const std::vector<double>& amplitudes, double spacing_s) {
  double sum = 0.0;
  for (double a : amplitudes) sum += a;
  std::vector<Impulse> impulses;
  impulses.reserve(amplitudes.size());
  for (std::size_t i = 0; i < amplitudes.size(); ++i) {
    impulses.push_back({static_cast<double>(i) * spacing_s, amplitudes[i] / sum});
  }
  return Shaper(std::move(name), std::move(impulses));
}

// --- Extra-insensitive family --------------------------------------------------------------
//
// The h-hump EI shaper has n = h + 2 impulses. Its conditions, for the design damping ζ and
// frequency ratios r = ω/ω_m: W(r) = V(r)² equals V_tol² with dW/dr = 0 at h humps, and
// C = S = 0 at h + 1 zeros, humps and zeros alternating; ω_m itself is the middle hump (h
// odd) or the middle zero (h even). With ΣA = 1 that is 4h + 3 equations in the n amplitudes,
// n - 1 times and the 2h free ratios. For ζ = 0 the undamped closed forms below satisfy them
// exactly; for ζ > 0 Newton's method solves them, started from the undamped design.

std::vector<double> undamped_ei_amplitudes(int humps, double v) {
  switch (humps) {
    case 1:
      return {(1 + v) / 4, (1 - v) / 2, (1 + v) / 4};
    case 2: {
      const double x = std::cbrt(v * v * (std::sqrt(1 - v * v) + 1));
      const double a1 = (3 * x * x + 2 * x + 3 * v * v) / (16 * x);
      return {a1, 0.5 - a1, 0.5 - a1, a1};
    }
    case 3: {
      const double a1 = (1 + 3 * v + 2 * std::sqrt(2 * v * (v + 1))) / 16;
      const double a2 = (1 - v) / 4;
      return {a1, a2, 1 - 2 * (a1 + a2), a2, a1};
    }
    default:
      throw InvalidArgument(fmt::format("EI shapers have 1 to 3 humps, got {}", humps));
  }
}

struct HumpLayout {
  std::vector<double> hump_ratios;  // all humps, ω_m included when h is odd
  std::vector<double> zero_ratios;  // all zeros, ω_m included when h is even
};

// Locates the humps and zeros of an undamped shaper's V around ratio 1 on a fine grid.
HumpLayout locate_humps(const Shaper& shaper, const Mode& mode, int humps) {
  const Mode undamped{mode.natural_frequency_rad_s, 0.0};
  constexpr int kPoints = 4001;
  std::vector<double> r(kPoints), v(kPoints);
  for (int i = 0; i < kPoints; ++i) {
    r[i] = 0.2 + 1.6 * i / (kPoints - 1.0);
    v[i] = residual_vibration(shaper, {r[i] * undamped.natural_frequency_rad_s, 0.0});
  }
  HumpLayout layout;
  for (int i = 1; i + 1 < kPoints; ++i) {
    if (v[i] < v[i - 1] && v[i] <= v[i + 1] && v[i] < 1e-3) layout.zero_ratios.push_back(r[i]);
    if (v[i] > v[i - 1] && v[i] >= v[i + 1]) layout.hump_ratios.push_back(r[i]);
  }
  // Keep the h + 1 zeros nearest to ratio 1 and the h humps between them.
  auto by_distance = [](std::vector<double>& xs, std::size_t keep) {
    std::sort(xs.begin(), xs.end(),
              [](double a, double b) { return std::abs(a - 1) < std::abs(b - 1); });
    if (xs.size() > keep) xs.resize(keep);
    std::sort(xs.begin(), xs.end());
  };
  by_distance(layout.zero_ratios, static_cast<std::size_t>(humps + 1));
  std::erase_if(layout.hump_ratios, [&](double x) {
    return layout.zero_ratios.empty() || x < layout.zero_ratios.front() ||
           x > layout.zero_ratios.back();
  });
  return layout;
}

class HumpProblem {
 public:
  HumpProblem(const Mode& mode, int humps, double v_tol)
      : mode_(mode), humps_(humps), n_(humps + 2), v_tol_(v_tol) {}

  // x = [A_0..A_{n-1}, τ_1..τ_{n-1} (in damped periods), free hump ratios, free zero ratios]
  std::size_t size() const { return static_cast<std::size_t>(4 * humps_ + 3); }

  Shaper shaper(const Eigen::VectorXd& x) const {
    std::vector<Impulse> imp(static_cast<std::size_t>(n_));
    const double td = damped_period_s(mode_);
    double sum = 0.0;
    for (int i = 0; i < n_; ++i) sum += x[i];
    for (int i = 0; i < n_; ++i) {
      imp[static_cast<std::size_t>(i)] = {i == 0 ? 0.0 : x[n_ + i - 1] * td, x[i] / sum};
    }
    return Shaper("ei", std::move(imp));
  }

  // The hump and zero ratios of x, ω_m put back in the middle.
  HumpLayout layout(const Eigen::VectorXd& x) const {
    HumpLayout l;
    const int base = 2 * n_ - 1;
    const bool center_hump = humps_ % 2 == 1;
    const int free_humps = center_hump ? humps_ - 1 : humps_;
    for (int i = 0; i < free_humps; ++i) l.hump_ratios.push_back(x[base + i]);
    for (int i = 0; i < humps_ + 1 - (center_hump ? 0 : 1); ++i) {
      l.zero_ratios.push_back(x[base + free_humps + i]);
    }
    (center_hump ? l.hump_ratios : l.zero_ratios).push_back(1.0);
    return l;
  }

  Eigen::VectorXd residuals(const Eigen::VectorXd& x) const {
    Eigen::VectorXd f(static_cast<Eigen::Index>(size()));
    // ΣA = 1 on the raw amplitudes (the shaper normalises; this pins the scale).
    double sum = 0.0;
    for (int i = 0; i < n_; ++i) sum += x[i];
    Eigen::Index k = 0;
    f[k++] = sum - 1.0;
    // Times in order are not enforced here; a solution with crossed times is rejected later.
    std::vector<Impulse> imp(static_cast<std::size_t>(n_));
    const double td = damped_period_s(mode_);
    for (int i = 0; i < n_; ++i) {
      imp[static_cast<std::size_t>(i)] = {i == 0 ? 0.0 : x[n_ + i - 1] * td, x[i]};
    }
    const HumpLayout l = layout(x);
    const double tn = imp.back().time_s;
    auto at = [&](double ratio, auto&& use) {
      const double zw = mode_.damping_ratio * ratio * mode_.natural_frequency_rad_s;
      const double wd = ratio * mode_.damped_frequency_rad_s();
      double c = 0, s = 0, dc = 0, ds = 0;
      for (const Impulse& p : imp) {
        const double e = p.amplitude * std::exp(zw * (p.time_s - tn));
        const double ct = std::cos(wd * p.time_s), st = std::sin(wd * p.time_s);
        c += e * ct;
        s += e * st;
        // d/dr of e^{ζωr(t - t_N)}(cos, sin)(ω_d r t), per unit of r
        const double dz = mode_.damping_ratio * mode_.natural_frequency_rad_s * (p.time_s - tn);
        const double dw = mode_.damped_frequency_rad_s() * p.time_s;
        dc += e * (dz * ct - dw * st);
        ds += e * (dz * st + dw * ct);
      }
      use(c, s, dc, ds);
    };
    for (double r : l.hump_ratios) {
      at(r, [&](double c, double s, double dc, double ds) {
        f[k++] = c * c + s * s - v_tol_ * v_tol_;  // W = V_tol²
        f[k++] = 2 * (c * dc + s * ds);            // dW/dr = 0
      });
    }
    for (double r : l.zero_ratios) {
      at(r, [&](double c, double s, double, double) {
        f[k++] = c;
        f[k++] = s;
      });
    }
    return f;
  }

  Eigen::VectorXd initial_guess(const Shaper& undamped_design, const HumpLayout& guess) const {
    Eigen::VectorXd x(static_cast<Eigen::Index>(size()));
    const double k = zvd_k(mode_.damping_ratio);
    double sum = 0.0;
    for (int i = 0; i < n_; ++i) sum += undamped_design.impulses()[static_cast<std::size_t>(i)].amplitude * std::pow(k, i);
    for (int i = 0; i < n_; ++i) {
      x[i] = undamped_design.impulses()[static_cast<std::size_t>(i)].amplitude * std::pow(k, i) / sum;
    }
    for (int i = 1; i < n_; ++i) x[n_ + i - 1] = 0.5 * i;
    int j = 2 * n_ - 1;
    for (double r : guess.hump_ratios) {
      if (std::abs(r - 1.0) > 1e-6) x[j++] = r;
    }
    for (double r : guess.zero_ratios) {
      if (std::abs(r - 1.0) > 1e-6) x[j++] = r;
    }
    return x;
  }

 private:
  Mode mode_;
  int humps_;
  int n_;
  double v_tol_;
};

// Damped Newton with a central-difference Jacobian; the systems are small (7 to 15).
bool solve_newton(const HumpProblem& problem, Eigen::VectorXd& x) {
  const auto n = static_cast<Eigen::Index>(problem.size());
  Eigen::VectorXd f = problem.residuals(x);
  for (int iter = 0; iter < 100 && f.norm() > 1e-13; ++iter) {
    Eigen::MatrixXd jac(n, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      const double h = 1e-7 * std::max(1.0, std::abs(x[j]));
      Eigen::VectorXd xp = x, xm = x;
      xp[j] += h;
      xm[j] -= h;
      jac.col(j) = (problem.residuals(xp) - problem.residuals(xm)) / (2 * h);
    }
    const Eigen::VectorXd step = jac.colPivHouseholderQr().solve(-f);
    double t = 1.0;
    const double f0 = f.norm();
    for (; t > 1e-6; t *= 0.5) {
      const Eigen::VectorXd trial = x + t * step;
      const Eigen::VectorXd ft = problem.residuals(trial);
      if (ft.allFinite() && ft.norm() < f0) {
        x = trial;
        f = ft;
        break;
      }
    }
    if (t <= 1e-6) return false;
  }
  return f.norm() <= 1e-12;
}

Shaper hump_ei_shaper(const Mode& mode, int humps, double v_tol, std::string name) {
  validate_mode(mode);
  validate_tolerance(v_tol);
  const Shaper undamped = evenly_spaced(name, undamped_ei_amplitudes(humps, v_tol),
                                        damped_period_s({mode.natural_frequency_rad_s, 0.0}) / 2);
  if (mode.damping_ratio == 0.0) return undamped;
  const HumpProblem problem(mode, humps, v_tol);
  const HumpLayout guess = locate_humps(undamped, mode, humps);
  if (guess.zero_ratios.size() != static_cast<std::size_t>(humps + 1) ||
      guess.hump_ratios.size() != static_cast<std::size_t>(humps)) {
    throw InvalidArgument(fmt::format(
        "{}: cannot place {} humps for vibration tolerance {} (tolerance too large?)", name,
        humps, v_tol));
  }
  // Newton straight from the undamped design converges for small ζ; further out, follow the
  // solution by continuation in ζ (steps of at most 0.02), each step started from the last.
  const HumpProblem first({mode.natural_frequency_rad_s, 0.0}, humps, v_tol);
  Eigen::VectorXd x = problem.initial_guess(undamped, guess);
  bool ok = solve_newton(problem, x);
  if (!ok) {
    x = first.initial_guess(undamped, guess);
    const int steps = static_cast<int>(std::ceil(mode.damping_ratio / 0.02));
    ok = true;
    for (int i = 1; ok && i <= steps; ++i) {
      const double zeta = mode.damping_ratio * i / steps;
      ok = solve_newton(HumpProblem({mode.natural_frequency_rad_s, zeta}, humps, v_tol), x);
    }
  }
  bool ordered = ok;
  for (int i = 0; ok && i < humps + 2; ++i) ordered = ordered && x[i] > 0.0;
  for (int i = 1; ok && i < humps + 1; ++i) {
    ordered = ordered && x[humps + 2 + i] > x[humps + 1 + i];
  }
  if (!ordered) {
    throw InvalidArgument(fmt::format(
        "{}: no solution for damping ratio {} with vibration tolerance {} (the extra-insensitive "
        "conditions have none this far from undamped; use a numerical design)",
        name, mode.damping_ratio, v_tol));
  }
  Shaper s = problem.shaper(x);
  return Shaper(std::move(name), std::vector<Impulse>(s.impulses().begin(), s.impulses().end()));
}

}  // namespace

double zvd_k(double damping_ratio) {
  return std::exp(-damping_ratio * kPi / std::sqrt(1.0 - damping_ratio * damping_ratio));
}

Shaper zv_dn_shaper(const Mode& mode, int derivatives) {
  validate_mode(mode);
  if (derivatives < 0 || derivatives > 30) {
    throw InvalidArgument(
        fmt::format("number of derivative constraints must be in 0..30, got {}", derivatives));
  }
  const int n = derivatives + 1;  // binomial order
  const double k = zvd_k(mode.damping_ratio);
  std::vector<double> a(static_cast<std::size_t>(n + 1));
  double binom = 1.0, kp = 1.0;
  for (int i = 0; i <= n; ++i) {
    a[static_cast<std::size_t>(i)] = binom * kp;  // C(n, i) K^i; the sum is (1+K)^n
    binom = binom * (n - i) / (i + 1);
    kp *= k;
  }
  static constexpr std::array<const char*, 4> kNames{"zv", "zvd", "zvdd", "zvddd"};
  std::string name = derivatives < 4 ? kNames[static_cast<std::size_t>(derivatives)]
                                     : fmt::format("zv-d{}", derivatives);
  return evenly_spaced(std::move(name), a, kPi / mode.damped_frequency_rad_s());
}

Shaper mzv_shaper(const Mode& mode) {
  validate_mode(mode);
  // Undamped, A = (1 - 1/√2, √2 - 1, 1 - 1/√2) at phases 0, 3π/4, 3π/2 cancel exactly. With
  // damping, impulse i is scaled by K^i, K = e^{-(3/4)ζπ/√(1-ζ²)}, which cancels the
  // e^{ζω t_i} of (3)-(4), so C = S = 0 still holds at ω_m.
  const double k = std::exp(-0.75 * mode.damping_ratio * kPi /
                            std::sqrt(1.0 - mode.damping_ratio * mode.damping_ratio));
  const double a1 = 1.0 - 1.0 / std::numbers::sqrt2;
  return evenly_spaced("mzv", {a1, (std::numbers::sqrt2 - 1.0) * k, a1 * k * k},
                       0.375 * damped_period_s(mode));
}

Shaper ei_shaper(const Mode& mode, double v_tol) { return hump_ei_shaper(mode, 1, v_tol, "ei"); }
Shaper two_hump_ei_shaper(const Mode& mode, double v_tol) {
  return hump_ei_shaper(mode, 2, v_tol, "2hei");
}
Shaper three_hump_ei_shaper(const Mode& mode, double v_tol) {
  return hump_ei_shaper(mode, 3, v_tol, "3hei");
}

Shaper design_shaper(ShaperType type, const Mode& mode, double v_tol) {
  switch (type) {
    case ShaperType::kZv: return zv_shaper(mode);
    case ShaperType::kZvd: return zvd_shaper(mode);
    case ShaperType::kZvdd: return zvdd_shaper(mode);
    case ShaperType::kZvddd: return zvddd_shaper(mode);
    case ShaperType::kMzv: return mzv_shaper(mode);
    case ShaperType::kEi: return ei_shaper(mode, v_tol);
    case ShaperType::kTwoHumpEi: return two_hump_ei_shaper(mode, v_tol);
    case ShaperType::kThreeHumpEi: return three_hump_ei_shaper(mode, v_tol);
  }
  throw InvalidArgument("unknown shaper type");
}

const std::vector<ShaperType>& all_shaper_types() {
  static const std::vector<ShaperType> kAll{ShaperType::kZv,  ShaperType::kZvd,
                                            ShaperType::kZvdd, ShaperType::kZvddd,
                                            ShaperType::kMzv, ShaperType::kEi,
                                            ShaperType::kTwoHumpEi, ShaperType::kThreeHumpEi};
  return kAll;
}

std::string_view to_string(ShaperType type) {
  switch (type) {
    case ShaperType::kZv: return "zv";
    case ShaperType::kZvd: return "zvd";
    case ShaperType::kZvdd: return "zvdd";
    case ShaperType::kZvddd: return "zvddd";
    case ShaperType::kMzv: return "mzv";
    case ShaperType::kEi: return "ei";
    case ShaperType::kTwoHumpEi: return "2hei";
    case ShaperType::kThreeHumpEi: return "3hei";
  }
  return "?";
}

ShaperType shaper_type_from_string(std::string_view name) {
  for (ShaperType t : all_shaper_types()) {
    if (to_string(t) == name) return t;
  }
  throw InvalidArgument(fmt::format(
      "unknown shaper '{}' (expected one of zv, zvd, zvdd, zvddd, mzv, ei, 2hei, 3hei)", name));
}

Shaper convolve_all(const std::vector<Shaper>& shapers) {
  Shaper out;
  for (const Shaper& s : shapers) out = out.size() == 1 && out.duration_s() == 0.0 ? s : out.convolve(s);
  return out;
}

}  // namespace autoshaper::shaping
