// A dense solver for small strictly convex quadratic programs
//   min ½ pᵀ B p + cᵀ p   subject to   C p <= d,
// by Lawson and Hanson's reduction (Solving Least Squares Problems, ch. 23): with B = L Lᵀ
// and z = Lᵀ p + L⁻¹ c the problem is the least-distance program min |z| s.t. G z >= h,
// whose solution comes from the non-negative least squares problem
// min |E u - f|, u >= 0, E = [Gᵀ; hᵀ], f = (0, .., 0, 1) (the same path as SLSQP's). Exact
// (active-set) and fast for the tens of variables and constraints of the (c) designs.
// Internal to shaping/src.
#pragma once

#include <Eigen/Dense>

#include <cmath>
#include <vector>

namespace autoshaper::shaping::internal {

// Lawson-Hanson NNLS: min |E u - f| over u >= 0. False when it did not converge (within
// max_solves least-squares solves, when given). `solves` counts them.
inline bool nnls(const Eigen::MatrixXd& e, const Eigen::VectorXd& f, Eigen::VectorXd* u_out,
                 int max_solves = -1, int* solves = nullptr) {
  const Eigen::Index n = e.cols();
  Eigen::VectorXd u = Eigen::VectorXd::Zero(n);
  std::vector<bool> passive(static_cast<std::size_t>(n), false);
  const double tol = 1e-12 * std::max(1.0, e.cwiseAbs().maxCoeff()) * std::max(1.0, f.norm());
  const int max_iterations = 3 * static_cast<int>(n) + 30;
  int done = 0;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    const Eigen::VectorXd w = e.transpose() * (f - e * u);
    Eigen::Index t = -1;
    double best = tol;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (!passive[static_cast<std::size_t>(j)] && w[j] > best) {
        best = w[j];
        t = j;
      }
    }
    if (t < 0) {
      *u_out = u;
      return true;
    }
    passive[static_cast<std::size_t>(t)] = true;
    for (int inner = 0; inner < 3 * static_cast<int>(n) + 30; ++inner) {
      if (max_solves >= 0 && done == max_solves) return false;
      std::vector<Eigen::Index> cols;
      for (Eigen::Index j = 0; j < n; ++j) {
        if (passive[static_cast<std::size_t>(j)]) cols.push_back(j);
      }
      Eigen::MatrixXd ep(e.rows(), static_cast<Eigen::Index>(cols.size()));
      for (std::size_t k = 0; k < cols.size(); ++k) {
        ep.col(static_cast<Eigen::Index>(k)) = e.col(cols[k]);
      }
      const Eigen::VectorXd zp = ep.colPivHouseholderQr().solve(f);
      ++done;
      if (solves) *solves = done;
      Eigen::VectorXd z = Eigen::VectorXd::Zero(n);
      bool positive = true;
      for (std::size_t k = 0; k < cols.size(); ++k) {
        z[cols[k]] = zp[static_cast<Eigen::Index>(k)];
        if (zp[static_cast<Eigen::Index>(k)] <= 0.0) positive = false;
      }
      if (positive) {
        u = z;
        break;
      }
      double alpha = 1.0;
      for (Eigen::Index j : cols) {
        if (z[j] <= 0.0) alpha = std::min(alpha, u[j] / (u[j] - z[j]));
      }
      u += alpha * (z - u);
      for (Eigen::Index j : cols) {
        if (u[j] <= 1e-14) {
          u[j] = 0.0;
          passive[static_cast<std::size_t>(j)] = false;
        }
      }
    }
  }
  *u_out = u;
  return false;
}

struct QpResult {
  bool ok = false;
  Eigen::VectorXd p;       // the step
  Eigen::VectorXd lambda;  // multipliers of C p <= d, >= 0
  int iterations = 0;      // NNLS least-squares solves
};

// min ½ pᵀ B p + cᵀ p s.t. C p <= d, B symmetric positive definite. max_iterations (when >= 0)
// bounds the NNLS's active-set changes: past it the result is not ok.
inline QpResult solve_small_qp(const Eigen::MatrixXd& b, const Eigen::VectorXd& c,
                               const Eigen::MatrixXd& cm, const Eigen::VectorXd& d,
                               int max_iterations = -1) {
  QpResult out;
  const Eigen::LLT<Eigen::MatrixXd> llt(b);
  if (llt.info() != Eigen::Success) return out;
  const Eigen::Index m = b.rows();
  const Eigen::VectorXd b_inv_c = llt.solve(c);
  // G = -C L⁻ᵀ (rows), h = -(d + C B⁻¹ c).
  const Eigen::MatrixXd g =
      -llt.matrixU().transpose().solve(cm.transpose()).transpose();  // (L⁻¹ Cᵀ)ᵀ = C L⁻ᵀ
  const Eigen::VectorXd h = -(d + cm * b_inv_c);
  Eigen::MatrixXd e(m + 1, cm.rows());
  e.topRows(m) = g.transpose();
  e.row(m) = h.transpose();
  Eigen::VectorXd f = Eigen::VectorXd::Zero(m + 1);
  f[m] = 1.0;
  Eigen::VectorXd u;
  if (!nnls(e, f, &u, max_iterations, &out.iterations)) return out;
  const Eigen::VectorXd r = e * u - f;
  if (!(std::abs(r[m]) > 1e-12)) return out;  // |r| = 0: the constraints are inconsistent
  const Eigen::VectorXd z = -r.head(m) / r[m];
  out.p = llt.matrixU().solve(z) - b_inv_c;  // p = L⁻ᵀ z - B⁻¹ c
  out.lambda = -u / r[m];
  out.ok = out.p.allFinite();
  return out;
}

}  // namespace autoshaper::shaping::internal
