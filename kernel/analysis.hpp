// The after-loop analysis of a run in batch, each in one crossing from Python: the base-pose
// prediction (b) over a chunk of physics steps (validation/prediction.py, BasePrediction) and the
// Pinocchio side of the recorded samples (validation/analysis.py, Analysis._samples).
//
// Included by freefloat_kernel.cpp after class Kernel (it works on a Kernel's model and data
// through its public accessors; shift_rows, FREE_NQ/FREE_NV and the Out* helpers come from
// there). Every formula names the Python routine it mirrors: the Python stays the reference
// and the fallback (tests/test_kernel_analysis.py compares the two column by column).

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

// conventions.quat_rotate: R(q) v = v + w t + u x t, t = 2 u x v (u = (x, y, z)).
inline void quat_rotate(const double *q, const double *v, double *out) {
  const double w = q[0], x = q[1], y = q[2], z = q[3], a = v[0], b = v[1], c = v[2];
  const double tx = 2 * (y * c - z * b), ty = 2 * (z * a - x * c), tz = 2 * (x * b - y * a);
  out[0] = a + w * tx + y * tz - z * ty;
  out[1] = b + w * ty + z * tx - x * tz;
  out[2] = c + w * tz + x * ty - y * tx;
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

// One RK4 integration of the base pose y = (p [m], quat wxyz) along a sampled joint trajectory,
// the arithmetic of BasePrediction._advance_general (its node twist _twist, right-hand side _f,
// the cubic Hermite midpoint hermite_midpoint, the normalisation after every step; with zero
// momentum the twist is evaluated once per node as there). BasePrediction._advance_zero_momentum
// is the same RK4 in matrix form: its values differ from these at rounding level only.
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
    double y[7];
    for (int i = 0; i < 7; ++i) y[i] = y0[i];
    maps_at(K_, Q, m0_);
    emit(y, m0_, 0, P, Qt, C);
    for (size_t i = 1; i < m; ++i) {
      const double *q0 = Q + (i - 1) * n_, *q1 = Q + i * n_;
      const double *qd0 = QD + (i - 1) * n_, *qd1 = QD + i * n_;
      const double h = t[i] - t[i - 1];
      for (int j = 0; j < n_; ++j) {  // hermite_midpoint
        qm_[j] = 0.5 * (q0[j] + q1[j]) + h / 8 * (qd0[j] - qd1[j]);
        qdm_[j] = 1.5 * (q1[j] - q0[j]) / h - 0.25 * (qd0[j] + qd1[j]);
      }
      maps_at(K_, qm_.data(), mm_);
      maps_at(K_, q1, m1_);
      const Eigen::Map<const Eigen::VectorXd> qd0v(qd0, n_), qd1v(qd1, n_);
      Vec6 tw0, twm, tw1;
      if (zero_) {
        qd_ = qd0v;
        tw0 = twist(m0_, qd_, nullptr);
        twm = twist(mm_, qdm_, nullptr);
        qd_ = qd1v;
        tw1 = twist(m1_, qd_, nullptr);
      }
      double k1[7], k2[7], k3[7], k4[7], ys[7];
      qd_ = qd0v;
      f(y, zero_ ? tw0 : twist(m0_, qd_, y + 3), k1);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + 0.5 * h * k1[a];
      f(ys, zero_ ? twm : twist(mm_, qdm_, ys + 3), k2);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + 0.5 * h * k2[a];
      f(ys, zero_ ? twm : twist(mm_, qdm_, ys + 3), k3);
      for (int a = 0; a < 7; ++a) ys[a] = y[a] + h * k3[a];
      qd_ = qd1v;
      f(ys, zero_ ? tw1 : twist(m1_, qd_, ys + 3), k4);
      for (int a = 0; a < 7; ++a) y[a] = y[a] + h / 6 * (k1[a] + 2 * k2[a] + 2 * k3[a] + k4[a]);
      const double nq = std::sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5] + y[6] * y[6]);
      for (int a = 3; a < 7; ++a) y[a] /= nq;
      emit(y, m1_, i, P, Qt, C);
      std::swap(m0_, m1_);
    }
  }

 private:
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
