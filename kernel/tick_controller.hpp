// kernel/tick_controller.hpp: the compiled loop's one seam for "a controller the kernel can
// call" (kernel/loop.hpp): per control tick, MuJoCo's state and the reference row in, a command
// of n joint rates or torques out, with no Python in between.
//
// The implementations:
//   RmrcTick       the built-in RMRC's lean tick (Kernel::rmrc_tick, controller/rmrc.py)
//   PrescribedTick the built-in prescribed joint path, qd = qd_ref + k (q_ref - q)
//                  (controller/builtin.py, Prescribed)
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

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "../controller/include/freefloat_controller.h"
#include "common.hpp"
#include "kernel_model.hpp"
#include "state.hpp"

// References of ticks first.. first + size - 1 (each part empty: not given).
struct ReferenceTable {
  int first = 0;
  std::vector<double> t, p, v, a, R, w, q, qd, qdd;
  int nj = 0;  // joints of the joint path's rows

  // The row of tick i at time `time`; -1: not in the table or not at this bitwise time.
  int row(int i, double time) const {
    const int j = i - first;
    if (j < 0 || j >= static_cast<int>(t.size()) || t[j] != time) return -1;
    return j;
  }
};

// What a tick gets: the tick, MuJoCo's time and state, the reference row (>= 0).
struct TickIn {
  int tick;
  double t;
  const double *qpos;
  const double *qvel;
  const ReferenceTable *ref;
  int row;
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
