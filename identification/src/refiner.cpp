// The only translation unit that includes Ceres (its headers compile slowly).
#include "autoshaper/identification/refiner.hpp"

#include <ceres/ceres.h>
#include <ceres/covariance.h>

#include <Eigen/Dense>
#include <array>
#include <cassert>
#include <cmath>
#include <fmt/format.h>
#include <memory>

namespace autoshaper::identification {

bool RefinerOptions::is_valid(std::string* error) const {
  auto fail = [error](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  if (max_iterations < 1)
    return fail(fmt::format("refiner.max_iterations must be >= 1, got {}", max_iterations));
  if (!(function_tolerance > 0.0) || !(parameter_tolerance > 0.0))
    return fail("refiner tolerances must be > 0");
  if (!(max_damping_ratio > 0.0 && max_damping_ratio < 1.0))
    return fail(
        fmt::format("refiner.max_damping_ratio must be in (0, 1), got {}", max_damping_ratio));
  return true;
}

namespace {

// Residuals r_i = s(τ_i) - y_i of one window. Parameter blocks: one (ω_n, ζ) block per mode,
// then the window's linear block [a_0, b_0, a_1, b_1, ..., c, (d)].
class WindowCost final : public ceres::CostFunction {
 public:
  // chirp_mode < modes: that mode's (β, γ) are a parameter block of its own (after the linear
  // one), its third harmonic two more linear coefficients (see chirped_mode); the other modes
  // are linear.
  WindowCost(const DecayView& window, std::size_t modes, bool fit_drift, double max_zeta,
             std::size_t chirp_mode, const ArNoise& noise)
      : window_(window),
        modes_(modes),
        drift_(fit_drift),
        max_zeta_(max_zeta),
        chirp_mode_(chirp_mode),
        noise_(noise) {
    if (!noise_.white()) history_ = run_history(window.time_s);
    terms_.resize(modes);
    set_num_residuals(static_cast<int>(window.time_s.size()));
    for (std::size_t m = 0; m < modes; ++m) mutable_parameter_block_sizes()->push_back(2);
    mutable_parameter_block_sizes()->push_back(static_cast<int>(linear_size()));
    if (chirp_mode_ < modes_) mutable_parameter_block_sizes()->push_back(2);
  }

  // [a_0, b_0, ..., c, (d), (p, q)]: the chirped mode's third harmonic last.
  std::size_t linear_size() const {
    return 2 * modes_ + 1 + (drift_ ? 1 : 0) + (chirp_mode_ < modes_ ? 2 : 0);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const std::size_t n = window_.time_s.size();
    const double* lin = parameters[modes_];
    const std::size_t nl = linear_size();
    // Outside the physical domain the step is refused (Ceres shrinks the trust region); this is
    // cheaper than bounds, which make Ceres add a projected line search.
    for (std::size_t m = 0; m < modes_; ++m) {
      if (!(parameters[m][0] > 0.0) || !(parameters[m][1] > 0.0) ||
          !(parameters[m][1] < max_zeta_))
        return false;
    }
    const bool reuse = same_modes(parameters);
    // What does not depend on the sample, once (the Jacobian's stores could alias the
    // parameters as far as the compiler knows: it would load and recompute them every sample).
    for (std::size_t m = 0; m < modes_; ++m) {
      ModeTerms& t = terms_[m];
      t.wn = parameters[m][0];
      t.z = parameters[m][1];
      t.beta = std::sqrt(std::max(1.0 - t.z * t.z, 1e-12));
      t.wd = t.wn * t.beta;
      t.rate = -t.z * t.wn;
      t.wz_beta = t.wn * t.z / t.beta;
      t.a = lin[2 * m];
      t.b = lin[2 * m + 1];
    }
    for (std::size_t i = 0; i < n; ++i) {
      const double tau = window_.time_s[i] - window_.start_s;
      double s = lin[2 * modes_] + (drift_ ? lin[2 * modes_ + 1] * tau : 0.0);
      for (std::size_t m = 0; m < modes_; ++m) {
        const ModeTerms& t = terms_[m];
        const double a = t.a, b = t.b;
        if (m == chirp_mode_) {
          s += chirped_mode(parameters, jacobians, i, tau, t.wn, t.z, a, b, lin);
          continue;
        }
        double* basis = &basis_[3 * (modes_ * i + m)];
        if (!reuse) {
          // One argument for both, so that they stay one sincos call (after the store to
          // basis[0], t.wd * tau would be computed again: the store could alias t).
          const double phase = t.wd * tau;
          basis[0] = std::exp(t.rate * tau);
          basis[1] = std::cos(phase);
          basis[2] = std::sin(phase);
        }
        const double e = basis[0], c = basis[1], sn = basis[2];
        const double u = e * (a * c + b * sn);
        s += u;
        if (jacobians) {
          const double du_dalpha = -tau * u;
          const double du_dwd = tau * e * (-a * sn + b * c);
          if (jacobians[m]) {
            jacobians[m][2 * i] = t.z * du_dalpha + t.beta * du_dwd;
            jacobians[m][2 * i + 1] = t.wn * du_dalpha - t.wz_beta * du_dwd;
          }
          if (jacobians[modes_]) {
            jacobians[modes_][nl * i + 2 * m] = e * c;
            jacobians[modes_][nl * i + 2 * m + 1] = e * sn;
          }
        }
      }
      if (jacobians && jacobians[modes_]) {
        jacobians[modes_][nl * i + 2 * modes_] = 1.0;
        if (drift_) jacobians[modes_][nl * i + 2 * modes_ + 1] = tau;
      }
      residuals[i] = s - window_.value[i];
    }
    if (!noise_.white()) {
      // Generalized least squares: the same whitening filter on residuals and Jacobian columns.
      whiten(noise_, history_, residuals, n);
      if (jacobians) {
        for (std::size_t m = 0; m < modes_; ++m)
          if (jacobians[m])
            for (std::size_t c = 0; c < 2; ++c) whiten(noise_, history_, jacobians[m] + c, n, 2);
        if (jacobians[modes_])
          for (std::size_t c = 0; c < nl; ++c) whiten(noise_, history_, jacobians[modes_] + c, n, nl);
        if (chirp_mode_ < modes_ && jacobians[modes_ + 1])
          for (std::size_t c = 0; c < 2; ++c) whiten(noise_, history_, jacobians[modes_ + 1] + c, n, 2);
      }
    }
    return true;
  }

 private:
  // Whether the modes' (ω_n, ζ) are those basis_ holds (the envelope e^{-ζω_n τ}, cos ω_d τ and
  // sin ω_d τ of every sample and linear mode); if not, basis_ is to be filled for them. Ceres
  // evaluates each accepted step twice at the same point (the cost alone, then residuals and
  // Jacobian): the exp and sincos of the second evaluation, most of its cost, are not computed
  // again (and the values are the same, bit for bit). (The covariance's evaluation at the
  // solution comes after the last, refused or final, candidate's: it computes them.) The cache
  // makes Evaluate unsafe to call concurrently; the refiner solves on one thread and each
  // window has its own cost.
  bool same_modes(double const* const* parameters) const {
    bool same = !key_.empty();
    if (key_.empty()) {
      key_.resize(2 * modes_);
      basis_.resize(3 * modes_ * window_.time_s.size());
    }
    for (std::size_t m = 0; m < modes_; ++m) {
      for (std::size_t k = 0; k < 2; ++k) {
        same = same && key_[2 * m + k] == parameters[m][k];
        key_[2 * m + k] = parameters[m][k];
      }
    }
    return same;
  }

  // The chirped mode at sample i (parameter block modes_ + 1 = [β, γ]):
  //   u = e^{-ατ} (1 + γ e^{-2ατ}) (a cos θ + b sin θ) + e^{-3ατ} (p cos 3θ + q sin 3θ),
  //   θ = ω_d τ + β (1 - e^{-2ατ}), α = ζω_n:
  // β the extra phase, γ the envelope's correction and (p, q) the third harmonic, the terms of
  // a restoring force with a cubic part (∝ A² in the frequency, ∝ A³ in the signal).
  double chirped_mode(double const* const* parameters, double** jacobians, std::size_t i,
                      double tau, double wn, double z, double a, double b,
                      const double* lin) const {
    const std::size_t m = chirp_mode_;
    const std::size_t nl = linear_size();
    const double chirp = parameters[modes_ + 1][0];
    const double gamma = parameters[modes_ + 1][1];
    const double bz = std::sqrt(std::max(1.0 - z * z, 1e-12));
    const double e = std::exp(-z * wn * tau);
    const double e2 = e * e;
    const double g = 1.0 + gamma * e2;
    const double theta = wn * bz * tau + chirp * (1.0 - e2);
    const double c = std::cos(theta), sn = std::sin(theta);
    const double c3 = std::cos(3.0 * theta), s3 = std::sin(3.0 * theta);
    const double p = lin[nl - 2], q = lin[nl - 1];
    const double ab = a * c + b * sn;
    const double h = e2 * e * (p * c3 + q * s3);
    if (jacobians) {
      const double du_dtheta = e * g * (-a * sn + b * c) + 3.0 * e2 * e * (-p * s3 + q * c3);
      // ∂θ/∂α = 2βτ e^{-2ατ}; the envelopes: ∂/∂α [e(1 + γe²)] = -τe(g + 2γe²), ∂e³/∂α = -3τe³.
      const double du_dalpha = -tau * e * (g + 2.0 * gamma * e2) * ab - 3.0 * tau * h +
                               du_dtheta * 2.0 * chirp * tau * e2;
      const double du_dwd = tau * du_dtheta;
      if (jacobians[m]) {
        jacobians[m][2 * i] = z * du_dalpha + bz * du_dwd;
        jacobians[m][2 * i + 1] = wn * du_dalpha - (wn * z / bz) * du_dwd;
      }
      if (jacobians[modes_ + 1]) {
        jacobians[modes_ + 1][2 * i] = du_dtheta * (1.0 - e2);
        jacobians[modes_ + 1][2 * i + 1] = e2 * e * ab;
      }
      if (jacobians[modes_]) {
        jacobians[modes_][nl * i + 2 * m] = e * g * c;
        jacobians[modes_][nl * i + 2 * m + 1] = e * g * sn;
        jacobians[modes_][nl * i + nl - 2] = e2 * e * c3;
        jacobians[modes_][nl * i + nl - 1] = e2 * e * s3;
      }
    }
    return e * g * ab + h;
  }

  DecayView window_;
  std::size_t modes_;
  bool drift_;
  double max_zeta_;
  std::size_t chirp_mode_;  // >= modes_: none
  ArNoise noise_;
  std::vector<std::uint8_t> history_;  // run history of the samples (coloured noise only)
  mutable std::vector<double> key_;    // the (ω_n, ζ) of every mode basis_ was computed for
  mutable std::vector<double> basis_;  // see same_modes
  // One mode's parameters and what follows from them: rate = -ζω_n, wz_beta = ω_nζ/β = -∂ω_d/∂ζ.
  struct ModeTerms {
    double wn, z, beta, wd, rate, wz_beta, a, b;
  };
  mutable std::vector<ModeTerms> terms_;  // scratch of Evaluate, one per mode
};

}  // namespace

RefinerResult refine_decays(std::span<const DecayView> windows,
                            std::span<const DampedMode> initial, const RefinerOptions& options,
                            std::optional<std::size_t> chirp_mode) {
  RefinerResult result;
  const std::size_t nm = initial.size();
  if (windows.empty() || nm == 0) {
    result.message = "nothing to refine (no window or no initial mode)";
    return result;
  }
  assert(!chirp_mode || (*chirp_mode < nm && windows.size() == 1));
  const std::size_t chirp_index = chirp_mode.value_or(nm);
  const bool chirped = chirp_index < nm;
  std::array<double, 2> chirp = {chirped ? initial[chirp_index].chirp_rad : 0.0,
                                 chirped ? initial[chirp_index].amplitude_correction : 0.0};
  std::vector<std::array<double, 2>> mode_params(nm);
  for (std::size_t m = 0; m < nm; ++m) {
    mode_params[m] = {initial[m].natural_frequency_rad_s,
                      std::clamp(initial[m].damping_ratio, 1e-4, 0.99 * options.max_damping_ratio)};
  }
  const std::size_t nl = 2 * nm + 1 + (options.fit_drift ? 1 : 0) + (chirped ? 2 : 0);
  std::vector<std::vector<double>> linear(windows.size(), std::vector<double>(nl, 0.0));
  std::size_t samples = 0;
  std::vector<const WindowCost*> costs;

  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const WindowCoefficients c0 =
        fit_coefficients(windows[w], initial, options.fit_drift, nullptr, &options.noise);
    for (std::size_t m = 0; m < nm; ++m) {
      linear[w][2 * m] = c0.cos_coeff[m];
      linear[w][2 * m + 1] = c0.sin_coeff[m];
    }
    linear[w][2 * nm] = c0.offset;
    if (options.fit_drift) linear[w][2 * nm + 1] = c0.drift;
    samples += windows[w].time_s.size();
    std::vector<double*> blocks;
    for (std::size_t m = 0; m < nm; ++m) blocks.push_back(mode_params[m].data());
    blocks.push_back(linear[w].data());
    if (chirped) blocks.push_back(chirp.data());
    auto* cost = new WindowCost(windows[w], nm, options.fit_drift, options.max_damping_ratio,
                                chirp_index, options.noise);
    costs.push_back(cost);
    problem.AddResidualBlock(cost, nullptr, blocks);
  }
  result.num_samples = samples;
  result.num_parameters = 2 * nm + nl * windows.size() + (chirped ? 2 : 0);
  if (samples <= result.num_parameters) {
    result.message = fmt::format("{} samples for {} parameters", samples, result.num_parameters);
    return result;
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.gradient_tolerance = 1e-14;
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  solver_options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  result.converged = summary.IsSolutionUsable();
  result.message = summary.message;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.rss = 2.0 * summary.final_cost;
  result.noise_variance =
      result.rss / static_cast<double>(result.num_samples - result.num_parameters);
  for (std::size_t m = 0; m < nm; ++m) {
    const bool c = m == chirp_index;
    result.modes.push_back(DampedMode{mode_params[m][0], mode_params[m][1], c ? chirp[0] : 0.0,
                                      c ? chirp[1] : 0.0});
  }
  for (std::size_t w = 0; w < windows.size(); ++w) {
    WindowCoefficients c;
    for (std::size_t m = 0; m < nm; ++m) {
      c.cos_coeff.push_back(linear[w][2 * m]);
      c.sin_coeff.push_back(linear[w][2 * m + 1]);
    }
    c.offset = linear[w][2 * nm];
    c.drift = options.fit_drift ? linear[w][2 * nm + 1] : 0.0;
    if (chirped) {
      c.harmonic_mode = chirp_index;
      c.harmonic_cos = linear[w][nl - 2];
      c.harmonic_sin = linear[w][nl - 1];
    }
    result.windows.push_back(std::move(c));
  }
  result.covariance.assign(nm, Eigen::Matrix2d::Zero());
  if (!result.converged || !options.compute_covariance) return result;

  if (options.covariance_algorithm == CovarianceAlgorithm::ceres && !chirped) {
    // ceres::Covariance gives (JᵀJ)⁻¹, i.e. unit-variance residuals: scale by σ̂².
    ceres::Covariance::Options cov_options;
    cov_options.algorithm_type = ceres::SPARSE_QR;
    cov_options.num_threads = 1;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> pairs;
    for (std::size_t m = 0; m < nm; ++m)
      pairs.emplace_back(mode_params[m].data(), mode_params[m].data());
    if (!covariance.Compute(pairs, &problem)) return result;
    result.covariance_ok = true;
    for (std::size_t m = 0; m < nm; ++m) {
      double block[4];
      covariance.GetCovarianceBlock(mode_params[m].data(), mode_params[m].data(), block);
      Eigen::Matrix2d c;
      c << block[0], block[1], block[2], block[3];
      result.covariance[m] = c * result.noise_variance;
    }
    return result;
  }

  // Normal equations: JᵀJ accumulated window by window (modes first, then each window's
  // linear block), Jacobi-scaled, inverted by an eigendecomposition with a condition check.
  const auto p = static_cast<Eigen::Index>(result.num_parameters);
  // The chirp's (β, γ) (one window only) are the last columns of the shared block.
  const auto pm = static_cast<Eigen::Index>(2 * nm + (chirped ? 2 : 0));
  const auto pl = static_cast<Eigen::Index>(nl);
  Eigen::MatrixXd jtj = Eigen::MatrixXd::Zero(p, p);
  for (std::size_t w = 0; w < windows.size(); ++w) {
    const auto n = static_cast<Eigen::Index>(windows[w].time_s.size());
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jm(n, pm), jl(n, pl);
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>> jmodes(nm, Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>(n, 2));
    std::vector<const double*> params;
    std::vector<double*> jac;
    for (std::size_t m = 0; m < nm; ++m) {
      params.push_back(mode_params[m].data());
      jac.push_back(jmodes[m].data());
    }
    params.push_back(linear[w].data());
    jac.push_back(jl.data());
    Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> jchirp(n, 2);
    if (chirped) {
      params.push_back(chirp.data());
      jac.push_back(jchirp.data());
    }
    Eigen::VectorXd r(n);
    if (!costs[w]->Evaluate(params.data(), r.data(), jac.data())) return result;
    for (std::size_t m = 0; m < nm; ++m) jm.middleCols(static_cast<Eigen::Index>(2 * m), 2) = jmodes[m];
    if (chirped) jm.rightCols(2) = jchirp;
    const Eigen::Index off = pm + static_cast<Eigen::Index>(w) * pl;
    jtj.topLeftCorner(pm, pm) += jm.transpose() * jm;
    const Eigen::MatrixXd cross = jm.transpose() * jl;
    jtj.block(0, off, pm, pl) += cross;
    jtj.block(off, 0, pl, pm) += cross.transpose();
    jtj.block(off, off, pl, pl) += jl.transpose() * jl;
  }
  const Eigen::VectorXd d = jtj.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd scaled = d.asDiagonal() * jtj * d.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(scaled);
  if (es.info() != Eigen::Success) return result;
  const double lmax = es.eigenvalues().maxCoeff();
  const double lmin = es.eigenvalues().minCoeff();
  if (!(lmin > 1e-14 * lmax)) return result;  // rank-deficient: no covariance
  const Eigen::MatrixXd inv_scaled =
      es.eigenvectors() * es.eigenvalues().cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
  const Eigen::MatrixXd cov = d.asDiagonal() * inv_scaled * d.asDiagonal();
  result.covariance_ok = true;
  for (std::size_t m = 0; m < nm; ++m) {
    const auto i = static_cast<Eigen::Index>(2 * m);
    result.covariance[m] = cov.block<2, 2>(i, i) * result.noise_variance;
  }
  if (chirped) {
    const std::array<Eigen::Index, 3> idx = {static_cast<Eigen::Index>(2 * chirp_index),
                                             static_cast<Eigen::Index>(2 * chirp_index + 1),
                                             pm - 2};
    for (std::size_t r = 0; r < 3; ++r)
      for (std::size_t c = 0; c < 3; ++c)
        result.chirp_covariance(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) =
            cov(idx[r], idx[c]) * result.noise_variance;
  }
  return result;
}

}  // namespace autoshaper::identification
