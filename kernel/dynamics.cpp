// kernel/dynamics.cpp: FreeDynamics (dynamics.hpp), the formulas of controller/dynamics.py
// (FreeFloatingDynamics.inverse / forward) in the same order; the state conversion of
// conventions.state_to_pin from MuJoCo's qpos/qvel (the base twist in base axes: R^T v_world
// and MuJoCo's own body-frame angular velocity).

#include "dynamics.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/rnea.hpp"

FreeDynamics::FreeDynamics(const Kernel &k)
    : model_(k.model()), n_(k.n()) {
  model_.gravity.setZero();  // zero gravity, as FreeFloatingDynamics sets
  data_ = pin::Data(model_);
  q_ = Eigen::VectorXd::Zero(model_.nq);
  v_ = Eigen::VectorXd::Zero(model_.nv);
  tau_full_ = Eigen::VectorXd::Zero(model_.nv);
}

void FreeDynamics::torques(const double *x, const double *v, const double *qdd_in,
                           const std::vector<double> &tau_max, double *tau_out, double *qdd_out,
                           double *a_world, double &saturated, double &tau_peak) {
  const int n = n_;
  for (int i = 0; i < 3; ++i) q_[i] = x[i];
  q_[3] = x[4], q_[4] = x[5], q_[5] = x[6], q_[6] = x[3];  // Pinocchio's quaternion: x, y, z, w
  for (int i = 0; i < n; ++i) q_[FREE_NQ + i] = x[FREE_NQ + i];
  const Eigen::Matrix3d R = Eigen::Quaterniond(x[3], x[4], x[5], x[6]).toRotationMatrix();
  v_.head<3>() = R.transpose() * Eigen::Vector3d(v[0], v[1], v[2]);
  v_.segment<3>(3) = Eigen::Vector3d(v[3], v[4], v[5]);  // MuJoCo's: body axes already
  for (int i = 0; i < n; ++i) v_[FREE_NV + i] = v[FREE_NV + i];
  pin::crba(model_, data_, q_);  // the upper triangle
  Eigen::MatrixXd &M = data_.M;
  M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
  const Eigen::VectorXd c = pin::nonLinearEffects(model_, data_, q_, v_);
  const Eigen::Map<const Eigen::VectorXd> qdd(qdd_in, n);
  const auto Hbm = M.topRightCorner(FREE_NV, n);
  // H_b: the composite inertia of the whole system at the base (Ycrb[1] after crba)
  const Vec6 a_b = -(data_.Ycrb[1].inverse() * (Hbm * qdd + c.head<FREE_NV>()));
  Eigen::Map<Eigen::VectorXd> tau(tau_out, n);
  tau = Hbm.transpose() * a_b + M.bottomRightCorner(n, n) * qdd + c.tail(n);
  tau_peak = n ? tau.cwiseAbs().maxCoeff() : 0.0;
  bool sat = false;
  if (tau_max.size() == static_cast<size_t>(n))
    for (int i = 0; i < n; ++i) {
      const double t = std::min(std::max(tau[i], -tau_max[i]), tau_max[i]);
      sat = sat || t != tau[i];
      tau[i] = t;
    }
  saturated = sat ? 1.0 : 0.0;
  Vec6 ab = a_b;
  if (sat) {  // what the clipped torques do (ABA)
    tau_full_.tail(n) = tau;
    const Eigen::VectorXd a = pin::aba(model_, data_, q_, v_, tau_full_);
    ab = a.head<FREE_NV>();
    for (int i = 0; i < n; ++i) qdd_out[i] = a[FREE_NV + i];
  } else {
    for (int i = 0; i < n; ++i) qdd_out[i] = qdd_in[i];
  }
  // base_accel_pin_to_world: [R (a_lin + w x v); R a_ang], v, w in base axes
  const Eigen::Vector3d vl = v_.head<3>(), w = v_.segment<3>(3);
  const Eigen::Vector3d al = ab.head<3>() + w.cross(vl), aw = ab.tail<3>();
  Eigen::Map<Eigen::Vector3d> lin(a_world), ang(a_world + 3);
  lin = R * al;
  ang = R * aw;
}
