// kernel/kernel_model.hpp: class Kernel, one robot's Pinocchio model and data built from what
// the Python side already parsed from the one MJCF file, its end-effector frame and its
// preallocated work arrays; the members are defined in kernel_model.cpp, bound in
// bind_model.cpp (and the analysis methods in bind_analysis.cpp).
//
// The units that include this header compile Pinocchio's multibody headers (the model and data
// members); the others (module.cpp, bind_state.cpp, nanobind_core.cpp) do not.

#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "pinocchio/multibody.hpp"
#include "pinocchio/multibody/joint.hpp"
#include "pinocchio/spatial.hpp"

#include <nanobind/nanobind.h>

#include "common.hpp"
#include "jstar.hpp"

namespace pin = pinocchio;

// One robot: model, data, the end-effector frame, preallocated work arrays.
class Kernel {
 public:
  Kernel(const std::vector<std::string> &types, const std::vector<int> &parents, Mat placements,
         Mat axes, Vec masses, Mat levers, Mat inertias, const std::vector<std::string> &names,
         const std::vector<std::string> &frame_names, const std::vector<int> &frame_parents,
         Mat frame_placements, const std::string &ee_frame);

  int n() const { return n_; }
  int nq() const { return model_.nq; }
  int njoints() const { return model_.njoints; }

  // for kernel/analysis.hpp (the batch analysis works on this model, data and work vectors;
  // v_work stays zero: no member writes it)
  const pin::Model &model() const { return model_; }
  pin::Data &data() { return data_; }
  Eigen::VectorXd &q_work() { return q_; }
  const Eigen::VectorXd &v_work() const { return v_; }
  pin::FrameIndex ee_frame() const { return ee_; }
  int frame_id(const std::string &name) const;

  // J* at pin q (robot.FreeFloatingRobot._j_star): J* = J_m - X_eeG I_G^-1 A_m, with Me_ the
  // momentum -> rigid ee twist map (used by the drift term), by the lean recursion of
  // kernel/jstar.hpp. Needs q_ set. Sets Jstar_, Me_ and data_.oMf[ee_] (the ee pose that
  // rmrc_command and task_terms read), as j_star_ccrba() does; no other member of data_.
  void j_star();

  // The same outputs by Pinocchio's generic algorithms (ccrba, getFrameJacobian,
  // Inertia::inverse): the reference route of j_star(), kept for the comparison tests
  // (j_star_routes). Also fills data_ (Ag, Ig, com, oMi, J) as ccrba does.
  void j_star_ccrba();

  void set_q(const double *p_base, const double *quat_wxyz, const double *q);

  // J*'s first `rows` rows as a fresh numpy array (rows, n), made by numpy.empty (cached, with
  // its shape) and filled through the buffer protocol: about half the cost of exporting an
  // nb::ndarray (a capsule, a wrapper object and a call of numpy.asarray on it).
  nb::object copy_jstar(int rows);

  // FreeFloatingRobot.generalized_jacobian: J* (6, n) at zero momentum (position-invariant).
  // The arguments are read through the buffer protocol (kernel/pybuf.hpp: TypeError for
  // anything but 1-D float64 C-contiguous arrays, as an nb::ndarray argument).
  nb::object generalized_jacobian(nb::handle quat_arg, nb::handle q_arg);

  // FreeFloatingRobot.task_terms: (J* (6, n), ee_drift (6,), p_world_ee, R_world_ee).
  nb::tuple task_terms(Vec p_base, Vec quat_wxyz, Vec q, Vec momentum);

  // The lean path of ResolvedRateController.command (GjmRmrc, no null space, known momentum)
  // from MuJoCo's qpos (the state conversion of conventions.state_from_mj: only the pose is
  // used): J*, drift, task error, DLS (DampedInverse.solve), rate limit (rmrc._limit).
  // rows: 2 (planar), 3 (position) or 6 (pose; R_des row-major 3x3 (9,), w_des (3,); either
  // empty when the reference gives none).
  // Returns (qd (n,), sigma_min, damping_sq, scale).
  nb::tuple rmrc_command(Vec qpos, Vec p_des, Vec v_des, Vec R_des, Vec w_des, Vec momentum,
                         int rows, double gain_position, double gain_orientation,
                         double sigma_threshold, double damping_max, Vec qd_max);

  // rmrc_command on raw arrays (the C++ loop calls it per tick): qpos (nq), p_des, v_des (3),
  // R_des (9, row-major) and w_des (3) or nullptr, momentum (6), qd_max (n) or empty; writes
  // qd_out (n). The arguments are checked by the callers.
  void rmrc_tick(const double *qpos, const double *p_des, const double *v_des,
                 const double *R_des, const double *w_des, const double *momentum, int rows,
                 double gain_position, double gain_orientation, double sigma_threshold,
                 double damping_max, const std::vector<double> &qd_max, double *pq,
                 double &sigma_min, double &lam2, double &scale);

  // FreeFloatingRobot.base_frame_maps_batch at k joint configurations Q (k, n), base at the
  // identity pose: (J_base_b (k, 6, n), D_b (k, 6, 6), com_b (k, 3)).
  nb::tuple base_frame_maps_batch(Mat Q);

  // For the comparison of the two routes of j_star() at a Pinocchio q (nq,): (J* (6, n), Me
  // (6, 6), ee pose (4, 4)) by the lean recursion, then the same by j_star_ccrba().
  nb::tuple j_star_routes(Vec q);

  // For the equivalence test: (A_G (6, nv), com (3,)) at a Pinocchio q (nq,).
  nb::tuple centroidal(Vec q);

  // what j_star() left: J* (6, n) and the momentum -> ee twist map Me (the drift is Me h)
  const Eigen::MatrixXd &jstar() const { return Jstar_; }
  // the recursion j_star() last ran (its outputs: the momentum map, I_G, the sites' poses)
  const freefloat::JStarRecursion &recursion() const { return rec_; }

  // DampedInverse.damping_sq: lambda^2 = lambda_max^2 (1 - (sigma_min / sigma_0)^2) below sigma_0
  static double damping_sq(double sigma_min, double sigma_threshold, double damping_max);
  const Mat6 &ee_momentum_map() const { return Me_; }

  // DampedInverse.solve of a position task (rows 3), as rmrc_tick does it: qd = J^T (J J^T +
  // lambda^2 I)^-1 u with lambda^2 from sigma_min (the closed-form 3x3 algebra).
  static void dls3(const Eigen::MatrixXd &J3, const Eigen::Vector3d &u, double sigma_threshold,
                   double damping_max, double *out, double &sigma_min, double &lam2);

 private:

  // rmrc._sym3_eigs: the two largest by the trigonometric method, the smallest as
  // det / (largest * middle).
  static void sym3_eigs(const Eigen::Matrix3d &A, double &lo, double &mid, double &hi);

  // rmrc._solve3: (A + lam2 I)^-1 u by the adjugate.
  static Eigen::Vector3d solve3(const Eigen::Matrix3d &A, double lam2, const Eigen::Vector3d &u);

  pin::Model model_;
  pin::Data data_;
  pin::FrameIndex ee_ = 0;
  int n_ = 0;
  Eigen::VectorXd q_, v_;
  pin::Data::Matrix6x J_;
  Eigen::MatrixXd Jstar_;
  Mat6 Me_;
  freefloat::JStarRecursion rec_;  // j_star()'s and base_frame_maps_batch's recursion
  nb::object np_empty_, shape6_;   // numpy.empty and (6, n): copy_jstar's output
};

// The Kernel methods of the after-loop analysis (predict_base, analysis_samples;
// kernel/analysis.hpp), added to the class by bind_model (bind_analysis.cpp).
void bind_analysis(nb::class_<Kernel> &k);
