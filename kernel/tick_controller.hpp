// kernel/tick_controller.hpp: the compiled loop's one seam for "a controller the kernel can
// call" (kernel/loop.hpp): per control tick, MuJoCo's state and the reference row in, a command
// of n joint rates or torques out, with no Python in between.
//
// The implementations:
//   RmrcTick       the built-in RMRC's lean tick (Kernel::rmrc_tick, controller/rmrc.py)
//   PrescribedTick the built-in prescribed joint path, qd = qd_ref + k (q_ref - q)
//                  (controller/builtin.py, Prescribed)
//   ComputedTorqueTick  the built-in computed torque on the joint path (ComputedTorque)
//   RacTorqueTick  the built-in resolved-acceleration control with J* at torque level, position
//                  task (GjmRacTorque without a null-space term)
//   RacRateTick    the same RAC integrated into a rate command (GjmRac, position task)
//   LibraryTick    a shared library's freefloat_controller_step (the C ABI of
//                  controller/include/freefloat_controller.h; controller/shared_library.py
//                  loads it and calls init, Python hands the loop the step function and instance)
// A further built-in controller joins by implementing TickController (its reference comes from
// the same table).
//
// The reference table (ReferenceTable) holds, for a run of ticks, the times MuJoCo's clock
// will show and the references Python evaluated at exactly those times (the hand line p, v, a;
// its orientation R, w; the joint path q, qd, qdd): bit for bit what the per-tick Python
// calls give, so both loops hand the controller the same numbers.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "../controller/include/freefloat_controller.h"
#include "common.hpp"
#include "dynamics.hpp"
#include "kernel_model.hpp"
#include "linalg.hpp"
#include "state.hpp"

// References of ticks first.. first + size - 1 (each part empty: not given).
struct ReferenceTable {
  int first = 0;
  std::vector<double> t, p, v, a, R, w, dw, q, qd, qdd;
  int nj = 0;     // joints of the joint path's rows
  int hands = 1;  // hand lines per row (several: the sites of a multi-site task, in order)

  // The row of tick i at time `time`; -1: not in the table or not at this bitwise time.
  int row(int i, double time) const {
    const int j = i - first;
    if (j < 0 || j >= static_cast<int>(t.size()) || t[j] != time) return -1;
    return j;
  }
};

// What a tick gets: the tick, MuJoCo's time and state (the joints' view, Loop::set_joints),
// the reference row (>= 0), and MuJoCo's whole qpos/qvel (sensed where [sensors] says) for a
// controller that also reads joints outside the view (the composite controller's strain gauges).
struct TickIn {
  int tick;
  double t;
  const double *qpos;
  const double *qvel;
  const ReferenceTable *ref;
  int row;
  const double *mj_qpos;
  const double *mj_qvel;
};

// A controller the compiled loop calls at each tick.
class TickController {
 public:
  virtual ~TickController() = default;
  // tick's command into cmd (n values) and its diagnostics into diag (n_diagnostics()); kind:
  // FF_COMMAND_RATES or FF_COMMAND_TORQUES; returns FF_OK or an error status (message set).
  virtual int command(const TickIn &in, double *cmd, int &kind, double *diag,
                      std::string &message) = 0;
  virtual int n() const = 0;
  virtual int n_diagnostics() const = 0;
  // the state this tick was handed, (13 + 2n): p, quat, v, w, q, qd (RawRun.handed's row);
  // false: none (a controller that reads MuJoCo's qpos itself, as the RMRC's kernel tick)
  virtual bool handed(double *) const { return false; }
  // what the torques are expected to do, (6 + n): the base acceleration world-aligned
  // [origin [m/s^2]; angular [rad/s^2]] and the joint accelerations (RawRun.expect's row);
  // false: no expectation (a rate command)
  virtual bool expectation(double *) const { return false; }
};

// A controller that is handed freefloat's state (RobotState's conventions), as the C ABI's
// ff_input holds it: filled from MuJoCo's qpos/qvel with conventions.state_from_mj's
// arithmetic (state.hpp), recorded as handed.
class StateTick : public TickController {
 public:
  explicit StateTick(int n) : n_(n), q_(n), qd_(n) {
    std::memset(&in_, 0, sizeof in_);
    in_.struct_size = sizeof(ff_input);
    in_.q = q_.data(), in_.qd = qd_.data();
  }
  int n() const override { return n_; }
  bool handed(double *row) const override {
    std::memcpy(row, in_.p_world_base, sizeof(double) * 3);
    std::memcpy(row + 3, in_.quat_world_base, sizeof(double) * 4);
    std::memcpy(row + 7, in_.v_world_base, sizeof(double) * 3);
    std::memcpy(row + 10, in_.w_world_base, sizeof(double) * 3);
    std::memcpy(row + 13, q_.data(), sizeof(double) * n_);
    std::memcpy(row + 13 + n_, qd_.data(), sizeof(double) * n_);
    return true;
  }

 protected:
  void fill_state(const TickIn &in) {
    const double *x = in.qpos, *v = in.qvel;
    in_.tick = in.tick, in_.t = in.t;
    for (int i = 0; i < 3; ++i) in_.p_world_base[i] = x[i], in_.v_world_base[i] = v[i];
    for (int i = 0; i < 4; ++i) in_.quat_world_base[i] = x[3 + i];
    world_angular_velocity(x, v, in_.w_world_base);
    for (int i = 0; i < n_; ++i) q_[i] = x[FREE_NQ + i], qd_[i] = v[FREE_NV + i];
  }
  int n_;
  std::vector<double> q_, qd_;
  ff_input in_;
};

// The built-in prescribed joint path (Prescribed.command): qd = qd_ref + gain (q_ref - q).
class PrescribedTick : public StateTick {
 public:
  PrescribedTick(int n, double gain) : StateTick(n), gain_(gain) {}
  int command(const TickIn &in, double *cmd, int &kind, double *, std::string &) override {
    fill_state(in);
    const ReferenceTable &r = *in.ref;
    const size_t o = static_cast<size_t>(r.nj) * static_cast<size_t>(in.row);
    for (int i = 0; i < n_; ++i) cmd[i] = r.qd[o + i] + gain_ * (r.q[o + i] - q_[i]);
    kind = FF_COMMAND_RATES;
    return FF_OK;
  }
  int n_diagnostics() const override { return 0; }

 private:
  double gain_;
};

// The built-in RMRC (Kernel::rmrc_tick): diagnostics sigma_min, damping_sq, scale.
class RmrcTick : public TickController {
 public:
  RmrcTick(Kernel &k, const double *momentum, int rows, double gp, double go, double sthr,
           double dmax, std::vector<double> qd_max)
      : k_(k), rows_(rows), gp_(gp), go_(go), sthr_(sthr), dmax_(dmax),
        qd_max_(std::move(qd_max)) {
    for (int i = 0; i < 6; ++i) h_[i] = momentum[i];
  }

  int command(const TickIn &in, double *cmd, int &kind, double *diag, std::string &) override {
    const ReferenceTable &r = *in.ref;
    const size_t j = static_cast<size_t>(in.row);
    double sigma, lam2, scale;
    k_.rmrc_tick(in.qpos, &r.p[3 * j], &r.v[3 * j], r.R.empty() ? nullptr : &r.R[9 * j],
                 r.w.empty() ? nullptr : &r.w[3 * j], h_, rows_, gp_, go_, sthr_, dmax_,
                 qd_max_, cmd, sigma, lam2, scale);
    diag[0] = sigma, diag[1] = lam2, diag[2] = scale;
    kind = FF_COMMAND_RATES;
    return FF_OK;
  }
  int n() const override { return k_.n(); }
  int n_diagnostics() const override { return 3; }

 private:
  Kernel &k_;
  double h_[6];
  int rows_;
  double gp_, go_, sthr_, dmax_;
  std::vector<double> qd_max_;
};

// A shared library's step (C ABI): the input struct filled from MuJoCo's state with the
// arithmetic of conventions.state_from_mj (state.hpp) and from the reference row.
// The torque level shared by the built-in torque ticks (builtin._TorqueLevel._torques): the
// free-floating inverse dynamics of the wanted joint accelerations, clipped to the motors'
// limits, with what the torques do as the expectation; diagnostics (..., saturated, tau_peak).
class TorqueTick : public StateTick {
 public:
  TorqueTick(const Kernel &k, std::vector<double> tau_max)
      : StateTick(k.n()), dyn_(k), tau_max_(std::move(tau_max)), qdd_(k.n()), expect_(6 + k.n()) {}
  bool expectation(double *row) const override {
    std::memcpy(row, expect_.data(), sizeof(double) * expect_.size());
    return true;
  }

 protected:
  // tau into cmd from the joint accelerations qdd_; diag[0] saturated, diag[1] tau_peak
  void torques(const TickIn &in, double *cmd, double *diag) {
    dyn_.torques(in.qpos, in.qvel, qdd_.data(), tau_max_, cmd, expect_.data() + 6,
                 expect_.data(), diag[0], diag[1]);
  }
  FreeDynamics dyn_;
  std::vector<double> tau_max_, qdd_, expect_;
};

// ComputedTorque.command: qdd = qdd_ref + kv (qd_ref - qd) + kp (q_ref - q), then the torques.
class ComputedTorqueTick : public TorqueTick {
 public:
  ComputedTorqueTick(const Kernel &k, double kp, double kv, std::vector<double> tau_max)
      : TorqueTick(k, std::move(tau_max)), kp_(kp), kv_(kv) {}
  int command(const TickIn &in, double *cmd, int &kind, double *diag, std::string &) override {
    fill_state(in);
    const ReferenceTable &r = *in.ref;
    const size_t o = static_cast<size_t>(r.nj) * static_cast<size_t>(in.row);
    for (int i = 0; i < n_; ++i)
      qdd_[i] = r.qdd[o + i] + kv_ * (r.qd[o + i] - qd_[i]) + kp_ * (r.q[o + i] - q_[i]);
    torques(in, cmd, diag);
    kind = FF_COMMAND_TORQUES;
    return FF_OK;
  }
  int n_diagnostics() const override { return 2; }  // saturated, tau_peak

 private:
  double kp_, kv_;
};

// ResolvedAccelerationController.command (the RAC of GjmRac and GjmRacTorque), task rows m: 3
// (position), 2 (planar: world x, y) or 6 (pose): qdd = J*^# (xdd_des + kv (xd_des - xd) +
// kp e - c), xd = J* qd + drift (m rows), e = [p_des - p; log(R_des R^T)], c the time
// derivative of xd at qdd = 0 by a central difference along the state's own motion (p + v dt,
// exp3(w dt) R, q + qd dt; the momentum held). The DLS: Kernel::dls3's closed form for 3 rows,
// the SVD (fflin::dls) otherwise, as DampedInverse.solve.
class RacAccel {
 public:
  RacAccel(Kernel &k, const double *h, double kp, double kv, double sthr, double dmax,
           double fd_step, int rows = 3)
      : k_(k), kp_(kp), kv_(kv), sthr_(sthr), dmax_(dmax), fd_(fd_step), m_(rows),
        J_(rows, k.n()), qs_(k.n()) {
    if (rows != 2 && rows != 3 && rows != 6) throw std::invalid_argument("rows: 2, 3 or 6");
    for (int i = 0; i < 6; ++i) h_[i] = h[i];
  }
  // qdd (n) at the state `in` (StateTick's ff_input, q, qd) for reference row j
  void qdd(const ff_input &in, const double *q, const double *qdp, const ReferenceTable &r,
           size_t j, double *out, double &sigma, double &lam2) {
    const Eigen::VectorXd u = terms(in, q, qdp, r, j);
    if (m_ == 3) {
      Kernel::dls3(J_, Eigen::Vector3d(u[0], u[1], u[2]), sthr_, dmax_, out, sigma, lam2);
      return;
    }
    Eigen::VectorXd x;
    fflin::dls(J_, u, sthr_, dmax_, x, sigma, lam2);
    std::copy(x.data(), x.data() + x.size(), out);
  }
  // ResolvedAccelerationController.terms: u of the task J qdd = u (J: J() after the call) and
  // the base-rotation rows J_bw at the state (Jbw(), for the reaction null space)
  Eigen::VectorXd terms(const ff_input &in, const double *q, const double *qdp,
                        const ReferenceTable &r, size_t j) {
    const int n = k_.n(), m = m_, mp = std::min(m_, 3);
    const Eigen::Map<const Eigen::VectorXd> qd(qdp, n);
    const Eigen::VectorXd xd = task_velocity(in.p_world_base, in.quat_world_base, q, qd);
    J_ = k_.jstar().topRows(m);
    Jbw_.resize(3, n);
    k_.recursion().base_rotation_rows(Jbw_.data());
    const Eigen::Vector3d p_ee = k_.data().oMf[k_.ee_frame()].translation();
    const Eigen::Matrix3d R_ee = k_.data().oMf[k_.ee_frame()].rotation();
    const Eigen::Matrix3d R = Eigen::Quaterniond(in.quat_world_base[0], in.quat_world_base[1],
                                                 in.quat_world_base[2], in.quat_world_base[3])
                                  .toRotationMatrix();
    const Eigen::Vector3d w(in.w_world_base[0], in.w_world_base[1], in.w_world_base[2]);
    Eigen::VectorXd x_at[2];
    for (int s = 0; s < 2; ++s) {
      const double dt = (s == 0 ? 1.0 : -1.0) * fd_;
      double p1[3], quat1[4];
      for (int a = 0; a < 3; ++a) p1[a] = in.p_world_base[a] + in.v_world_base[a] * dt;
      const Eigen::Quaterniond q1(Eigen::Matrix3d(pin::exp3(Eigen::Vector3d(w * dt)) * R));
      quat1[0] = q1.w(), quat1[1] = q1.x(), quat1[2] = q1.y(), quat1[3] = q1.z();
      for (int a = 0; a < n; ++a) qs_[a] = q[a] + qdp[a] * dt;
      x_at[s] = task_velocity(p1, quat1, qs_.data(), qd);
    }
    const Eigen::VectorXd c = (x_at[0] - x_at[1]) / (2 * fd_);
    Eigen::VectorXd u(m);
    for (int a = 0; a < mp; ++a)
      u[a] = r.a[3 * j + a] + kv_ * (r.v[3 * j + a] - xd[a]) + kp_ * (r.p[3 * j + a] - p_ee[a]) -
             c[a];
    if (m == 6) {  // the orientation rows: R_des, w_des, dw_des from the table, else hold
      Eigen::Matrix3d Rd = R_ee;
      Eigen::Vector3d wd = Eigen::Vector3d::Zero(), dwd = Eigen::Vector3d::Zero();
      if (!r.R.empty()) {
        Rd = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&r.R[9 * j]);
        wd = Eigen::Map<const Eigen::Vector3d>(&r.w[3 * j]);
        if (!r.dw.empty()) dwd = Eigen::Map<const Eigen::Vector3d>(&r.dw[3 * j]);
      }
      const Eigen::Vector3d eo = pin::log3(Eigen::Matrix3d(Rd * R_ee.transpose()));
      for (int a = 0; a < 3; ++a)
        u[3 + a] = dwd[a] + kv_ * (wd[a] - xd[3 + a]) + kp_ * eo[a] - c[3 + a];
    }
    return u;
  }
  const Eigen::MatrixXd &J() const { return J_; }
  const Eigen::MatrixXd &Jbw() const { return Jbw_; }
  double kv() const { return kv_; }
  double sigma_threshold() const { return sthr_; }
  double damping_max() const { return dmax_; }

 private:
  // J* qd + drift (m,) at the pose (p, quat (w, x, y, z), q); leaves J* and the hand in k_
  Eigen::VectorXd task_velocity(const double *p, const double *quat, const double *q,
                                const Eigen::Map<const Eigen::VectorXd> &qd) {
    k_.set_q(p, quat, q);
    k_.j_star();
    const Eigen::Map<const Vec6> h(h_);
    Eigen::VectorXd out = k_.jstar().topRows(m_) * qd;
    if (!h.isZero(0)) out += (k_.ee_momentum_map() * h).head(m_);
    return out;
  }
  Kernel &k_;
  double h_[6];
  double kp_, kv_, sthr_, dmax_, fd_;
  int m_;
  Eigen::MatrixXd J_, Jbw_;
  std::vector<double> qs_;
};

// GjmRacTorque.command (position task; no null-space term or the reaction null space): the
// RAC's qdd, then the torques. Diagnostics: sigma_min, damping_sq, saturated, tau_peak.
class RacTorqueTick : public TorqueTick {
 public:
  RacTorqueTick(Kernel &k, const double *h, double kp, double kv, double sthr, double dmax,
                double fd_step, std::vector<double> tau_max, bool reactionless, int rows = 3)
      : TorqueTick(k, std::move(tau_max)), rac_(k, h, kp, kv, sthr, dmax, fd_step, rows),
        reactionless_(reactionless), zero_(k.n(), 0.0), tau0_(k.n()), qdd0_(k.n()) {}
  int command(const TickIn &in, double *cmd, int &kind, double *diag, std::string &) override {
    fill_state(in);
    const size_t j = static_cast<size_t>(in.row);
    if (!reactionless_) {
      rac_.qdd(in_, q_.data(), qd_.data(), *in.ref, j, qdd_.data(), diag[0], diag[1]);
    } else {
      // the reaction null space at acceleration level (GjmRacTorque.command): J_bw qdd = -b -
      // kv w_b, b the base angular acceleration at qdd = 0 by the inverse dynamics
      const Eigen::VectorXd u = rac_.terms(in_, q_.data(), qd_.data(), *in.ref, j);
      double a0[6], sat, peak;
      dyn_.torques(in.qpos, in.qvel, zero_.data(), {}, tau0_.data(), qdd0_.data(), a0, sat, peak);
      Eigen::Vector3d b;
      for (int a = 0; a < 3; ++a) b[a] = a0[3 + a] + rac_.kv() * in_.w_world_base[a];
      Eigen::VectorXd x;
      fflin::reactionless_solve(rac_.J(), u, rac_.Jbw(), b, rac_.sigma_threshold(),
                                rac_.damping_max(), x, diag[0], diag[1]);
      std::copy(x.data(), x.data() + n_, qdd_.begin());
    }
    torques(in, cmd, diag + 2);
    kind = FF_COMMAND_TORQUES;
    return FF_OK;
  }
  int n_diagnostics() const override { return 4; }

 private:
  RacAccel rac_;
  bool reactionless_;
  std::vector<double> zero_, tau0_, qdd0_;
};

// CompositeTorque.command (controller/composite.py): the torque RAC on the rigid model (the
// slow torque) plus the fast feedback -g C qd_e on the elastic rates (qvel entries `dofs` of
// MuJoCo's state), clipped to the motor limits; no expectation (the Python controller states
// none). Diagnostics: sigma_min, damping_sq, saturated, tau_peak, tau_fast_peak, fast_gain.
class CompositeTick : public RacTorqueTick {
 public:
  CompositeTick(Kernel &k, const double *h, double kp, double kv, double sthr, double dmax,
                double fd_step, int rows, std::vector<double> C, double gain,
                std::vector<int> dofs, std::vector<double> tau_max)
      : RacTorqueTick(k, h, kp, kv, sthr, dmax, fd_step, tau_max, false, rows),
        C_(std::move(C)),
        gain_(gain), dofs_(std::move(dofs)), lim_(std::move(tau_max)) {
    if (C_.size() != static_cast<size_t>(n_) * dofs_.size())
      throw std::invalid_argument("C: n x (elastic joints) values");
  }
  int command(const TickIn &in, double *cmd, int &kind, double *diag,
              std::string &message) override {
    const int status = RacTorqueTick::command(in, cmd, kind, diag, message);
    const size_t ne = dofs_.size();
    double peak = 0.0;
    for (int i = 0; i < n_; ++i) {
      double s = 0.0;
      for (size_t e = 0; e < ne; ++e) s += C_[i * ne + e] * in.mj_qvel[dofs_[e]];
      const double f = -gain_ * s;
      peak = std::max(peak, std::abs(f));
      double x = cmd[i] + f;
      if (lim_.size() == static_cast<size_t>(n_)) x = std::min(std::max(x, -lim_[i]), lim_[i]);
      cmd[i] = x;
    }
    diag[4] = peak, diag[5] = gain_;
    return status;
  }
  int n_diagnostics() const override { return 6; }
  bool expectation(double *) const override { return false; }

 private:
  std::vector<double> C_;  // (n, elastic) row-major
  double gain_;
  std::vector<int> dofs_;
  std::vector<double> lim_;
};

// GjmRac.command (position task): the RAC's qdd integrated over the control period into the
// rate command (the integrator state starts at the first measured rates), limited as RMRC
// (rmrc._limit). Diagnostics: sigma_min, damping_sq, scale.
class RacRateTick : public StateTick {
 public:
  RacRateTick(Kernel &k, const double *h, double kp, double kv, double sthr, double dmax,
              double fd_step, int rows, double dt, std::vector<double> qd_max)
      : StateTick(k.n()), rac_(k, h, kp, kv, sthr, dmax, fd_step, rows), dt_(dt),
        qd_max_(std::move(qd_max)), qdd_(k.n()), qd_cmd_(k.n()) {}
  int command(const TickIn &in, double *cmd, int &kind, double *diag, std::string &) override {
    fill_state(in);
    if (!started_) qd_cmd_ = qd_, started_ = true;
    rac_.qdd(in_, q_.data(), qd_.data(), *in.ref, static_cast<size_t>(in.row), qdd_.data(),
             diag[0], diag[1]);
    for (int i = 0; i < n_; ++i) cmd[i] = qd_cmd_[i] + qdd_[i] * dt_;
    diag[2] = limit_rates(cmd, n_, qd_max_);
    std::copy(cmd, cmd + n_, qd_cmd_.begin());
    kind = FF_COMMAND_RATES;
    return FF_OK;
  }
  int n_diagnostics() const override { return 3; }

 private:
  RacAccel rac_;
  double dt_;
  std::vector<double> qd_max_, qdd_, qd_cmd_;
  bool started_ = false;
};

class LibraryTick : public StateTick {
 public:
  LibraryTick(uintptr_t step, uintptr_t instance, int n, int n_diag)
      : StateTick(n), step_(reinterpret_cast<ff_step_fn>(step)),
        instance_(reinterpret_cast<void *>(instance)), n_diag_(n_diag) {
    if (!step_) throw std::invalid_argument("no step function");
  }

  int command(const TickIn &in, double *cmd, int &kind, double *diag,
              std::string &message) override {
    fill_state(in);
    const ReferenceTable &r = *in.ref;
    const size_t j = static_cast<size_t>(in.row);
    in_.has_hand = !r.p.empty();
    if (in_.has_hand) {
      for (int i = 0; i < 3; ++i)
        in_.hand_position[i] = r.p[3 * j + i], in_.hand_velocity[i] = r.v[3 * j + i],
        in_.hand_acceleration[i] = r.a[3 * j + i];
    }
    in_.has_orientation = !r.R.empty();
    if (in_.has_orientation) {
      std::memcpy(in_.hand_rotation, &r.R[9 * j], sizeof(double) * 9);
      std::memcpy(in_.hand_angular_velocity, &r.w[3 * j], sizeof(double) * 3);
    }
    in_.has_joints = !r.q.empty();
    if (in_.has_joints) {
      const size_t o = static_cast<size_t>(r.nj) * j;
      in_.q_ref = &r.q[o], in_.qd_ref = &r.qd[o], in_.qdd_ref = &r.qdd[o];
    }
    ff_output out;
    out.kind = FF_COMMAND_RATES;
    out.command = cmd, out.diagnostics = diag;
    out.message[0] = '\0';
    for (int i = 0; i < n_; ++i) cmd[i] = std::nan("");  // unwritten: refused as NaN
    const int status = step_(instance_, &in_, &out);
    kind = out.kind;
    if (status != FF_OK) {
      out.message[FF_MESSAGE_SIZE - 1] = '\0';
      message = out.message;
    }
    return status;
  }
  int n_diagnostics() const override { return n_diag_; }

 private:
  ff_step_fn step_;
  void *instance_;
  int n_diag_;
};
