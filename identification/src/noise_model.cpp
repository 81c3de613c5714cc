#include "autoshaper/identification/noise_model.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "autoshaper/identification/segmentation.hpp"

namespace autoshaper::identification {

std::vector<std::uint8_t> run_history(std::span<const double> time_s) {
  std::vector<std::uint8_t> h(time_s.size(), 0);
  const double limit = 1.5 * median_sample_period(time_s);
  for (std::size_t i = 1; i < time_s.size(); ++i) {
    const double dt = time_s[i] - time_s[i - 1];
    h[i] = dt > limit ? 0 : static_cast<std::uint8_t>(std::min<int>(h[i - 1] + 1, 255));
  }
  return h;
}

namespace {

// Levinson-Durbin on autocovariances c[0..P]: the order-j predictors and their innovation
// variances for j = 0..P (stops early if the recursion degenerates).
void levinson(std::span<const double> c, std::vector<std::vector<double>>& pred,
              std::vector<double>& v) {
  pred.assign(1, {});
  v.assign(1, c[0]);
  for (std::size_t j = 1; j < c.size(); ++j) {
    const std::vector<double>& a = pred.back();
    if (!(v.back() > 0.0)) break;
    double acc = c[j];
    for (std::size_t l = 1; l < j; ++l) acc -= a[l - 1] * c[j - l];
    const double k = acc / v.back();
    if (!(std::abs(k) < 1.0)) break;
    std::vector<double> next(j);
    for (std::size_t l = 1; l < j; ++l) next[l - 1] = a[l - 1] - k * a[j - l - 1];
    next[j - 1] = k;
    pred.push_back(std::move(next));
    v.push_back(v.back() * (1.0 - k * k));
  }
}

ArNoise from_levinson(const std::vector<std::vector<double>>& pred, const std::vector<double>& v,
                      std::size_t p) {
  ArNoise n;
  n.process_variance = v[0];
  n.innovation_variance = v[p];
  if (p == 0) return n;
  n.ar = pred[p];
  n.predictors.assign(pred.begin(), pred.begin() + static_cast<std::ptrdiff_t>(p + 1));
  n.scale.resize(p + 1);
  for (std::size_t j = 0; j <= p; ++j) n.scale[j] = std::sqrt(v[p] / v[j]);
  return n;
}

}  // namespace

ArNoise estimate_ar_noise(std::span<const std::span<const double>> residuals,
                          std::span<const std::span<const std::uint8_t>> histories,
                          std::size_t max_order) {
  assert(residuals.size() == histories.size());
  std::vector<double> c(max_order + 1, 0.0);
  double total = 0.0;
  for (std::size_t w = 0; w < residuals.size(); ++w) {
    const auto r = residuals[w];
    const auto h = histories[w];
    double mean = 0.0;
    for (const double x : r) mean += x;
    mean /= std::max<double>(1.0, static_cast<double>(r.size()));
    total += static_cast<double>(r.size());
    for (std::size_t i = 0; i < r.size(); ++i) {
      const double xi = r[i] - mean;
      c[0] += xi * xi;
      for (std::size_t k = 1; k <= max_order && k <= h[i]; ++k) c[k] += xi * (r[i - k] - mean);
    }
  }
  ArNoise white;
  if (!(total > static_cast<double>(4 * max_order + 8)) || !(c[0] > 0.0)) return white;
  for (double& x : c) x /= total;
  std::vector<std::vector<double>> pred;
  std::vector<double> v;
  levinson(c, pred, v);
  std::size_t best = 0;
  double best_bic = total * std::log(v[0]);
  for (std::size_t p = 1; p < v.size(); ++p) {
    const double bic = total * std::log(v[p]) + static_cast<double>(p) * std::log(total);
    if (bic < best_bic) {
      best_bic = bic;
      best = p;
    }
  }
  return from_levinson(pred, v, best);
}

ArNoise ar_noise_from_coefficients(std::vector<double> ar) {
  const std::size_t p = ar.size();
  if (p == 0) return {};
  // Step-down: reflection coefficients and the lower-order predictors.
  std::vector<std::vector<double>> pred(p + 1);
  pred[p] = ar;
  std::vector<double> k(p + 1, 0.0);
  for (std::size_t j = p; j >= 1; --j) {
    const std::vector<double>& a = pred[j];
    k[j] = a[j - 1];
    assert(std::abs(k[j]) < 1.0);
    std::vector<double> lower(j - 1);
    for (std::size_t l = 1; l < j; ++l)
      lower[l - 1] = (a[l - 1] + k[j] * a[j - l - 1]) / (1.0 - k[j] * k[j]);
    pred[j - 1] = std::move(lower);
  }
  // Innovation variances relative to v_0 = 1.
  std::vector<double> v(p + 1, 1.0);
  for (std::size_t j = 1; j <= p; ++j) v[j] = v[j - 1] * (1.0 - k[j] * k[j]);
  ArNoise n = from_levinson(pred, v, p);
  n.process_variance = 0.0;  // unknown: no data
  n.innovation_variance = 0.0;
  return n;
}

void whiten(const ArNoise& noise, std::span<const std::uint8_t> history, double* x,
            std::size_t n, std::size_t stride) {
  const std::size_t p = noise.order();
  if (p == 0) return;
  assert(history.size() >= n);
  for (std::size_t i = n; i-- > 0;) {
    const std::size_t j = std::min<std::size_t>(history[i], p);
    const std::vector<double>& a = noise.predictors[j];
    double e = x[i * stride];
    for (std::size_t l = 1; l <= j; ++l) e -= a[l - 1] * x[(i - l) * stride];
    x[i * stride] = e * noise.scale[j];
  }
}

}  // namespace autoshaper::identification
