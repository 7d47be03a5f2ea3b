// The closed loop in C++ (validation/run/simulate.py, Simulation.batches, is the reference and the
// fallback): per physics step the control tick, the command written into ctrl, mj_step and the
// copies into the run's buffers, with no Python in between for the built-in RMRC and one Python
// call per tick (the user's command) for every other controller.
//
// MuJoCo is called through the library the `mujoco` Python package already loaded
// (dlopen RTLD_NOLOAD of its libmujoco, whose path Python passes), on the mjModel/mjData that the
// Python bindings own (their addresses): one library, one copy of its globals (the warning
// handler Python installed stays in force). The struct layout comes from the headers of the
// mujoco wheel the kernel was built against; the loop refuses a library of another version
// (mj_version() != mjVERSION_HEADER), and Python falls back to its own loop.
//
// mj_step is run as its parts (engine_forward.c: checkPos, checkVel, forward, checkAcc, the
// optional forward/inverse comparison, the integrator), so that at a control tick the
// accelerations and actuator forces MuJoCo computes at the tick's own state and ctrl are
// copied out (analysis.tick_dynamics recomputes exactly these on a scratch MjData in the Python
// path); tests/run/test_loop.py shows the trajectories are bitwise those of mj_step.
#pragma once

#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <mujoco/mujoco.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "common.hpp"
#include "kernel_model.hpp"  // Kernel::rmrc_tick, the built-in RMRC's tick
#include "state.hpp"         // state_tuple, the Python ticks' state

namespace ffloop {

struct MjApi {
  void (*check_pos)(const mjModel *, mjData *) = nullptr;
  void (*check_vel)(const mjModel *, mjData *) = nullptr;
  void (*forward)(const mjModel *, mjData *) = nullptr;
  void (*check_acc)(const mjModel *, mjData *) = nullptr;
  void (*compare_fwd_inv)(const mjModel *, mjData *) = nullptr;
  void (*euler)(const mjModel *, mjData *) = nullptr;
  void (*runge_kutta)(const mjModel *, mjData *, int) = nullptr;
  void (*implicit)(const mjModel *, mjData *) = nullptr;
  int (*version)() = nullptr;
};

template <typename F>
void bind(void *lib, const char *name, F &f, const std::string &path) {
  void *s = dlsym(lib, name);
  if (!s) throw std::runtime_error(std::string(name) + " not found in " + path);
  f = reinterpret_cast<F>(s);
}

// The functions of the already loaded libmujoco at `path` (never a second copy).
inline MjApi load_api(const std::string &path) {
  void *lib = dlopen(path.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (!lib)
    throw std::runtime_error(path + " is not loaded in this process (import mujoco first): " +
                             std::string(dlerror() ? dlerror() : ""));
  MjApi a;
  bind(lib, "mj_version", a.version, path);
  if (a.version() != mjVERSION_HEADER)
    throw std::runtime_error("the loaded MuJoCo is version " + std::to_string(a.version()) +
                             ", the kernel was built against " +
                             std::to_string(mjVERSION_HEADER) +
                             ": reinstall freefloat (pip install -e .) to rebuild it");
  bind(lib, "mj_checkPos", a.check_pos, path);
  bind(lib, "mj_checkVel", a.check_vel, path);
  bind(lib, "mj_forward", a.forward, path);
  bind(lib, "mj_checkAcc", a.check_acc, path);
  bind(lib, "mj_compareFwdInv", a.compare_fwd_inv, path);
  bind(lib, "mj_Euler", a.euler, path);
  bind(lib, "mj_RungeKutta", a.runge_kutta, path);
  bind(lib, "mj_implicit", a.implicit, path);
  dlclose(lib);  // balances this dlopen; the library stays loaded (the bindings hold it)
  return a;
}

// What run() returns (validation/run/simulate.py reads the same numbers).
enum Code : int { DONE = 0, DIVERGED = 1, INTERRUPTED = 2, RETABLE = 3 };

}  // namespace ffloop

using Buf1 = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Buf2 = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using IdxVec = nb::ndarray<const int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// One run's loop over the run's own buffers (RawRun), steps [k0, k1) per run() call.
class Loop {
 public:
  Loop(uintptr_t m_addr, uintptr_t d_addr, const std::string &lib, Buf1 T, Buf2 QP, Buf2 QV,
       Buf2 CT, int ctrl_every, double t0, double dt, int base_body, Buf2 tick_qacc,
       Buf2 tick_qfrc, Buf2 tick_R, Buf1 costs)
      : api_(ffloop::load_api(lib)),
        m_(reinterpret_cast<const mjModel *>(m_addr)),
        d_(reinterpret_cast<mjData *>(d_addr)),
        T_(T), QP_(QP), QV_(QV), CT_(CT), qacc_(tick_qacc), qfrc_(tick_qfrc), R_(tick_R),
        costs_(costs), ce_(ctrl_every), t0_(t0), dt_(dt), base_(base_body) {
    if (ctrl_every < 1) throw std::invalid_argument("ctrl_every must be >= 1");
    const size_t N1 = T.shape(0);
    need(QP.shape(0), N1, "qpos rows");
    need(QV.shape(0), N1, "qvel rows");
    need(CT.shape(0), N1, "ctrl rows");
    need(QP.shape(1), m_->nq, "qpos columns (nq)");
    need(QV.shape(1), m_->nv, "qvel columns (nv)");
    need(CT.shape(1), m_->nu, "ctrl columns (nu)");
    ticks_ = tick_qacc.shape(0);
    need(ticks_, (N1 - 1) / ctrl_every + 1, "tick rows");
    need(tick_qfrc.shape(0), ticks_, "tick qfrc rows");
    need(tick_R.shape(0), ticks_, "tick R rows");
    need(costs.shape(0), ticks_, "tick costs");
    need(tick_qacc.shape(1), m_->nv, "tick qacc columns (nv)");
    need(tick_qfrc.shape(1), m_->nv, "tick qfrc columns (nv)");
    need(tick_R.shape(1), 9, "tick R columns");
    if (base_body < 0 || base_body >= m_->nbody) throw std::invalid_argument("base body id");
    steps_ = static_cast<int>(N1 - 1);
    const int it = m_->opt.integrator;
    if (it != mjINT_EULER && it != mjINT_RK4 && it != mjINT_IMPLICIT && it != mjINT_IMPLICITFAST)
      throw std::invalid_argument("integrator " + std::to_string(it) + " not covered");
  }

  // The built-in RMRC (Kernel::rmrc_tick) at every tick; diag (ticks, 3): sigma_min,
  // damping_sq, scale. finish(tick, t, qd) is called only for a non-finite command (it raises
  // the Python path's ControllerFault).
  void set_rmrc(Kernel &k, Vec momentum, int rows, double gain_position, double gain_orientation,
                double sigma_threshold, double damping_max, Vec qd_max, Buf2 diag,
                nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    if (k.nq() != m_->nq) throw std::invalid_argument("kernel nq != MuJoCo nq");
    need(diag.shape(0), ticks_, "diag rows");
    need(diag.shape(1), 3, "diag columns");
    kernel_ = &k;
    for (int i = 0; i < 6; ++i) h_[i] = momentum.data()[i];
    rows_ = rows, gp_ = gain_position, go_ = gain_orientation, sthr_ = sigma_threshold,
    dmax_ = damping_max;
    qd_max_.assign(qd_max.data(), qd_max.data() + qd_max.shape(0));
    diag_ = diag;
    finish_ = std::move(finish);
    qd_.resize(k.n());
  }

  // The reference of the ticks first_tick.. (p, v (k, 3) [m, m/s]; R (k, 9) row-major and
  // w (k, 3) or 0 rows: none), evaluated by Python at the times `times` (k,): a tick whose
  // d->time is not bitwise its table time makes run() return RETABLE (Python re-evaluates).
  void set_reference(int first_tick, Vec times, Mat p, Mat v, Mat R, Mat w) {
    const size_t n = times.shape(0);
    need(p.shape(0), n, "p rows");
    need(v.shape(0), n, "v rows");
    ref_first_ = first_tick;
    ref_t_.assign(times.data(), times.data() + n);
    ref_p_.assign(p.data(), p.data() + 3 * n);
    ref_v_.assign(v.data(), v.data() + 3 * n);
    ref_R_.assign(R.data(), R.data() + R.shape(0) * 9);
    ref_w_.assign(w.data(), w.data() + w.shape(0) * 3);
    if (!ref_R_.empty()) need(R.shape(0), n, "R rows");
    if (!ref_w_.empty()) need(w.shape(0), n, "w rows");
  }

  // Any controller through the protocol: command(t, make_state(state tuple)) per tick; a
  // float64 (n,) finite array is written directly while the run drives the velocity servos
  // (rates), anything else goes through finish(tick, t, out), which returns the checked
  // command array or raises (simulate._Tick.finish: the same checks as the Python loop).
  void set_python(nb::object command, nb::object make_state, nb::object finish, int n) {
    py_command_ = std::move(command);
    make_state_ = std::move(make_state);
    finish_ = std::move(finish);
    n_py_ = n;
  }

  // The ctrl entries the commands go to (the actuator set the first command picked) and
  // whether they are joint rates; until it is called every command goes through finish().
  void set_selection(IdxVec sel, bool rates) {
    std::vector<int> s;
    for (size_t i = 0; i < sel.shape(0); ++i) {
      const int64_t a = sel.data()[i];
      if (a < 0 || a >= m_->nu) throw std::invalid_argument("actuator index out of range");
      s.push_back(static_cast<int>(a));
    }
    const size_t n = kernel_ ? static_cast<size_t>(kernel_->n()) : static_cast<size_t>(n_py_);
    if (s.size() != n) throw std::invalid_argument("actuator set size != the joints commanded");
    sel_ = std::move(s);
    rates_ = rates;
    picked_ = true;
  }

  // Steps k0..k1-1 (polling stop() after each step but the last, as Simulation.batches does).
  int run(int k0, int k1, nb::object stop) {
    if (k0 < 0 || k1 > steps_ || k0 > k1) throw std::invalid_argument("step range");
    if (!kernel_ && !py_command_.is_valid())
      throw std::invalid_argument("no controller set (set_rmrc or set_python)");
    if (kernel_ && !picked_) throw std::invalid_argument("set_selection first");
    const bool poll = !stop.is_none();
    const int nq = m_->nq, nv = m_->nv, nu = m_->nu;
    double *T = T_.data(), *QP = QP_.data(), *QV = QV_.data(), *CT = CT_.data();
    for (int k = k0; k < k1; ++k) {
      k_ = k;
      const bool tick = k % ce_ == 0;
      if (tick) {
        const int i = k / ce_;
        if (kernel_) {
          if (!rmrc(i)) return ffloop::RETABLE;
        } else {
          python_tick(i);
        }
        ticks_done_ = i + 1;
      }
      std::memcpy(CT + static_cast<size_t>(k) * nu, d_->ctrl, sizeof(double) * nu);
      step(tick ? k / ce_ : -1);
      T[k + 1] = d_->time;
      std::memcpy(QP + static_cast<size_t>(k + 1) * nq, d_->qpos, sizeof(double) * nq);
      std::memcpy(QV + static_cast<size_t>(k + 1) * nv, d_->qvel, sizeof(double) * nv);
      // on a bad qpos/qvel/qacc MuJoCo warns and resets the data (time back to its start)
      if (std::abs(d_->time - (t0_ + (k + 1) * dt_)) > 0.5 * dt_) return ffloop::DIVERGED;
      if (k + 1 < k1 && poll && nb::cast<bool>(stop())) {
        k_ = k + 1;
        return ffloop::INTERRUPTED;
      }
    }
    k_ = k1;
    return ffloop::DONE;
  }

  // Drops the Python objects the loop holds (the controller, its checks): they refer back to
  // the Python side that owns this loop, a cycle the garbage collector cannot see through C++.
  void release() {
    py_command_ = nb::object();
    make_state_ = nb::object();
    finish_ = nb::object();
  }

  int k() const { return k_; }
  int ticks_done() const { return ticks_done_; }

 private:
  // mj_step (engine_forward.c) as its parts, the tick's dynamics copied after checkAcc.
  void step(int tick) {
    api_.check_pos(m_, d_);
    api_.check_vel(m_, d_);
    api_.forward(m_, d_);
    api_.check_acc(m_, d_);
    if (m_->opt.enableflags & mjENBL_FWDINV) api_.compare_fwd_inv(m_, d_);
    if (tick >= 0) {
      const int nv = m_->nv;
      std::memcpy(qacc_.data() + static_cast<size_t>(tick) * nv, d_->qacc, sizeof(double) * nv);
      std::memcpy(qfrc_.data() + static_cast<size_t>(tick) * nv, d_->qfrc_actuator,
                  sizeof(double) * nv);
      std::memcpy(R_.data() + static_cast<size_t>(tick) * 9, d_->xmat + 9 * base_,
                  sizeof(double) * 9);
    }
    switch (m_->opt.integrator) {
      case mjINT_EULER: api_.euler(m_, d_); break;
      case mjINT_RK4: api_.runge_kutta(m_, d_, 4); break;
      default: api_.implicit(m_, d_); break;  // mjINT_IMPLICIT, mjINT_IMPLICITFAST
    }
  }

  // One tick of the built-in RMRC; false: the reference table does not hold this tick's time.
  bool rmrc(int i) {
    const int j = i - ref_first_;
    const double t = d_->time;
    if (j < 0 || j >= static_cast<int>(ref_t_.size()) || ref_t_[j] != t) return false;
    const auto c0 = std::chrono::steady_clock::now();
    double sigma, lam2, scale;
    kernel_->rmrc_tick(d_->qpos, &ref_p_[3 * j], &ref_v_[3 * j],
                       ref_R_.empty() ? nullptr : &ref_R_[9 * j],
                       ref_w_.empty() ? nullptr : &ref_w_[3 * j], h_, rows_, gp_, go_, sthr_,
                       dmax_, qd_max_, qd_.data(), sigma, lam2, scale);
    costs_.data()[i] = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0)
                           .count();
    double *dg = diag_.data() + 3 * static_cast<size_t>(i);
    dg[0] = sigma, dg[1] = lam2, dg[2] = scale;
    for (double x : qd_)
      if (!std::isfinite(x)) {  // the Python path's refusal, raised by Python
        double *p;
        Out1 a = out1(qd_.size(), p);
        std::copy(qd_.begin(), qd_.end(), p);
        finish_(i, t, a);
        throw std::runtime_error("finish() accepted a non-finite command");
      }
    for (size_t a = 0; a < sel_.size(); ++a) d_->ctrl[sel_[a]] = qd_[a];
    return true;
  }

  void python_tick(int i) {
    const double t = d_->time;
    nb::object state = make_state_(state_tuple(d_->qpos, d_->qvel, m_->nq, m_->nv));
    const auto c0 = std::chrono::steady_clock::now();
    nb::object out = py_command_(t, state);
    costs_.data()[i] = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0)
                           .count();
    Vec a;
    if (picked_ && rates_ && nb::try_cast(out, a, false) && a.shape(0) == static_cast<size_t>(n_py_) &&
        all_finite(a.data(), n_py_)) {
      write(a.data());
      return;
    }
    nb::object checked = finish_(i, t, out);  // raises where the Python loop raises
    Vec b = nb::cast<Vec>(checked);
    need(b.shape(0), n_py_, "finish() result");
    if (!picked_) throw std::runtime_error("finish() did not set the actuator set");
    write(b.data());
  }

  static bool all_finite(const double *x, int n) {
    for (int i = 0; i < n; ++i)
      if (!std::isfinite(x[i])) return false;
    return true;
  }

  void write(const double *x) {
    for (size_t a = 0; a < sel_.size(); ++a) d_->ctrl[sel_[a]] = x[a];
  }

  ffloop::MjApi api_;
  const mjModel *m_;
  mjData *d_;
  Buf1 T_;
  Buf2 QP_, QV_, CT_, qacc_, qfrc_, R_;
  Buf1 costs_;
  int ce_;
  double t0_, dt_;
  int base_;
  size_t ticks_ = 0;
  int steps_ = 0;
  std::vector<int> sel_;
  int k_ = 0, ticks_done_ = 0;
  // built-in RMRC
  Kernel *kernel_ = nullptr;
  double h_[6] = {0, 0, 0, 0, 0, 0};
  int rows_ = 3;
  double gp_ = 0, go_ = 0, sthr_ = 0, dmax_ = 0;
  std::vector<double> qd_max_, qd_;
  Buf2 diag_;
  int ref_first_ = 0;
  std::vector<double> ref_t_, ref_p_, ref_v_, ref_R_, ref_w_;
  // a controller through the protocol
  nb::object py_command_, make_state_, finish_;
  int n_py_ = 0;
  bool rates_ = true, picked_ = false;
};
