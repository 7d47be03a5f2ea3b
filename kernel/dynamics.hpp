// kernel/dynamics.hpp: the free-floating inverse and forward dynamics with no base wrench
// (controller/dynamics.py, FreeFloatingDynamics, and builtin._TorqueLevel._torques), for the
// compiled loop's torque ticks (tick_controller.hpp). Its own pin::Data and a copy of the
// kernel's model with zero gravity; Pinocchio's crba / nonLinearEffects / aba are compiled in
// dynamics.cpp only.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "kernel_model.hpp"

class FreeDynamics {
 public:
  explicit FreeDynamics(const Kernel &k);

  // _TorqueLevel._torques at MuJoCo's state (qpos (7 + n), qvel (6 + n)): tau = ID(qdd) with the
  // base free (H_b a_b + H_bm qdd + c_b = 0), clipped per joint to +-tau_max (empty: none);
  // tau_peak = max |ID tau|, saturated = 1 when any joint was clipped, in which case the
  // accelerations are the forward dynamics' (ABA) of the clipped torques. Writes tau (n),
  // qdd_out (n) and a_world (6): the base acceleration world-aligned [origin; angular]
  // (conventions.base_accel_pin_to_world).
  void torques(const double *qpos, const double *qvel, const double *qdd,
               const std::vector<double> &tau_max, double *tau, double *qdd_out,
               double *a_world, double &saturated, double &tau_peak);

 private:
  pin::Model model_;
  pin::Data data_;
  int n_;
  Eigen::VectorXd q_, v_, tau_full_;
};
