// kernel/linalg.hpp: the small linear algebra of the compiled ticks' task solves, each the
// kernel's counterpart of one Python routine (equal to rounding, not bitwise: Eigen's SVD and
// products against numpy's LAPACK):
//   pinv              numpy.linalg.pinv(A, rcond) (nullspace.RCOND)
//   dls               rmrc.DampedInverse.solve (the closed-form 3x3 algebra for 3 rows, as
//                     Kernel::dls3; the SVD form otherwise)
//   reactionless_solve  nullspace.reactionless_solve
//   min_base_rotation   nullspace.min_base_rotation
//   task_null_projector nullspace.task_null_projector
#pragma once

#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "kernel_model.hpp"

namespace fflin {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double RCOND = 1e-10;  // nullspace.RCOND: relative cut-off of the pseudo-inverses

// numpy.linalg.pinv(A, rcond): V diag(1/s, s > rcond max(s)) U^T by the thin SVD
inline MatrixXd pinv(const MatrixXd &A, double rcond = RCOND) {
  if (A.size() == 0) return MatrixXd::Zero(A.cols(), A.rows());
  Eigen::JacobiSVD<MatrixXd> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const VectorXd &s = svd.singularValues();
  const double cut = rcond * (s.size() ? s.maxCoeff() : 0.0);
  VectorXd inv(s.size());
  for (Eigen::Index i = 0; i < s.size(); ++i) inv[i] = s[i] > cut ? 1.0 / s[i] : 0.0;
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

// DampedInverse.solve: x = J^T (J J^T + lambda^2 I)^-1 u (J: m x n, m <= n), lambda^2 from the
// smallest singular value (Kernel::damping_sq)
inline void dls(const MatrixXd &J, const VectorXd &u, double sigma_threshold, double damping_max,
                VectorXd &x, double &sigma_min, double &lam2) {
  x.resize(J.cols());
  if (J.rows() == 3) {
    Kernel::dls3(J, Eigen::Vector3d(u[0], u[1], u[2]), sigma_threshold, damping_max, x.data(),
                 sigma_min, lam2);
    return;
  }
  Eigen::JacobiSVD<MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const VectorXd &s = svd.singularValues();
  sigma_min = s[s.size() - 1];
  lam2 = Kernel::damping_sq(sigma_min, sigma_threshold, damping_max);
  const VectorXd f = s.array() / (s.array() * s.array() + lam2);
  x.noalias() = svd.matrixV() * (f.asDiagonal() * (svd.matrixU().transpose() * u));
}

// nullspace.task_null_projector: N = I - J^+ J
inline MatrixXd task_null_projector(const MatrixXd &J) {
  return MatrixXd::Identity(J.cols(), J.cols()) - pinv(J) * J;
}

// nullspace.reactionless_solve: the task J qd = u inside the reaction null space of J_bw (3 x n)
// so that J_bw qd + w_drift = 0: qd = qd_r + N z, qd_r = -J_bw^+ w_drift, z = dls(J N, u - J qd_r)
inline void reactionless_solve(const MatrixXd &J, const VectorXd &u, const MatrixXd &Jbw,
                               const Eigen::Vector3d &w_drift, double sigma_threshold,
                               double damping_max, VectorXd &qd, double &sigma_min,
                               double &lam2) {
  const MatrixXd P = pinv(Jbw);
  const MatrixXd N = MatrixXd::Identity(Jbw.cols(), Jbw.cols()) - P * Jbw;
  const VectorXd qd_r = -(P * w_drift);
  VectorXd z;
  dls(J * N, u - J * qd_r, sigma_threshold, damping_max, z, sigma_min, lam2);
  qd = qd_r + N * z;
}

// nullspace.min_base_rotation: qd0 plus the task null-space motion that minimises
// |J_bw qd + w_drift| (least squares)
inline VectorXd min_base_rotation(const MatrixXd &J, const VectorXd &qd0, const MatrixXd &Jbw,
                                  const Eigen::Vector3d &w_drift) {
  const MatrixXd N = task_null_projector(J);
  return qd0 - N * (pinv(Jbw * N) * (Jbw * qd0 + w_drift));
}

}  // namespace fflin
