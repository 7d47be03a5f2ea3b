// The after-loop analysis of a run in batch, each in one crossing from Python: the base-pose
// prediction (b) over a chunk of physics steps (validation/analysis/prediction.py,
// BasePrediction) and the Pinocchio side of the recorded samples (validation/analysis/samples.py,
// Analysis._samples).
//
// Bound as Kernel methods by bind_analysis.cpp (it works on a Kernel's model and data through
// its public accessors, kernel_model.hpp; shift_rows, FREE_NQ/FREE_NV and the Out* helpers come
// from common.hpp). Every formula names the Python routine it mirrors: the Python stays the
// reference and the fallback (tests/kernel/test_kernel_analysis.py compares the two column by column).

#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "pinocchio/algorithm/centroidal.hpp"
#include "pinocchio/algorithm/frames.hpp"

#include "common.hpp"
#include "kernel_model.hpp"
#include "state.hpp"  // quat_rotate

namespace analysis {

using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// conventions._matrix_rows / quat_wxyz_to_matrix: R(q) of a quaternion (w, x, y, z), the same
// expressions (applied as they are to the not-normalised RK4 stage quaternions).
inline Eigen::Matrix3d quat_matrix(const double *q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  Eigen::Matrix3d R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return R;
}

// conventions.quat_derivative: dq/dt = 0.5 q (x) (0, omega), omega in body axes.
inline void quat_derivative(const double *q, const double *om, double *out) {
  const double w = q[0], x = q[1], y = q[2], z = q[3], wx = om[0], wy = om[1], wz = om[2];
  out[0] = 0.5 * (-x * wx - y * wy - z * wz);
  out[1] = 0.5 * (w * wx + y * wz - z * wy);
  out[2] = 0.5 * (w * wy - x * wz + z * wx);
  out[3] = 0.5 * (w * wz + x * wy - y * wx);
}

// The momentum-model maps in the base frame at joint angles q, base at the identity pose
// (FreeFloatingRobot.base_frame_maps_batch, Kernel::base_frame_maps_batch per configuration):
// D_b = X_bG I_G^-1 (shift to the base origin, r = -com_b), J_base_b = -D_b A_m, com_b.
struct Maps {
  Mat6 D;
  Mat6x J;
  Eigen::Vector3d com;
};

inline void maps_at(Kernel &K, const double *q, Maps &mp) {
  Eigen::VectorXd &qw = K.q_work();
  const int n = K.n();
  qw.head<FREE_NQ>() << 0, 0, 0, 0, 0, 0, 1;
  for (int j = 0; j < n; ++j) qw[FREE_NQ + j] = q[j];
  pin::Data &d = K.data();
  pin::ccrba(K.model(), d, qw, K.v_work());  // v_work is zero (Kernel never writes it)
  mp.com = d.com[0];
  shift_rows(-mp.com, d.Ig.inverse(), mp.D);
  mp.J.noalias() = -(mp.D * d.Ag.rightCols(n));
}

// One RK4 integration of the base pose y = (p [m], quat wxyz) along a sampled joint trajectory.
// With h != 0: the arithmetic of BasePrediction._advance_general (its node twist _twist,
// right-hand side _f, the cubic Hermite midpoint hermite_midpoint, the normalisation after every
// step). With h = 0: that of BasePrediction._advance_zero_momentum, the same RK4 in matrix form
// (quat_{k+1} = M_k quat_k, normalised on output only; positions as a running sum), operation
// for operation, so the two routes differ by the order of the small products only.
class Rk4 {
 public:
  Rk4(Kernel &K, const double *h_world, bool zero) : K_(K), zero_(zero), n_(K.n()) {
    for (int i = 0; i < 6; ++i) h_[i] = h_world[i];
    for (Maps *mp : {&m0_, &mm_, &m1_}) mp->J.resize(6, n_);
    qm_.resize(n_);
    qdm_.resize(n_);
    qd_.resize(n_);
  }

  // prediction._twist: [v; w] (base axes) = J_base_b qd + D_b blockdiag(R^T, R^T) h (the
  // momentum term only where h != 0; ``quat`` is the stage's attitude).
  Vec6 twist(const Maps &mp, const Eigen::VectorXd &qd, const double *quat) const {
    if (zero_) return mp.J * qd;
    const Eigen::Matrix3d R = quat_matrix(quat);
    Vec6 hb;
    hb.head<3>() = R.transpose() * h_.head<3>();
    hb.tail<3>() = R.transpose() * h_.tail<3>();
    return mp.J * qd + mp.D * hb;
  }

  // prediction._f: dy/dt = (R(quat) v, quat') for y = (p, quat).
  void f(const double *y, const Vec6 &v, double *dy) const {
    quat_rotate(y + 3, v.data(), dy);
    quat_derivative(y + 3, v.data() + 3, dy + 3);
  }

  // The prediction at every node of (t (m,), Q (m, n), QD (m, n)), node 0 being y0 itself:
  // writes P (m, 3), Quat (m, 4) and com_b (m, 3) (row-major).
  void run(const double *y0, const double *t, const double *Q, const double *QD, size_t m,
           double *P, double *Qt, double *C) {
    if (zero_)
      run_zero(y0, t, Q, QD, m, P, Qt, C);
    else
      run_general(y0, t, Q, QD, m, P, Qt, C);
  }

 private:
  using M4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
  using V4 = Eigen::Matrix<double, 4, 1>;

  // conventions.quat_rate_matrix: A with dq/dt = A q for the body rate omega (0.5 W(omega)).
  static M4 rate_matrix(const double *om) {
    const double x = om[0], y = om[1], z = om[2];
    M4 W;
    W << 0, -x, -y, -z, x, 0, z, -y, y, -z, 0, x, z, y, -x, 0;
    return 0.5 * W;
  }

  // A B for 4x4 (numpy's matmul: sums in index order).
  static M4 mul(const M4 &A, const M4 &B) {
    M4 out;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        double acc = A(i, 0) * B(0, j);
        for (int l = 1; l < 4; ++l) acc += A(i, l) * B(l, j);
        out(i, j) = acc;
      }
    return out;
  }

  // A v for 4x4 A, summed as numpy's matvec and einsum over 4 terms do (two SIMD lanes:
  // (a0 v0 + a2 v2) + (a1 v1 + a3 v3), measured on this numpy): the recursion
  // quat_{k+1} = M_k quat_k is where the order shows (its entries are O(1)).
  static V4 mulv(const M4 &A, const V4 &v) {
    V4 out;
    for (int i = 0; i < 4; ++i)
      out[i] = (A(i, 0) * v[0] + A(i, 2) * v[2]) + (A(i, 1) * v[1] + A(i, 3) * v[3]);
    return out;
  }

  // J qd of the twists with numpy's einsum order for up to 7 terms (two SIMD lanes, the odd
  // term into lane 0: (sum of even terms + last) + sum of odd terms); sequential beyond.
  Vec6 twist_einsum(const Maps &mp, const double *qd) const {
    Vec6 out;
    for (int i = 0; i < 6; ++i) {
      if (n_ < 2 || n_ > 7) {
        double acc = mp.J(i, 0) * qd[0];
        for (int j = 1; j < n_; ++j) acc += mp.J(i, j) * qd[j];
        out[i] = acc;
        continue;
      }
      double l0 = mp.J(i, 0) * qd[0], l1 = mp.J(i, 1) * qd[1];
      int j = 2;
      for (; j + 1 < n_; j += 2) {
        l0 += mp.J(i, j) * qd[j];
        l1 += mp.J(i, j + 1) * qd[j + 1];
      }
      if (j < n_) l0 += mp.J(i, j) * qd[j];
      out[i] = l0 + l1;
    }
    return out;
  }

  // conventions.quat_rotate_batch (its operation order): v + w t + u x t, t = 2 u x v.
  static Eigen::Vector3d rot_batch(const V4 &q, const double *v) {
    const double w = q[0], ux = q[1], uy = q[2], uz = q[3];
    const double t0 = 2 * (uy * v[2] - uz * v[1]), t1 = 2 * (uz * v[0] - ux * v[2]),
                 t2 = 2 * (ux * v[1] - uy * v[0]);
    return Eigen::Vector3d(v[0] + w * t0 + (uy * t2 - uz * t1),
                           v[1] + w * t1 + (uz * t0 - ux * t2),
                           v[2] + w * t2 + (ux * t1 - uy * t0));
  }

  static double norm4(const V4 &q) {
    return std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  }

  // BasePrediction._advance_zero_momentum: the twists at the nodes and midpoints (h = 0: no
  // attitude dependence), per step S2 = I + h/2 A0, K2 = Am S2, S3 = I + h/2 K2, K3 = Am S3,
  // S4 = I + h K3, K4 = A1 S4, M = I + h/6 (A0 + 2 K2 + 2 K3 + K4); quat_{k+1} = M quat_k (not
  // normalised: the map is linear, so normalising the output is exact); positions
  // p_k = p_0 + sum h/6 (R(qs) v0 + 2 R(S2 qs) vm + 2 R(S3 qs) vm + R(S4 qs) v1) with qs the
  // normalised attitude at the step's start.
  void run_zero(const double *y0, const double *t, const double *Q, const double *QD, size_t m,
                double *P, double *Qt, double *C) {
    maps_at(K_, Q, m0_);
    emit(y0, m0_, 0, P, Qt, C);
    V4 qu(y0[3], y0[4], y0[5], y0[6]);  // the unnormalised recursion
    const double p0[3] = {y0[0], y0[1], y0[2]};
    double sum[3] = {0, 0, 0};  // np.cumsum of the position increments
    const M4 eye = M4::Identity();
    Vec6 tw0 = twist_einsum(m0_, QD);
    for (size_t i = 1; i < m; ++i) {
      const double *q0 = Q + (i - 1) * n_, *q1 = Q + i * n_;
      const double *qd0 = QD + (i - 1) * n_, *qd1 = QD + i * n_;
      const double h = t[i] - t[i - 1];
      hermite(q0, q1, qd0, qd1, h);
      maps_at(K_, qm_.data(), mm_);
      maps_at(K_, q1, m1_);
      const Vec6 twm = twist_einsum(mm_, qdm_.data()), tw1 = twist_einsum(m1_, qd1);
      const M4 A0 = rate_matrix(tw0.data() + 3), Am = rate_matrix(twm.data() + 3),
               A1 = rate_matrix(tw1.data() + 3);
      const M4 S2 = eye + 0.5 * h * A0;
      const M4 K2 = mul(Am, S2);
      const M4 S3 = eye + 0.5 * h * K2;
      const M4 K3 = mul(Am, S3);
      const M4 S4 = eye + h * K3;
      const M4 K4 = mul(A1, S4);
      const M4 M = eye + h / 6 * (A0 + 2 * K2 + 2 * K3 + K4);
      const V4 qs = qu / norm4(qu);  // the normalised attitude at the step's start
      const Eigen::Vector3d dp = rot_batch(qs, tw0.data()) +
                                 2 * rot_batch(mulv(S2, qs), twm.data()) +
                                 2 * rot_batch(mulv(S3, qs), twm.data()) +
                                 rot_batch(mulv(S4, qs), tw1.data());
      qu = mulv(M, qu);
      double y[7];
      for (int a = 0; a < 3; ++a) {
        sum[a] += h / 6 * dp[a];
        y[a] = p0[a] + sum[a];
      }
      const double nq = norm4(qu);
      for (int a = 0; a < 4; ++a) y[3 + a] = qu[a] / nq;
      emit(y, m1_, i, P, Qt, C);
      std::swap(m0_, m1_);
      tw0 = tw1;
    }
  }

  void hermite(const double *q0, const double *q1, const double *qd0, const double *qd1,
               double h) {  // hermite_midpoint
    for (int j = 0; j < n_; ++j) {
      qm_[j] = 0.5 * (q0[j] + q1[j]) + h / 8 * (qd0[j] - qd1[j]);
      qdm_[j] = 1.5 * (q1[j] - q0[j]) / h - 0.25 * (qd0[j] + qd1[j]);
    }
  }

  // BasePrediction._advance_general, step by step (any momentum).
  void run_general(const double *y0, const double *t, const double *Q, const double *QD,
                   size_t m, double *P, double *Qt, double *C) {
    double y[7];
    for (int i = 0; i < 7; ++i) y[i] = y0[i];
    maps_at(K_, Q, m0_);
    emit(y, m0_, 0, P, Qt, C);
    for (size_t i = 1; i < m; ++i) {
      const double *q0 = Q + (i - 1) * n_, *q1 = Q + i * n_;
      const double *qd0 = QD + (i - 1) * n_, *qd1 = QD + i * n_;
      const double h = t[i] - t[i - 1];
      hermite(q0, q1, qd0, qd1, h);
      maps_at(K_, qm_.data(), mm_);
      maps_at(K_, q1, m1_);
      // the twist at each stage depends on the stage's attitude (h != 0): 4 evaluations
      double k1[7], k2[7], k3[7], k4[7], ys[7];
      qd_ = Eigen::Map<const Eigen::VectorXd>(qd0, n_);
      f(y, twist(m0_, qd_, y + 3), k1);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + 0.5 * h * k1[a];
      f(ys, twist(mm_, qdm_, ys + 3), k2);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + 0.5 * h * k2[a];
      f(ys, twist(mm_, qdm_, ys + 3), k3);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + h * k3[a];
      qd_ = Eigen::Map<const Eigen::VectorXd>(qd1, n_);
      f(ys, twist(m1_, qd_, ys + 3), k4);
      for (int a = 0; a < 7; ++a) y[a] = y[a] + h / 6 * (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a]);
      const double nq = std::sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6]);
      for (int a = 3; a < 7; ++a) y[a] /= nq;
      emit(y, m1_, i, P, Qt, C);
      std::swap(m0_, m1_);
    }
  }

  static void emit(const double *y, const Maps &mp, size_t i, double *P, double *Qt,
                   double *C) {
    for (int a = 0; a < 3; ++a) P[3 * i + a] = y[a], C[3 * i + a] = mp.com[a];
    for (int a = 0; a < 4; ++a) Qt[4 * i + a] = y[3 + a];
  }

  Kernel &K_;
  bool zero_;
  int n_;
  Vec6 h_;
  Maps m0_, mm_, m1_;
  Eigen::VectorXd qm_, qdm_, qd_;
};

// BasePrediction.advance over one chunk: y0 (7,) = (p [m], quat wxyz) at node 0, t (m,) [s],
// Q, QD (m, n) the joint angles [rad] and rates [rad/s] at the nodes, h_world (6,) the conserved
// momentum [p; L_G] (world axes), zero: h == 0. Returns (P (m, 3), Quat (m, 4), com_b (m, 3)),
// row 0 being y0 and com_b(Q[0]).
inline nb::tuple predict_base(Kernel &K, Vec y0, Vec t, Mat Q, Mat QD, Vec h_world,
                              bool zero) {
  need(y0.shape(0), 7, "y0");
  need(h_world.shape(0), 6, "h_world");
  const size_t m = t.shape(0);
  if (m < 1) throw std::invalid_argument("t: at least one node");
  need(Q.shape(0), m, "Q rows");
  need(QD.shape(0), m, "QD rows");
  need(Q.shape(1), K.n(), "Q columns");
  need(QD.shape(1), K.n(), "QD columns");
  double *pP, *pQ, *pC;
  Out2 Po = out2(m, 3, pP), Qo = out2(m, 4, pQ), Co = out2(m, 3, pC);
  Rk4(K, h_world.data(), zero).run(y0.data(), t.data(), Q.data(), QD.data(), m, pP, pQ, pC);
  return nb::make_tuple(Po, Qo, Co);
}

// The J* of another frame at the configuration of the last ccrba: FreeFloatingRobot._j_star
// (frame_id) (J* = J_f,m - X_fG I_G^-1 A_m), written into the rows [r0, r0 + rows) of out.
inline void frame_j_star(Kernel &K, pin::FrameIndex fid, const Mat6 &Iginv,
                         pin::Data::Matrix6x &J, Eigen::MatrixXd &out, int r0, int rows) {
  pin::Data &d = K.data();
  const int n = K.n();
  J.setZero();
  pin::getFrameJacobian(K.model(), d, fid, pin::LOCAL_WORLD_ALIGNED, J);  // places oMf[fid]
  Mat6 Me;
  shift_rows(d.oMf[fid].translation() - d.com[0], Iginv, Me);
  const Mat6x Js = J.rightCols(n) - Me * d.Ag.rightCols(n);
  out.middleRows(r0, rows) = Js.topRows(rows);
}

// The Pinocchio side of Analysis._samples at k recorded states, MuJoCo's qpos (k, 7 + n) and
// qvel (k, 6 + n), for the conserved momentum h0 (6,) the run assumes:
//   state_from_mj -> FreeFloatingRobot.kinematics(st, h0) (one ccrba; the same with the state's
//   velocity fills hg, which FreeFloatingRobot.momentum(st) reads): ee twist J* qd + ee_drift,
//   base twist J_base qd + base_drift (world-aligned, [v; w]);
//   singularity_measures(J*[:rows])[0] (sigma_min), or with ``hands`` (kernel frame ids) that
//   of the stacked J* of those frames, the first min(rows, 6) rows of each
//   (MultiSiteKinematics.stacked);
//   A_m qd (the momentum the joints alone inject), I_G,rot^-1 L0 (the rigid spin closed form),
//   Pinocchio's momentum h of the state.
// Returns (ee_pred (k, 6), base_pred (k, 6), sigma_min (k,), Am_qd (k, 6), spin (k, 3),
// h (k, 6)).
inline nb::tuple analysis_samples(Kernel &K, Mat qpos, Mat qvel, Vec h0, int rows,
                                  const std::vector<int> &hands) {
  const pin::Model &model = K.model();
  const int n = K.n(), nq = model.nq, nv = model.nv;
  const size_t k = qpos.shape(0);
  need(qpos.shape(1), nq, "qpos columns");
  need(qvel.shape(0), k, "qvel rows");
  need(qvel.shape(1), nv, "qvel columns");
  need(h0.shape(0), 6, "h0");
  if (rows < 1 || rows > 6) throw std::invalid_argument("rows must be 1..6");
  for (int f : hands)
    if (f <= 0 || f >= static_cast<int>(model.nframes))
      throw std::invalid_argument("hand frame id " + std::to_string(f) + " out of range");
  double *pe, *pb, *ps, *pa, *pw, *ph;
  Out2 ee = out2(k, 6, pe), base = out2(k, 6, pb);
  Out1 sig = out1(k, ps);
  Out2 am = out2(k, 6, pa), spin = out2(k, 3, pw), hg = out2(k, 6, ph);
  {
    pin::Data &d = K.data();
    Eigen::VectorXd &q = K.q_work();
    Eigen::VectorXd v(nv);
    const Eigen::Map<const Vec6> h(h0.data());
    pin::Data::Matrix6x J = pin::Data::Matrix6x::Zero(6, nv);
    const int hr = std::min(rows, 6);
    Eigen::MatrixXd Jstack(hands.empty() ? rows : hr * static_cast<int>(hands.size()), n);
    Mat6 Me, Mb;
    for (size_t i = 0; i < k; ++i) {
      const double *x = qpos.data() + i * nq, *xv = qvel.data() + i * nv;
      // conventions.state_from_mj then state_to_pin: q = (p, quat xyzw, q); v = (R^T v_world,
      // R^T w_world, qd) with w_world = quat_rotate(quat, qvel[3:6]) and R = R(quat)
      for (int a = 0; a < 3; ++a) q[a] = x[a];
      q[3] = x[4], q[4] = x[5], q[5] = x[6], q[6] = x[3];
      for (int j = 0; j < n; ++j) q[FREE_NQ + j] = x[FREE_NQ + j];
      double w_world[3];
      quat_rotate(x + 3, xv + 3, w_world);
      const Eigen::Matrix3d R = quat_matrix(x + 3);
      v.head<3>() = R.transpose() * Eigen::Map<const Eigen::Vector3d>(xv);
      v.segment<3>(3) = R.transpose() * Eigen::Map<const Eigen::Vector3d>(w_world);
      for (int j = 0; j < n; ++j) v[FREE_NV + j] = xv[FREE_NV + j];
      const Eigen::Map<const Eigen::VectorXd> qd(xv + FREE_NV, n);
      pin::ccrba(model, d, q, v);  // A_G, I_G, com, and h = A_G v
      // FreeFloatingRobot.kinematics / _j_star: J* = J_m - X_eeG I_G^-1 A_m
      J.setZero();
      pin::getFrameJacobian(model, d, K.ee_frame(), pin::LOCAL_WORLD_ALIGNED, J);
      const Mat6 Iginv = d.Ig.inverse();
      const Eigen::Vector3d com = d.com[0];
      shift_rows(d.oMf[K.ee_frame()].translation() - com, Iginv, Me);
      const auto Am = d.Ag.rightCols(n);
      const Mat6x Js = J.rightCols(n) - Me * Am;
      Eigen::Map<Vec6>(pe + 6 * i) = Js * qd + Me * h;
      shift_rows(Eigen::Map<const Eigen::Vector3d>(x) - com, Iginv, Mb);  // h -> base twist
      const Mat6x Jb = -(Mb * Am);
      Eigen::Map<Vec6>(pb + 6 * i) = Jb * qd + Mb * h;
      if (hands.empty()) {
        Jstack = Js.topRows(rows);
      } else {
        for (size_t s = 0; s < hands.size(); ++s)
          frame_j_star(K, static_cast<pin::FrameIndex>(hands[s]), Iginv, J, Jstack,
                       hr * static_cast<int>(s), hr);
      }
      // singularity_measures: the smallest singular value (numpy's SVD there: the two agree
      // to rounding, relative ~1e-16 of the largest)
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Jstack);
      ps[i] = svd.singularValues()[svd.singularValues().size() - 1];
      Eigen::Map<Vec6>(pa + 6 * i) = Am * qd;
      // the rigid spin closed form w = I_G^-1 L0 (np.linalg.solve: LU with partial pivoting)
      Eigen::Map<Eigen::Vector3d>(pw + 3 * i) =
          d.Ig.inertia().matrix().partialPivLu().solve(h.tail<3>());
      Eigen::Map<Vec6>(ph + 6 * i) = d.hg.toVector();
    }
  }
  return nb::make_tuple(ee, base, sig, am, spin, hg);
}

}  // namespace analysis
