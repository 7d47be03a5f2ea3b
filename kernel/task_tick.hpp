// kernel/task_tick.hpp: RmrcTaskTick, the built-in RMRC's whole tick where the lean RmrcTick
// (Kernel::rmrc_tick) does not cover it: a null-space objective (reactionless with its attitude
// feedback, min_base_rotation, joint_limits, manipulability), several hands (the stacked J* of
// their sites, controller/multisite.py) and the fixed-base contrast (FixedBaseRmrc: the
// fixed-base Jacobian on the base pose of the first state). The Python reference is
// ResolvedRateController.command (controller/rmrc.py) and MultiSiteRateController.command;
// the kernel's maps come from the one recursion (kernel/jstar.hpp: J* and J_m per site, J_bw,
// I_G^-1), the solves from kernel/linalg.hpp. Equal to the Python path to rounding
// (tests/run/test_loop.py), not bitwise (Eigen's SVD against LAPACK's).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "linalg.hpp"
#include "tick_controller.hpp"

class RmrcTaskTick : public StateTick {
 public:
  // nullspace.py's objectives, in the order controller/choices.py's Nullspace lists them
  enum Null : int { NONE = 0, REACTIONLESS = 1, MIN_BASE_ROTATION = 2, JOINT_LIMITS = 3,
                    MANIPULABILITY = 4 };
  static constexpr double FD_STEP = 1e-6;  // nullspace.FD_STEP [rad]

  RmrcTaskTick(Kernel &k, const std::vector<std::string> &sites, int rows, bool generalized,
               bool freeze_base, double gain_position, double gain_orientation,
               double sigma_threshold, double damping_max, std::vector<double> qd_max,
               int nullspace, double nullspace_gain, double attitude_gain, const double *h,
               std::vector<double> q_lower, std::vector<double> q_upper)
      : StateTick(k.n()), k_(k), rows_(rows), generalized_(generalized), freeze_(freeze_base),
        gp_(gain_position), go_(gain_orientation), sthr_(sigma_threshold), dmax_(damping_max),
        qd_max_(std::move(qd_max)), null_(nullspace), kn_(nullspace_gain), kb_(attitude_gain),
        lower_(std::move(q_lower)), upper_(std::move(q_upper)), Js_(6, k.n()), Jf_(6, k.n()) {
    if (rows != 2 && rows != 3 && rows != 6) throw std::invalid_argument("rows: 2, 3 or 6");
    if (sites.empty()) throw std::invalid_argument("no site");
    if (nullspace < NONE || nullspace > MANIPULABILITY) throw std::invalid_argument("nullspace");
    if (nullspace == JOINT_LIMITS && (lower_.size() != static_cast<size_t>(n_) ||
                                      upper_.size() != static_cast<size_t>(n_)))
      throw std::invalid_argument("joint limits: n values each");
    for (const std::string &s : sites)
      sites_.push_back(k.recursion().site(k.model(), static_cast<pin::FrameIndex>(k.frame_id(s))));
    for (int i = 0; i < 6; ++i) h_[i] = h[i];
  }

  int command(const TickIn &in, double *cmd, int &kind, double *diag, std::string &) override {
    fill_state(in);
    const ReferenceTable &r = *in.ref;
    const int ns = static_cast<int>(sites_.size()), m = rows_, n = n_;
    if (r.hands != ns)
      throw std::runtime_error("the reference table holds " + std::to_string(r.hands) +
                               " hand lines for " + std::to_string(ns) + " sites");
    const double *p_b = in_.p_world_base, *quat = in_.quat_world_base;
    if (freeze_) {  // FixedBaseRmrc._state: the base pose of the first state, for good
      if (!frozen_) {
        std::copy(p_b, p_b + 3, p0_), std::copy(quat, quat + 4, quat0_);
        frozen_ = true;
      }
      p_b = p0_, quat = quat0_;
    }
    k_.set_q(p_b, quat, q_.data());
    k_.j_star();
    const freefloat::JStarRecursion &rec = k_.recursion();
    const Eigen::Vector3d y_h = rec.ig_inv_times(Eigen::Vector3d(h_[3], h_[4], h_[5]));
    const bool drift = generalized_ && !Eigen::Map<const Vec6>(h_).isZero(0);
    J_.resize(m * ns, n);
    u_.resize(m * ns);
    const size_t j = static_cast<size_t>(in.row);
    const int mp = std::min(m, 3);
    for (int s = 0; s < ns; ++s) {
      Eigen::Matrix3d R;
      Eigen::Vector3d prel;
      rec.site_pose(sites_[s], R, prel);
      rec.site_jacobians(sites_[s], prel, Js_.data(), generalized_ ? nullptr : Jf_.data());
      J_.middleRows(s * m, m) = (generalized_ ? Js_ : Jf_).topRows(m);
      Vec6 d = Vec6::Zero();  // Me h: the rigid hand twist the momentum gives
      if (drift) {
        const Eigen::Vector3d lin =
            Eigen::Vector3d(h_[0], h_[1], h_[2]) / rec.mass - (prel - rec.com_rel).cross(y_h);
        d << lin, y_h;
      }
      const Eigen::Vector3d p = rec.origin + prel;
      const double *pd = &r.p[3 * (ns * j + s)], *vd = &r.v[3 * (ns * j + s)];
      for (int a = 0; a < mp; ++a)
        u_[s * m + a] = vd[a] + gp_ * (pd[a] - p[a]) - d[a];
      if (m == 6) {
        Eigen::Matrix3d Rd = R;
        Eigen::Vector3d wd = Eigen::Vector3d::Zero();
        if (!r.R.empty()) {
          Rd = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(
              &r.R[9 * (ns * j + s)]);
          wd = Eigen::Map<const Eigen::Vector3d>(&r.w[3 * (ns * j + s)]);
        }
        const Eigen::Vector3d eo = pin::log3(Eigen::Matrix3d(Rd * R.transpose()));
        for (int a = 0; a < 3; ++a) u_[s * m + 3 + a] = wd[a] + go_ * eo[a] - d[3 + a];
      }
    }
    Eigen::VectorXd qd;
    double sigma = 0, lam2 = 0;
    if (null_ == REACTIONLESS || null_ == MIN_BASE_ROTATION) {
      Jbw_.resize(3, n);
      rec.base_rotation_rows(Jbw_.data());
    }
    if (null_ == REACTIONLESS) {
      Eigen::Vector3d w = y_h;  // base_drift[3:]
      if (kb_ > 0) {  // the attitude feedback to the first state's attitude
        const Eigen::Matrix3d Rb = Eigen::Quaterniond(in_.quat_world_base[0],
                                                      in_.quat_world_base[1],
                                                      in_.quat_world_base[2],
                                                      in_.quat_world_base[3])
                                       .toRotationMatrix();
        if (!have_R0_) R0_ = Rb, have_R0_ = true;
        w -= kb_ * pin::log3(Eigen::Matrix3d(R0_ * Rb.transpose()));
      }
      fflin::reactionless_solve(J_, u_, Jbw_, w, sthr_, dmax_, qd, sigma, lam2);
    } else {
      fflin::dls(J_, u_, sthr_, dmax_, qd, sigma, lam2);
    }
    if (null_ == MIN_BASE_ROTATION) {
      qd = fflin::min_base_rotation(J_, qd, Jbw_, y_h);
    } else if (null_ == JOINT_LIMITS) {  // nullspace.joint_limit_gradient
      Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
      for (int a = 0; a < n; ++a) {
        const double span = upper_[a] - lower_[a];
        if (std::isfinite(span) && span > 0 && span < 1e6)
          g[a] = -(q_[a] - 0.5 * (upper_[a] + lower_[a])) / (span * span);
      }
      qd += kn_ * (fflin::task_null_projector(J_) * g);
    } else if (null_ == MANIPULABILITY) {  // nullspace.manipulability_gradient, the base held
      const Eigen::MatrixXd N = fflin::task_null_projector(J_);
      Eigen::VectorXd g(n);
      std::vector<double> qs(q_);
      for (int a = 0; a < n; ++a) {
        double w[2];
        for (int sg = 0; sg < 2; ++sg) {
          qs[a] = q_[a] + (sg == 0 ? 1.0 : -1.0) * FD_STEP;
          k_.set_q(nullptr, quat, qs.data());
          k_.j_star();
          const Eigen::MatrixXd Jm = k_.jstar().topRows(m);
          w[sg] = std::sqrt(std::max((Jm * Jm.transpose()).determinant(), 0.0));
        }
        qs[a] = q_[a];
        g[a] = (w[0] - w[1]) / (2 * FD_STEP);
      }
      qd += kn_ * (N * g);
    }
    std::copy(qd.data(), qd.data() + n, cmd);
    diag[0] = sigma, diag[1] = lam2, diag[2] = limit_rates(cmd, n, qd_max_);
    kind = FF_COMMAND_RATES;
    return FF_OK;
  }
  int n_diagnostics() const override { return 3; }  // sigma_min, damping_sq, scale

 private:
  Kernel &k_;
  std::vector<freefloat::JStarRecursion::Site> sites_;
  int rows_;
  bool generalized_, freeze_, frozen_ = false, have_R0_ = false;
  double gp_, go_, sthr_, dmax_;
  std::vector<double> qd_max_;
  int null_;
  double kn_, kb_, h_[6], p0_[3], quat0_[4];
  std::vector<double> lower_, upper_;
  Eigen::MatrixXd Js_, Jf_, J_, Jbw_;
  Eigen::VectorXd u_;
  Eigen::Matrix3d R0_;
};

// The built-in post-capture controllers (controller/detumble.py) on the combined robot's kernel
// (the target welded to the hand): JointDamping (kind 0: zero joint rates) and Reactionless
// (kind 1: qd_r = -J_bw^+ w_drift under the combined momentum h, clipped to +-qd_max, stopped
// LIMIT_MARGIN inside a joint's range, plus gain (qd_r - qd)). No diagnostics.
class PostCaptureTick : public StateTick {
 public:
  static constexpr double LIMIT_MARGIN = 0.05;  // detumble.LIMIT_MARGIN [rad]

  PostCaptureTick(Kernel *k, int n, int kind, const double *h, std::vector<double> qd_max,
                  std::vector<double> q_lower, std::vector<double> q_upper, double gain)
      : StateTick(n), k_(k), kind_(kind), qd_max_(std::move(qd_max)),
        lower_(std::move(q_lower)), upper_(std::move(q_upper)), gain_(gain) {
    if (kind != 0 && kind != 1) throw std::invalid_argument("kind: 0 (joint_damping), 1");
    if (kind == 1) {
      if (!k || k->n() != n) throw std::invalid_argument("reactionless: the combined kernel");
      if (qd_max_.size() != static_cast<size_t>(n) || lower_.size() != qd_max_.size() ||
          upper_.size() != qd_max_.size())
        throw std::invalid_argument("qd_max, q_lower, q_upper: n values each");
      for (int i = 0; i < 6; ++i) h_[i] = h[i];
    }
  }
  int command(const TickIn &in, double *cmd, int &kind, double *, std::string &) override {
    fill_state(in);
    kind = FF_COMMAND_RATES;
    if (kind_ == 0) {
      std::fill(cmd, cmd + n_, 0.0);
      return FF_OK;
    }
    k_->set_q(in_.p_world_base, in_.quat_world_base, q_.data());
    k_->j_star();
    const freefloat::JStarRecursion &rec = k_->recursion();
    Eigen::MatrixXd Jbw(3, n_);
    rec.base_rotation_rows(Jbw.data());
    const Eigen::Vector3d w = rec.ig_inv_times(Eigen::Vector3d(h_[3], h_[4], h_[5]));
    const Eigen::VectorXd qd = -(fflin::pinv(Jbw) * w);
    for (int a = 0; a < n_; ++a) {
      double x = std::min(std::max(qd[a], -qd_max_[a]), qd_max_[a]);
      if ((q_[a] > upper_[a] - LIMIT_MARGIN && x > 0) ||
          (q_[a] < lower_[a] + LIMIT_MARGIN && x < 0))
        x = 0.0;
      cmd[a] = x + gain_ * (x - qd_[a]);
    }
    return FF_OK;
  }
  int n_diagnostics() const override { return 0; }

 private:
  Kernel *k_;
  int kind_;
  double h_[6] = {0, 0, 0, 0, 0, 0};
  std::vector<double> qd_max_, lower_, upper_;
  double gain_;
};
