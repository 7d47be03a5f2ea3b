// The closed loop in C++ (validation/run/simulate.py, Simulation.batches, is the reference and the
// fallback): per physics step the control tick, the command written into ctrl, mj_step and the
// copies into the run's buffers, with no Python in between for a controller the kernel can call
// (tick_controller.hpp: the built-in RMRC, a shared library through the C ABI) and one Python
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
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <mujoco/mujoco.h>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include "common.hpp"
#include "mjlib.hpp"            // the loaded libmujoco, by its path
#include "kernel_model.hpp"     // Kernel::rmrc_tick, the built-in RMRC's tick
#include "state.hpp"            // state_tuple, the Python ticks' state
#include "tick_controller.hpp"  // the seam: a controller the kernel can call
#include "task_tick.hpp"        // the RMRC's null-space, multi-site and fixed-base tick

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
};

// The functions of the already loaded libmujoco at `path` (kernel/mjlib.hpp).
inline MjApi load_api(const std::string &path) {
  using ffmj::bind;
  void *lib = ffmj::open_loaded(path);
  MjApi a;
  bind(lib, "mj_checkPos", a.check_pos, path);
  bind(lib, "mj_checkVel", a.check_vel, path);
  bind(lib, "mj_forward", a.forward, path);
  bind(lib, "mj_checkAcc", a.check_acc, path);
  bind(lib, "mj_compareFwdInv", a.compare_fwd_inv, path);
  bind(lib, "mj_Euler", a.euler, path);
  bind(lib, "mj_RungeKutta", a.runge_kutta, path);
  bind(lib, "mj_implicit", a.implicit, path);
  dlclose(lib);
  return a;
}

// What run() returns (validation/run/simulate.py reads the same numbers).
enum Code : int { DONE = 0, DIVERGED = 1, INTERRUPTED = 2, RETABLE = 3, HANDOFF = 4 };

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

  // The built-in RMRC (Kernel::rmrc_tick, RmrcTick) at every tick; diag (ticks, 3): sigma_min,
  // damping_sq, scale. finish: see controller_tick.
  void set_rmrc(Kernel &k, Vec momentum, int rows, double gain_position, double gain_orientation,
                double sigma_threshold, double damping_max, Vec qd_max, Buf2 diag,
                nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    if (k.nq() != view_nq()) throw std::invalid_argument("kernel nq != the joints' view nq");
    std::vector<double> lim(qd_max.data(), qd_max.data() + qd_max.shape(0));
    set_controller(std::make_unique<RmrcTick>(k, momentum.data(), rows, gain_position,
                                              gain_orientation, sigma_threshold, damping_max,
                                              std::move(lim)),
                   diag, std::move(finish));
  }

  // A shared library's freefloat_controller_step (LibraryTick; controller/shared_library.py
  // called init): step's and the instance's addresses, n joints, diag (ticks, n_diagnostics),
  // handed (ticks, 13 + 2n): the state each step was handed.
  void set_library(uintptr_t step, uintptr_t instance, int n, Buf2 diag, Buf2 handed,
                   nb::object finish) {
    if (n != view_n()) throw std::invalid_argument("library n != the joints commanded");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * n), "handed columns");
    handed_ = handed;
    set_controller(std::make_unique<LibraryTick>(step, instance, n,
                                                 static_cast<int>(diag.shape(1))),
                   diag, std::move(finish));
  }

  // The built-in torque controllers at the tick (tick_controller.hpp): computed torque on the
  // joint path (gains kp [1/s^2], kv [1/s]) or, with a hand line, the torque-level RAC with J*
  // (position task: momentum (6), kp, kv, sigma_threshold, damping_max, fd_step [s]); tau_max
  // (n) or empty; diag (ticks, 2 or 4); handed (ticks, 13 + 2n); expect (ticks, nv): what the
  // torques are to do (RawRun.expect). finish: see controller_tick.
  void set_computed_torque(Kernel &k, double kp, double kv, Vec tau_max, Buf2 diag, Buf2 handed,
                           Buf2 expect, nb::object finish) {
    torque_buffers(k, handed, expect);
    set_controller(std::make_unique<ComputedTorqueTick>(k, kp, kv, vec(tau_max)), diag,
                   std::move(finish));
  }
  void set_rac_torque(Kernel &k, Vec momentum, double kp, double kv, double sigma_threshold,
                      double damping_max, double fd_step, int rows, bool reactionless,
                      Vec tau_max, Buf2 diag, Buf2 handed, Buf2 expect, nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    torque_buffers(k, handed, expect);
    set_controller(std::make_unique<RacTorqueTick>(k, momentum.data(), kp, kv, sigma_threshold,
                                                   damping_max, fd_step, vec(tau_max),
                                                   reactionless, rows),
                   diag, std::move(finish));
  }

  // The composite controller of a flexible arm (CompositeTick): the torque RAC's arguments as
  // set_rac_torque's, C (n, elastic) the collocated map, the fast gain [N m s/rad], the elastic
  // joints' qvel entries in MuJoCo's state.
  void set_composite(Kernel &k, Vec momentum, double kp, double kv, double sigma_threshold,
                     double damping_max, double fd_step, int rows, Mat C, double gain,
                     IdxVec dofs,
                     Vec tau_max, Buf2 diag, Buf2 handed, Buf2 expect, nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    torque_buffers(k, handed, expect);
    std::vector<int> ds;
    for (size_t a = 0; a < dofs.shape(0); ++a) {
      const int64_t x = dofs.data()[a];
      if (x < 0 || x >= m_->nv) throw std::invalid_argument("elastic dof out of range");
      ds.push_back(static_cast<int>(x));
    }
    need(C.shape(0), static_cast<size_t>(k.n()), "C rows");
    need(C.shape(1), ds.size(), "C columns");
    std::vector<double> c(C.data(), C.data() + C.shape(0) * C.shape(1));
    set_controller(std::make_unique<CompositeTick>(k, momentum.data(), kp, kv, sigma_threshold,
                                                   damping_max, fd_step, rows, std::move(c), gain,
                                                   std::move(ds), vec(tau_max)),
                   diag, std::move(finish));
  }

  // The post-capture controller after HANDOFF (PostCaptureTick, task_tick.hpp): kind 0
  // joint_damping, 1 reactionless on the combined robot's kernel k (None for kind 0) with the
  // combined momentum h (6), qd_max, q_lower, q_upper (n each), the gain; diag (ticks, 0);
  // handed (ticks, 13 + 2n). finish: see controller_tick.
  void set_post_capture(int kind, Kernel *k, Vec momentum, Vec qd_max, Vec q_lower, Vec q_upper,
                        double gain, Buf2 diag, Buf2 handed, nb::object finish) {
    const int n = view_n();
    need(momentum.shape(0), 6, "momentum");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * n), "handed columns");
    if (k && k->nq() != view_nq()) throw std::invalid_argument("kernel nq != the joints' view nq");
    handed_ = handed;
    set_controller(std::make_unique<PostCaptureTick>(k, n, kind, momentum.data(), vec(qd_max),
                                                     vec(q_lower), vec(q_upper), gain),
                   diag, std::move(finish));
  }

  // The built-in RMRC where the lean tick does not cover it (RmrcTaskTick, task_tick.hpp):
  // sites (one per hand line, the reference's order), rows per site (2, 3, 6), the generalized
  // or the fixed-base Jacobian (freeze_base: on the first state's base pose), the gains, the
  // DLS, qd_max (n) or empty, the null-space objective (RmrcTaskTick::Null) with its gain and
  // the attitude gain, momentum (6), the joint limits (n each: joint_limits); diag (ticks, 3);
  // handed (ticks, 13 + 2n).
  void set_rmrc_task(Kernel &k, const std::vector<std::string> &sites, int rows,
                     bool generalized, bool freeze_base, double gain_position,
                     double gain_orientation, double sigma_threshold, double damping_max,
                     Vec qd_max, int nullspace, double nullspace_gain, double attitude_gain,
                     Vec momentum, Vec q_lower, Vec q_upper, Buf2 diag, Buf2 handed,
                     nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    if (k.nq() != view_nq()) throw std::invalid_argument("kernel nq != the joints' view nq");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * k.n()), "handed columns");
    handed_ = handed;
    set_controller(std::make_unique<RmrcTaskTick>(
                       k, sites, rows, generalized, freeze_base, gain_position,
                       gain_orientation, sigma_threshold, damping_max, vec(qd_max), nullspace,
                       nullspace_gain, attitude_gain, momentum.data(), vec(q_lower),
                       vec(q_upper)),
                   diag, std::move(finish));
  }

  // The built-in RAC at rate level (RacRateTick): as set_rac_torque's, with the control period
  // dt [s] and the joint-rate limits qd_max (n) or empty; diag (ticks, 3); handed (ticks,
  // 13 + 2n).
  void set_rac_rate(Kernel &k, Vec momentum, double kp, double kv, double sigma_threshold,
                    double damping_max, double fd_step, int rows, double dt, Vec qd_max,
                    Buf2 diag, Buf2 handed, nb::object finish) {
    need(momentum.shape(0), 6, "momentum");
    if (k.nq() != view_nq()) throw std::invalid_argument("kernel nq != the joints' view nq");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * k.n()), "handed columns");
    handed_ = handed;
    set_controller(std::make_unique<RacRateTick>(k, momentum.data(), kp, kv, sigma_threshold,
                                                 damping_max, fd_step, rows, dt, vec(qd_max)),
                   diag, std::move(finish));
  }

  // The built-in prescribed joint path (PrescribedTick): qd = qd_ref + gain (q_ref - q), the
  // path from the reference table; handed (ticks, 13 + 2n) as set_library's. finish: see
  // controller_tick.
  void set_prescribed(int n, double gain, Buf2 diag, Buf2 handed, nb::object finish) {
    if (n != view_n()) throw std::invalid_argument("n != the joints commanded");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * n), "handed columns");
    handed_ = handed;
    set_controller(std::make_unique<PrescribedTick>(n, gain), diag, std::move(finish));
  }

  // The reference of the ticks first_tick.. (the hand line p, v, a (k, 3) [m, m/s, m/s^2], its
  // orientation R (k, 9) row-major, w (k, 3) and dw (k, 3) [rad/s^2], the joint path q, qd,
  // qdd (k, n); each part 0 rows: none), evaluated by Python at the times `times` (k,): a tick whose d->time is not
  // bitwise its table time makes run() return RETABLE (Python re-evaluates).
  void set_reference(int first_tick, Vec times, Mat p, Mat v, Mat a, Mat R, Mat w, Mat dw, Mat q,
                     Mat qd, Mat qdd) {
    const size_t n = times.shape(0);
    ReferenceTable &r = ref_;
    r.first = first_tick;
    auto take = [n](std::vector<double> &out, const Mat &x, size_t cols, const char *what) {
      out.assign(x.data(), x.data() + x.shape(0) * x.shape(1));
      if (x.shape(0) != 0) {
        need(x.shape(0), n, what);
        need(x.shape(1), cols, what);
      }
    };
    r.t.assign(times.data(), times.data() + n);
    r.nj = q.shape(0) ? static_cast<int>(q.shape(1)) : 0;
    r.hands = p.shape(0) ? std::max(1, static_cast<int>(p.shape(1) / 3)) : 1;
    const size_t h = static_cast<size_t>(r.hands);
    take(r.p, p, 3 * h, "p"), take(r.v, v, 3 * h, "v"), take(r.a, a, 3 * h, "a");
    take(r.R, R, 9 * h, "R"), take(r.w, w, 3 * h, "w"), take(r.dw, dw, 3 * h, "dw");
    take(r.q, q, r.nj, "q"), take(r.qd, qd, r.nj, "qd"), take(r.qdd, qdd, r.nj, "qdd");
    if (r.p.size() != r.v.size() || (!r.a.empty() && r.a.size() != r.p.size()) ||
        r.R.size() / 3 != r.w.size() || (!r.dw.empty() && r.dw.size() != r.w.size()) ||
        r.q.size() != r.qd.size() || r.q.size() != r.qdd.size())
      throw std::invalid_argument("reference parts of different lengths");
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

  // [sensors] (validation/run/sensing.py, Sensed): one sensed quantity's tables. vector 0: in
  // qpos, 1: in qvel; index (dim,) its entries; src (ticks,) the tick whose sample reaches tick
  // i; err (ticks, dim) the error of the sample of tick i; dq (ticks, 4) wxyz the attitude's
  // error quaternion (0 rows: an additive quantity); step: quantization (0: none). The sensed
  // state at tick i: the TRUE state of tick src[i] (the run's own buffers) plus err[src[i]]
  // (quantized), or quat_true (x) dq[src[i]]; every other entry MuJoCo's state now.
  void add_sensor(int vector, IdxVec index, IdxVec src, Mat err, Mat dq, double step) {
    Sensor c;
    c.vector = vector;
    if (vector != 0 && vector != 1) throw std::invalid_argument("vector: 0 (qpos) or 1 (qvel)");
    const int width = vector == 0 ? m_->nq : m_->nv;
    for (size_t a = 0; a < index.shape(0); ++a) {
      const int64_t x = index.data()[a];
      if (x < 0 || x >= width) throw std::invalid_argument("sensor index out of range");
      c.index.push_back(static_cast<int>(x));
    }
    need(src.shape(0), ticks_, "sensor src rows");
    for (size_t a = 0; a < src.shape(0); ++a) {
      const int64_t x = src.data()[a];
      if (x < 0 || x > static_cast<int64_t>(a)) throw std::invalid_argument("sensor src: 0..i");
      c.src.push_back(x);
    }
    need(err.shape(0), ticks_, "sensor err rows");
    c.dim = static_cast<int>(err.shape(1));
    c.err.assign(err.data(), err.data() + err.shape(0) * err.shape(1));
    if (dq.shape(0)) {
      need(dq.shape(0), ticks_, "sensor dq rows");
      need(dq.shape(1), 4, "sensor dq columns");
      need(c.index.size(), 4, "attitude sensor index");
      c.dq.assign(dq.data(), dq.data() + dq.shape(0) * 4);
    } else {
      need(c.index.size(), static_cast<size_t>(c.dim), "sensor index");
    }
    c.step = step;
    sensors_.push_back(std::move(c));
    sq_.resize(m_->nq), sv_.resize(m_->nv);
  }

  // A Python callable watch(k) called at every tick before the controller (the grasp's
  // condition, validation/run/capture.py); True: it changed the controller (the grasp engaged),
  // and run() returns HANDOFF at that tick, before its command, for Python to hand the rest
  // of the run to another controller (clear_controller, then set_python). None: no watch.
  void set_watch(nb::object watch) { watch_ = std::move(watch); }

  // Drops the controller the kernel calls (after HANDOFF): set_python gives the next one.
  void clear_controller() {
    ctl_.reset();
    diag_ = Buf2(), expect_ = Buf2();
  }

  // Where the states handed are recorded (ticks, 13 + 2n), for every mode (RawRun.handed).
  void set_handed(Buf2 handed) {
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * view_n()), "handed columns");
    handed_ = handed;
  }

  // The joints the controller knows (indices into the robot's joints, which come first in
  // qpos/qvel after the free joint, one entry each: hinges and slides): a flexible arm's
  // quasi-rigid controller, or the robot of a scene whose targets follow it in qpos. Every
  // tick is then handed the view [base; those joints] (conventions.state_from_mj(qpos, qvel,
  // joints)'s selection), its state recorded as handed, its expected joint accelerations
  // written at 6 + joint. Called before the set_* of the controller (their sizes are the view's).
  void set_joints(IdxVec joints) {
    if (ctl_ || py_command_.is_valid()) throw std::invalid_argument("set_joints before set_*");
    const int n_all = m_->nv - FREE_NV;
    vq_.clear(), vv_.clear(), jv_.clear();
    for (int a = 0; a < FREE_NQ; ++a) vq_.push_back(a);
    for (int a = 0; a < FREE_NV; ++a) vv_.push_back(a);
    for (size_t a = 0; a < joints.shape(0); ++a) {
      const int64_t j = joints.data()[a];
      if (j < 0 || FREE_NQ + j >= m_->nq || FREE_NV + j >= m_->nv || j >= n_all)
        throw std::invalid_argument("joint index out of range");
      vq_.push_back(FREE_NQ + static_cast<int>(j));
      vv_.push_back(FREE_NV + static_cast<int>(j));
      jv_.push_back(static_cast<int>(j));
    }
    cq_.resize(vq_.size()), cv_.resize(vv_.size());
  }

  // [actuation] (validation/run/sensing.py, CommandDelay): the command computed at tick i is
  // recorded in commanded (ticks, n) and applied at the hold ticks (i % hold == 0), the one of
  // tick i - latency (none before it arrives: ctrl keeps its initial value).
  void set_delay(int latency, int hold, Buf2 commanded) {
    if (latency < 0 || hold < 1) throw std::invalid_argument("latency >= 0, hold >= 1");
    need(commanded.shape(0), ticks_, "commanded rows");
    latency_ = latency, hold_ = hold;
    commanded_ = commanded;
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
    const size_t n = ctl_ ? static_cast<size_t>(ctl_->n()) : static_cast<size_t>(n_py_);
    if (s.size() != n) throw std::invalid_argument("actuator set size != the joints commanded");
    sel_ = std::move(s);
    rates_ = rates;
    picked_ = true;
  }

  // Steps k0..k1-1 (polling stop() after each step but the last, as Simulation.batches does).
  int run(int k0, int k1, nb::object stop) {
    if (k0 < 0 || k1 > steps_ || k0 > k1) throw std::invalid_argument("step range");
    if (!ctl_ && !py_command_.is_valid())
      throw std::invalid_argument("no controller set (set_rmrc, set_library or set_python)");
    const bool poll = !stop.is_none();
    const int nq = m_->nq, nv = m_->nv, nu = m_->nu;
    double *T = T_.data(), *QP = QP_.data(), *QV = QV_.data(), *CT = CT_.data();
    for (int k = k0; k < k1; ++k) {
      k_ = k;
      const bool tick = k % ce_ == 0;
      if (tick) {
        const int i = k / ce_;
        cur_tick_ = i;
        if (watch_.is_valid() && !watch_.is_none() && nb::cast<bool>(watch_(k))) {
          k_ = k;
          return ffloop::HANDOFF;
        }
        if (!sensors_.empty()) sense(i);
        if (ctl_) {
          if (!controller_tick(i)) return ffloop::RETABLE;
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
    watch_ = nb::object();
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

  static std::vector<double> vec(const Vec &x) {
    return std::vector<double>(x.data(), x.data() + x.shape(0));
  }

  void torque_buffers(const Kernel &k, Buf2 handed, Buf2 expect) {
    if (k.nq() != view_nq()) throw std::invalid_argument("kernel nq != the joints' view nq");
    need(handed.shape(0), ticks_, "handed rows");
    need(handed.shape(1), static_cast<size_t>(13 + 2 * k.n()), "handed columns");
    need(expect.shape(0), ticks_, "expect rows");
    need(expect.shape(1), static_cast<size_t>(m_->nv), "expect columns");
    handed_ = handed;
    expect_ = expect;
  }

  void set_controller(std::unique_ptr<TickController> c, Buf2 diag, nb::object finish) {
    need(diag.shape(0), ticks_, "diag rows");
    need(diag.shape(1), static_cast<size_t>(c->n_diagnostics()), "diag columns");
    diag_ = diag;
    finish_ = std::move(finish);
    if (c->n() != view_n()) throw std::invalid_argument("controller n != the joints commanded");
    cmd_.assign(c->n(), 0.0);
    ex_.assign(FREE_NV + c->n(), std::nan(""));
    ctl_ = std::move(c);
  }

  // One tick of the controller the kernel calls; false: the reference table does not hold this
  // tick's time. Anything but a finite command of the kind already picked (the first command, a
  // non-zero status, a non-finite value, the other kind) goes through
  // finish(tick, t, status, message, kind, command), which raises where the Python loop raises
  // or, for the first command, picks the actuator set and returns the checked command.
  bool controller_tick(int i) {
    const double t = d_->time;
    const int j = ref_.row(i, t);
    if (j < 0) return false;
    double *dg = diag_.data() + static_cast<size_t>(i) * diag_.shape(1);
    int kind = FF_COMMAND_RATES;
    std::string message;
    const double *qp = sensors_.empty() ? d_->qpos : sq_.data();
    const double *qv = sensors_.empty() ? d_->qvel : sv_.data();
    const double *mq = qp, *mv = qv;
    view(qp, qv);
    const TickIn in{i, t, qp, qv, &ref_, j, mq, mv};
    const auto c0 = std::chrono::steady_clock::now();
    const int status = ctl_->command(in, cmd_.data(), kind, dg, message);
    costs_.data()[i] = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0)
                           .count();
    if (handed_.is_valid()) {
      double *row = handed_.data() + static_cast<size_t>(i) * handed_.shape(1);
      // the sensed state, or the joints' view
      if (!ctl_->handed(row) && (!sensors_.empty() || !vq_.empty())) state_row(qp, qv, row);
    }
    if (expect_.is_valid()) {
      double *row = expect_.data() + static_cast<size_t>(i) * expect_.shape(1);
      if (jv_.empty()) {
        ctl_->expectation(row);
      } else if (ctl_->expectation(ex_.data())) {  // the view's joints at 6 + joint
        std::copy(ex_.begin(), ex_.begin() + FREE_NV, row);
        for (size_t a = 0; a < jv_.size(); ++a) row[FREE_NV + jv_[a]] = ex_[FREE_NV + a];
      }
    }
    const int n = static_cast<int>(cmd_.size());
    const bool torques = kind == FF_COMMAND_TORQUES;
    if (status == FF_OK && picked_ && torques != rates_ && all_finite(cmd_.data(), n)) {
      write(cmd_.data());
      return true;
    }
    const bool first = !picked_;
    double *p;
    Out1 a = out1(cmd_.size(), p);
    std::copy(cmd_.begin(), cmd_.end(), p);
    nb::object checked = finish_(i, t, status, message, kind, a);  // raises where Python raises
    if (status != FF_OK || !first)
      throw std::runtime_error("finish() accepted a command the loop refuses");
    if (!picked_) throw std::runtime_error("finish() did not set the actuator set");
    Vec b = nb::cast<Vec>(checked);
    need(b.shape(0), cmd_.size(), "finish() result");
    write(b.data());
    return true;
  }

  void python_tick(int i) {
    const double t = d_->time;
    const double *qp = sensors_.empty() ? d_->qpos : sq_.data();
    const double *qv = sensors_.empty() ? d_->qvel : sv_.data();
    view(qp, qv);
    nb::object state = make_state_(state_tuple(qp, qv, view_nq(), FREE_NV + view_n()));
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
    if (!commanded_.is_valid()) {
      for (size_t a = 0; a < sel_.size(); ++a) d_->ctrl[sel_[a]] = x[a];
      return;
    }
    const size_t n = sel_.size(), i = static_cast<size_t>(cur_tick_);
    std::copy(x, x + n, commanded_.data() + i * n);
    if (cur_tick_ % hold_) return;
    const int j = cur_tick_ - latency_;
    if (j < 0) return;  // nothing has arrived yet: ctrl keeps its initial value
    const double *c = commanded_.data() + static_cast<size_t>(j) * n;
    for (size_t a = 0; a < n; ++a) d_->ctrl[sel_[a]] = c[a];
  }

  // The sensed state of tick i into sq_, sv_ (Sensed.__call__, the same arithmetic:
  // conventions.quat_multiply's order for the attitude, numpy's round-half-to-even).
  void sense(int i) {
    const int nq = m_->nq, nv = m_->nv;
    std::copy(d_->qpos, d_->qpos + nq, sq_.begin());
    std::copy(d_->qvel, d_->qvel + nv, sv_.begin());
    for (const Sensor &c : sensors_) {
      const int64_t j = c.src[static_cast<size_t>(i)];
      const size_t row = static_cast<size_t>(j) * ce_;
      const double *tr = c.vector == 0 ? QP_.data() + row * nq : QV_.data() + row * nv;
      std::vector<double> &out = c.vector == 0 ? sq_ : sv_;
      if (!c.dq.empty()) {
        const double *b = &c.dq[4 * static_cast<size_t>(j)];
        const double w1 = tr[c.index[0]], x1 = tr[c.index[1]], y1 = tr[c.index[2]],
                     z1 = tr[c.index[3]], w2 = b[0], x2 = b[1], y2 = b[2], z2 = b[3];
        out[c.index[0]] = w1 * w2 - (x1 * x2 + y1 * y2 + z1 * z2);
        out[c.index[1]] = w1 * x2 + w2 * x1 + (y1 * z2 - z1 * y2);
        out[c.index[2]] = w1 * y2 + w2 * y1 + (z1 * x2 - x1 * z2);
        out[c.index[3]] = w1 * z2 + w2 * z1 + (x1 * y2 - y1 * x2);
        continue;
      }
      const double *e = &c.err[static_cast<size_t>(j) * c.dim];
      for (int a = 0; a < c.dim; ++a) {
        double x = tr[c.index[a]] + e[a];
        if (c.step > 0) x = std::nearbyint(x / c.step) * c.step;
        out[c.index[a]] = x;
      }
    }
  }

  // the joints' view (set_joints): qp, qv pointed at [base; the joints] gathered from them
  void view(const double *&qp, const double *&qv) {
    if (vq_.empty()) return;
    for (size_t a = 0; a < vq_.size(); ++a) cq_[a] = qp[vq_[a]];
    for (size_t a = 0; a < vv_.size(); ++a) cv_[a] = qv[vv_[a]];
    qp = cq_.data(), qv = cv_.data();
  }
  // the joints the controller is handed and their qpos width (set_joints; else all of them)
  int view_n() const {
    return vq_.empty() ? m_->nv - FREE_NV : static_cast<int>(jv_.size());
  }
  int view_nq() const { return vq_.empty() ? m_->nq : FREE_NQ + view_n(); }

  // freefloat's state row (13 + 2n: p, quat, v, w, q, qd) of MuJoCo-form qpos/qvel (the view)
  void state_row(const double *x, const double *v, double *row) const {
    const int n = view_n();
    std::copy(x, x + 3, row);
    std::copy(x + 3, x + 7, row + 3);
    std::copy(v, v + 3, row + 7);
    world_angular_velocity(x, v, row + 10);
    std::copy(x + FREE_NQ, x + FREE_NQ + n, row + 13);
    std::copy(v + FREE_NV, v + FREE_NV + n, row + 13 + n);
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
  // a controller the kernel calls (tick_controller.hpp) and its reference
  std::unique_ptr<TickController> ctl_;
  std::vector<double> cmd_;
  Buf2 diag_, handed_, expect_;
  ReferenceTable ref_;
  // [sensors] and [actuation]
  struct Sensor {
    int vector = 0, dim = 0;
    std::vector<int> index;
    std::vector<int64_t> src;
    std::vector<double> err, dq;
    double step = 0;
  };
  std::vector<Sensor> sensors_;
  std::vector<double> sq_, sv_;
  // the joints' view (set_joints): qpos and qvel indices, the joints, the gathered state, the
  // expectation of the view's joints
  std::vector<int> vq_, vv_, jv_;
  std::vector<double> cq_, cv_, ex_;
  Buf2 commanded_;
  int latency_ = 0, hold_ = 1, cur_tick_ = 0;
  // a controller through the protocol; the watch before each tick
  nb::object py_command_, make_state_, finish_, watch_;
  int n_py_ = 0;
  bool rates_ = true, picked_ = false;
};
