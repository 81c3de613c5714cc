// Constraint residuals of the numerical designer, templated on the scalar so that Ceres can
// differentiate them automatically (T = ceres::Jet) and the designer can evaluate them plainly
// (T = double). Internal to shaping/src.
#pragma once

#include <cmath>
#include <cstddef>
#include <numbers>
#include <vector>

namespace autoshaper::shaping::internal {

// One (a) or (b) block: the equalities at one design point.
struct EqualityBlock {
  double omega = 0.0;          // ω_m, rad/s
  double zeta = 0.0;           // ζ_m
  int order = 0;               // p
  bool vibration_form = false;  // false: (a) pairs (9)-(10); true: (b) limits of d^kV/dω^k
};

// One (c) sample: V(ω, ζ) <= tolerance.
struct InsensitivitySample {
  double omega = 0.0;
  double zeta = 0.0;
  double tolerance = 0.0;
};

struct ConstraintSpec {
  std::vector<EqualityBlock> blocks;
  std::vector<InsensitivitySample> samples;

  // 1 (the sum of amplitudes) + 2(p + 1) per block.
  std::size_t equality_count() const {
    std::size_t n = 1;
    for (const EqualityBlock& b : blocks) n += static_cast<std::size_t>(2 * (b.order + 1));
    return n;
  }
  std::size_t inequality_count() const { return samples.size(); }
};

// (V² - tol²) / (2 tol²) for one (c) sample, V = V(ω, ζ) (12): about the relative excess of V
// over its tolerance, and smooth where V = 0.
template <typename T>
T sample_excess(const InsensitivitySample& p, const T* t, const T* a, int n) {
  using std::cos;
  using std::exp;
  using std::sin;
  const std::size_t count = static_cast<std::size_t>(n);
  const T& t_last = t[count - 1];
  const double wd = p.omega * std::sqrt(1.0 - p.zeta * p.zeta);
  T re = T(0.0);
  T im = T(0.0);
  for (std::size_t i = 0; i < count; ++i) {
    // e^{-ζωt_N} folded into each term: every factor stays <= 1.
    const T grow = a[i] * exp(p.zeta * p.omega * (t[i] - t_last));
    re += grow * cos(wd * t[i]);
    im += grow * sin(wd * t[i]);
  }
  const double tol2 = p.tolerance * p.tolerance;
  return (re * re + im * im - tol2) / (2.0 * tol2);
}

// sample_excess for doubles with its gradient: d_delta[k] with respect to the gap
// δ_k = (t_{k+1} - t_k) / t_ref_s (k = 0..n-2), d_amp[i] with respect to a_i. With
// g_i = a_i e^{σ(t_i - t_N)}, σ = ζω, c_i = cos ω_d t_i, s_i = sin ω_d t_i, re = Σ g_i c_i,
// im = Σ g_i s_i: d re/d a_i = e^{σ(t_i - t_N)} c_i, d re/d t_i = g_i (σ c_i - ω_d s_i) and
// t_N also scales every term, d re/d t_N += -σ re (likewise im with s_i, c_i swapped);
// d excess = (re d re + im d im) / tol²; d/dδ_k = t_ref Σ_{i > k} d/dt_i.
// Hand-written because the (c) designs evaluate it millions of times: autodiff Jets were most
// of their run time.
inline double sample_excess_gradient(const InsensitivitySample& p, const double* t,
                                     const double* a, int n, double t_ref_s, double* d_delta,
                                     double* d_amp) {
  const std::size_t count = static_cast<std::size_t>(n);
  const double t_last = t[count - 1];
  const double sigma = p.zeta * p.omega;
  const double wd = p.omega * std::sqrt(1.0 - p.zeta * p.zeta);
  constexpr std::size_t kMax = 64;
  double ec[kMax];
  double es[kMax];
  double re = 0.0;
  double im = 0.0;
  for (std::size_t i = 0; i < count; ++i) {
    const double e = std::exp(sigma * (t[i] - t_last));
    ec[i] = e * std::cos(wd * t[i]);
    es[i] = e * std::sin(wd * t[i]);
    re += a[i] * ec[i];
    im += a[i] * es[i];
  }
  const double tol2 = p.tolerance * p.tolerance;
  // d excess / d t_i, accumulated from the last impulse down into the gap derivatives.
  double suffix = 0.0;
  for (std::size_t i = count; i-- > 0;) {
    d_amp[i] = (re * ec[i] + im * es[i]) / tol2;
    double dre = a[i] * (sigma * ec[i] - wd * es[i]);
    double dim = a[i] * (sigma * es[i] + wd * ec[i]);
    if (i + 1 == count) {
      dre -= sigma * re;
      dim -= sigma * im;
    }
    if (i == 0) break;
    suffix += (re * dre + im * dim) / tol2;
    d_delta[i - 1] = t_ref_s * suffix;
  }
  return (re * re + im * im - tol2) / (2.0 * tol2);
}

// Evaluates, for impulses at times t[0..n) (seconds, t[0] = 0, non-decreasing) with
// amplitudes a[0..n):
//  eq[0]   = sum a - 1;
//  (a) block, k = 0..p: Re and Im of  sum_i a_i w_k(t_i) e^{ζωt_i} e^{iω_d t_i}   (3)-(4), (9)-(10)
//  (b) block: k = 0 as (a), then for k = 1..p the 2-vector
//          e^{-ζωt_N} (Re, Im) sum_i a_i w_k(t_i) e^{ζωt_i} e^{iω_d t_i}
//          whose Euclidean norm is the limit of d^kV/dω^k (see vibration_derivative_limit) in
//          the same scaled units. Least squares sees the sum of squares, which is the same
//          (d^kV/dω^k)² whether the norm is given as one scalar or as its two components;
//          the components give Gauss-Newton a Jacobian of full rank, where the scalar norm is
//          a cone at the solution (rank 1) and the solver crawls;
//  with w_k(t) = (ω_d t / π)^k / k!: t^k made dimensionless so that every order weighs
//  about the same;
//  ineq[j] = sample_excess(sample j), unless with_samples is false (ineq unused).
template <typename T>
void evaluate_constraints(const ConstraintSpec& spec, const T* t, const T* a, int n, T* eq,
                          T* ineq, bool with_samples = true) {
  using std::cos;
  using std::exp;
  using std::sin;
  const std::size_t count = static_cast<std::size_t>(n);
  const T& t_last = t[count - 1];

  T sum = T(0.0);
  for (std::size_t i = 0; i < count; ++i) sum += a[i];
  std::size_t e = 0;
  eq[e++] = sum - 1.0;

  for (const EqualityBlock& b : spec.blocks) {
    const double wd = b.omega * std::sqrt(1.0 - b.zeta * b.zeta);
    const std::size_t orders = static_cast<std::size_t>(b.order) + 1;
    // Accumulate every order in one pass over the impulses.
    std::vector<T> re(orders, T(0.0));
    std::vector<T> im(orders, T(0.0));
    for (std::size_t i = 0; i < count; ++i) {
      const T grow = a[i] * exp(b.zeta * b.omega * t[i]);
      const T c = grow * cos(wd * t[i]);
      const T s = grow * sin(wd * t[i]);
      const T x = t[i] * (wd / std::numbers::pi);
      T w = T(1.0);
      for (std::size_t k = 0; k < orders; ++k) {
        if (k > 0) w = w * x / static_cast<double>(k);
        re[k] += w * c;
        im[k] += w * s;
      }
    }
    eq[e++] = re[0];
    eq[e++] = im[0];
    if (!b.vibration_form) {
      for (std::size_t k = 1; k < orders; ++k) {
        eq[e++] = re[k];
        eq[e++] = im[k];
      }
    } else {
      const T decay = exp(-b.zeta * b.omega * t_last);
      for (std::size_t k = 1; k < orders; ++k) {
        eq[e++] = decay * re[k];
        eq[e++] = decay * im[k];
      }
    }
  }

  if (!with_samples) return;
  for (std::size_t j = 0; j < spec.samples.size(); ++j) {
    ineq[j] = sample_excess(spec.samples[j], t, a, n);
  }
}

}  // namespace autoshaper::shaping::internal
